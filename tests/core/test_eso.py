import numpy as np
import pytest

from ftc_core.discretize import foh
from ftc_core.eso import ExtendedStateObserver, LowPassFilter, eso_poles, torque_equivalent

DT = 0.002
PAPER_SETS = [((8.0, 28.0, 7.0), 0.1), ((8.0, 28.0, 7.0), 0.01), ((8.0, 28.0, 7.0), 0.001),
              ((2.0, 3.0, 0.3), 0.01)]


class DampedPlant:
    """Known decoupled plant: M = diag(m), H = d * dq (Eq. 8 with constant inertia)."""

    def __init__(self, m, d=0.0):
        self.m = np.asarray(m, dtype=float)
        self.n = self.m.size
        self.d = np.broadcast_to(np.asarray(d, dtype=float), (self.n,))

    def mass_matrix(self, q):
        return np.diag(self.m)

    def bias(self, q, dq):
        return self.d * dq

    def forward_dynamics(self, q, dq, tau):
        return (tau - self.bias(q, dq)) / self.m


def settle_steps(alpha, eps):
    return int(20.0 / np.abs(eso_poles(alpha, eps).real).min() / DT) + 1


def lyapunov(a, q):
    """P with A^T P + P A = -Q (Kronecker form)."""
    n = a.shape[0]
    k = np.kron(np.eye(n), a.T) + np.kron(a.T, np.eye(n))
    p = np.linalg.solve(k, -q.reshape(-1)).reshape(n, n)
    return (p + p.T) / 2


@pytest.mark.parametrize('alpha,eps', PAPER_SETS)
def test_constant_disturbance_estimated_exactly(alpha, eps):
    plant = DampedPlant([0.5, 1.0, 2.0])
    phi = np.array([3.0, -20.0, 0.7])
    eso = ExtendedStateObserver(alpha, eps, DT, 3)
    q, dq, tau_prev = np.zeros(3), np.zeros(3), np.zeros(3)
    eso.reset(q)
    for k in range(settle_steps(alpha, eps)):
        tau = np.array([3.0, 1.0, -2.0]) * np.sin(2.0 * k * DT)
        phi_hat = eso.update(q, tau_prev, plant)
        acc = plant.forward_dynamics(q, dq, tau) + phi            # ZOH plant, exact
        q, dq, tau_prev = q + DT * dq + 0.5 * DT * DT * acc, dq + DT * acc, tau
    np.testing.assert_allclose(phi_hat, phi, atol=1e-6)


@pytest.mark.parametrize('alpha,eps', PAPER_SETS)
def test_sinusoidal_disturbance_within_eq17_bound(alpha, eps):
    amp, w, sub = np.array([10.0, 30.0, 5.0]), np.pi, 4
    plant = DampedPlant([0.5, 1.0, 2.0], d=0.3)

    def phi(t):
        return amp * np.sin(w * t) + 2.0

    a_o = np.array([[-alpha[0], 1, 0], [-alpha[1], 0, 1], [-alpha[2], 0, 0]])
    p = lyapunov(a_o, np.eye(3))
    np.testing.assert_allclose(a_o.T @ p + p @ a_o, -np.eye(3), atol=1e-9)
    bound = 2 * eps * (amp * w) * np.linalg.norm(p[:, 2]) / 1.0    # Eq. 17, L = max|dphi/dt|
    eso = ExtendedStateObserver(alpha, eps, DT, 3)
    q, dq, tau_prev = np.zeros(3), np.zeros(3), np.zeros(3)
    eso.reset(q)
    n_steps = settle_steps(alpha, eps) * 12 // 20 + int(1.0 / DT)
    worst = np.zeros(3)
    for k in range(n_steps):
        t = k * DT
        tau = np.array([1.0, 2.0, 3.0]) * np.cos(1.5 * t)
        phi_hat = eso.update(q, tau_prev, plant)
        if k > n_steps - int(1.0 / DT):
            worst = np.maximum(worst, np.abs(phi(t) - phi_hat))
        h = DT / sub                                               # RK4 plant, tau held
        for j in range(sub):
            ts = t + j * h
            f = lambda tt, x, v: plant.forward_dynamics(x, v, tau) + phi(tt)  # noqa: E731
            k1v, k1x = f(ts, q, dq), dq
            k2v, k2x = f(ts + h / 2, q + h / 2 * k1x, dq + h / 2 * k1v), dq + h / 2 * k1v
            k3v, k3x = f(ts + h / 2, q + h / 2 * k2x, dq + h / 2 * k2v), dq + h / 2 * k2v
            k4v, k4x = f(ts + h, q + h * k3x, dq + h * k3v), dq + h * k3v
            q = q + h / 6 * (k1x + 2 * k2x + 2 * k3x + k4x)
            dq = dq + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        tau_prev = tau
    # Eq. 17 holds for the continuous ESO; sampling adds at most half a sample of dphi/dt
    assert np.all(worst <= bound + amp * w * DT / 2), (worst, bound)
    assert np.all(worst > 0.05 * bound)                            # the bound is not vacuous here


@pytest.mark.parametrize('alpha,eps', PAPER_SETS[1:])
def test_matches_fine_step_continuous_eso(alpha, eps):
    """Discrete ESO vs Eq. 10 integrated at dt/20 on the continuous x1(t): within dt/2 of lag."""
    amp, w, c0 = 10.0, np.pi, 5.0
    x1 = lambda t: c0 * t * t / 2 + amp * t / w - amp * np.sin(w * t) / w ** 2  # noqa: E731
    l = np.array(alpha) / np.array([eps, eps ** 2, eps ** 3])
    a_c = np.array([[-l[0], 1, 0], [-l[1], 0, 1], [-l[2], 0, 0]])
    sub, n_steps = 20, settle_steps(alpha, eps) + 500
    ad, b0, b1 = foh(a_c, l[:, None], DT / sub)
    tf = np.arange(n_steps * sub + 1) * (DT / sub)
    xf, ref, z = x1(tf), np.empty(tf.size), np.zeros(3)
    ref[0] = 0.0
    for i in range(1, tf.size):
        z = ad @ z + b0[:, 0] * xf[i - 1] + b1[:, 0] * xf[i]
        ref[i] = z[2]
    eso = ExtendedStateObserver(alpha, eps, DT, 1)
    free = DampedPlant([1.0])
    err = []
    for k in range(1, n_steps + 1):
        phi_hat = eso.update(np.array([x1(k * DT)]), np.zeros(1), free)[0]
        if k > n_steps - 500:
            err.append(phi_hat - ref[k * sub])
    assert np.max(np.abs(err)) < amp * w * DT / 2


def test_torque_equivalent_is_minus_m_phi():
    plant = DampedPlant([0.5, 1.0, 2.0])
    np.testing.assert_allclose(torque_equivalent(plant, np.zeros(3), np.array([2.0, -1.0, 0.5])),
                               [-1.0, 1.0, -1.0])


def test_low_pass_filter_step_response_eq54():
    v = 0.05
    filt = LowPassFilter(v, 2)
    ys = np.array([filt.update([1.0, -2.0]) for _ in range(100)])
    k = np.arange(100)
    np.testing.assert_allclose(ys[:, 0], 1 - (1 - v) ** (k + 1), rtol=1e-12)
    np.testing.assert_allclose(ys[:, 1], -2 * (1 - (1 - v) ** (k + 1)), rtol=1e-12)
    filt.reset([1.0, -2.0])
    np.testing.assert_allclose(filt.update([1.0, -2.0]), [1.0, -2.0])
    assert np.array_equal(LowPassFilter(1.0, 1).update([3.5]), [3.5])   # v = 1: no filter
    with pytest.raises(ValueError):
        LowPassFilter(0.0, 1)
