"""Fault classification (classification.py): the rule on synthetic samples, the degraded-period
handling, and on the simulator: a locked joint is classified stuck within CLASSIFY_BOUND s, a
bias or a loss of effectiveness is not classified stuck or failed, and over the grid of kinds x
joints (the experiment's model error) each fault is classified as its kind within GRID_BOUND s
(`pytest -s` prints the delays)."""
import dataclasses
import math

import numpy as np
import pytest

from ftc_core import metrics
from ftc_core.classification import (ADDITIVE, CLASSES, EXPECTED_CLASS, FAILED_CLASSES,
                                     MULTIPLICATIVE, NONE, STUCK, TOTAL_FAILURE,
                                     ClassificationSettings, FaultClassifier)
from ftc_core.fault_observer import DEFAULT_SETTLE_TIME
from ftc_core.scenario import load_scenario
from ftc_core.simulator import build_components, simulate

DT = 0.002
BAND = 5.0
# Stated delays of a lock's classification: after its detection, the motion window (0.03 s) and
# the persistence (0.01 s) less one step, 0.038 s, within CLASSIFY_AFTER_DETECTION; from its
# onset within CLASSIFY_BOUND when the locked joint was moving (measured below: 0.078 s on joint 2
# from 2 s; a lock at the turn of the trajectory, 1.5 s, is detected only after 0.30 s, since the
# joint's error grows slowly there).
CLASSIFY_AFTER_DETECTION = 0.05
CLASSIFY_BOUND = 0.15


def classifier(torque_limit=None, **settings):
    return FaultClassifier([-BAND] * 3, [BAND] * 3, DT, ClassificationSettings(**settings),
                           None if torque_limit is None else [torque_limit] * 3)


def feed(clf, steps, q, u, z, detected=(True, False, False), t0=0.0, valid=True):
    """Feed `steps` samples; q, u, z are functions of the step index giving (3,) values."""
    out = None
    for k in range(steps):
        out = clf.update(t0 + k * DT, q(k), u(k), z(k), detected,
                         valid if isinstance(valid, bool) else valid(k))
    return out


def moving(k):
    return np.array([0.3 * math.sin(0.98 * k * DT), 0.0, 0.0])


def still(k):
    return np.array([0.2, 0.0, 0.0])


def test_a_joint_that_does_not_move_under_a_large_estimate_is_stuck_after_window_and_persistence():
    clf = classifier()
    needed = clf.size + clf.settings.persistence - 1
    z = lambda k: np.array([40.0, 0.0, 0.0])      # noqa: E731 - outside the band
    u = lambda k: np.array([60.0 + 10 * math.sin(k * DT), 0.0, 0.0])  # noqa: E731
    assert feed(clf, needed - 1, still, u, z).kind == (NONE, NONE, NONE)
    got = clf.update((needed - 1) * DT, still(0), u(0), z(0), (True, False, False))
    assert got.kind == (STUCK, NONE, NONE)
    assert got.time[0] == pytest.approx((needed - 1) * DT) and got.margin[0] == 1.0
    # held: a reading that stays within release_motion of the locked position keeps it
    jitter = clf.settings.release_motion * 0.9
    near = lambda k: still(k) + [jitter * (-1) ** k, 0.0, 0.0]  # noqa: E731
    assert feed(clf, 200, near, u, z, t0=1.0).kind[0] == STUCK


def test_a_stuck_joint_that_moves_past_release_motion_is_released_and_can_fail_later():
    clf = classifier()
    needed = clf.size + clf.settings.persistence
    z = lambda k: np.array([40.0, 0.0, 0.0])      # noqa: E731 - outside the band
    u = lambda k: np.array([60.0, 0.0, 0.0])      # noqa: E731
    assert feed(clf, needed, still, u, z).kind[0] == STUCK
    step = clf.settings.release_motion * 1.01
    free = lambda k: still(k) + [step + 1e-3 * k, 0.0, 0.0]     # noqa: E731 - the lock let go
    got = clf.update(1.0, free(0), u(0), z(0), (True, False, False))
    assert got.kind[0] == NONE and math.isnan(got.time[0]) and math.isnan(got.margin[0])
    # it has moved since its detection: at rest again under the fault it is a total failure
    assert feed(clf, 50, free, u, z, t0=1.002).kind[0] == NONE
    assert feed(clf, clf.size + clf.failure_steps, still, u, z, t0=2.0).kind[0] == TOTAL_FAILURE


def test_a_joint_that_moved_and_then_came_to_rest_is_a_total_failure():
    clf = classifier()
    z = lambda k: np.array([40.0, 0.0, 0.0])      # noqa: E731
    u = lambda k: np.array([40.0, 0.0, 0.0])      # noqa: E731
    feed(clf, 100, moving, u, z)                  # moving after the detection: not at rest
    # at rest for less than failure_persistence (a joint sticking at a reversal): no decision
    assert feed(clf, clf.size + clf.failure_steps - 2, still, u, z, t0=0.2).kind[0] == NONE
    assert feed(clf, 1, still, u, z, t0=2.0).kind[0] == TOTAL_FAILURE


def test_a_failed_joint_whose_command_reaches_it_again_is_released():
    clf = classifier()
    u = lambda k: np.array([40.0, 0.0, 0.0])      # noqa: E731 - outside the band
    lost = lambda k: np.array([40.0, 0.0, 0.0])   # noqa: E731 - all of the command lost
    feed(clf, 100, moving, u, lost)
    assert feed(clf, clf.size + clf.failure_steps, still, u, lost, t0=0.2).kind[0] == \
        TOTAL_FAILURE
    needed = clf.size + clf.settings.persistence
    # still failed: under `response` of the command reaches the joint, or the command is small
    part = lambda k: np.array([40.0 * (1 - 0.9 * clf.settings.response), 0.0, 0.0])  # noqa: E731
    assert feed(clf, 3 * needed, moving, u, part, t0=2.0).kind[0] == TOTAL_FAILURE
    small = lambda k: np.array([0.5 * BAND, 0.0, 0.0])                             # noqa: E731
    assert feed(clf, 3 * needed, moving, small, lambda k: 0.0 * small(k), t0=3.0).kind[0] == \
        TOTAL_FAILURE
    # the actuator responds again: the estimate drops to 0 under a large command
    healthy = lambda k: np.zeros(3)               # noqa: E731
    assert feed(clf, needed - 1, moving, u, healthy, t0=4.0).kind[0] == TOTAL_FAILURE
    got = clf.update(5.0, moving(0), u(0), healthy(0), (True, False, False))
    assert got.kind[0] == NONE and math.isnan(got.time[0])


def test_a_failed_joint_at_rest_stays_a_candidate_while_the_command_passes_through_the_band():
    clf = classifier()
    z = lambda k: np.array([40.0 if k < 300 or k > 340 else 2.0, 0.0, 0.0])  # noqa: E731
    u = lambda k: np.array([40.0, 0.0, 0.0])      # noqa: E731
    feed(clf, 100, moving, u, z)
    assert feed(clf, clf.size + clf.failure_steps - 1, still, u, z, t0=0.2).kind[0] == \
        TOTAL_FAILURE
    clf = classifier()                            # a joint never at rest with z outside: none
    feed(clf, 100, moving, u, z)
    inside = lambda k: np.array([2.0, 0.0, 0.0])  # noqa: E731
    assert feed(clf, clf.size + clf.failure_steps + 50, still, u, inside, t0=0.2).kind[0] \
        == NONE


def test_an_estimate_inside_the_band_or_an_undetected_joint_is_never_stuck():
    clf = classifier()
    inside = lambda k: np.array([2.0, 0.0, 0.0])  # noqa: E731
    u = lambda k: np.full(3, 30.0)                # noqa: E731
    assert feed(clf, 600, still, u, inside).kind[0] != STUCK
    clf = classifier()
    outside = lambda k: np.array([40.0, 40.0, 0.0])  # noqa: E731
    assert feed(clf, 600, still, u, outside, detected=(False, False, False)).kind == (NONE,) * 3


def healthy_then(clf, z_fault, u, healthy=lambda u: 0.0 * u, steps=None):
    """Feed joint 1 the healthy relation z = healthy(u) over the healthy window and its lag
    (undetected),
    then z_fault(u) (detected) for `steps` (default: compare delay + window + persistence + 20);
    returns the last Classification and the step count of the faulty part."""
    before = clf.healthy_size + clf.healthy_lag_steps
    feed(clf, before, moving, lambda k: u(k),
         lambda k: np.array([healthy(u(k)[0]), 0.0, 0.0]), detected=(False, False, False))
    steps = steps or clf.compare_delay_steps + clf.compare_size + clf.settings.persistence + 20
    got = feed(clf, steps, moving, lambda k: u(k + before),
               lambda k: np.array([z_fault(u(k + before)[0]), 0.0, 0.0]), t0=before * DT)
    return got, steps


def swept(k):
    return np.array([50.0 + 30.0 * math.sin(2 * math.pi * k * DT), 0.0, 0.0])


def test_an_offset_is_additive_and_a_gain_on_the_command_multiplicative():
    clf = classifier()
    got, _ = healthy_then(clf, lambda u: -20.0, swept)
    assert got.kind[0] == ADDITIVE and got.margin[0] == pytest.approx(1.0)
    clf = classifier()
    got, _ = healthy_then(clf, lambda u: 0.5 * u, swept)
    assert got.kind[0] == MULTIPLICATIVE and got.margin[0] == pytest.approx(1.0)


def test_the_healthy_line_takes_the_model_error_out_of_the_fault_torque():
    """Healthy z = a0 + b0 u (a model error of 3 N m and 20 % of the torque); a loss rho = 0.5
    gives z = rho u + a0 + b0 (1 - rho) u (module docstring): multiplicative with the line, and a
    bias f = 20 N m gives z = -(1 - b0) f + a0 + b0 u: additive."""
    a0, b0, rho, f = 3.0, 0.2, 0.5, 20.0
    line = lambda u: a0 + b0 * u                                      # noqa: E731
    clf = classifier()
    got, _ = healthy_then(clf, lambda u: rho * u + a0 + b0 * (1 - rho) * u, swept, line)
    assert clf._line[0] == pytest.approx((a0, b0))
    assert got.kind[0] == MULTIPLICATIVE and got.margin[0] == pytest.approx(1.0)
    clf = classifier()
    got, _ = healthy_then(clf, lambda u: -(1 - b0) * f + a0 + b0 * u, swept, line)
    assert got.kind[0] == ADDITIVE and got.margin[0] == pytest.approx(1.0)


def test_no_decision_while_the_command_does_not_move_enough_to_tell_the_models_apart():
    clf = classifier()
    steady = lambda k: np.array([40.0, 0.0, 0.0])                      # noqa: E731
    got, _ = healthy_then(clf, lambda u: -20.0, steady, steps=2000)
    assert got.kind[0] == NONE


def test_a_saturated_command_that_does_not_reach_the_joint_is_a_total_failure():
    limit = 100.0
    clf = classifier(torque_limit=limit)
    saturated = lambda k: np.array([limit, 0.0, 0.0])                  # noqa: E731
    needed = clf.size + clf.settings.persistence - 1
    # while moving (falling): z = u - tau_t with tau_t = 3 % of u, within the tolerance
    got, _ = healthy_then(clf, lambda u: 0.97 * u, saturated, steps=needed - 1)
    assert got.kind[0] == NONE
    got = feed(clf, 1, moving, saturated, lambda k: np.array([97.0, 0.0, 0.0]), t0=9.0)
    assert got.kind[0] == TOTAL_FAILURE
    assert got.margin[0] == pytest.approx(clf.settings.failure_tolerance - 0.03)
    # a loss of 0.8 at saturation, or a compensated bias (x ~ u) below the limit: no
    clf = classifier(torque_limit=limit)
    got, _ = healthy_then(clf, lambda u: 0.8 * u, saturated, steps=300)
    assert got.kind[0] != TOTAL_FAILURE
    clf = classifier(torque_limit=limit)
    below = lambda k: np.array([0.9 * limit, 0.0, 0.0])                # noqa: E731
    got, _ = healthy_then(clf, lambda u: u, below, steps=300)
    assert got.kind[0] != TOTAL_FAILURE
    clf = classifier()                                                  # no torque limit
    got, _ = healthy_then(clf, lambda u: u, saturated, steps=300)
    assert got.kind[0] != TOTAL_FAILURE


def test_no_decision_on_a_degraded_period_nor_in_its_settle_window_nor_from_samples_before_it():
    clf = classifier()
    z = lambda k: np.array([40.0, 0.0, 0.0])      # noqa: E731
    u = lambda k: np.array([60.0, 0.0, 0.0])      # noqa: E731
    needed = clf.size + clf.settings.persistence - 1
    feed(clf, needed - 1, still, u, z)            # one sample short of a decision
    assert feed(clf, 1, still, u, z, valid=False).kind[0] == NONE   # the degraded period
    # The settle window, then a full window and the persistence again: the samples before the
    # degraded period do not count.
    got = feed(clf, clf.settle_steps + needed - 1, still, u, z, t0=1.0)
    assert got.kind[0] == NONE
    assert feed(clf, 1, still, u, z, t0=2.0).kind[0] == STUCK


def test_a_braked_period_nan_effort_counts_as_degraded():
    clf = classifier()
    z = lambda k: np.array([40.0, 0.0, 0.0])      # noqa: E731
    u = lambda k: np.array([60.0, 0.0, 0.0])      # noqa: E731
    needed = clf.size + clf.settings.persistence - 1
    feed(clf, needed - 1, still, u, z)
    assert feed(clf, 1, still, lambda k: np.full(3, np.nan), z).kind[0] == NONE
    assert feed(clf, clf.settle_steps + needed - 1, still, u, z, t0=1.0).kind[0] == NONE
    assert feed(clf, 1, still, u, z, t0=2.0).kind[0] == STUCK


def test_degraded_periods_keep_earlier_decisions():
    clf = classifier()
    z = lambda k: np.array([40.0, 0.0, 0.0])      # noqa: E731
    u = lambda k: np.array([60.0, 0.0, 0.0])      # noqa: E731
    feed(clf, clf.size + clf.settings.persistence, still, u, z)
    assert feed(clf, 50, still, u, z, valid=False).kind[0] == STUCK


@pytest.mark.parametrize('bad', [dict(window=0.0), dict(persistence=0), dict(model_margin=1.5),
                                 dict(settle=-1.0), dict(stuck_motion=math.nan)])
def test_bad_settings_are_refused_with_the_field_named(bad):
    with pytest.raises(ValueError, match=f'classification.{next(iter(bad))}'):
        ClassificationSettings(**bad)


# -- on the simulator -------------------------------------------------------------------------
ONSET = 1.5


def case(faults, reconfiguration=True, law='aftc_ssmc', duration=3.5):
    raw = {k: v for k, v in load_scenario('exp_single_fault').raw.items() if k != 'variants'}
    raw.update(duration=duration, faults=faults, controllers=[law],
               reconfiguration=reconfiguration)
    return raw


@pytest.mark.parametrize('onset', [1.5, 2.0])
def test_a_locked_joint_is_classified_stuck_within_the_stated_delay_and_reconfigured(onset):
    rec = simulate(case([{'kind': 'lock_in_place', 'joint': 2, 'start': onset}]))
    (fault,) = metrics.compute(rec)['faults']
    assert fault['fault_class'] == STUCK and fault['class_correct']
    delay = fault['classification_delay']
    assert delay - fault['detection_delay'] <= CLASSIFY_AFTER_DETECTION
    if onset == 2.0:
        assert delay <= CLASSIFY_BOUND
    # the controller acts one step later (on the estimate of the step before)
    assert fault['reconfiguration_delay'] == pytest.approx(fault['classification_delay'] + DT)
    assert rec.excluded[-1].tolist() == [False, True, False]


@pytest.mark.parametrize('fault', [
    {'kind': 'bias', 'joint': 2, 'start': ONSET, 'profile': 'constant', 'amplitude': 50.0},
    {'kind': 'bias', 'joint': 1, 'start': ONSET, 'profile': 'ramp', 'amplitude': 100.0,
     'rise_time': 1.0},
    {'kind': 'loss_of_effectiveness', 'joint': 2, 'start': ONSET, 'profile': 'constant',
     'amplitude': 0.5},
    {'kind': 'loss_of_effectiveness', 'joint': 3, 'start': ONSET, 'profile': 'constant',
     'amplitude': 0.75}])
def test_a_bias_or_a_loss_of_effectiveness_is_not_classified_stuck_nor_failed(fault):
    on = simulate(case([fault], duration=6.0))
    kinds = metrics.compute(on)['faults'][0]
    assert kinds['detection_delay'] is not None          # detected: the classifier did run
    assert kinds['fault_class'] in (ADDITIVE, MULTIPLICATIVE)
    failed = [CLASSES.index(kind) for kind in FAILED_CLASSES]
    assert not np.isin(on.fault_class, failed).any()
    assert not on.excluded.any()
    off = simulate(case([fault], reconfiguration=False, duration=6.0))
    for f in dataclasses.fields(off):
        a, b = getattr(on, f.name), getattr(off, f.name)
        if isinstance(a, np.ndarray) and f.name != 'wall_time':
            np.testing.assert_array_equal(a, b, err_msg=f.name)


def classification_time(raw, invalid=range(0)):
    """The observer's classification time of joint 2 over the scenario `raw`, run as the
    simulator runs it, with period_valid=False on the steps in `invalid`."""
    comp = build_components(raw)
    drive, ctrl, obs = comp.drive, comp.controller, comp.observer
    phi, classes = np.zeros(3), None
    for k in range(comp.scenario.steps):
        t = k * DT
        sample = drive.sample()
        cmd = ctrl.command(k, t, sample.q_meas, sample.dq_meas, phi, classes)
        est = obs.update(k, t, sample.q_meas, sample.effort, period_valid=k not in invalid)
        phi, classes = est.phi_hat_filtered, est.fault_class
        drive.apply(cmd.tau)
    return est.class_time[1], est.fault_class[1], obs.classifier.settle_steps


def test_the_observer_takes_period_valid_per_step():
    """Degraded periods right after the lock's detection push the stuck decision past their
    settle window (the default True everywhere is the simulator's run)."""
    raw = case([{'kind': 'lock_in_place', 'joint': 2, 'start': 2.0}], duration=3.0)
    t_ok, kind_ok, settle = classification_time(raw)
    k0 = round(t_ok / DT) - 3               # three steps before the decision
    t_bad, kind_bad, _ = classification_time(raw, invalid=range(k0, k0 + 5))
    assert kind_ok == kind_bad == STUCK
    # after the degraded periods: the observer's detection hold-off (they were unobserved), the
    # classifier's settle window, then a full motion window and persistence
    clf = classifier()
    hold_off = round(DEFAULT_SETTLE_TIME / DT)
    assert t_bad == pytest.approx(
        (k0 + 5 + hold_off + settle + clf.size + clf.settings.persistence - 2) * DT)


# -- the grid: every kind on every joint, the experiment's model error ---------------------------
GRID_ONSET = 4.0
# Stated bounds on the delay from the onset to the decision of the right class [s] (measured:
# docs/core_models.md sec. 6, `scripts/classification_table.py`): a bias or a loss is decided
# after its detection (up to 3 s after a small fault's onset), the comparison delay (0.3 s) and
# a window that grows until the command has moved enough (0.3 s at least); a lock within the
# motion window and persistence of its detection; a total failure of joint 2 or 3 while the
# joint falls, before the run diverges (|e| > 1 rad, 0.56 s after the onset); of joint 1 (no
# gravity: friction holds it, the command ramps up to its limit) once the command saturates.
GRID_BOUND = {'bias': 4.0, 'loss_of_effectiveness': 4.0, 'lock_in_place': CLASSIFY_BOUND,
              'total_failure': 0.5}
GRID_BOUND_JOINT_1_FAILURE = 2.5
GRID = [(kind, joint, magnitude)
        for kind, magnitudes in (('bias', (10.0, 30.0)), ('loss_of_effectiveness', (0.6,)),
                                 ('lock_in_place', (None,)), ('total_failure', (None,)))
        for joint in (1, 2, 3) for magnitude in magnitudes]


@pytest.mark.parametrize('kind, joint, magnitude', GRID)
def test_each_kind_on_each_joint_is_classified_as_its_kind_within_the_stated_delay(
        kind, joint, magnitude):
    fault = {'kind': kind, 'joint': joint, 'start': GRID_ONSET}
    if magnitude is not None:
        fault.update(profile='constant', amplitude=magnitude)
    rec = simulate(case([fault], duration=8.0))
    j, expected = joint - 1, EXPECTED_CLASS[kind]
    assert CLASSES[rec.fault_class[-1, j]] == expected
    right = np.flatnonzero(rec.fault_class[:, j] == CLASSES.index(expected))
    delay = rec.t[right[0]] - GRID_ONSET
    bound = GRID_BOUND_JOINT_1_FAILURE if (kind, joint) == ('total_failure', 1) \
        else GRID_BOUND[kind]
    print(f'{kind} joint_{joint} {magnitude}: {expected} {delay:.3f} s after the onset')
    assert 0.0 <= delay <= bound
    others = [i for i in range(3) if i != j]
    assert not rec.fault_class[:, others].any()          # no other joint classified
    if expected in FAILED_CLASSES:                       # reconfigured on the next step
        assert rec.excluded[-1].tolist() == [i == j for i in range(3)]
        first = np.flatnonzero(rec.excluded[:, j])[0]
        assert rec.t[first] == pytest.approx(rec.t[right[0]] + DT)
    else:
        assert not rec.excluded.any()
