"""ftc_ros_common.joint_order: message fields in URDF joint order, or the reason they are unusable."""
import numpy as np

from ftc_ros_common.joint_order import JointOrder

URDF = ('joint_1', 'joint_2', 'joint_3')


def test_fields_in_urdf_order_pass_through_and_no_names_means_urdf_order():
    order = JointOrder(URDF)
    for names in (URDF, ()):
        (q, dq), reason = order.pick(names, positions=[1.0, 2.0, 3.0], velocities=[4, 5, 6])
        assert reason is None
        np.testing.assert_array_equal(q, [1.0, 2.0, 3.0])
        np.testing.assert_array_equal(dq, [4.0, 5.0, 6.0])
        assert dq.dtype == float


def test_a_permutation_and_extra_joints_are_put_into_urdf_order():
    order = JointOrder(URDF)
    (q,), _ = order.pick(['joint_3', 'joint_1', 'joint_2'], positions=[3.0, 1.0, 2.0])
    np.testing.assert_array_equal(q, [1.0, 2.0, 3.0])
    (q,), _ = order.pick(['gripper', 'joint_2', 'joint_1', 'joint_3'], p=[9.0, 2.0, 1.0, 3.0])
    np.testing.assert_array_equal(q, [1.0, 2.0, 3.0])
    assert order.index(['joint_3', 'joint_1', 'joint_2']) == [1, 2, 0]


def test_unusable_messages_say_why():
    order = JointOrder(URDF)
    arrays, reason = order.pick(['joint_1', 'joint_2'], positions=[1.0, 2.0])
    assert arrays is None and "lack ['joint_3']" in reason
    arrays, reason = order.pick(URDF, positions=[1.0, 2.0], velocities=[1.0, 2.0, 3.0])
    assert arrays is None and reason == '2 positions for 3 joints'
    arrays, reason = order.pick(URDF, positions=[1.0, float('nan'), 3.0])
    assert arrays is None and reason.startswith('non-finite positions')
