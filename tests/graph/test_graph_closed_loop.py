"""The running graph closes the loop, tracks, detects a fault injected at run time and tolerates
it; the laws rank as in the paper; a law switch at run time is bumpless.

Every run is lockstep (bit-identical to the offline simulator, test_lockstep_matches_simulator)
on the experiment setting: exp_single_fault (Eq. 53 trajectory, paper_experiment gains, 2048-line
encoders, plant model error), shortened to RUN s, with no scheduled fault. The fault is injected
through ~/inject_fault while the run goes: a constant bias of BIAS N m on joint 2 from ONSET s.

Offline check of the ranking with ftc_core.simulator.simulate on this scenario (4 s, the same
fault, RMS of e_2 after the onset): PFTC-SMC 0.0666, AFTC-SMC 0.00585, AFTC-SSMC 0.00319 rad; the
same order held for biases of 10, 20, 30, 40 and 60 N m from 1.0 or 1.5 s and for Eq. 55 moved
to 1 s (SMC / SSMC 1.8-1.9, PFTC / SMC 9-14). Detection there: joint 2 only, 62 ms after onset.

The runs (one graph each, stopped when its run is over) are computed once per module, when a
test first needs them, so the tests do not depend on their order.
"""
import dataclasses
import math
import re

import numpy as np
import pytest
from sensor_msgs.msg import JointState

from fara_bringup.harness import by_step, wait_until
from fara_bringup.scenario_params import graph_parameters
from ftc_core.scenario import load_scenario
from ftc_interfaces.msg import ControllerState, FaultEstimate, FaultSpec
from ftc_interfaces.srv import InjectFault, ListFaults, SetController

RUN = 3.0            # s of graph time per run
ONSET = 1.5          # s, start of the injected fault
BIAS = 30.0          # N m on joint 2
DT = 0.002
STEPS = round(RUN / DT)
K_ONSET = round(ONSET / DT)
SETTLE = 0.5         # s: the start-up transient excluded from the fault-free tracking bound

# Bounds (measured values of these runs in the comments; docs/reproduction.md for the paper's)
TRACKING_BOUND = 0.005   # rad, max |e| from SETTLE to the onset; measured ~0.0012 (AFTC-SSMC)
DETECTION_DELAY = 0.15   # s, detection_time - onset on joint 2; measured 0.082 s (bands of 16.5 N m)
FAULT_ERROR_BOUND = 0.03  # rad, max |e| after the onset, AFTC-SSMC; measured 0.0097 (joint 2)
# The switch aftc_ssmc -> aftc_smc is requested at SWITCH_AT s, in the transient after the onset,
# where the laws differ most: offline, switching at 1.6 s, the torque the bumpless transfer
# absorbs is (2.3, -8.8, 3.8) N m; without it the largest step-to-step change after the switch
# would be 9.4 N m on joint 2, with it 0.91 N m, against 1.1 N m elsewhere (switch taking effect at
# 1.70 s, as seen in the graph: 6.0 N m without, 0.92 with; at 1.8 s: 3.0 without). Later (2.1 s)
# the laws nearly agree (0.25 N m) and the test could not tell a bump from none.
SWITCH_AT = 1.6          # s of graph time (= onset + ONSET_WINDOW steps)
SWITCH_WINDOW = 25       # steps after the switch over which the bumpless offset decays (50 ms)
ONSET_WINDOW = 50        # steps after the onset excluded from "elsewhere" (the fault's own jump)
SWITCH_JUMP_RATIO = 1.5  # max step-to-step torque change near the switch / elsewhere


def scenario():
    base = load_scenario('exp_single_fault')
    return dataclasses.replace(base, duration=RUN, faults=(), faults_label='none',
                               laws=('pftc_smc', 'aftc_smc', 'aftc_ssmc'))


def bias_request(joint='joint_2', amplitude=BIAS, start=ONSET):
    return InjectFault.Request(fault=FaultSpec(joint=joint, kind='bias', profile='constant',
                                               amplitude=amplitude, start=start, duration=0.0))


# Steps analysed: 1..STEPS-1. Step 0 is answered while the driver holds it (autostart off),
# before the probe's subscriptions are matched on the controller's side, which publishes its
# controller state (with the desired state) only to matched subscribers.
FIRST = 1


@dataclasses.dataclass
class Run:
    """Row i of an array is step FIRST + i."""
    law: str
    q: np.ndarray            # true joint positions [rad]
    qd: np.ndarray           # desired positions [rad]
    tau: np.ndarray          # torque commands [N m]
    laws: list               # ControllerState.law per step
    estimate_used: np.ndarray
    estimates: dict          # step -> FaultEstimate
    fault: object            # the fault as the injector holds it
    switch_message: str = ''

    @property
    def e(self):
        return self.qd - self.q


def complete(messages, what):
    steps = by_step(messages, DT)
    missing = sorted(set(range(FIRST, STEPS)) - set(steps))
    assert not missing, f'{what}: {len(missing)} steps missing (first {missing[:5]})'
    return steps


def run_graph(starter, workdir, law, switch_to=None):
    """One lockstep run of RUN s with the fault injected during the run; optionally a switch to
    `switch_to` requested at about SWITCH_AT s."""
    params = graph_parameters(scenario(), law, workdir=workdir)
    params['driver']['duration'] = RUN
    # ControllerState at every step (not every state_period): the law, the estimate use and the
    # desired state the controller used, step by step
    params['controller']['state_period'] = 0.0
    graph = starter(clock_mode='lockstep', params=params, autostart=False)
    graph.wait_ready(timeout=60)
    true_states = graph.collect(JointState, '/sim/true_joint_states')
    commands = graph.collect(JointState, '/joint_torque_command')
    states = graph.collect(ControllerState, '/ftc/controller_state')
    estimates = graph.collect(FaultEstimate, '/ftc/fault_estimate')
    graph.begin()
    graph.wait_for_status(lambda s: s.step >= 50, 30, 'step 50')
    response = graph.call_service(InjectFault, '/ftc_fault_injector/inject_fault',
                                  bias_request())
    assert response.success, response.message
    faults = graph.call_service(ListFaults, '/ftc_fault_injector/list_faults',
                                ListFaults.Request()).faults
    assert len(faults) == 1 and faults[0].start == ONSET, \
        f'the fault was not held as requested (start {ONSET} s): {faults}; {response.message}'
    message = ''
    if switch_to:
        graph.wait_for_status(lambda s: s.step >= round(SWITCH_AT / DT), 30, 'the switch time')
        answer = graph.call_service(SetController, '/ftc_controller/set_controller',
                                    SetController.Request(law=switch_to))
        assert answer.success, answer.message
        message = answer.message
    graph.wait_for_status(lambda s: s.finished, 120, f'the end of the {RUN} s run')
    # The probe takes the messages in one thread, after the driver's status: wait until it has
    # taken every step of every topic (the estimate of the last state comes last).
    collections = {'/sim/true_joint_states': true_states,
                   '/joint_torque_command': commands, '/ftc/controller_state': states,
                   '/ftc/fault_estimate': estimates}
    try:
        wait_until(lambda: all(len(set(by_step(m, DT)) & set(range(FIRST, STEPS))) ==
                               STEPS - FIRST for m in collections.values())
                   and by_step(estimates, DT).get(STEPS) is not None, 15,
                   'the probe to take every step of the run')
    except TimeoutError:
        pass                                  # complete() below says which steps are missing
    starter.stop(graph)
    q = complete(true_states, '/sim/true_joint_states')
    tau = complete(commands, '/joint_torque_command')
    st = complete(states, '/ftc/controller_state')
    ks = range(FIRST, STEPS)
    return Run(law=law,
               q=np.array([q[k].position for k in ks]),
               qd=np.array([st[k].desired_position for k in ks]),
               tau=np.array([tau[k].effort for k in ks]),
               laws=[st[k].law for k in ks],
               estimate_used=np.array([st[k].estimate_used for k in ks]),
               estimates=by_step(estimates, DT), fault=faults[0], switch_message=message)


@pytest.fixture(scope='module')
def runs(start_module_graph, tmp_path_factory):
    cache = {}

    def get(law, switch_to=None):
        key = (law, switch_to)
        if key not in cache:
            try:
                cache[key] = run_graph(start_module_graph, tmp_path_factory.mktemp(law), law,
                                       switch_to)
            except Exception as err:     # noqa: BLE001 - every test of this run fails with it
                cache[key] = err
        if isinstance(cache[key], Exception):
            raise cache[key]
        return cache[key]
    return get


def rms_after_onset(run, joint=1):
    return float(np.sqrt(np.mean(run.e[K_ONSET - FIRST:, joint] ** 2)))


@pytest.mark.timeout(120)
def test_graph_closes_the_loop_and_tracks_the_trajectory(runs):
    run = runs('aftc_ssmc')
    assert all(law == 'aftc_ssmc' for law in run.laws)
    assert run.estimate_used.all(), 'a step ran without the fault estimate'
    assert np.ptp(run.q[:, 1]) > 0.1, 'the arm did not move'
    before = np.abs(run.e[round(SETTLE / DT) - FIRST:K_ONSET - FIRST]).max(axis=0)
    print(f'\nmax |e| from {SETTLE} s to the onset: {before.round(5)} rad '
          f'(bound {TRACKING_BOUND})')
    assert (before < TRACKING_BOUND).all()


@pytest.mark.timeout(120)
def test_observer_flags_only_the_faulted_joint_within_the_delay(runs):
    run = runs('aftc_ssmc')
    first = {}
    for k in sorted(run.estimates):
        for j, flag in enumerate(run.estimates[k].detected):
            if flag:
                first.setdefault(j, k)
    assert not [j for j, k in first.items() if k < K_ONSET], f'detected before the fault: {first}'
    last = run.estimates[STEPS]
    assert list(last.detected) == [False, True, False], f'flags {list(last.detected)}'
    assert last.isolated_joint == 1
    delay = last.detection_time[1] - ONSET
    print(f'\njoint 2 detected {delay * 1e3:.0f} ms after the onset (bound '
          f'{DETECTION_DELAY * 1e3:.0f} ms); estimate {last.torque_estimate[1]:.1f} N m of '
          f'{BIAS} N m bias')
    assert 0.0 < delay <= DETECTION_DELAY
    assert math.isnan(last.detection_time[0]) and math.isnan(last.detection_time[2])


@pytest.mark.timeout(120)
def test_error_stays_bounded_after_the_fault(runs):
    run = runs('aftc_ssmc')
    after = np.abs(run.e[K_ONSET - FIRST:]).max(axis=0)
    print(f'\nmax |e| after the onset: {after.round(5)} rad (bound {FAULT_ERROR_BOUND})')
    assert (after < FAULT_ERROR_BOUND).all()
    # and it settles: the last 0.5 s are no worse than the first 0.5 s after the onset
    k_half = round(0.5 / DT)
    i_onset = K_ONSET - FIRST
    assert np.abs(run.e[-k_half:, 1]).max() <= np.abs(run.e[i_onset:i_onset + k_half, 1]).max()


@pytest.mark.timeout(240)
def test_aftc_ssmc_beats_aftc_smc_beats_pftc_smc_on_the_faulted_joint(runs):
    rms = {law: rms_after_onset(runs(law)) for law in ('aftc_ssmc', 'aftc_smc', 'pftc_smc')}
    print('\nRMS e_2 after the onset: ' + ', '.join(f'{k} {v:.5f}' for k, v in rms.items())
          + f' rad; SMC/SSMC {rms["aftc_smc"] / rms["aftc_ssmc"]:.2f}, PFTC/SMC '
          f'{rms["pftc_smc"] / rms["aftc_smc"]:.1f}')
    assert rms['aftc_ssmc'] < rms['aftc_smc'] < rms['pftc_smc']


@pytest.mark.timeout(120)
def test_switch_of_law_at_run_time_is_bumpless(runs):
    run = runs('aftc_ssmc', switch_to='aftc_smc')
    switched = [i + FIRST for i in range(1, len(run.laws)) if run.laws[i] != run.laws[i - 1]]
    assert len(switched) == 1 and run.laws[-1] == 'aftc_smc', \
        f'law changes at steps {switched}: {run.switch_message}'
    k_s = switched[0]
    assert k_s - K_ONSET >= ONSET_WINDOW, f'switch at step {k_s}, inside the onset window'
    reported = re.search(r'after step (\d+)', run.switch_message)
    assert reported and int(reported.group(1)) == k_s - 1, run.switch_message
    jumps = np.abs(np.diff(run.tau, axis=0))   # jumps[i] = |tau_k - tau_{k-1}|, k = i+FIRST+1
    i_s = k_s - FIRST - 1
    near = jumps[i_s:i_s + SWITCH_WINDOW].max(axis=0)
    elsewhere_mask = np.ones(len(jumps), dtype=bool)
    elsewhere_mask[:round(SETTLE / DT)] = False                       # start-up transient
    i_onset = K_ONSET - FIRST - 1
    elsewhere_mask[i_onset:i_onset + ONSET_WINDOW] = False            # the fault's onset
    elsewhere_mask[i_s - SWITCH_WINDOW:i_s + 2 * SWITCH_WINDOW] = False
    elsewhere = jumps[elsewhere_mask].max(axis=0)
    print(f'\nswitch at step {k_s} (t = {k_s * DT:.3f} s): max |d tau| per step near it '
          f'{near.round(3)} N m, elsewhere {elsewhere.round(3)} N m (ratio bound '
          f'{SWITCH_JUMP_RATIO})')
    assert (near <= SWITCH_JUMP_RATIO * elsewhere).all()
