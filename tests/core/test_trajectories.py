"""Desired trajectories: analytic derivatives, Eq. 43 and Eq. 53 presets."""
import math

import numpy as np
import pytest

from ftc_core.trajectories import SineTrajectory, TRAJECTORY_PRESETS, trajectory


@pytest.mark.parametrize('traj', [SineTrajectory([0.5, -0.2, 1.0], [0.5, 2.0, 3.0],
                                                 phase=[0.1, 0.0, -1.0], offset=[0.0, 0.3, -0.4]),
                                  trajectory('paper_simulation'), trajectory('paper_experiment')])
def test_derivatives_match_finite_differences(traj):
    h = 1e-5
    for t in (0.0, 0.7, 3.3, 12.0):
        q, dq, ddq = traj.evaluate(t)
        q_m, dq_m, _ = traj.evaluate(t - h)
        q_p, dq_p, _ = traj.evaluate(t + h)
        np.testing.assert_allclose(dq, (q_p - q_m) / (2 * h), atol=1e-8)
        np.testing.assert_allclose(ddq, (dq_p - dq_m) / (2 * h), atol=1e-8)
        assert q.shape == dq.shape == ddq.shape == (3,)


def test_eq43():
    traj = trajectory('paper_simulation')
    for t in (0.0, 1.0, 4.2):
        q, _, _ = traj.evaluate(t)
        np.testing.assert_allclose(q, [0.5 * math.sin(t / 2), 0.3 * math.sin(t),
                                       0.2 * math.sin(t)], atol=1e-15)


def test_eq53_sample_index_conversion():
    traj = trajectory('paper_experiment')
    np.testing.assert_allclose(traj.omega, 500 * math.pi / 1600)
    for k in (0, 800, 1234, 5000):
        q, _, _ = traj.evaluate(k / 500)
        np.testing.assert_allclose(q, math.pi / 6 * math.sin(math.pi * k / 1600), atol=1e-15)
    q, _, _ = traj.evaluate(800 / 500)  # quarter period: k = 800
    np.testing.assert_allclose(q, math.pi / 6)


def test_vector_time_gives_rows():
    traj = trajectory('paper_simulation')
    t = np.array([0.0, 0.5, 1.0])
    q, dq, ddq = traj.evaluate(t)
    assert q.shape == (3, 3)
    for row, tk in enumerate(t):
        np.testing.assert_allclose(np.stack([q[row], dq[row], ddq[row]]),
                                   np.stack(traj.evaluate(tk)))


def test_validation_and_presets():
    with pytest.raises(ValueError):
        SineTrajectory([1.0, math.nan], 1.0)
    with pytest.raises(ValueError):
        SineTrajectory([1.0, 2.0], [1.0, 2.0, 3.0])
    with pytest.raises(KeyError, match='paper_simulation'):
        trajectory('circle')
    assert set(TRAJECTORY_PRESETS) == {'paper_simulation', 'paper_experiment'}


def test_per_run_parameters_give_each_run_its_own_sines():
    amplitude = np.array([[0.5, 0.3, 0.2], [0.1, -0.4, 0.25]])
    omega = np.array([[0.5, 1.0, 1.0], [2.0, 0.7, 1.5]])
    batch = SineTrajectory(amplitude, omega, phase=[[0.0], [0.3]], offset=0.1)
    assert batch.n == 3
    q, dq, ddq = batch.evaluate(0.8)
    assert q.shape == (2, 3)
    for r in range(2):
        alone = SineTrajectory(amplitude[r], omega[r], phase=[0.0, 0.3][r], offset=0.1)
        np.testing.assert_allclose(np.stack([q[r], dq[r], ddq[r]]), np.stack(alone.evaluate(0.8)),
                                   rtol=1e-15, atol=1e-15)
    assert batch.evaluate(np.array([0.0, 0.8]))[0].shape == (2, 2, 3)
    with pytest.raises(ValueError, match=r'\(N, n\)'):
        SineTrajectory(np.ones((2, 2, 3)), 1.0)
