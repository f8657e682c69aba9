"""What the project needs of rclpy that rclpy 7.1 (Jazzy) offers no public API for: one function
each.

- `rcl_error()`: the exception class rclpy raises when rcl refuses a command line (`rclpy.init`
  with a malformed `--ros-args` or parameter file; a composed node's own `cli_args`). rclpy
  defines it only in its C extension (`RCLError` of `rclpy._rclpy_pybind11`, which
  `rclpy.impl.implementation_singleton` loads); `rclpy.exceptions` has no alias for it.
- `parameter_override_names(node)`: the names of the parameters the parameter files and `-p`
  gave a node. rclpy keeps them in `Node._parameter_overrides`; its public API reads declared
  parameters only, so a typo in a file would pass unnoticed (node_main).
- `clock_now(clock)`: the clock's time read through its rcl handle (`Clock.handle.get_now`):
  `Clock.now()` builds a Time object per call, 5 us of the recorder's ~30 us per message.
- `raw_taker(subscription)`: a raw subscription's waiting messages taken without an executor
  (`Subscription.handle.take_message`), with the time the middleware received each: how the
  recorder and the Foxglove bridge take in batches; rclpy takes only inside an executor's
  callback.

Nothing else of the project touches these internals. If an rclpy release renames or removes
one, its function raises a RuntimeError that names what moved (a node then fails at start
instead of silently misbehaving), and tests/ros_common/test_rclpy_internals.py, which checks
each against the installed rclpy, fails the same way. The last two return a function, bound
once, for the hot path.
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


def clock_now(clock):
    """A function returning `clock`'s time now as an rcl Time (`.nanoseconds`): graph time for
    a node's clock with use_sim_time."""
    now = getattr(getattr(clock, 'handle', None), 'get_now', None)
    if not callable(now):
        raise RuntimeError(_moved('Clock.handle.get_now'))
    return now


def raw_taker(subscription):
    """A function returning the messages waiting on `subscription` (created with `raw=True`),
    oldest first, as (serialized message, received_timestamp in ns of the system clock) pairs,
    [] when none; it never blocks."""
    handle = getattr(subscription, 'handle', None)
    take = getattr(handle, 'take_message', None)
    if not (callable(take) and hasattr(handle, '__enter__')):
        raise RuntimeError(_moved('Subscription.handle.take_message'))
    msg_type = subscription.msg_type

    def take_waiting():
        taken = []
        with handle:    # holds the rcl subscription alive while taking
            while (message := take(msg_type, True)) is not None:
                taken.append((message[0], message[1]['received_timestamp']))
        return taken
    return take_waiting
