"""Bulk decoding of a topic's CDR messages into numpy columns (rosbags' field definitions).

Per-message deserialisation costs 20-30 us in rosbags, most of a 60 s run's read time.
Messages of one topic that share a byte layout (same length, same strings and sequence lengths:
every step of a run) are decoded in bulk instead: the layout of the first is walked once with
the type's field definitions, checked against rosbags' decoding of that message, and every
numeric field is cut out of the stacked bytes with numpy. Other messages go through rosbags.
The analysis (ftc_bag_tools.bag_reader) reads its columns through `decode`.
"""
from collections.abc import Collection
from dataclasses import dataclass
from typing import Any

import numpy as np

_SIZES = {'bool': 1, 'byte': 1, 'char': 1, 'int8': 1, 'uint8': 1, 'int16': 2, 'uint16': 2,
          'int32': 4, 'uint32': 4, 'float32': 4, 'int64': 8, 'uint64': 8, 'float64': 8}
_DTYPES = {'bool': 'b1', 'byte': 'u1', 'char': 'u1', 'int8': 'i1', 'uint8': 'u1', 'int16': 'i2',
           'uint16': 'u2', 'int32': 'i4', 'uint32': 'u4', 'float32': 'f4', 'int64': 'i8',
           'uint64': 'u8', 'float64': 'f8'}


class _Unsupported(Exception):
    """A field the bulk decoder does not walk (sequences of messages): use rosbags."""


class _Layout:
    """Byte layout of one CDR message: numeric fields and the bytes that fix the layout."""

    def __init__(self, store: Any, msgtype: str, raw: bytes) -> None:
        from rosbags.typesys.base import Nodetype
        self._store, self._nodetype = store, Nodetype
        self.raw = raw
        self.order = '<' if raw[1] & 1 else '>'
        # path -> (offset, dtype, count or None for a scalar)
        self.leaves: dict[str, tuple[int, str, int | None]] = {}
        self.strings: dict[str, Any] = {}   # path -> str or list of str
        # (start, stop): length prefixes and string bytes
        self.structure: list[tuple[int, int]] = []
        self.size = len(raw)
        self.end = self._walk(msgtype, 4, '')
        if self.end > self.size:
            raise _Unsupported('message shorter than its layout')

    def _align(self, pos: int, size: int) -> int:
        return 4 + (pos - 4 + size - 1) // size * size

    def _uint32(self, pos: int) -> int:
        if pos + 4 > self.size:
            raise _Unsupported('truncated')
        self.structure.append((pos, pos + 4))
        return int(np.frombuffer(self.raw, self.order + 'u4', 1, pos)[0])

    def _string(self, pos: int) -> tuple[int, str]:
        pos = self._align(pos, 4)
        length = self._uint32(pos)
        self.structure.append((pos + 4, pos + 4 + length))
        text = bytes(self.raw[pos + 4:pos + 4 + max(0, length - 1)]).decode()
        return pos + 4 + length, text

    def _walk(self, msgtype: str, pos: int, prefix: str) -> int:
        N = self._nodetype
        for name, (kind, detail) in self._store.fielddefs[msgtype][1]:
            path = prefix + name
            if kind == N.NAME:
                pos = self._walk(detail, pos, path + '.')
            elif kind == N.BASE:
                typ = detail[0]
                if typ == 'string':
                    pos, self.strings[path] = self._string(pos)
                else:
                    pos = self._align(pos, _SIZES[typ])
                    self.leaves[path] = (pos, self.order + _DTYPES[typ], None)
                    pos += _SIZES[typ]
            elif kind in (N.ARRAY, N.SEQUENCE):
                (sub_kind, sub), count = detail
                if sub_kind != N.BASE:
                    raise _Unsupported(f'{path}: sequence of messages')
                if kind == N.SEQUENCE:
                    pos = self._align(pos, 4)
                    count = self._uint32(pos)
                    pos += 4
                typ = sub[0]
                if typ == 'string':
                    values = []
                    for _ in range(count):
                        pos, text = self._string(pos)
                        values.append(text)
                    self.strings[path] = values
                else:
                    if count:
                        pos = self._align(pos, _SIZES[typ])
                    self.leaves[path] = (pos, self.order + _DTYPES[typ], count)
                    pos += count * _SIZES[typ]
            else:
                raise _Unsupported(f'{path}: field kind {kind}')
        return pos


def _get(msg: Any, path: str) -> Any:
    for part in path.split('.'):
        msg = getattr(msg, part)
    return msg


@dataclass
class Group:
    """Rows of one topic decoded together: numeric fields (rows, ...) and their strings."""
    rows: np.ndarray
    values: dict[str, np.ndarray]
    strings: dict[str, Any]


def decode(store: Any, msgtype: str, raws: list[bytes], paths: Collection[str],
           string_paths: Collection[str] = ()) -> list[Group]:
    """Decode the messages `raws` (list of CDR bytes) of `msgtype`: a list of Group covering
    every row, each with the numeric `paths` as arrays and the `string_paths` values."""
    groups: list[Group] = []
    if not raws:
        return groups
    lengths = np.fromiter((len(r) for r in raws), dtype=np.int64, count=len(raws))
    pending: list[int] = []             # rows for rosbags
    for length in np.unique(lengths):
        rows = np.flatnonzero(lengths == length)
        try:
            layout = _Layout(store, msgtype, raws[rows[0]])
            reference = store.deserialize_cdr(raws[rows[0]], msgtype)
            for path in paths:
                offset, dtype, count = layout.leaves[path]
                got = np.frombuffer(layout.raw, dtype, 1 if count is None else count, offset)
                want = np.atleast_1d(np.asarray(_get(reference, path)))
                if got.shape != want.shape or not np.array_equal(got, want, equal_nan=True):
                    raise _Unsupported(f'{path}: layout disagrees with rosbags')
            for path in string_paths:
                want = _get(reference, path)
                if layout.strings[path] != (list(want) if isinstance(want, list) else want):
                    raise _Unsupported(f'{path}: layout disagrees with rosbags')
        except (_Unsupported, KeyError):
            pending.extend(rows.tolist())
            continue
        block = np.frombuffer(b''.join(raws[i] for i in rows), np.uint8).reshape(rows.size,
                                                                                    int(length))
        if layout.structure and rows.size > 1:
            cols = np.concatenate([np.arange(a, b) for a, b in layout.structure if b > a]
                                  or [np.zeros(0, dtype=np.int64)])
            same = np.all(block[:, cols] == block[0, cols], axis=1)
        else:
            same = np.ones(rows.size, dtype=bool)
        pending.extend(rows[~same].tolist())
        rows, block = rows[same], block[same]
        values: dict[str, np.ndarray] = {}
        for path in paths:
            offset, dtype, count = layout.leaves[path]
            width = np.dtype(dtype).itemsize * (1 if count is None else count)
            column = np.ascontiguousarray(block[:, offset:offset + width]).view(dtype)
            column = column.astype(column.dtype.newbyteorder('='))
            values[path] = column[:, 0] if count is None else column.reshape(rows.size, count)
        groups.append(Group(rows, values, {p: layout.strings[p] for p in string_paths}))
    for i in pending:
        msg = store.deserialize_cdr(raws[i], msgtype)
        values = {}
        for path in paths:
            value = np.asarray(_get(msg, path))
            values[path] = value[None] if value.ndim == 0 else value[None, :]
        strings = {p: (list(v) if isinstance(v := _get(msg, p), list) else v)
                   for p in string_paths}
        groups.append(Group(np.array([i]), values, strings))
    return groups

