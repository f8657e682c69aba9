"""The driver's monitoring topics at their own rates (parameters clock_period and status_period):
/clock every clock_period of graph time, /sim/driver_status every status_period and at once when
a counter or flag changes, both for the last step; 0 = every period. The loop topics
(/joint_states, /sim/true_joint_states) stay at every step."""
import pytest
from ftc_interfaces.msg import DriverStatus
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from ftc_ros_common import qos
from ftc_ros_common.stamps import period_ns, stamp_step

DT = 0.002
RUN = 0.5   # s of graph time: 250 steps


def run_and_collect(start_graph, driver_params):
    # A state the driver waits on longer than resend_period is published again, with its /clock
    # and status, off the periods this test checks (seen on a loaded machine with the default
    # 0.1 s); resends have their own tests, so here they come only after a 5 s stall.
    params = {'driver': dict(driver_params, duration=RUN, resend_period=5.0)}
    graph = start_graph(clock_mode='lockstep', params=params, autostart=False)
    graph.wait_ready(timeout=60)
    # a deep reliable queue (the driver's /clock writer is reliable): the probe keeps every one
    clocks = graph.collect(Clock, '/clock', qos.CONTROL)
    statuses = graph.collect(DriverStatus, '/sim/driver_status')
    states = graph.collect(JointState, '/joint_states')
    graph.begin()
    graph.wait_for_status(lambda s: s.finished, 60, 'the end of the run')
    start_graph.stop(graph)
    dt_ns = period_ns(DT)
    steps = lambda msgs, stamp: sorted({stamp_step(stamp(m), dt_ns) for m in msgs})  # noqa: E731
    return (steps(clocks, lambda m: m.clock), steps(statuses, lambda m: m.header.stamp),
            steps(states, lambda m: m.header.stamp), statuses)


@pytest.mark.timeout(120)
def test_clock_and_status_at_their_periods_and_status_on_every_change(start_graph):
    clock_steps, status_steps, state_steps, statuses = run_and_collect(
        start_graph, {'clock_period': 0.01, 'status_period': 0.04})
    last = round(RUN / DT)
    assert state_steps == list(range(last + 1))
    assert clock_steps == list(range(0, last + 1, 5))          # 10 ms = 5 periods
    periodic = set(range(0, last + 1, 20))                     # 40 ms = 20 periods
    assert periodic | {last} <= set(status_steps)
    extra = set(status_steps) - periodic - {last}
    # the others are changes: the run starting (step 1 answers step 0) and nothing else here
    changed = {stamp_step(m.header.stamp, period_ns(DT)) for m in statuses
               if m.started and not m.finished and m.step == 1}
    assert extra == changed == {1}, sorted(extra)
    final = [m for m in statuses if m.step == last]
    assert final and final[-1].finished and final[-1].late_cycles == 0


@pytest.mark.timeout(120)
def test_period_zero_publishes_clock_and_status_every_step(start_graph):
    clock_steps, status_steps, state_steps, _ = run_and_collect(
        start_graph, {'clock_period': 0.0, 'status_period': 0.0})
    every = list(range(round(RUN / DT) + 1))
    assert clock_steps == status_steps == state_steps == every
