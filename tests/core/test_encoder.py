"""Encoder model: resolution, quantisation, count-difference velocity and its filter, ideal mode."""
import math

import numpy as np
import pytest

from ftc_core.encoder import BatchEncoder, Encoder

LINES = [2048, 2048, 2048]
RATIOS = [120, 120, 100]
DT = 0.002


def test_resolution_per_joint():
    enc = Encoder(LINES, RATIOS, DT)
    expected = [2 * math.pi / (4 * 2048 * 120), 2 * math.pi / (4 * 2048 * 120),
                2 * math.pi / (4 * 2048 * 100)]
    np.testing.assert_allclose(enc.resolution, expected, rtol=1e-15)
    assert enc.resolution[2] == pytest.approx(7.67e-6, rel=1e-3)


def test_quantisation_error_within_half_a_count():
    enc = Encoder(LINES, RATIOS, DT)
    home = np.array([0.3, -1.2, 2.0])
    enc.reset(home)
    rng = np.random.default_rng(0)
    for q in home + rng.uniform(-3.0, 3.0, size=(2000, 3)):
        q_meas, _ = enc.measure(q, np.zeros(3))
        assert np.all(np.abs(q_meas - q) <= 0.5 * enc.resolution * (1 + 1e-6))
        np.testing.assert_allclose(q_meas, home + enc.counts * enc.resolution, atol=1e-12)


def test_reset_homes_at_the_start_pose():
    enc = Encoder(LINES, RATIOS, DT)
    home = np.array([0.1, 0.2, -0.3])
    enc.reset(home)
    q_meas, dq_meas = enc.measure(home, np.ones(3))
    np.testing.assert_array_equal(q_meas, home)
    np.testing.assert_array_equal(dq_meas, np.zeros(3))
    np.testing.assert_array_equal(enc.counts, [0, 0, 0])
    enc.measure(home + np.array([2.4, 2.6, -2.6]) * enc.resolution, np.zeros(3))
    np.testing.assert_array_equal(enc.counts, [2, 3, -3])  # home is mid-cell: round to nearest


def test_velocity_of_constant_speed_motion_unfiltered():
    enc = Encoder(LINES, RATIOS, DT)
    v = np.array([0.5, -0.3, 0.05])
    measured = [enc.measure(v * k * DT, v)[1] for k in range(500)]
    measured = np.array(measured[1:])
    # each backward difference is within one count per sample of the true speed...
    assert np.all(np.abs(measured - v) <= enc.resolution / DT * (1 + 1e-9))
    # ...and counts do not drift: the mean is exact up to one count over the window
    assert np.all(np.abs(measured.mean(axis=0) - v) <= enc.resolution / (len(measured) * DT))


def test_filter_step_response_and_pole():
    cutoff = 20.0
    enc = Encoder(LINES, RATIOS, DT, cutoff_hz=cutoff)
    a = math.exp(-2 * math.pi * cutoff * DT)
    np.testing.assert_allclose(enc.a, a)
    # motion of exactly 3 counts per sample from rest: raw velocity is a clean step
    v = 3 * enc.resolution / DT
    for k in range(1, 60):
        _, dq_meas = enc.measure(v * k * DT, v)
        np.testing.assert_allclose(dq_meas, v * (1 - a ** k), rtol=1e-9)


def test_unfiltered_pole_is_zero_and_per_joint_cutoff():
    np.testing.assert_array_equal(Encoder(LINES, RATIOS, DT).a, np.zeros(3))
    enc = Encoder(LINES, RATIOS, DT, cutoff_hz=[0.0, 10.0, 50.0])
    assert enc.a[0] == 0.0 and 0 < enc.a[2] < enc.a[1] < 1


def test_ideal_mode_passes_the_true_state():
    enc = Encoder(LINES, RATIOS, DT, cutoff_hz=20.0, ideal=True)
    q, dq = np.array([0.123456789, -1.0, 2.0]), np.array([0.3, 0.2, -0.1])
    q_meas, dq_meas = enc.measure(q, dq)
    np.testing.assert_array_equal(q_meas, q)
    np.testing.assert_array_equal(dq_meas, dq)
    assert q_meas is not q and dq_meas is not dq


@pytest.mark.parametrize('kwargs', [dict(lines=[2048, 0, 2048]), dict(gear_ratios=[120, 120]),
                                    dict(dt=0.0), dict(cutoff_hz=-1.0),
                                    dict(lines=[2048, math.nan, 2048])])
def test_invalid_parameters(kwargs):
    args = dict(lines=LINES, gear_ratios=RATIOS, dt=DT) | kwargs
    with pytest.raises(ValueError):
        Encoder(**args)


def test_a_batch_of_mixed_encoders_equals_each_alone():
    """Runs with their own cut-offs, homes and ideal flags, one with a non-finite position:
    each run reads what it reads alone, bit for bit, and the non-finite one spoils only its own
    row (the one-run Encoder refuses it)."""
    cutoff = np.array([[0.0], [80.0], [20.0]])
    ideal = np.array([False, False, True])
    batch = BatchEncoder(LINES, RATIOS, DT, cutoff, ideal=ideal, N=3)
    homes = np.array([[0.3, -1.2, 2.0], [0.0, 0.1, 0.2], [1.0, 1.0, 1.0]])
    batch.reset(homes)
    alone = [Encoder(LINES, RATIOS, DT, cutoff_hz=float(c[0]), ideal=bool(i))
             for c, i in zip(cutoff, ideal)]
    for enc, home in zip(alone, homes):
        enc.reset(home)
    rng = np.random.default_rng(1)
    for k in range(300):
        q = homes + 0.01 * k * rng.uniform(-1.0, 1.0, size=(3, 3))
        dq = rng.uniform(-1.0, 1.0, size=(3, 3))
        if k >= 200:
            q[0, 1] = math.nan
        q_meas, dq_meas = batch.measure(q, dq)
        for i, enc in enumerate(alone):
            if k >= 200 and i == 0:
                assert np.isnan(q_meas[0, 1]) and np.isfinite(q_meas[1:]).all()
                with pytest.raises(ValueError, match='not finite'):
                    enc.measure(q[i], dq[i])
                continue
            qm, dqm = enc.measure(q[i], dq[i])
            np.testing.assert_array_equal(q_meas[i], qm)
            np.testing.assert_array_equal(dq_meas[i], dqm)
    np.testing.assert_array_equal(q_meas[2], q[2])   # the ideal run passes the truth


def test_a_batch_encoder_refuses_shapes_it_cannot_broadcast():
    with pytest.raises(ValueError, match='cutoff_hz'):
        BatchEncoder(LINES, RATIOS, DT, np.zeros((2, 3)), N=3)
    with pytest.raises(ValueError, match='N must be'):
        BatchEncoder(LINES, RATIOS, DT, N=0)
