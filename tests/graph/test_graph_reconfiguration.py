"""A lock-in-place injected through ~/inject_fault is classified by the observer and acted on by
the controller: the running graph reports the reconfiguration in ControllerState and
/diagnostics, at the step the offline simulator takes it.

Lockstep run of exp_single_fault (Eq. 53, paper_experiment gains, 2048-line encoders, plant model
error), RUN s with AFTC-SSMC and reconfiguration on, no scheduled fault; joint 2 is locked from
ONSET s by a request to the injector while the run goes. Offline (ftc_core.simulator, the same
scenario with the lock scheduled): detected after 0.042 s, classified stuck after 0.078 s, taken
out of the law one step later. A lock that ends (LOCKED s): the classifier releases the joint
and the controller takes it back into the law, in the graph at the step it does offline.
"""
import dataclasses
import math

import numpy as np

from fara_bringup.harness import by_step, wait_until
from fara_bringup.scenario_params import graph_parameters
from ftc_core.scenario import load_scenario
from ftc_core.simulator import simulate
from ftc_controller.controller_node import DEFAULT_STATE_PERIOD
from ftc_interfaces.msg import ControllerState, FaultEstimate, FaultSpec
from ftc_interfaces.srv import InjectFault, ListFaults
from ftc_ros_common import diagnostics

RUN = 2.6            # s of graph time
ONSET = 2.0          # s, start of the lock
DT = 0.002
WAIT = 60.0          # s of wall time for the run to get past the reconfiguration


def scenario(faults=(), run=RUN):
    base = load_scenario('exp_single_fault')
    return dataclasses.replace(base, duration=run, faults=tuple(faults),
                               faults_label='custom' if faults else 'none',
                               laws=('aftc_ssmc',), reconfiguration=True)


def offline_exclusion(run=RUN, duration=math.inf):
    """(first, last) t at which the offline simulator has joint 2 out of the law."""
    raw = {k: v for k, v in load_scenario('exp_single_fault').raw.items() if k != 'variants'}
    lock = {'kind': 'lock_in_place', 'joint': 2, 'start': ONSET}
    if math.isfinite(duration):
        lock['duration'] = duration
    raw.update(duration=run, controllers=['aftc_ssmc'], reconfiguration=True, faults=[lock])
    rec = simulate(raw)
    hits = np.flatnonzero(rec.excluded[:, 1])
    assert hits.size, 'offline: joint 2 was never taken out of the law'
    return rec.t[hits[0]], rec.t[hits[-1]]


def run_with_lock(start_graph, tmp_path, run, duration):
    """Start a lockstep graph of `run` s (AFTC-SSMC, reconfiguration on) and, once it runs,
    ask the injector for a lock of joint 2 from ONSET for `duration` s (0: for good). Returns
    the graph and the ControllerState and FaultEstimate messages it collects."""
    params = graph_parameters(scenario(run=run), 'aftc_ssmc', workdir=tmp_path)
    params['driver']['duration'] = run
    assert params['controller']['reconfiguration'] is True
    graph = start_graph(clock_mode='lockstep', params=params, autostart=False)
    graph.wait_ready(timeout=60)
    states = graph.collect(ControllerState, '/ftc/controller_state')
    estimates = graph.collect(FaultEstimate, '/ftc/fault_estimate')
    graph.begin()
    graph.wait_for_status(lambda s: s.step >= 50, 30, 'step 50')
    response = graph.call_service(InjectFault, '/ftc_fault_injector/inject_fault',
                                  InjectFault.Request(fault=FaultSpec(
                                      joint='joint_2', kind='lock_in_place', start=ONSET,
                                      duration=duration)))
    assert response.success, response.message
    return graph, states, estimates


def test_an_injected_lock_is_classified_and_reconfigured_as_offline(start_graph, tmp_path):
    expected = offline_exclusion()[0]
    graph, states, estimates = run_with_lock(start_graph, tmp_path, RUN, 0.0)
    faults = graph.call_service(ListFaults, '/ftc_fault_injector/list_faults',
                                ListFaults.Request()).faults
    assert len(faults) == 1 and faults[0].start == ONSET, f'not held as requested: {faults}'
    status = graph.wait_for_diagnostic(
        'ftc_controller: reconfiguration', lambda st: st.level == diagnostics.WARN, WAIT)
    values = diagnostics.values(status)
    assert values['excluded'] == 'joint_2' and values['joint_2.reason'] == 'stuck'
    assert values['joint_2.policy'] == 'hold'
    assert 'joint_2 out of the law since t = ' in status.message
    graph.wait_for_status(lambda s: s.finished, WAIT, f'the end of the {RUN} s run')
    # The probe takes the messages in one thread, after the driver's status: wait until it has
    # taken the last estimate (the estimate of the last state comes last) and the states up to
    # the last one of the run (the controller sends one every state_period and at a change).
    last = round(RUN / DT) - 1
    every = round(DEFAULT_STATE_PERIOD / DT)      # in steps
    wait_until(lambda: max(by_step(states, DT), default=-1) >= last - last % every
               and by_step(estimates, DT).get(last) is not None, 30,
               'the probe to take the end of the run')

    reconfigured = [m for m in states if m.excluded[1]]
    assert reconfigured, 'no ControllerState with joint 2 excluded'
    first = min(reconfigured, key=lambda m: m.step)
    assert first.reconfiguration and list(first.excluded) == [False, True, False]
    assert list(first.reconfiguration_reason) == ['', 'stuck', '']
    assert list(first.joint_policy) == ['law', 'hold', 'law']
    assert first.step * DT == first.reconfiguration_time[1]
    assert math.isclose(first.reconfiguration_time[1], expected, abs_tol=DT / 2), \
        f'graph reconfigured at {first.reconfiguration_time[1]} s, offline at {expected} s'
    assert math.isnan(first.reconfiguration_time[0]) and math.isnan(first.reconfiguration_time[2])
    before = [m for m in states if m.step < first.step]
    assert before and not any(any(m.excluded) for m in before)
    # the observer published the class with the estimate of the step before
    classified = [m for m in estimates if list(m.fault_class) == ['none', 'stuck', 'none']]
    assert classified and min(m.step for m in classified) == first.step - 1
    assert min(classified, key=lambda m: m.step).classification_time[1] == (first.step - 1) * DT


RUN_RELEASE = 3.0    # s of graph time
LOCKED = 0.4         # s, how long the lock lasts


def test_an_injected_lock_that_ends_is_released_as_offline(start_graph, tmp_path):
    """A lock of LOCKED s: the joint comes back into the law when the classifier releases it,
    at the step the offline simulator does."""
    first_off, last_off = offline_exclusion(RUN_RELEASE, LOCKED)
    assert last_off < ONSET + LOCKED + 0.05 < RUN_RELEASE - 0.2, (first_off, last_off)
    graph, states, _ = run_with_lock(start_graph, tmp_path, RUN_RELEASE, LOCKED)
    graph.wait_for_status(lambda s: s.finished, WAIT, f'the end of the {RUN_RELEASE} s run')
    back = round((last_off + DT) / DT)           # the first step with joint 2 in the law again
    wait_until(lambda: max(by_step(states, DT), default=-1) >= back, 30,
               'the probe to take the state of the release')
    ordered = sorted(states, key=lambda m: m.step)
    out = [m.step for m in ordered if m.excluded[1]]
    assert out, 'no ControllerState with joint 2 excluded'
    assert math.isclose(min(out) * DT, first_off, abs_tol=DT / 2)
    released = [m for m in ordered if m.step > max(out)]
    assert released, 'joint 2 was never taken back into the law'
    again = released[0]
    assert again.step == back, f'graph released at step {again.step}, offline at {back}'
    assert list(again.excluded) == [False, False, False]
    assert list(again.joint_policy) == ['law', 'law', 'law']
    assert math.isnan(again.reconfiguration_time[1]) and again.reconfiguration_reason[1] == ''
