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

The batch axis. `BatchEso` and `BatchLowPassFilter` compute N runs of n joints at once: every
state, input and output is a float array (N, n) (run i in row i), and the per-run parameters
broadcast to it (eps (N, n), alpha (N, 3) or (3,), v (N, 1)); N is fixed when they are built.
They are the one implementation of Eq. 10 and 54. `ExtendedStateObserver` and `LowPassFilter`,
which the nodes, the single-case simulator and the gain check use on (n,) vectors, are their
N = 1 case: each holds a batch of one and only reshapes (n,) <-> (1, n).
"""

import numpy as np
from typing import Any

from numpy.typing import ArrayLike, NDArray

from ftc_core.dynamics import BatchDynamics
from ftc_core.model_protocol import Matrix, RobotModel, Vector


def per_run(value: ArrayLike, shape: tuple[int, ...], name: str) -> NDArray[np.float64]:
    """`value` as a float array broadcast to `shape` (a copy): one per run, per joint or one
    for all; ValueError naming `name` if it does not broadcast."""
    a = np.asarray(value, dtype=float)
    try:
        return np.broadcast_to(a, shape).copy()
    except ValueError:
        raise ValueError(f'{name} must broadcast to {shape} (runs, joints), got shape '
                         f'{a.shape}') from None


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


class BatchEso:
    """Discrete ESO of Eq. 10 for N runs of n joints (module docstring: the discretisation).

    alpha: (a1, a2, a3), or one row per run (N, 3); eps: broadcastable to (N, n); dt: sample
    time [s]. The state is public and updated in place: `state` (3, N, n) with the views x1
    (x1_hat), x2 (x2_hat) and phi (phi_hat), and q_prev (N, n), the measurement of the previous
    step; `gain` (3, N, n) holds each joint's current-estimator gain K (eso_gain).
    Inputs of shape (n,) broadcast to every run.
    """

    def __init__(self, alpha: ArrayLike, eps: ArrayLike, dt: float, n: int, batch: int) -> None:
        if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
            raise ValueError(f'batch must be an integer >= 1 (the number of runs), got {batch!r}')
        self.n, self.batch, self.dt = n, batch, float(dt)
        alpha = per_run(alpha, (batch, 3), 'alpha')
        eps = per_run(eps, (batch, n), 'eps')
        gains: dict[tuple[float, ...], Vector] = {}     # one eso_gain per distinct (alpha, eps)
        self.gain = np.empty((3, batch, n))
        for i in range(batch):
            for j in range(n):
                key = (*alpha[i].tolist(), float(eps[i, j]))
                if key not in gains:
                    gains[key] = eso_gain(alpha[i], eps[i, j], dt)
                self.gain[:, i, j] = gains[key]
        # The prediction F z + G acc of the module docstring as two columns over the state rows
        # (x1, x2, phi): z + (dt, 0, 0) x2 + (dt^2/2, dt, 0) acc, the operations in the order of
        # the equations; with K r it is three products on the whole (3, N, n) state per step.
        # Every operand has that full shape: on small arrays numpy's broadcasting costs more
        # than copying the (N, n) factor into the three rows of a buffer first.
        full = (3, batch, n)
        self._f_x2 = np.broadcast_to([[[self.dt]], [[0.0]], [[0.0]]], full).copy()
        self._g_acc = np.broadcast_to([[[0.5 * self.dt * self.dt]], [[self.dt]], [[0.0]]],
                                      full).copy()
        self.state = np.zeros(full)
        self.x1, self.x2, self.phi = self.state
        self.q_prev = np.zeros((batch, n))
        self._acc, self._r = np.empty((batch, n)), np.empty((batch, n))
        self._rows, self._tmp = np.empty(full), np.empty(full)

    def reset(self, q0: ArrayLike, dq0: ArrayLike | None = None) -> None:
        """Start every run at x1_hat = q0, x2_hat = dq0 (default 0), phi_hat = 0 (N, n)."""
        self.x1[...] = q0
        self.x2[...] = 0.0 if dq0 is None else dq0
        self.phi[...] = 0.0
        self.q_prev[...] = self.x1

    def rehome(self, runs: NDArray[np.bool_], q: ArrayLike, dq: ArrayLike) -> None:
        """Re-home the runs where `runs` (N,) is True at x1_hat = q, x2_hat = dq (N, n), keeping
        their phi_hat (after a period the observer did not see, fault_observer.py)."""
        self.x1[runs] = np.asarray(q, dtype=float)[runs]
        self.x2[runs] = np.asarray(dq, dtype=float)[runs]
        self.q_prev[runs] = self.x1[runs]

    def update(self, q_meas: NDArray[np.floating[Any]], tau: NDArray[np.floating[Any]],
               dynamics: BatchDynamics) -> Matrix:
        """Advance every run from step k-1 to k with q_meas = q_k and tau = tau_{k-1} (N, n) on
        the nominal model `dynamics`; return phi_hat_k (N, n), the state's row itself."""
        return self.advance(q_meas, dynamics.forward_dynamics(self.q_prev, self.x2, tau))

    def advance(self, q_meas: NDArray[np.floating[Any]],
                f_hat: NDArray[np.floating[Any]]) -> Matrix:
        """The step of Eq. 10 given f_hat = M^-1 (tau_{k-1} - H(q_{k-1}, x2_hat_{k-1})) (N, n):

            prediction  x1_p = x1_hat + dt x2_hat + dt^2/2 (f_hat + phi_hat)
                        x2_p = x2_hat + dt (f_hat + phi_hat),   phi_p = phi_hat
            correction  (x1_hat, x2_hat, phi_hat) = (x1_p, x2_p, phi_p) + K (q_k - x1_p)

        Returns phi_hat_k, the state's row itself (N, n)."""
        z, tmp, rows, acc = self.state, self._tmp, self._rows, self._acc
        np.add(f_hat, self.phi, out=acc)                 # f_hat + phi_hat
        rows[...] = self.x2
        np.multiply(self._f_x2, rows, out=tmp)
        z += tmp
        rows[...] = acc
        np.multiply(self._g_acc, rows, out=tmp)
        z += tmp                                         # the prediction (x1_p, x2_p, phi_p)
        np.subtract(q_meas, self.x1, out=self._r)        # the innovation q_k - x1_p
        rows[...] = self._r
        np.multiply(self.gain, rows, out=tmp)
        z += tmp
        self.q_prev[...] = q_meas
        return self.phi


class ExtendedStateObserver:
    """Discrete ESO of Eq. 10 for n joints: the N = 1 case of BatchEso on (n,) vectors.

    alpha: (a1, a2, a3) shared by the joints; eps: scalar or (n,); dt: sample time [s].
    The state is public so that it can be saved and restored: `state` (3, n) with rows
    (x1_hat, x2_hat, phi_hat) and `q_prev` (n,), the measurement of the previous step.
    `state`, its rows and `q_prev` are copies: set them to change them.
    """

    def __init__(self, alpha: ArrayLike, eps: ArrayLike, dt: float, n: int) -> None:
        self._attach(BatchEso(alpha, np.broadcast_to(np.asarray(eps, dtype=float), (n,)), dt,
                              n, 1))
        self.reset(np.zeros(n))

    @classmethod
    def of(cls, batch: BatchEso) -> 'ExtendedStateObserver':
        """The (n,) view of `batch`, a BatchEso of one run, sharing its state."""
        if batch.batch != 1:
            raise ValueError(f'ExtendedStateObserver.of needs a batch of one run, got {batch.batch}')
        eso = cls.__new__(cls)
        eso._attach(batch)
        return eso

    def _attach(self, batch: BatchEso) -> None:
        self.batch, self.n, self.dt = batch, batch.n, batch.dt
        self.gain = batch.gain[:, 0]                                           # (3, n)

    @property
    def state(self) -> Matrix:
        return self.batch.state[:, 0].copy()

    @state.setter
    def state(self, value: ArrayLike) -> None:
        self.batch.state[:, 0] = np.asarray(value, dtype=float).reshape(3, self.n)

    x1_hat = property(lambda self: self.batch.x1[0].copy())
    x2_hat = property(lambda self: self.batch.x2[0].copy())
    phi_hat = property(lambda self: self.batch.phi[0].copy())

    @property
    def q_prev(self) -> Vector:
        return self.batch.q_prev[0].copy()

    @q_prev.setter
    def q_prev(self, value: ArrayLike) -> None:
        self.batch.q_prev[0] = value

    def reset(self, q0: ArrayLike, dq0: Vector | None = None) -> None:
        """Start at x1_hat = q0, x2_hat = dq0 (default 0), phi_hat = 0."""
        self.batch.reset(q0, dq0)

    def update(self, q_meas: ArrayLike, tau: Vector, model: RobotModel) -> Vector:
        """Advance from step k-1 to k with q_meas = q_k and tau = tau_{k-1}; return phi_hat_k."""
        b = self.batch
        f_hat = model.forward_dynamics(b.q_prev[0], b.x2[0], tau)
        return b.advance(np.asarray(q_meas, dtype=float), f_hat)[0].copy()


def torque_equivalent(model: RobotModel | BatchDynamics, q: Vector, phi_hat: Vector) -> Vector:
    """tau_ob = -M(q) phi_hat [N m] of Eq. 25, the estimate of zeta = rho tau + psi - f (Eq. 8).

    model: a BatchDynamics, with q and phi_hat (N, n) (M a through RNEA, mass_times), or a
    RobotModel, with q and phi_hat (n,)."""
    if isinstance(model, BatchDynamics):
        m_phi = model.mass_times(q, phi_hat)
    else:
        m_phi = model.mass_matrix(q).dot(phi_hat)
    return -m_phi


class BatchLowPassFilter:
    """First-order filter of Eq. 54 for N runs of n joints: y_k = (1 - v) y_{k-1} + v x_k.

    v: in (0, 1] (v = 1: none), a scalar or one per run (N,) or (N, 1). The state y (N, n),
    updated in place, is y_{-1} = 0 at reset (no fault estimate before the first sample,
    matching the ESO's phi_hat = 0) unless reset(y0) sets it. Time constant about
    -dt / ln(1 - v) (v = 0.05 at 2 ms: 39 ms).
    """

    def __init__(self, v: ArrayLike, n: int, batch: int) -> None:
        v = np.asarray(v, dtype=float)
        if v.size not in (1, batch) or not np.all((v > 0.0) & (v <= 1.0)):
            raise ValueError(f'filter coefficient v must be in (0, 1], one or one per run '
                             f'({batch}), got {v}')
        self.n, self.batch = n, batch
        self.v = np.broadcast_to(v.reshape(-1, 1), (batch, 1)).copy()
        # (N, n) copies of the coefficients: no broadcasting in the per-step products
        self._v, self._a = (np.broadcast_to(c, (batch, n)).copy() for c in (self.v, 1.0 - self.v))
        self.y = np.zeros((batch, n))
        self._tmp = np.empty((batch, n))

    def reset(self, y0: ArrayLike = 0.0) -> None:
        self.y[...] = y0

    def update(self, x: NDArray[np.floating[Any]]) -> Matrix:
        """Feed x_k (N, n); return y_k, the state array itself (N, n)."""
        np.multiply(self._a, self.y, out=self.y)
        np.multiply(self._v, x, out=self._tmp)
        self.y += self._tmp
        return self.y


class LowPassFilter:
    """First-order filter of Eq. 54 for n joints, v in (0, 1]: the N = 1 case of
    BatchLowPassFilter on (n,) vectors (its docstring: the initial value, the time constant)."""

    def __init__(self, v: float, n: int) -> None:
        if not 0.0 < v <= 1.0:
            raise ValueError(f'filter coefficient v must be in (0, 1], got {v}')
        self.v, self.n = float(v), n
        self.batch = BatchLowPassFilter(v, n, 1)

    @property
    def y(self) -> Vector:
        """The filter state y_{k-1} (n,), a copy."""
        return self.batch.y[0].copy()

    @y.setter
    def y(self, value: ArrayLike) -> None:
        self.batch.y[0] = np.broadcast_to(np.asarray(value, dtype=float), (self.n,))

    def reset(self, y0: ArrayLike = 0.0) -> None:
        self.y = y0

    def update(self, x: ArrayLike) -> Vector:
        return self.batch.update(np.asarray(x, dtype=float))[0].copy()
