"""ftc_ros_common.rclpy_internals against the installed rclpy: each private use still means
what node_main takes it for. A failure here means rclpy changed; update that module."""
import types

import pytest
import rclpy
from rclpy.node import Node

from ftc_ros_common.rclpy_internals import parameter_override_names, rcl_error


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
