"""Extended state observer (Eq. 10) and the fault-estimate low-pass filter (Eq. 54).

Per joint the ESO of Eq. 10 estimates x1 = q, x2 = dq and the lumped disturbance
phi = -M^-1 zeta of Eq. 9 (zeta = rho tau + psi - f, Eq. 8), with f_hat = M^-1(tau - H(x1, x2_hat))
from the nominal model (the paper takes f_hat = f). Its error e = x - x_hat obeys
de/dt = A_o e + B dphi/dt with A_o = [[-l1, 1, 0], [-l2, 0, 1], [-l3, 0, 0]],
l = (a1/eps, a2/eps^2, a3/eps^3); the poles are the roots of s^3 + a1 s^2 + a2 s + a3 divided by
eps.

Discretisation (sample time dt, here 2 ms). The continuous poles are
    alpha = (8, 28, 7):   eps = 0.1   -> -2.70, -38.6 +- 33.1j   rad/s (|lambda| dt = 0.10)
                          eps = 0.01  -> -27.0, -386  +- 331j    rad/s (|lambda| dt = 1.02)
                          eps = 0.001 -> -270,  -3865 +- 3313j   rad/s (|lambda| dt = 10.2)
    alpha = (2, 3, 0.3):  eps = 0.01  -> -10.7, -94.6 +- 138j    rad/s (|lambda| dt = 0.33)
against a Nyquist rate of pi/dt = 1571 rad/s. Forward Euler is stable only for
dt < 2 Re(-lambda)/|lambda|^2 = 0.30 ms at eps = 0.001, so it is out. An exact discretisation of
Eq. 10 itself (matrix exponential, x1 interpolated linearly between samples) is stable for any
eps but not accurate once the observer is faster than the sampling: it reacts to the
inter-sample shape it assumes for x1, and at eps = 0.001 it is off by more than 100 % of a
constant disturbance on a plant driven by a zero-order-held torque (and by 2.7 rad/s^2 on a
10 rad/s^2 sinusoid).

This module therefore uses the pole-matched discrete ESO (Miklosovic, Radke, Gao, "Discrete
implementation and generalization of the extended state observer", ACC 2006): the observer's
model of Eq. 9, a chain of integrators q'' = f + phi, is discretised exactly for f held over the
sample (this is exactly how the plant is driven, docs/architecture.md step 4) and phi constant
over the sample,

    prediction:  x1_p = x1_hat + dt x2_hat + dt^2/2 (f_hat + phi_hat)
                 x2_p = x2_hat + dt (f_hat + phi_hat),      phi_p = phi_hat
    correction:  [x1_hat, x2_hat, phi_hat] = [x1_p, x2_p, phi_p] + K (x1_k - x1_p)

(a current estimator: the estimate of step k uses the measurement of step k). K is placed so that
the error dynamics (I - K C) F have the eigenvalues exp(lambda_i dt) of the continuous ESO, so
the convergence rate and the eps trade-off of Fig. 2 are preserved, the observer is stable for
every eps > 0 (eigenvalue moduli exp(Re lambda_i dt) < 1), and a constant phi is estimated with
zero steady-state error at any eps on a zero-order-held plant (3e-9 rad/s^2 at eps = 0.001).
The price is that phi_hat_k estimates the mean of phi over the last sample, so it lags the
continuous ESO by a fraction of a sample: on a 10 sin(pi t) disturbance the two differ by less
than |dphi/dt| dt/2 (0.023 rad/s^2 at eps = 0.01, 0.025 at eps = 0.001, tested), small next to
the 40 ms lag of the Eq. 54 filter. No sub-steps are needed. f_hat over [t_{k-1}, t_k) is evaluated at (q_meas_{k-1}, x2_hat_{k-1}, tau_{k-1}).
"""

import numpy as np
from typing import Any

from numpy.typing import ArrayLike, NDArray

from ftc_core.model_protocol import Matrix, RobotModel, Vector


def eso_poles(alpha: ArrayLike, eps: float) -> NDArray[np.inexact[Any]]:
    """Continuous ESO poles [rad/s]: roots of s^3 + a1 s^2 + a2 s + a3, divided by eps."""
    return np.roots(np.r_[1.0, np.asarray(alpha, dtype=float)]) / float(eps)


def eso_gain(alpha: ArrayLike, eps: float, dt: float) -> Vector:
    """Current-estimator gain K (3,) with eig((I - K C) F) = exp(eso_poles(alpha, eps) dt)."""
    f = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    cf = f[0]
    obs = np.vstack([cf, cf @ f, cf @ f @ f])
    p = np.real(np.poly(np.exp(eso_poles(alpha, eps) * dt)))
    p_of_f = f @ f @ f + p[1] * f @ f + p[2] * f + p[3] * np.eye(3)
    return p_of_f @ np.linalg.solve(obs, np.array([0.0, 0.0, 1.0]))


class ExtendedStateObserver:
    """Discrete ESO of Eq. 10 for n joints (see the module docstring for the discretisation).

    alpha: (a1, a2, a3) shared by the joints; eps: scalar or (n,); dt: sample time [s].
    The state is public so that it can be saved and restored: `state` (3, n) with rows
    (x1_hat, x2_hat, phi_hat) and `q_prev` (n,), the measurement of the previous step.
    `state` and its rows are copies: set `state` to change them.
    """

    def __init__(self, alpha: ArrayLike, eps: ArrayLike, dt: float, n: int) -> None:
        eps = np.broadcast_to(np.asarray(eps, dtype=float), (n,))
        self.n, self.dt = n, float(dt)
        self.gain = np.array([eso_gain(alpha, e, dt) for e in eps]).T          # (3, n)
        self._gain = self.gain.T.tolist()                                       # per joint K
        self._half_dt2 = 0.5 * self.dt * self.dt
        self.reset(np.zeros(n))

    # Per joint the update is a scalar recurrence (F and K act joint by joint): for n = 3 a loop
    # on Python floats is cheaper than the ten numpy calls of the (3, n) products, so the state
    # is kept as three lists.
    @property
    def state(self) -> Matrix:
        return np.array([self._x1, self._x2, self._phi])

    @state.setter
    def state(self, value: ArrayLike) -> None:
        self._x1, self._x2, self._phi = np.asarray(value, dtype=float).reshape(3, self.n).tolist()

    x1_hat = property(lambda self: np.array(self._x1))
    x2_hat = property(lambda self: np.array(self._x2))
    phi_hat = property(lambda self: np.array(self._phi))

    def reset(self, q0: ArrayLike, dq0: Vector | None = None) -> None:
        """Start at x1_hat = q0, x2_hat = dq0 (default 0), phi_hat = 0."""
        zero = np.zeros(self.n)
        self.state = (np.broadcast_to(q0, (self.n,)), zero if dq0 is None else dq0, zero)
        self.q_prev = np.array(self._x1)

    def update(self, q_meas: ArrayLike, tau: Vector, model: RobotModel) -> Vector:
        """Advance from step k-1 to k with q_meas = q_k and tau = tau_{k-1}; return phi_hat_k."""
        f_hat = model.forward_dynamics(self.q_prev, np.array(self._x2), tau).tolist()
        dt, half_dt2 = self.dt, self._half_dt2
        x1, x2, phi = [], [], []
        # (g1, g2, g3): the joint's current-estimator gain K (eso_gain)
        for y, f, z1, z2, z3, (g1, g2, g3) in zip(np.asarray(q_meas, dtype=float).tolist(),
                                                  f_hat, self._x1, self._x2, self._phi,
                                                  self._gain):
            acc = f + z3
            p1 = z1 + dt * z2 + half_dt2 * acc    # prediction F z + G acc
            r = y - p1                            # innovation x1_k - x1_p
            x1.append(p1 + g1 * r)
            x2.append(z2 + dt * acc + g2 * r)
            phi.append(z3 + g3 * r)
        self._x1, self._x2, self._phi = x1, x2, phi
        self.q_prev = np.array(q_meas, dtype=float)
        return np.array(phi)


def torque_equivalent(model: RobotModel, q: Vector, phi_hat: Vector) -> Vector:
    """tau_ob = -M(q) phi_hat [N m] of Eq. 25, the estimate of zeta = rho tau + psi - f (Eq. 8)."""
    return -model.mass_matrix(q).dot(phi_hat)


class LowPassFilter:
    """First-order filter of Eq. 54: y_k = (1 - v) y_{k-1} + v x_k, v in (0, 1] (v = 1: none).

    The initial value y_{-1} is 0 (no fault estimate before the first sample, matching the ESO's
    phi_hat = 0 at reset) unless reset(y0) sets it. Time constant about -dt / ln(1 - v)
    (v = 0.05 at 2 ms: 39 ms).
    """

    def __init__(self, v: float, n: int) -> None:
        if not 0.0 < v <= 1.0:
            raise ValueError(f'filter coefficient v must be in (0, 1], got {v}')
        self.v, self.n = float(v), n
        self.reset()

    # y is kept as a list: for n = 3 one comprehension on Python floats beats three numpy calls
    @property
    def y(self) -> Vector:
        """The filter state y_{k-1} (n,), a copy."""
        return np.array(self._y)

    @y.setter
    def y(self, value: ArrayLike) -> None:
        self._y = np.array(np.broadcast_to(np.asarray(value, dtype=float), (self.n,))).tolist()

    def reset(self, y0: ArrayLike = 0.0) -> None:
        self.y = y0

    def update(self, x: ArrayLike) -> Vector:
        a, v = 1.0 - self.v, self.v
        self._y = [a * y + v * u for y, u in zip(self._y, np.asarray(x, dtype=float).tolist())]
        return np.array(self._y)
