"""ftc_ros_common.rclpy_internals against the installed rclpy: each private use still means
what node_main, the recorder and the Foxglove bridge take it for. A failure here means rclpy
changed; update that module."""
import time
import types

import pytest
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rclpy.time import Time
from sensor_msgs.msg import JointState

from fara_bringup.domain import reserve_domain
from ftc_ros_common.rclpy_internals import (clock_now, parameter_override_names, raw_taker,
                                            rcl_error)


@pytest.fixture
def context():
    ctx = rclpy.Context()
    yield ctx
    rclpy.try_shutdown(context=ctx)


def test_rcl_error_is_what_rclpy_init_raises_for_a_malformed_command_line(context):
    error = rcl_error()
    assert error is not Exception
    with pytest.raises(error) as raised:
        rclpy.init(args=['probe', '--ros-args', '-p', 'no_assignment'], context=context)
    print(f'\n{type(raised.value).__name__}: {str(raised.value).splitlines()[0]}')


def test_rcl_error_is_what_a_node_raises_for_malformed_cli_args(context):
    rclpy.init(args=['probe'], context=context)
    with pytest.raises(rcl_error()):
        Node('probe', context=context, cli_args=['--ros-args', '-p', 'no_assignment'])


def test_parameter_override_names_are_those_of_the_files_and_dash_p(context, tmp_path):
    params = tmp_path / 'probe.yaml'
    params.write_text('probe:\n  ros__parameters:\n    from_file: 2.5\n')
    rclpy.init(args=['probe'], context=context)
    node = Node('probe', context=context, start_parameter_services=False,
                cli_args=['--ros-args', '-p', 'from_cli:=1', '--params-file', str(params)])
    try:
        node.declare_parameter('from_cli', 0)
        # declared or not, an override is listed; a declared parameter without one is not
        node.declare_parameter('declared_only', 0)
        assert parameter_override_names(node) == {'from_cli', 'from_file'}
    finally:
        node.destroy_node()


def test_a_node_without_the_internal_is_refused_by_name():
    with pytest.raises(RuntimeError, match='Node._parameter_overrides'):
        parameter_override_names(types.SimpleNamespace())


def test_clock_now_is_the_nodes_clock_and_graph_time_with_use_sim_time(context):
    rclpy.init(args=['probe'], context=context)
    wall = Node('probe', context=context, start_parameter_services=False)
    sim = Node('probe_sim', context=context, start_parameter_services=False,
               parameter_overrides=[Parameter('use_sim_time', value=True)])
    try:
        assert abs(clock_now(wall.get_clock())().nanoseconds - time.time_ns()) < 1_000_000_000
        now = clock_now(sim.get_clock())      # bound before the time moves, as the nodes do
        sim.get_clock().set_ros_time_override(Time(seconds=12, nanoseconds=5))
        assert now().nanoseconds == 12_000_000_005
    finally:
        wall.destroy_node()
        sim.destroy_node()


def test_raw_taker_takes_the_waiting_messages_serialized_oldest_first(context):
    domain = reserve_domain()     # a domain of its own: no other process publishes on it
    try:
        rclpy.init(args=['probe'], context=context, domain_id=domain.id)
        node = Node('probe', context=context, start_parameter_services=False)
        publisher = node.create_publisher(JointState, 'taken', 10)
        subscription = node.create_subscription(JointState, 'taken', lambda _d: None, 10,
                                                raw=True)
        take = raw_taker(subscription)
        assert take() == []
        deadline = time.monotonic() + 10
        while publisher.get_subscription_count() < 1 and time.monotonic() < deadline:
            time.sleep(0.01)
        sent = [JointState(name=[f'joint_{i}'], position=[0.5 * i]) for i in range(3)]
        for msg in sent:
            publisher.publish(msg)
        taken = []
        while len(taken) < len(sent) and time.monotonic() < deadline:
            taken += take()
            time.sleep(0.01)
        assert all(isinstance(t, bytes) for t, _ in taken)     # serialized, as they came
        assert [(list(m.name), list(m.position)) for m in
                (deserialize_message(t, JointState) for t, _ in taken)] == \
            [(list(m.name), list(m.position)) for m in sent]
        received = [r for _, r in taken]     # the system clock's ns, in the order of arrival
        assert received == sorted(received)
        assert abs(received[0] - time.time_ns()) < 60e9
        assert take() == []
        node.destroy_node()
    finally:
        domain.release()


@pytest.mark.parametrize('function, moved', [(clock_now, 'Clock.handle.get_now'),
                                             (raw_taker, 'Subscription.handle.take_message')])
def test_an_object_without_the_handle_is_refused_by_name(function, moved):
    with pytest.raises(RuntimeError, match=moved):
        function(types.SimpleNamespace())
