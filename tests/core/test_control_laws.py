import dataclasses

import numpy as np
import pytest

from ftc_core.control_laws import SlidingModeLaw, sat, sync_matrices
from ftc_core.gains import ControllerGains

DT = 0.002


class CoupledPlant:
    """Known plant: constant SPD inertia, H = viscous damping + constant gravity-like offset."""

    def __init__(self):
        self.n = 3
        self.m = np.array([[1.2, 0.3, 0.1], [0.3, 0.8, 0.05], [0.1, 0.05, 0.4]])

    def mass_matrix(self, q):
        return self.m

    def bias(self, q, dq):
        return 0.3 * dq + np.array([0.0, 4.0, 1.0])

    def forward_dynamics(self, q, dq, tau):
        return np.linalg.solve(self.m, tau - self.bias(q, dq))


def ssmc(**kw):
    g = dict(c=7.0, alpha=20.0, kappa=0.5, k1=220.0, k2=250.0, k3=30.0, lam=1.7)
    g.update(kw)
    return ControllerGains.create(3, 'aftc_ssmc', **g)


def args(seed=0):
    rng = np.random.default_rng(seed)
    return tuple(rng.standard_normal(3) * s for s in (0.1, 0.3, 0.1, 0.3, 1.0, 2.0))


def test_sat_eq49():
    lam = 1.7
    s = np.array([-3.0, -lam, -0.85, 0.0, 0.85, lam, lam * (1 - 1e-12), 10.0])
    np.testing.assert_allclose([sat(x, lam) for x in s], [-1, -1, -0.5, 0, 0.5, 1, 1 - 1e-12, 1])
    assert [sat(1.0, 2.0), sat(1.0, 0.5)] == [0.5, 1.0]
    assert np.isnan(sat(float('nan'), 1.0))


def test_cross_coupling_errors_sum_to_zero_and_match_eq18_eq20():
    s_mat, x_mat = sync_matrices(np.ones(3), np.ones(3))
    e = np.array([0.3, -0.1, 0.05])
    eps = s_mat @ e
    np.testing.assert_allclose(eps, [e[0] - e[1], e[1] - e[2], e[2] - e[0]])
    np.testing.assert_allclose(x_mat @ e, [eps[0] - eps[2], eps[1] - eps[0], eps[2] - eps[1]])
    rng = np.random.default_rng(3)
    for _ in range(20):
        assert abs(np.sum(x_mat @ rng.standard_normal(3))) < 1e-15
    _, x4 = sync_matrices([1.0, 2.0, 0.5, 1.5], [1.0, 1.0, 2.0, 0.7])   # general n, weights
    psi_e = np.array([1.0, 2.0, 0.5, 1.5]) * np.array([0.1, 0.2, -0.3, 0.4])
    eps4 = psi_e - np.roll(psi_e, -1)
    g = np.array([1.0, 1.0, 2.0, 0.7]) * eps4
    np.testing.assert_allclose(x4 @ np.array([0.1, 0.2, -0.3, 0.4]), g - np.roll(g, 1))


def test_ssmc_with_zero_sync_gains_equals_aftc_smc_exactly():
    plant = CoupledPlant()
    smc = ControllerGains.create(3, 'aftc_smc', c=7.0, k1=220.0, k2=250.0, lam=1.7)
    zero = dataclasses.replace(ssmc(), alpha=(0.0,) * 3, kappa=(0.0,) * 3, k3=(0.0,) * 3)  # fails Thm 2
    a, b = SlidingModeLaw(zero, DT, 3), SlidingModeLaw(smc, DT, 3)
    for seed in range(5):
        q, dq, qd, dqd, qdd, phi = args(seed)
        ta, _ = a.compute(q, dq, qd, dqd, qdd, phi, plant)
        tb, _ = b.compute(q, dq, qd, dqd, qdd, phi, plant)
        assert np.array_equal(ta, tb)


def test_aftc_and_pftc_smc_match_eq46_eq48():
    plant = CoupledPlant()
    q, dq, qd, dqd, qdd, phi = args(1)
    m = plant.mass_matrix(q)
    e, de = qd - q, dqd - dq
    s = de + 7 * e
    pftc = m @ (qdd + 7 * de) + plant.bias(q, dq) + 220 * np.clip(s / 1.7, -1, 1) + 250 * s
    g = ControllerGains.create(3, 'aftc_smc', c=7.0, k1=220.0, k2=250.0, lam=1.7)
    tau, st = SlidingModeLaw(g, DT, 3).compute(q, dq, qd, dqd, qdd, phi, plant)
    np.testing.assert_allclose(tau, pftc - m @ phi, rtol=1e-12)
    assert st.estimate_used
    tau_p, st_p = SlidingModeLaw(dataclasses.replace(g, law='pftc_smc'), DT, 3).compute(
        q, dq, qd, dqd, qdd, phi, plant)
    np.testing.assert_allclose(tau_p, pftc, rtol=1e-12)
    assert not st_p.estimate_used and not st_p.tau_ob.any()


def test_ssmc_matches_eq24_eq25_and_integrates_xi():
    plant = CoupledPlant()
    law = SlidingModeLaw(ssmc(), DT, 3)
    q, dq, qd, dqd, qdd, phi = args(2)
    law.reset([0.01, -0.02, 0.01])
    tau, st = law.compute(q, dq, qd, dqd, qdd, phi, plant)
    e, de = qd - q, dqd - dq
    eps = e - np.roll(e, -1)
    xi, dxi = eps - np.roll(eps, 1), (de - np.roll(de, -1)) - np.roll(de - np.roll(de, -1), 1)
    s = de + 7 * e + 20 * xi + 0.5 * np.array([0.01, -0.02, 0.01])
    m = plant.mass_matrix(q)
    expected = (m @ qdd + plant.bias(q, dq) + m @ (7 * de + 20 * dxi) + 220 * np.clip(s / 1.7, -1, 1)
                + 250 * s + 30 * xi - m @ phi)
    np.testing.assert_allclose(tau, expected, rtol=1e-12)
    np.testing.assert_allclose(st.s, s, rtol=1e-12)
    np.testing.assert_allclose(st.sync_error, eps)
    np.testing.assert_allclose(law.xi_integral, [0.01, -0.02, 0.01] + DT * xi)
    law.reset()
    assert not law.xi_integral.any()


def test_closed_loop_tracks_with_exact_estimate():
    """Known plant + constant fault torque, AFTC-SSMC with the true phi: error stays tiny."""
    plant = CoupledPlant()
    law = SlidingModeLaw(ssmc(), DT, 3)
    q, dq = np.zeros(3), np.zeros(3)
    fault = np.array([0.0, 30.0, 0.0])
    for k in range(1000):
        t = k * DT
        qd = np.array([0.5 * np.sin(t / 2), 0.3 * np.sin(t), 0.2 * np.sin(t)])
        dqd = np.array([0.25 * np.cos(t / 2), 0.3 * np.cos(t), 0.2 * np.cos(t)])
        qdd = np.array([-0.125 * np.sin(t / 2), -0.3 * np.sin(t), -0.2 * np.sin(t)])
        phi = np.linalg.solve(plant.m, fault)
        tau, st = law.compute(q, dq, qd, dqd, qdd, phi, plant)
        for _ in range(4):
            acc = plant.forward_dynamics(q, dq, tau + fault)
            q, dq = q + DT / 4 * dq + 0.5 * (DT / 4) ** 2 * acc, dq + DT / 4 * acc
    assert np.abs(st.e).max() < 1e-4


def test_bad_law_name_rejected():
    with pytest.raises(ValueError, match='unknown law'):
        SlidingModeLaw(dataclasses.replace(ssmc(), law='pid'), DT, 3)
