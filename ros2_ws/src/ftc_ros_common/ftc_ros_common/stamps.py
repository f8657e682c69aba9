"""Stamps of the control grid: step k happens at t_k = k dt of graph time.

Every message of step k carries the stamp t_k, computed from integers so that it is exact, and
every node turns a stamp back into k and uses t = k * dt in the core, as the offline simulator does
(docs/architecture.md). A stamp off the grid is not a step of this graph.
"""
from builtin_interfaces.msg import Time

NS_PER_S = 1_000_000_000


def period_ns(dt):
    """The control period in integer nanoseconds; dt must be a whole number of them."""
    ns = round(dt * NS_PER_S)
    if ns <= 0 or abs(ns - dt * NS_PER_S) > 1e-3:
        raise ValueError(f'control period {dt} s is not a positive whole number of nanoseconds')
    return ns


def step_stamp(step, dt_ns):
    """builtin_interfaces/Time of step k."""
    sec, nanosec = divmod(step * dt_ns, NS_PER_S)
    return Time(sec=sec, nanosec=nanosec)


def stamp_step(stamp, dt_ns):
    """Step index of a stamp, or None if the stamp is not on the grid of period dt_ns."""
    return step_of(stamp.sec, stamp.nanosec, dt_ns)


def step_of(sec, nanosec, dt_ns):
    """Step index of the stamp (sec, nanosec) of a serialized message (ftc_ros_common.cdr), or
    None if it is not on the grid of period dt_ns."""
    step, rest = divmod(sec * NS_PER_S + nanosec, dt_ns)
    return step if rest == 0 and step >= 0 else None
