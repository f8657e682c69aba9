"""The monitoring topics at their own rates. The driver's (parameters clock_period and
status_period): /clock every clock_period of graph time, /sim/driver_status every status_period
and at once when a counter or flag changes, both for the last step; 0 = every period. The loop
topics (/joint_states, /sim/true_joint_states) stay at every step. The controller's
/ftc/controller_state (parameter state_period): every state_period and at once when the law, the
estimate use or an exclusion changes; 0 = every step."""
import pytest
from ftc_controller.controller_node import DEFAULT_STATE_PERIOD
from ftc_interfaces.msg import ControllerState, DriverStatus
from ftc_interfaces.srv import SetController
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from fara_bringup.harness import wait_until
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


def controller_states(start_graph, controller_params, switch_to=None):
    """The ControllerStates of a RUN s lockstep run, one per step sent (first copy), in step
    order; with `switch_to`, a switch of law requested at about step 100."""
    params = {'driver': {'duration': RUN, 'resend_period': 5.0}, 'controller': controller_params}
    graph = start_graph(clock_mode='lockstep', params=params, autostart=False)
    graph.wait_ready(timeout=60)
    states = graph.collect(ControllerState, '/ftc/controller_state', qos.CONTROL)
    graph.begin()
    if switch_to:
        graph.wait_for_status(lambda s: s.step >= 100, 60, 'step 100')
        answer = graph.call_service(SetController, '/ftc_controller/set_controller',
                                    SetController.Request(law=switch_to))
        assert answer.success, answer.message
    graph.wait_for_status(lambda s: s.finished, 60, 'the end of the run')
    last = round(RUN / DT)
    every = max(1, round(controller_params.get('state_period', DEFAULT_STATE_PERIOD) / DT))
    wait_until(lambda: any(m.step >= last - last % every for m in states), 15,
               'the state of the last period')
    start_graph.stop(graph)
    first = {}
    for m in states:
        first.setdefault(m.step, m)
    return [first[k] for k in sorted(first)], last


@pytest.mark.timeout(120)
def test_controller_state_every_state_period_and_at_once_on_a_switch_of_law(start_graph):
    states, last = controller_states(start_graph, {'controller': 'aftc_ssmc'}, 'aftc_smc')
    every = round(DEFAULT_STATE_PERIOD / DT)
    steps = [m.step for m in states]
    periodic = set(range(0, last + 1, every))
    assert periodic <= set(steps), sorted(periodic - set(steps))
    key = lambda m: (m.law, m.estimate_used, tuple(m.excluded))  # noqa: E731
    # every other one is a change against the state before it
    for before, m in zip(states, states[1:]):
        if m.step not in periodic:
            assert key(m) != key(before), (before.step, m.step, key(m))
    switched = next(i for i, m in enumerate(states) if m.law == 'aftc_smc')
    assert states[switched - 1].law == 'aftc_ssmc'
    # the first step under the new law is sent, whether or not it is a periodic one
    assert all(m.law == 'aftc_smc' for m in states[switched:])
    print(f'\n{len(states)} states for {last + 1} steps; switch at step '
          f'{states[switched].step}; off-period ones at {sorted(set(steps) - periodic)}')


@pytest.mark.timeout(120)
def test_state_period_zero_publishes_controller_state_every_step(start_graph):
    states, last = controller_states(start_graph, {'state_period': 0.0})
    assert [m.step for m in states] == list(range(last + 1))
