"""ftc_ros_common.cdr against rclpy.serialization, over many random messages of every type the
graph publishes or takes through it: the codec's bytes equal rclpy's at every byte that carries
a value (Fast CDR leaves alignment padding as its buffer held it, and rclpy's bytes end with
the spare room of its size estimate; the codec writes zeros and ends at the last field),
rclpy reads the codec's bytes back into the same message, and the codec reads rclpy's bytes into
the message's values. A Layout packs and unpacks the same bytes as the Codec."""
import math
import random

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from ftc_interfaces.msg import ControllerState, DriverStatus, FaultEstimate
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ftc_ros_common.cdr import Codec, Layout

TYPES = (JointState, FaultEstimate, ControllerState, DriverStatus, Clock)
RANGES = {'b': (-128, 127), 'B': (0, 255), 'h': (-2 ** 15, 2 ** 15 - 1), 'H': (0, 2 ** 16 - 1),
          'i': (-2 ** 31, 2 ** 31 - 1), 'I': (0, 2 ** 32 - 1), 'q': (-2 ** 63, 2 ** 63 - 1),
          'Q': (0, 2 ** 64 - 1)}
MESSAGES = 300      # random messages per type


def random_number(rng, code):
    if code == '?':
        return rng.random() < 0.5
    if code in 'fd':
        pick = rng.random()
        if pick < 0.05:
            return rng.choice([math.nan, math.inf, -math.inf, 0.0, -0.0])
        value = rng.uniform(-1e3, 1e3) * 10 ** rng.randint(-8, 8)
        return float(struct_round(value)) if code == 'f' else value
    low, high = RANGES[code]
    return rng.randint(low, high)


def struct_round(value):
    """The float32 nearest to `value` (what a float32 field holds)."""
    import struct
    return struct.unpack('<f', struct.pack('<f', value))[0]


def random_text(rng):
    alphabet = 'abcxyz_019 /éü'
    return ''.join(rng.choice(alphabet) for _ in range(rng.randint(0, 12)))


def random_values(rng, codec):
    values = {}
    for path, kind, code, _size, count in codec.fields:
        if kind == 'prim':
            values[path] = random_number(rng, code)
        elif kind == 'string':
            values[path] = random_text(rng)
        elif kind == 'seq':
            values[path] = [random_number(rng, code) for _ in range(rng.randint(0, 7))]
        elif kind == 'array':
            values[path] = [random_number(rng, code) for _ in range(count)]
        elif kind == 'strings':
            values[path] = [random_text(rng) for _ in range(rng.randint(0, 5))]
        else:
            values[path] = [random_text(rng) for _ in range(count)]
    return values


def build(msg_class, values):
    """The rclpy message of `values` ({path: value})."""
    msg = msg_class()
    for path, value in values.items():
        *parents, name = path.split('.')
        target = msg
        for part in parents:
            target = getattr(target, part)
        setattr(target, name, value)
    return msg


def same(a, b):
    """Equal values, NaN equal to NaN, sequences element-wise."""
    if isinstance(a, (list, tuple)) or hasattr(a, 'tolist'):
        a, b = list(a), list(b)
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b))
    if isinstance(a, float) and math.isnan(a):
        return isinstance(b, float) and math.isnan(b)
    return a == b


def value_of(msg, path):
    for part in path.split('.'):
        msg = getattr(msg, part)
    return msg


@pytest.mark.parametrize('msg_class', TYPES, ids=lambda c: c.__name__)
def test_codec_bytes_are_rclpys_at_every_value_byte(msg_class):
    rng = random.Random(f'cdr {msg_class.__name__}')
    codec = Codec(msg_class)
    for _ in range(MESSAGES):
        values = random_values(rng, codec)
        msg = build(msg_class, values)
        ours, theirs = codec.serialize(values), serialize_message(msg)
        pads = set(codec.padding(ours))
        assert set(codec.padding(theirs)) == pads | set(range(len(ours), len(theirs)))
        differ = [i for i, (x, y) in enumerate(zip(ours, theirs)) if x != y]
        assert set(differ) <= pads, (msg_class.__name__, differ, sorted(pads))
        assert all(ours[i] == 0 for i in pads)
        assert deserialize_message(ours, msg_class) == msg or all(
            same(value_of(deserialize_message(ours, msg_class), p), value_of(msg, p))
            for p in codec.paths)
        back = codec.deserialize(theirs)
        assert set(back) == set(codec.paths)
        for path in codec.paths:
            assert same(back[path], value_of(msg, path)), path


@pytest.mark.parametrize('msg_class', TYPES, ids=lambda c: c.__name__)
def test_a_layout_packs_and_unpacks_the_codecs_bytes(msg_class):
    rng = random.Random(f'layout {msg_class.__name__}')
    codec = Codec(msg_class)
    for _ in range(MESSAGES // 3):
        sample = random_values(rng, codec)
        layout = Layout(codec, sample)
        for _ in range(3):
            values = dict(sample)       # the same strings and lengths, new numbers
            for path, kind, code, _size, _count in codec.fields:
                if kind == 'prim':
                    values[path] = random_number(rng, code)
                elif kind in ('seq', 'array'):
                    values[path] = [random_number(rng, code) for _ in sample[path]]
            assert set(layout.paths) == {p for p, kind, *_ in codec.fields if kind == 'prim' or (
                kind in ('seq', 'array') and sample[p])}
            data = layout.pack(*(values[p] for p in layout.paths))
            assert data == codec.serialize(values)
            groups = layout.unpack(serialize_message(build(msg_class, values)))
            assert groups is not None
            for path, got in zip(layout.paths, groups):
                assert same(got, values[path]), path


def test_a_layout_refuses_bytes_of_another_layout():
    codec = Codec(JointState)
    names = ['joint_1', 'joint_2', 'joint_3']
    layout = Layout(codec, {'name': names, 'position': [0.0] * 3, 'velocity': [0.0] * 3,
                            'effort': [0.0] * 3})
    other = [{'name': ['joint_2', 'joint_1', 'joint_3'], 'position': [1.0] * 3,
              'velocity': [0.0] * 3, 'effort': [0.0] * 3},              # same size, other order
             {'name': names, 'position': [1.0] * 3, 'effort': [0.0] * 3},   # no velocities
             {'header.frame_id': 'a', 'name': names, 'position': [1.0] * 3,
              'velocity': [0.0] * 3, 'effort': [0.0] * 3}]
    for values in other:
        assert layout.unpack(serialize_message(build(JointState, values))) is None


def test_malformed_bytes_and_unhandled_types_are_refused_in_one_line():
    codec = Codec(JointState)
    data = codec.serialize({'name': ['joint_1'], 'position': [1.0]})
    with pytest.raises(ValueError, match='JointState: malformed CDR'):
        codec.deserialize(data[:-3])
    with pytest.raises(ValueError, match='JointState: not little-endian CDR'):
        codec.deserialize(b'\x00\x00' + data[2:])
    with pytest.raises(TypeError, match='DiagnosticArray.status: a sequence of messages'):
        Codec(DiagnosticArray)


def test_read_gives_every_field_by_either_path():
    codec = Codec(JointState)
    names = ['joint_1', 'joint_2', 'joint_3']
    sample = {'name': names, 'position': [0.0] * 3, 'velocity': [0.0] * 3, 'effort': [0.0] * 3}
    layout = Layout(codec, sample)
    for values in (dict(sample, position=[1.0, 2.0, 3.0]),                   # the layout's
                   {'name': names[:2], 'position': [1.0, 2.0], 'effort': [4.0, 5.0]}):  # not
        data = serialize_message(build(JointState, values))
        got = layout.read(data)
        assert got.keys() == set(codec.paths)
        for path in codec.paths:
            assert same(got[path], values.get(path, '' if path == 'header.frame_id' else
                                              0 if 'stamp' in path else [])), path
