"""Reconfiguration (control_laws.ring_matrices, SlidingModeLaw(excluded), Controller): the ring
over the remaining joints equals the law written directly for them; the failed joint's policy;
bumpless for the healthy joints; no reconfiguration in fault-free runs and paper cases."""
import dataclasses

import numpy as np
import pytest

from ftc_core import metrics
from ftc_core.campaign import CampaignError, load_campaign
from ftc_core.classification import CLASSES, NONE, STUCK, TOTAL_FAILURE
from ftc_core.control_laws import SlidingModeLaw, ring_matrices, sat
from ftc_core.controller import HOLD_PUSH, Controller
from ftc_core.gains import load_preset
from ftc_core.robot_model import load_robot
from ftc_core.scenario import ScenarioError, load_scenario, scenario_names
from ftc_core.simulator import simulate
from ftc_core.trajectories import trajectory

DT = 0.002
RNG = np.random.default_rng(12)
PSI = np.array([1.2, 0.7, 0.9])
GAMMA = np.array([0.8, 1.1, 1.3])
PHI = np.array([0.5, -2.0, 1.0])      # the fault estimate given to the controllers below


def test_the_ring_over_two_of_three_joints_is_eq_18_and_20_written_for_them():
    s_mat, x_mat = ring_matrices(PSI, GAMMA, [False, True, False])
    for _ in range(5):
        e = RNG.normal(size=3)
        eps1 = PSI[0] * e[0] - PSI[2] * e[2]          # Eq. 18 over the ring (1, 3)
        eps3 = PSI[2] * e[2] - PSI[0] * e[0]
        xi1 = GAMMA[0] * eps1 - GAMMA[2] * eps3       # Eq. 20 over the ring (1, 3)
        xi3 = GAMMA[2] * eps3 - GAMMA[0] * eps1
        np.testing.assert_allclose(s_mat @ e, [eps1, 0.0, eps3], rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(x_mat @ e, [xi1, 0.0, xi3], rtol=1e-14, atol=1e-14)


def test_the_ring_over_three_of_four_joints_is_the_three_joint_ring():
    psi, gamma = np.array([1.0, 2.0, 0.5, 1.5]), np.array([0.9, 1.2, 0.4, 2.0])
    s_mat, x_mat = ring_matrices(psi, gamma, [False, False, True, False])
    e = RNG.normal(size=4)
    a, b, d = 0, 1, 3                                 # the ring 1 -> 2 -> 4 -> 1
    eps = {a: psi[a] * e[a] - psi[b] * e[b], b: psi[b] * e[b] - psi[d] * e[d],
           d: psi[d] * e[d] - psi[a] * e[a]}
    xi = {a: gamma[a] * eps[a] - gamma[d] * eps[d], b: gamma[b] * eps[b] - gamma[a] * eps[a],
          d: gamma[d] * eps[d] - gamma[b] * eps[b]}
    np.testing.assert_allclose(s_mat @ e, [eps[a], eps[b], 0.0, eps[d]], atol=1e-14)
    np.testing.assert_allclose(x_mat @ e, [xi[a], xi[b], 0.0, xi[d]], atol=1e-14)
    assert not ring_matrices(psi, gamma, [True, True, True, False])[1].any()   # m = 1: none


@pytest.fixture(scope='module')
def robot():
    return load_robot()


@pytest.mark.parametrize('locked', [True, False], ids=['stuck', 'failed'])
def test_the_shrunk_law_gives_the_healthy_joints_the_torque_of_the_law_written_for_them(robot,
                                                                                      locked):
    gains = dataclasses.replace(load_preset('paper_experiment').controllers['aftc_ssmc'],
                                psi=tuple(PSI), gamma=tuple(GAMMA))
    law = SlidingModeLaw(gains, DT, 3, excluded=[False, True, False],
                         locked=[False, locked, False])
    law.reset([0.01, 0.5, -0.02])
    q, dq = np.array([0.3, -0.2, 0.4]), np.array([0.1, 0.2, -0.3])
    qd, dqd, qdd = np.array([0.31, 0.1, 0.38]), np.array([0.12, 0.0, -0.25]), np.array(
        [0.5, 2.0, -0.4])
    phi = np.array([0.3, -1.0, 2.0])
    tau, st = law.compute(q, dq, qd, dqd, qdd, phi, robot)
    # directly, for the ring (1, 3)
    e, de = qd - q, dqd - dq
    c, alpha, kappa = (np.broadcast_to(np.asarray(g, dtype=float), 3)
                       for g in (gains.c, gains.alpha, gains.kappa))
    k1, k2, k3, lam = (np.broadcast_to(np.asarray(g, dtype=float), 3)
                       for g in (gains.k1, gains.k2, gains.k3, gains.lam))
    def ring(v):   # noqa: E306 - xi of Eq. 18, 20 over (1, 3)
        eps1, eps3 = PSI[0] * v[0] - PSI[2] * v[2], PSI[2] * v[2] - PSI[0] * v[0]
        return np.array([GAMMA[0] * eps1 - GAMMA[2] * eps3, 0.0,
                         GAMMA[2] * eps3 - GAMMA[0] * eps1])
    xi, dxi = ring(e), ring(de)
    s = de + c * e + alpha * xi + kappa * np.array([0.01, 0.5, -0.02])
    acc = qdd + c * de + alpha * dxi
    if locked:
        acc[1] = 0.0                                  # a locked joint does not accelerate
    m = robot.mass_matrix(q)
    direct = (m @ acc + robot.bias(q, dq) + k1 * np.array([sat(x, y) for x, y in zip(s, lam)])
              + k2 * s + k3 * xi - m @ phi)
    # a stuck joint's torque is the controller's policy; a failed one keeps its own SMC row
    rows = [0, 2] if locked else [0, 1, 2]
    np.testing.assert_allclose(tau[rows], direct[rows], rtol=1e-12)
    np.testing.assert_allclose(st.xi, xi, atol=1e-15)
    assert law.xi_integral[1] == 0.5                  # joint 2's integral has stopped
    # nothing of joint 2's error enters the others (nor, locked, its desired motion)
    law.reset([0.01, 0.5, -0.02])
    moved = ((qd + [0, 0.3, 0], dqd + [0, -1.0, 0], qdd + [0, 5.0, 0]) if locked
             else (qd + [0, 0.3, 0], dqd, qdd))
    tau2, _ = law.compute(q, dq, *moved, phi, robot)
    np.testing.assert_allclose(tau2[[0, 2]], tau[[0, 2]], rtol=1e-12)


def test_a_locked_joint_must_be_excluded():
    gains = load_preset('paper_experiment').controllers['aftc_ssmc']
    with pytest.raises(ValueError, match='a locked joint must be excluded'):
        SlidingModeLaw(gains, DT, 3, excluded=[False, False, False], locked=[False, True, False])


def controller(robot, law='aftc_ssmc', **kwargs):
    return Controller(robot, trajectory('paper_experiment'), load_preset('paper_experiment'),
                      law, DT, **kwargs)


def drive_both(robot, classes_at, steps=60, at=20, **kwargs):
    """A controller given `classes_at` from step `at` and a twin given none, on the same
    (noisy) inputs; returns both command lists."""
    a, b = controller(robot, **kwargs), controller(robot, **kwargs)
    rng = np.random.default_rng(3)
    phi = PHI
    out_a, out_b = [], []
    for k in range(steps):
        t = k * DT
        qd, dqd, _ = a.trajectory.evaluate(t)
        q, dq = qd + rng.normal(0, 1e-3, 3), dqd + rng.normal(0, 1e-2, 3)
        out_a.append(a.command(k, t, q, dq, phi, classes_at if k >= at else None))
        out_b.append(b.command(k, t, q, dq, phi, None))
    return out_a, out_b, a


@pytest.mark.parametrize('kind, policy', [(STUCK, 'hold'), (TOTAL_FAILURE, 'own')])
def test_a_failed_joint_gets_its_policy_and_the_healthy_joints_no_bump(robot, kind, policy):
    at = 20
    cmds, twin, ctrl = drive_both(robot, (NONE, kind, NONE), at=at)
    before, first = cmds[at - 1], cmds[at]
    assert not before.excluded.any() and first.excluded.tolist() == [False, True, False]
    assert first.reconfiguration_time[1] == pytest.approx(at * DT)
    assert first.reconfiguration_reason == ('', kind, '')
    # bumpless: at the change the healthy joints get what the old law commands
    np.testing.assert_allclose(first.tau[[0, 2]], twin[at].tau[[0, 2]], rtol=1e-12)
    # joint 2's own SMC law outside the ring (its row has no integral), compensated like the
    # others; a stuck joint's acceleration is 0
    alone = SlidingModeLaw(ctrl.preset.controllers['aftc_ssmc'], DT, 3,
                           excluded=[False, True, False], locked=[False, policy == 'hold', False])
    push = HOLD_PUSH * robot.torque_limit[1]
    for k, cmd in enumerate(cmds[at:], start=at):
        q, dq = cmd.qd - cmd.state.e, cmd.dqd - cmd.state.de
        qdd = ctrl.trajectory.evaluate(k * DT)[2]
        own = alone.compute(q, dq, cmd.qd, cmd.dqd, qdd, PHI, robot)[0][1]
        if policy == 'hold':    # gravity plus the own law within +-push
            g = robot.gravity(q)[1]
            want = g + min(max(own - g, -push), push)
            assert abs(cmd.tau[1] - g) <= push + 1e-9
        else:
            want = own
        assert cmd.tau[1] == pytest.approx(want, abs=1e-9)
        assert cmd.state.xi[1] == 0.0
    assert cmds[-1].state.xi_integral[1] == first.state.xi_integral[1]     # stopped
    # the offset decays: later the healthy torques are the new law's, not the old one's
    assert not np.allclose(cmds[-1].tau[[0, 2]], twin[-1].tau[[0, 2]], rtol=1e-6)
    ctrl.reset()
    again = ctrl.command(0, 0.0, *ctrl.trajectory.evaluate(0.0)[:2], np.zeros(3))
    assert not again.excluded.any() and np.isnan(again.reconfiguration_time).all()


def test_a_released_lock_brings_the_joint_back_into_the_law_bumplessly(robot):
    """The classifier releases joint 2 at step 50 (its class back to none): the controller takes
    it back into the ring, and at that sample commands what the held configuration would."""
    a, b = controller(robot), controller(robot)      # b: the lock never releases
    rng = np.random.default_rng(5)
    for k in range(80):
        t = k * DT
        qd, dqd, _ = a.trajectory.evaluate(t)
        q, dq = qd + rng.normal(0, 1e-3, 3), dqd + rng.normal(0, 1e-2, 3)
        stuck = (NONE, STUCK, NONE) if k >= 20 else None
        got = a.command(k, t, q, dq, PHI, (NONE, NONE, NONE) if k >= 50 else stuck)
        held = b.command(k, t, q, dq, PHI, stuck)
        if k == 50:
            assert got.excluded.tolist() == [False, False, False] and held.excluded[1]
            assert got.reconfiguration_reason == ('', '', '')
            assert np.isnan(got.reconfiguration_time).all()
            np.testing.assert_allclose(got.tau, held.tau, rtol=1e-12)      # bumpless
    assert got.state.xi[1] != 0.0 and held.state.xi[1] == 0.0      # back in the ring
    assert not np.allclose(got.tau, held.tau, rtol=1e-6)


def test_off_the_classification_is_ignored_and_one_joint_always_stays(robot):
    cmds, twin, _ = drive_both(robot, (STUCK, STUCK, NONE), reconfiguration=False)
    assert not any(c.excluded.any() for c in cmds)
    np.testing.assert_array_equal(cmds[-1].tau, twin[-1].tau)
    cmds, _, ctrl = drive_both(robot, (STUCK, TOTAL_FAILURE, STUCK))
    assert cmds[-1].excluded.tolist() == [True, True, False]
    ctrl.configure(ctrl.preset, 'aftc_smc')           # a switch of law keeps the exclusion
    q, dq = ctrl.trajectory.evaluate(0.2)[:2]
    assert ctrl.command(100, 0.2, q, dq, np.zeros(3)).excluded.tolist() == [True, True, False]


# -- no false trigger ---------------------------------------------------------------------------
def scenario(name, law, reconfiguration, duration=None, faults=None):
    raw = {k: v for k, v in load_scenario(name).raw.items() if k != 'variants'}
    raw.update(controllers=[law], reconfiguration=reconfiguration)
    if duration is not None:
        raw['duration'] = duration
    if faults is not None:
        raw['faults'] = faults
    return raw


def assert_same_records(a, b):
    for f in dataclasses.fields(a):
        if isinstance(getattr(a, f.name), np.ndarray):
            np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name), err_msg=f.name)


@pytest.mark.parametrize('law', ['pftc_smc', 'aftc_smc', 'aftc_ssmc'])
def test_no_reconfiguration_in_a_fault_free_run(law):
    rec = simulate(scenario('exp_single_fault', law, True, duration=3.0, faults=[]))
    assert not rec.excluded.any() and not rec.fault_class.any()


@pytest.mark.parametrize('name, duration', [('exp_multiple_faults', 11.5),
                                            ('sim4_multiple_faults', 6.0)])
def test_no_reconfiguration_in_a_paper_case(name, duration):
    """The paper's multiple-fault cases (Eq. 52, 56: bias and loss of effectiveness on every
    joint), shortened: on and off give the same record (scripts/check_reconfiguration.py runs
    every paper case in full)."""
    on = simulate(scenario(name, 'aftc_ssmc', True, duration=duration))
    assert on.detected.any(axis=0).sum() >= 2        # faults detected, so classified
    assert not on.excluded.any()
    assert_same_records(on, simulate(scenario(name, 'aftc_ssmc', False, duration=duration)))


def test_the_paper_presets_set_reconfiguration_off_and_a_scenario_defaults_to_on():
    assert all(load_scenario(name).reconfiguration is False for name in scenario_names())
    raw = scenario('exp_single_fault', 'aftc_smc', True)
    del raw['reconfiguration']
    assert load_scenario(raw).reconfiguration is True
    with pytest.raises(ScenarioError, match='reconfiguration: must be true or false'):
        load_scenario(dict(raw, reconfiguration='yes'))


def test_the_campaign_axis_runs_each_case_both_ways():
    base = dict(name='r', description='d', base='exp_single_fault', overrides={'duration': 2.0},
                axes={'kind': ['lock_in_place'], 'joint': [2], 'onset': [1.0],
                      'controller': ['aftc_ssmc']})
    plain = load_campaign(base)
    assert [c.inputs['reconfiguration'] for c in plain.cases] == [0]   # the base's: off
    both = load_campaign(dict(base, axes=dict(base['axes'], reconfiguration=[False, True])))
    assert [c.scenario['reconfiguration'] for c in both.cases] == [False, True]
    assert [c.inputs['reconfiguration'] for c in both.cases] == [0, 1]
    with pytest.raises(CampaignError, match='axes.reconfiguration'):
        load_campaign(dict(base, axes=dict(base['axes'], reconfiguration=[1, 0])))


# -- a lock that ends ---------------------------------------------------------------------------
RELEASE_BOUND = 0.05     # s from the end of the lock until the joint is back in the law
RECOVERED = 0.01         # rad: RMS |e| of every joint over the last 2 s


@pytest.mark.parametrize('joint', [1, 2, 3])
def test_a_lock_that_ends_is_released_and_the_arm_recovers(joint):
    faults = [{'kind': 'lock_in_place', 'joint': joint, 'start': 4.0, 'duration': 1.0}]
    rec = simulate(scenario('exp_single_fault', 'aftc_ssmc', True, duration=8.0, faults=faults))
    assert not rec.diverged
    out = rec.excluded[:, joint - 1]
    during = (rec.t >= 4.2) & (rec.t < 5.0)
    assert out[during].all()                          # held while locked
    back = rec.t[np.flatnonzero(out)[-1] + 1]
    assert 5.0 <= back <= 5.0 + RELEASE_BOUND
    assert not rec.excluded[rec.t > back].any()
    assert (rec.fault_class[rec.t > back, joint - 1] == CLASSES.index(NONE)).all()
    fault = metrics.compute(rec)['faults'][0]     # classified at the fault's last sample
    assert fault['fault_class'] == STUCK and fault['class_correct']
    last = rec.t >= 6.0
    e = rec.qd[last] - rec.q[last]
    assert np.sqrt(np.mean(e ** 2, axis=0)).max() < RECOVERED


def test_a_total_failure_that_ends_is_released():
    faults = [{'kind': 'total_failure', 'joint': 2, 'start': 4.0, 'duration': 0.5}]
    rec = simulate(scenario('exp_single_fault', 'aftc_ssmc', True, duration=8.0, faults=faults))
    assert not rec.diverged
    out = np.flatnonzero(rec.excluded[:, 1])
    assert out.size and 4.0 < rec.t[out[0]] < 4.5                 # taken out while failed
    back = rec.t[out[-1] + 1]
    assert 4.5 < back < 6.0 and not rec.excluded[rec.t >= back].any()
    assert (rec.fault_class[rec.t >= back, 1] == CLASSES.index(NONE)).all()


def test_a_lock_or_a_failure_that_lasts_stays_out_to_the_end():
    faults = [{'kind': 'lock_in_place', 'joint': 1, 'start': 2.0}]
    rec = simulate(scenario('exp_single_fault', 'aftc_ssmc', True, duration=6.0, faults=faults))
    first = np.flatnonzero(rec.excluded[:, 0])[0]
    assert rec.excluded[first:, 0].all()
    faults = [{'kind': 'total_failure', 'joint': 1, 'start': 4.0}]   # joint 1 does not fall
    rec = simulate(scenario('exp_single_fault', 'aftc_ssmc', True, duration=9.0, faults=faults))
    first = np.flatnonzero(rec.excluded[:, 0])[0]
    assert not rec.diverged and rec.excluded[first:, 0].all()
