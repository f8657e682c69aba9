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


def read_step(layout, data, dt_ns, what):
    """(fields, stamp (sec, nanosec), step k) of the serialized stamped message `data` read
    through `layout` (ftc_ros_common.cdr.Layout); ValueError with the one line to warn when it
    does not read, or its stamp is off the grid of period dt_ns: what the controller and the
    observer do first with a joint state."""
    try:
        msg = layout.read(data)
    except ValueError as err:
        raise ValueError(f'unreadable {what} ({err}); ignored') from None
    stamp = (msg['header.stamp.sec'], msg['header.stamp.nanosec'])
    k = step_of(*stamp, dt_ns)
    if k is None:
        raise ValueError(f'{what} stamp {stamp[0]}.{stamp[1]:09d} is not on the '
                         f'{dt_ns / NS_PER_S} s grid; ignored')
    return msg, stamp, k


def step_of(sec, nanosec, dt_ns):
    """Step index of the stamp (sec, nanosec) of a serialized message (ftc_ros_common.cdr), or
    None if it is not on the grid of period dt_ns."""
    step, rest = divmod(sec * NS_PER_S + nanosec, dt_ns)
    return step if rest == 0 and step >= 0 else None
