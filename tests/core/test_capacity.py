"""Beyond capacity (ftc_core.capacity): the capacity ratio of Eq. 6 on constructed needed
torques, and the needed torque of a scenario from its fault-free twin."""
import math

import numpy as np
import pytest

from ftc_core.capacity import (NeededTorque, beyond_capacity, capacity_ratio, fault_free_twin,
                               needed_torque)
from ftc_core.faults import FaultSpec
from ftc_core.scenario import load_scenario
from ftc_core.simulator import simulate

T = np.arange(0.0, 2.0, 0.01)
LIMIT = (100.0, 100.0)


def need(*columns, limit=LIMIT):
    """A NeededTorque on T with one column per joint (numbers or arrays over T)."""
    return NeededTorque(T, np.column_stack([np.broadcast_to(c, T.shape) for c in columns]),
                        np.array(limit, dtype=float))


def bias(value, joint=0, start=1.0, **kw):
    return FaultSpec('bias', joint, start, profile='constant', amplitude=value, **kw)


def loss(rho, joint=0, start=1.0):
    return FaultSpec('loss_of_effectiveness', joint, start, profile='constant', amplitude=rho)


def test_a_loss_is_beyond_capacity_when_the_remaining_limit_is_below_the_need():
    # (1 - rho) tau_max against |tau_n| = 50 N m: 0.6 x 100 is enough, 0.4 x 100 is not
    for rho, ratio in ((0.4, 50.0 / 60.0), (0.6, 50.0 / 40.0)):
        got = capacity_ratio([loss(rho)], need(-50.0, 0.0))
        assert got[0] == pytest.approx(ratio, rel=1e-12) and got[1] is None
    assert beyond_capacity(capacity_ratio([loss(0.4)], need(50.0, 0.0))) == [False, None]
    assert beyond_capacity(capacity_ratio([loss(0.6)], need(50.0, 0.0))) == [True, None]
    # a gain increase (rho < 0) leaves more than the limit
    assert capacity_ratio([loss(-0.5)], need(90.0, 0.0))[0] == pytest.approx(0.6)


def test_a_bias_counts_by_its_sign_against_the_needed_torque():
    # |tau_n - f| against tau_max: a bias that pushes the way the motion needs takes less of
    # the limit (the sign-free bound tau_max - |f| < |tau_n| would call both beyond)
    assert capacity_ratio([bias(50.0)], need(80.0, 0.0))[0] == pytest.approx(0.3)
    assert capacity_ratio([bias(-50.0)], need(80.0, 0.0))[0] == pytest.approx(1.3)
    # bias and loss together: |tau_n - f| / ((1 - rho) tau_max)
    both = capacity_ratio([bias(-20.0), loss(0.5)], need(30.0, 0.0))[0]
    assert both == pytest.approx(50.0 / 50.0)
    assert beyond_capacity([both, 1.0 + 1e-9]) == [False, True]


def test_only_the_samples_from_the_onset_count_and_a_profile_is_taken_at_each():
    before_onset = np.where(T < 1.0, 500.0, 10.0)   # a large torque before the fault is no need
    assert capacity_ratio([loss(0.5)], need(before_onset, 0.0))[0] == pytest.approx(0.2)
    ramp = FaultSpec('bias', 1, 1.0, profile='ramp', amplitude=-100.0, rise_time=0.5)
    # the ramp reaches -100 N m at 1.5 s: |50 + 100| / 100 at worst, on joint 2 only
    assert capacity_ratio([ramp], need(0.0, 50.0)) == [None, pytest.approx(1.5)]
    late = bias(90.0, start=5.0)                    # no sample after its onset
    assert capacity_ratio([late], need(0.0, 0.0)) == [None, None]


def test_total_failure_is_always_beyond_and_a_lock_has_no_ratio():
    failed = FaultSpec('total_failure', 0, 1.0)
    locked = FaultSpec('lock_in_place', 1, 1.0)
    assert capacity_ratio([failed, locked], need(0.0, 50.0)) == [math.inf, None]
    assert beyond_capacity(capacity_ratio([failed], need(0.0, 0.0))) == [True, None]


def test_ideal_actuators_have_room_for_any_bias_or_partial_loss():
    ideal = need(80.0, 80.0, limit=(math.inf, math.inf))
    assert capacity_ratio([bias(-200.0), loss(0.99, joint=1)], ideal) == [0.0, 0.0]


@pytest.mark.parametrize('needed, message', [
    (NeededTorque(T, np.zeros((T.size, 2)), np.array([100.0])), 'do not agree'),
    (NeededTorque(T, np.zeros((3, 2)), np.array(LIMIT)), 'do not agree'),
    (NeededTorque(T, np.full((T.size, 2), np.nan), np.array(LIMIT)), 'finite'),
    (NeededTorque(T, np.zeros((T.size, 2)), np.array([100.0, 0.0])), 'torque_limit > 0'),
])
def test_a_bad_needed_torque_is_refused_naming_it(needed, message):
    with pytest.raises(ValueError, match=message):
        capacity_ratio([bias(10.0)], needed)


def test_a_fault_on_a_joint_the_needed_torque_does_not_have_is_refused():
    with pytest.raises(ValueError, match='joint index'):
        capacity_ratio([bias(10.0, joint=2)], need(0.0, 0.0))


def test_the_needed_torque_is_the_fault_free_twins_joint_torque():
    raw = {k: v for k, v in load_scenario('exp_single_fault').raw.items() if k != 'variants'}
    raw.update(duration=1.0, controllers=['aftc_smc'],
               faults=[{'kind': 'loss_of_effectiveness', 'joint': 3, 'start': 0.5,
                        'profile': 'constant', 'amplitude': 0.95}])
    got = needed_torque(raw)
    twin = simulate(fault_free_twin(raw))
    assert not twin.faults
    np.testing.assert_array_equal(got.t, twin.t)
    np.testing.assert_array_equal(got.torque, twin.tau_applied)
    np.testing.assert_array_equal(got.torque_limit, [229.2, 229.2, 95.0])
    assert needed_torque(dict(raw, name='another name')) is got    # one twin per setting
    ratio = capacity_ratio(load_scenario(raw).faults, got)[2]
    after = np.abs(twin.tau_applied[twin.t >= 0.5, 2]).max()
    assert ratio == pytest.approx(after / (0.05 * 95.0), rel=1e-12) and ratio > 1.0
    ideal = needed_torque(dict(raw, actuator_limits=False))
    assert np.isinf(ideal.torque_limit).all()
