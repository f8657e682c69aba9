"""CDR codecs of the per-step topics: serialized publishing and raw subscriptions.

rclpy turns every message it publishes or takes into a Python object field by field, each
field through a setter that checks its type and range in Python (a JointState about 10 us, a
ControllerState about 40 us on this machine). On the hot path the nodes skip those objects: a
`Codec` of a message type writes the bytes that `rclpy.serialization.serialize_message` would
write (`Publisher.publish` takes them as they are) from plain values, and reads the bytes of a
raw subscription (`create_subscription(..., raw=True)`) into plain values; it is checked byte
for byte against rclpy.serialization over many random messages of every type the graph sends
this way (tests/core/test_cdr.py).

The format is the plain little-endian CDR (XCDR1) of ROS 2 (the OMG DDS-XTypes spec, sec. 7.4.3;
what rmw_fastrtps writes): a 4-byte encapsulation header 00 01 00 00, then the fields in order,
each primitive aligned to its size from the start of the body (8 at most), a string as a uint32
length including its NUL terminator followed by its bytes and the NUL, a sequence as a uint32
count followed by its elements, a nested message as its fields. A Codec handles message types
made of primitives, strings, nested messages and sequences or fixed arrays of primitives or
strings (every type of the graph's loop topics); a sequence of messages is refused when the
codec is made (TypeError naming the field).

Values are given and returned by the field's path (`header.stamp.sec`, `position`); a field
left out of `serialize` takes its type's default (0, '', empty), as a message constructed
without it would.
"""
import functools
import struct

from ftc_bag.type_registry import message_class

_PRIMITIVES = {   # rosidl type -> (struct code, size)
    'boolean': ('?', 1), 'octet': ('B', 1), 'char': ('b', 1), 'uint8': ('B', 1),
    'int8': ('b', 1), 'uint16': ('H', 2), 'int16': ('h', 2), 'uint32': ('I', 4),
    'int32': ('i', 4), 'uint64': ('Q', 8), 'int64': ('q', 8), 'float': ('f', 4),
    'double': ('d', 8),
}
_ENCAPSULATION = b'\x00\x01\x00\x00'   # CDR, little endian
_UINT32 = struct.Struct('<I')


def _message_class(namespaced):
    """The class of a nested message type (rosidl NamespacedType: pkg, msg, Name)."""
    return message_class('/'.join(namespaced.namespaces + [namespaced.name]))


def _fields(msg_class, prefix=''):
    """[(path, kind, code, size, count)] of a message class, nested messages flattened;
    kind: 'prim', 'string', 'seq', 'array', 'strings' (a sequence of strings), 'strarray'."""
    from rosidl_parser.definition import (AbstractNestedType, AbstractString, Array,
                                          BasicType, NamespacedType)
    out = []
    for name, slot in zip(msg_class.get_fields_and_field_types(), msg_class.SLOT_TYPES):
        path = prefix + name
        if isinstance(slot, BasicType):
            code, size = _PRIMITIVES[slot.typename]
            out.append((path, 'prim', code, size, None))
        elif isinstance(slot, AbstractString):
            out.append((path, 'string', None, 4, None))
        elif isinstance(slot, NamespacedType):
            out += _fields(_message_class(slot), path + '.')
        elif isinstance(slot, AbstractNestedType):
            inner = slot.value_type
            count = slot.size if isinstance(slot, Array) else None
            if isinstance(inner, BasicType):
                code, size = _PRIMITIVES[inner.typename]
                out.append((path, 'array' if count is not None else 'seq', code, size, count))
            elif isinstance(inner, AbstractString):
                out.append((path, 'strarray' if count is not None else 'strings', None, 4,
                            count))
            else:
                raise TypeError(f'{msg_class.__name__}.{path}: a sequence of messages is not '
                                'handled by this codec')
        else:
            raise TypeError(f'{msg_class.__name__}.{path}: field type {slot!r} not handled')
    return out


@functools.lru_cache(maxsize=None)
def codec(msg_class):
    """The Codec of a message class (one per class and process)."""
    return Codec(msg_class)


class Codec:
    """Serialize / deserialize one message type from / to plain values by field path."""

    def __init__(self, msg_class):
        self.msg_class = msg_class
        self.fields = _fields(msg_class)
        self.paths = [f[0] for f in self.fields]

    def serialize(self, values):
        """The CDR bytes of the message whose fields are `values` ({path: value}); a sequence
        may be any iterable of numbers (a list, a tuple, a numpy array)."""
        buf = bytearray(_ENCAPSULATION)
        for path, kind, code, size, count in self.fields:
            value = values.get(path)
            if kind == 'prim':
                buf += b'\0' * (-(len(buf) - 4) % size)
                buf += struct.pack('<' + code, 0 if value is None else value)
            elif kind == 'string':
                _put_string(buf, value or '')
            elif kind in ('seq', 'array'):
                value = () if value is None else tuple(value)
                if kind == 'seq':
                    buf += b'\0' * (-(len(buf) - 4) % 4)
                    buf += _UINT32.pack(len(value))
                elif len(value) != count:
                    raise ValueError(f'{path}: {len(value)} values for an array of {count}')
                if value:
                    buf += b'\0' * (-(len(buf) - 4) % size)
                    buf += struct.pack(f'<{len(value)}{code}', *value)
            else:
                value = () if value is None else list(value)
                if kind == 'strings':
                    buf += b'\0' * (-(len(buf) - 4) % 4)
                    buf += _UINT32.pack(len(value))
                elif len(value) != count:
                    raise ValueError(f'{path}: {len(value)} strings for an array of {count}')
                for text in value:
                    _put_string(buf, text)
        return bytes(buf)

    def deserialize(self, data):
        """{path: value} of CDR bytes (a primitive as a Python scalar, a string as str, a
        sequence as a tuple); ValueError for bytes that are not this type's CDR."""
        return self._read(data, None)

    def padding(self, data):
        """The offsets of the bytes that carry no value in CDR bytes of this type: alignment
        padding and what follows the last field (Fast CDR leaves padding as it was in its
        buffer, and rclpy.serialization's bytes end with the room its size estimate left;
        this codec writes zeros and ends at the last field)."""
        pads = []
        self._read(data, pads)
        return pads

    def _read(self, data, pads):
        if data[:2] != _ENCAPSULATION[:2]:
            raise ValueError(f'{self.msg_class.__name__}: not little-endian CDR '
                             f'(encapsulation {bytes(data[:4]).hex()})')
        out = {}
        pos = 4

        def align(pos, size):
            skip = -(pos - 4) % size
            if pads is not None:
                pads.extend(range(pos, pos + skip))
            return pos + skip
        try:
            for path, kind, code, size, count in self.fields:
                if kind == 'prim':
                    pos = align(pos, size)
                    (out[path],) = struct.unpack_from('<' + code, data, pos)
                    pos += size
                elif kind == 'string':
                    pos, out[path] = _get_string(data, align(pos, 4))
                elif kind in ('seq', 'array'):
                    if kind == 'seq':
                        pos = align(pos, 4)
                        (count,) = _UINT32.unpack_from(data, pos)
                        pos += 4
                    if count:
                        pos = align(pos, size)
                    out[path] = struct.unpack_from(f'<{count}{code}', data, pos)
                    pos += count * size
                else:
                    if kind == 'strings':
                        pos = align(pos, 4)
                        (count,) = _UINT32.unpack_from(data, pos)
                        pos += 4
                    texts = []
                    for _ in range(count):
                        pos, text = _get_string(data, align(pos, 4))
                        texts.append(text)
                    out[path] = texts
            if pads is not None:
                pads.extend(range(pos, len(data)))
        except (struct.error, UnicodeDecodeError) as err:
            raise ValueError(f'{self.msg_class.__name__}: malformed CDR at byte {pos}: '
                             f'{err}') from None
        return out


def _put_string(buf, text):
    raw = text.encode()
    buf += b'\0' * (-(len(buf) - 4) % 4)
    buf += _UINT32.pack(len(raw) + 1)
    buf += raw
    buf += b'\0'


def _get_string(data, pos):
    (length,) = _UINT32.unpack_from(data, pos)
    if length < 1 or pos + 4 + length > len(data):
        raise struct.error(f'string of {length} bytes does not fit')
    text = bytes(data[pos + 4:pos + 3 + length]).decode()
    return pos + 4 + length, text


class Layout:
    """One fixed byte layout of a message type, for the messages of a topic that keep their
    strings and sequence lengths from step to step (the names of the joints, three values per
    joint): `pack` writes the numbers into a copy of the template in a few `struct` calls, and
    `unpack` reads them back from bytes of that layout (None for bytes of another layout, which
    `Codec.deserialize` then reads).

    `sample` ({path: value}, as for Codec.serialize) fixes every string and every sequence
    length; the numeric fields (primitives, sequences and arrays of them, but not a sequence
    the sample leaves empty) are the groups, in field order (`paths`), that `pack` takes and
    `unpack` returns: a scalar for a primitive, a sequence for a sequence or array (of the
    sample's length)."""

    def __init__(self, codec, sample):
        self.codec = codec
        self.template = codec.serialize(sample)
        self.groups = []       # (path, struct.Struct, offset, scalar)
        fixed = []             # (start, stop): length prefixes and string bytes (not padding)
        constants = {}         # path -> value, of the fields that are not groups
        pos = 4

        def skip(pos, size):
            return pos + (-(pos - 4) % size)

        def prefix(pos):       # a uint32 length or count: the same in every message
            pos = skip(pos, 4)
            fixed.append((pos, pos + 4))
            return pos + 4
        for path, kind, code, size, count in codec.fields:
            if kind == 'prim':
                pos = skip(pos, size)
                self.groups.append((path, struct.Struct('<' + code), pos, True))
                pos += size
            elif kind in ('seq', 'array'):
                if kind == 'seq':
                    pos = prefix(pos)
                    count = len(sample.get(path) or ())
                if count:
                    pos = skip(pos, size)
                    self.groups.append((path, struct.Struct(f'<{count}{code}'), pos, False))
                    pos += count * size
                else:
                    constants[path] = ()
            else:
                texts = [sample.get(path) or ''] if kind == 'string' else list(
                    sample.get(path) or ())
                constants[path] = texts[0] if kind == 'string' else texts
                if kind == 'strings':
                    pos = prefix(pos)
                for text in texts:
                    pos = prefix(pos)
                    fixed.append((pos, pos + len(text.encode()) + 1))
                    pos += len(text.encode()) + 1
        self.size = pos
        self.constants = constants
        self.fixed = []        # merged (start, stop, bytes)
        for start, stop in fixed:
            if stop == start:
                continue
            if self.fixed and self.fixed[-1][1] == start:
                start = self.fixed.pop()[0]
            self.fixed.append((start, stop, self.template[start:stop]))
        self.paths = [g[0] for g in self.groups]

    def pack(self, *groups):
        """The CDR bytes of the layout with these numeric groups (in the order of `paths`)."""
        buf = bytearray(self.template)
        for (_path, packer, offset, scalar), value in zip(self.groups, groups):
            if scalar:
                packer.pack_into(buf, offset, value)
            else:
                packer.pack_into(buf, offset, *value)
        return bytes(buf)

    def unpack(self, data):
        """The numeric groups (in the order of `paths`) of bytes of this layout (what follows
        its last field is ignored, as Codec.deserialize does), else None."""
        if len(data) < self.size:
            return None
        for start, stop, expected in self.fixed:
            if data[start:stop] != expected:
                return None
        return [packer.unpack_from(data, offset)[0] if scalar else
                packer.unpack_from(data, offset) for _path, packer, offset, scalar in self.groups]

    def read(self, data):
        """{path: value} of CDR bytes of this type: from the layout when the bytes have it,
        else through Codec.deserialize (ValueError for bytes that are not this type's CDR)."""
        groups = self.unpack(data)
        if groups is None:
            return self.codec.deserialize(data)
        values = dict(self.constants)
        values.update(zip(self.paths, groups))
        return values
