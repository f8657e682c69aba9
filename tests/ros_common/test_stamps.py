"""The control grid's stamps (ftc_ros_common.stamps): what the controller and the observer do
first with a serialized joint state."""
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState

from ftc_ros_common.cdr import Layout, codec
from ftc_ros_common.stamps import read_step, step_stamp

DT_NS = 2_000_000
NAMES = ['joint_1', 'joint_2', 'joint_3']


def layout():
    zeros = [0.0] * 3
    return Layout(codec(JointState), {'name': NAMES, 'position': zeros, 'velocity': zeros,
                                      'effort': zeros})


def state(sec, nanosec):
    msg = JointState(name=NAMES, position=[0.1, 0.2, 0.3], velocity=[0.0] * 3, effort=[0.0] * 3)
    msg.header.stamp.sec, msg.header.stamp.nanosec = sec, nanosec
    return serialize_message(msg)


def test_a_state_on_the_grid_gives_its_step_and_fields():
    stamp = step_stamp(1234, DT_NS)
    msg, got, k = read_step(layout(), state(stamp.sec, stamp.nanosec), DT_NS, 'joint state')
    assert k == 1234 and got == (stamp.sec, stamp.nanosec)
    assert list(msg['position']) == [0.1, 0.2, 0.3]


def test_a_stamp_off_the_grid_is_refused_with_the_line_to_warn():
    with pytest.raises(ValueError, match=r'^joint state stamp 2\.000000001 is not on the '
                                         r'0\.002 s grid; ignored$'):
        read_step(layout(), state(2, 1), DT_NS, 'joint state')


def test_bytes_that_do_not_read_are_refused_with_the_line_to_warn():
    with pytest.raises(ValueError, match=r'^unreadable joint state \(.+\); ignored$'):
        read_step(layout(), b'\x00\x01\x00\x00garbage', DT_NS, 'joint state')
