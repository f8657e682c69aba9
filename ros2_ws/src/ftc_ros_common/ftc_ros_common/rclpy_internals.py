"""What node_main needs of rclpy that rclpy 7.1 (Jazzy) offers no public API for: one function each.

- `rcl_error()`: the exception class rclpy raises when rcl refuses a command line (`rclpy.init`
  with a malformed `--ros-args` or parameter file; a composed node's own `cli_args`). rclpy
  defines it only in its C extension (`RCLError` of `rclpy._rclpy_pybind11`, which
  `rclpy.impl.implementation_singleton` loads); `rclpy.exceptions` has no alias for it.
- `parameter_override_names(node)`: the names of the parameters the parameter files and `-p`
  gave a node. rclpy keeps them in `Node._parameter_overrides`; its public API reads declared
  parameters only, so a typo in a file would pass unnoticed.

Nothing else of the project touches these internals. If an rclpy release renames or removes
either, the function raises a RuntimeError that names what moved (a node then fails at start
instead of silently accepting typos), and tests/ros_common/test_rclpy_internals.py, which checks
both against the installed rclpy, fails the same way.
"""
import rclpy


def _moved(what):
    return (f'rclpy at {rclpy.__path__[0]} has no {what}: the rclpy internals that '
            f'ftc_ros_common.rclpy_internals relies on changed; update that module')


def rcl_error():
    """The exception class of rcl's refusals (rclpy's RCLError)."""
    from rclpy.impl.implementation_singleton import rclpy_implementation
    error = getattr(rclpy_implementation, 'RCLError', None)
    if not (isinstance(error, type) and issubclass(error, Exception)):
        raise RuntimeError(_moved('rclpy_implementation.RCLError exception class'))
    return error


def parameter_override_names(node):
    """The names of the parameter overrides of `node` (parameter files, `-p`, the
    `parameter_overrides` argument), declared or not."""
    overrides = getattr(node, '_parameter_overrides', None)
    if not isinstance(overrides, dict):
        raise RuntimeError(_moved('Node._parameter_overrides dict'))
    return set(overrides)
