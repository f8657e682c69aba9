"""Sliding mode control laws: PFTC-SMC (Eq. 48), AFTC-SMC (Eq. 46-47), AFTC-SSMC (Eq. 18-25).

All three are one law with e = q_d - q,
    eps_i = psi_i e_i - psi_{i+1} e_{i+1}            (Eq. 18, eps_n = psi_n e_n - psi_1 e_1)
    xi_i  = gamma_i eps_i - gamma_{i-1} eps_{i-1}    (Eq. 20, xi_1 = gamma_1 eps_1 - gamma_n eps_n)
    s     = de + c e + alpha xi + kappa int(xi) dt   (Eq. 24)
    tau   = M qdd_d + H + M (c de + alpha dxi) + k1 sat(s) + k2 s + k3 xi - M phi_hat  (Eq. 25)
with sgn replaced by sat (Eq. 49). AFTC-SMC is the case alpha = kappa = k3 = 0 (Eq. 46-47) and
PFTC-SMC is AFTC-SMC without tau_ob = -M phi_hat (Eq. 48). The code writes these equations in
this vector form (`sync_error`, `cross_coupling`, `sat`, `BatchSlidingModeLaw.compute`).

Batch axis: `BatchSlidingModeLaw` computes the law for N runs at once. Every per-step input and
output is an (N, n) array (N runs, n joints), the per-run gains are (N, n) arrays, the
compensation switch is (N, 1) and the ring of each run (its excluded and locked joints) is its
own row; N is fixed when the law is built. `SlidingModeLaw` is the N = 1 case: the batched law
built with N = 1 and a thin adapter that reshapes (n,) <-> (1, n), so the nodes, the offline
simulator and a batch of runs share one implementation of Eq. 18-25.

With exact model cancellation and the plant of Eq. 8 (qdd = M^-1(tau - H) + phi),
    ds/dt = -M^-1 (k1 sat(s) + k2 s) - (M^-1 k3 - kappa) xi - (phi - phi_hat),
which is where Theorem 2's condition k3 > kappa comes from (Eq. 30 has the sign of the kappa term
slipped; Eq. 31 is right up to writing M^-1 (k3 - kappa) for M^-1 k3 - kappa).

The computed-torque part M (qdd_d + c de + alpha dxi) + H - M phi_hat of Eq. 25 is one inverse
dynamics call (RNEA, ftc_core.dynamics.BatchDynamics.inverse_dynamics) at the acceleration
qdd_d + c de + alpha dxi - phi_hat; tau_ob = -M phi_hat is reported on its own (M times a vector,
BatchDynamics.mass_times). xi is linear in e, so dxi is Eq. 18 and 20 applied to de, exactly,
without differencing.

The law owns one state, the integral of xi (forward Euler at the sample time: s_k uses
int_k and then int_{k+1} = int_k + dt xi_k), so call compute() exactly once per sample.
Bumpless switching: the laws differ in the memoryless terms M alpha dxi + k3 xi and in s, so
switching between them makes a torque step even with the integral carried over. The node should
keep int(xi) of the SSMC law running (or reset() it to 0 when switching to SSMC) and add a
decaying torque offset tau_old - tau_new, taken at the switching sample, to the new law's
output; the xi_integral attribute is public (read, write, reset) for that.

Reconfiguration (controller.py): `excluded` marks joints taken out of the law (a joint that cannot
follow). The ring of Eq. 18 and 20 then runs over the remaining joints A = (a_1 < ... < a_m),
cyclic in that order, each with its own psi and gamma (`ring_index` gives each joint its next
and previous joint of the ring, per run; `ring_matrices` is the matrix form): eps_a = psi_a e_a -
psi_a' e_a' with a' the next joint of A, xi_a = gamma_a eps_a - gamma_a'' eps_a'' with a'' the
previous one. With the paper's unit weights the diagonal of X stays 2 psi_a gamma_a, so the
shrunk law keeps the per-joint gains Theorem 2's condition k3 > kappa is about; for m = 2 the
ring is eps_a = -eps_a' and xi_a = 2 eps_a, for m = 1 it vanishes (xi = 0: AFTC-SMC). An
excluded joint is its own next and previous joint, so its eps and xi are 0 (its xi integral
stops), so its e and de enter no other
joint's synchronisation terms, and its own row is its SMC law outside the ring (Eq. 46 for that
joint: s_i = de_i + c_i e_i + kappa_i int(xi_i)). `locked` marks the excluded joints that do not
move (stuck): the model's acceleration M (qdd_d + c de + alpha dxi) takes 0 for them in every
row, since a locked joint does not accelerate, and their torque is left to the controller's
policy. A failed joint that still moves keeps its acceleration term (the inertia coupling of
Eq. 1 that the computed-torque part of the law cancels).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, NamedTuple, Protocol

import numpy as np
from numpy.typing import ArrayLike

from ftc_core.dynamics import BatchDynamics, RobotDynamics
from ftc_core.model_protocol import Matrix, RobotModel, Vector

if TYPE_CHECKING:  # pragma: no cover - typing only, ftc_core.gains imports this module
    from ftc_core.gains import ControllerGains

LAWS = ('pftc_smc', 'aftc_smc', 'aftc_ssmc')
_GAINS = ('c', 'alpha', 'kappa', 'k1', 'k2', 'k3', 'lam', 'psi', 'gamma')
_SSMC_ONLY = ('alpha', 'kappa', 'k3')      # taken 0 for the SMC laws (Eq. 46-48)


def compensates(law: str) -> bool:
    """Whether `law` uses the fault estimate: AFTC-SMC and AFTC-SSMC do (Eq. 46-47, 25),
    PFTC-SMC does not (Eq. 48)."""
    return law != 'pftc_smc'


def sat(s: ArrayLike, lam: ArrayLike) -> np.ndarray:
    """Eq. 49: sgn(s) where |s| >= lam, s / lam otherwise (lam > 0; NaN stays NaN), elementwise.
    np.minimum / np.maximum rather than np.clip: a third of the cost on (1, 3) arrays."""
    return np.minimum(np.maximum(np.divide(s, lam), -1.0), 1.0)


def ring_index(excluded: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """(next, previous) joint of each joint's ring for an (..., n) bool array of excluded joints:
    integer arrays of its shape; the ring runs over the joints not excluded, cyclic in index
    order, and an excluded joint is its own next and previous joint (module docstring)."""
    excluded = np.asarray(excluded, dtype=bool)
    n = excluded.shape[-1]
    flat = excluded.reshape(-1, n)
    nxt, prev = np.tile(np.arange(n), (flat.shape[0], 1)), np.tile(np.arange(n), (flat.shape[0], 1))
    for row, out in enumerate(flat):
        keep = np.flatnonzero(~out)
        nxt[row, keep], prev[row, keep] = np.roll(keep, -1), np.roll(keep, 1)
    return nxt.reshape(excluded.shape), prev.reshape(excluded.shape)


def flat_index(neighbour: np.ndarray, planes: int = 1) -> np.ndarray:
    """Flat indices into a (planes, N, n) array (or (N, n) for planes = 1) of each element's
    neighbour in its own run and plane, from `neighbour` (N, n) (ring_index): what
    `sync_error` and `cross_coupling` take (one `take`, far cheaper than take_along_axis)."""
    count, n = neighbour.shape
    rows = n * np.arange(planes * count).reshape(planes, count, 1)
    index = rows + neighbour[None]
    return index[0] if planes == 1 else index


def sync_error(psi: np.ndarray, e: np.ndarray, nxt: np.ndarray) -> np.ndarray:
    """Eq. 18 around the ring: eps_i = psi_i e_i - psi_i' e_i' with i' = next joint of i (the
    flat indices `nxt` into e, flat_index)."""
    psi_e = psi * e
    return psi_e - psi_e.take(nxt)


def cross_coupling(gamma: np.ndarray, eps: np.ndarray, prev: np.ndarray) -> np.ndarray:
    """Eq. 20 around the ring: xi_i = gamma_i eps_i - gamma_i'' eps_i'' with i'' = previous
    joint of i (the flat indices `prev` into eps, flat_index)."""
    gamma_eps = gamma * eps
    return gamma_eps - gamma_eps.take(prev)


def ring_matrices(psi: ArrayLike, gamma: ArrayLike,
                  excluded: ArrayLike) -> tuple[Matrix, Matrix]:
    """(S, X) with eps = S e (Eq. 18) and xi = X e (Eq. 20) over the joints not `excluded`
    ((n,) bool): `sync_error` and `cross_coupling` applied to the unit vectors, so zero in the
    excluded joints' rows and columns (the matrix form, for analysis)."""
    psi = np.asarray(psi, dtype=float)
    n = psi.size
    nxt, prev = (flat_index(i) for i in ring_index(np.broadcast_to(excluded, (n, n))))
    eps = sync_error(psi, np.eye(n), nxt)            # row j: S applied to unit vector j
    return eps.T, cross_coupling(np.asarray(gamma, dtype=float), eps, prev).T


def sync_matrices(psi: ArrayLike, gamma: ArrayLike) -> tuple[Matrix, Matrix]:
    """(S, X) with eps = S e (Eq. 18) and xi = X e (Eq. 20), cyclic in the joint index."""
    return ring_matrices(psi, gamma, np.zeros(np.size(psi), dtype=bool))


class LawState(NamedTuple):
    """What one compute() used and produced: (n,) arrays and a bool from SlidingModeLaw,
    (N, n) arrays and an (N,) bool array from BatchSlidingModeLaw."""

    e: np.ndarray
    de: np.ndarray
    sync_error: np.ndarray       # epsilon of Eq. 18
    xi: np.ndarray               # the cross-coupling error of Eq. 20
    xi_integral: np.ndarray
    s: np.ndarray
    tau_ob: np.ndarray
    estimate_used: bool | np.ndarray


class BatchModel(Protocol):
    """The terms of Eq. 1 the law asks for, on (N, n) arrays (ftc_core.dynamics.BatchDynamics)."""

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """M(q) ddq + H(q, dq) [N m]."""
        ...

    def mass_times(self, q: np.ndarray, a: np.ndarray) -> np.ndarray:
        """M(q) a [N m]."""
        ...


def gain_rows(gains: Sequence[ControllerGains], n: int) -> dict[str, np.ndarray]:
    """The per-run gains of `gains` (one ControllerGains per run) as (N, n) arrays by name, with
    alpha, kappa and k3 taken 0 for the SMC laws; raises ValueError for an unknown law."""
    for g in gains:
        if g.law not in LAWS:
            raise ValueError(f'unknown law {g.law!r}; expected one of {LAWS}')
    rows = {k: np.empty((len(gains), n)) for k in _GAINS}
    for r, g in enumerate(gains):
        for k, out in rows.items():
            out[r] = 0.0 if k in _SSMC_ONLY and g.law != 'aftc_ssmc' else getattr(g, k)
    return rows


class BatchSlidingModeLaw:
    """The law of the module docstring for N runs, each with its own gains and ring.

    gains: one object per run with law, c, alpha, kappa, k1, k2, k3, lam, psi, gamma (e.g.
    ftc_core.gains.ControllerGains); for the SMC laws alpha, kappa and k3 are taken 0.
    dt: sample time [s]; n: joints; excluded, locked: (N, n) bool, the joints out of each run's
    ring and those of them that do not move (default none, `set_ring`).
    The gain arrays (N, n) and `compensation` ((N, 1), 1.0 where the law uses the estimate) are
    public; `xi_integral` (N, n) is the law's state.
    """

    def __init__(self, gains: Sequence[ControllerGains], dt: float, n: int,
                 excluded: ArrayLike | None = None, locked: ArrayLike | None = None) -> None:
        self.N, self.n, self.dt = len(gains), n, float(dt)
        if self.N < 1:
            raise ValueError('a batch law needs gains for at least one run')
        self.laws = [''] * self.N
        self.compensation = np.zeros((self.N, 1))
        shape = (self.N, n)
        self.c, self.alpha, self.kappa = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        self.k1, self.k2, self.k3 = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        self.lam, self.psi, self.gamma = np.zeros(shape), np.zeros(shape), np.zeros(shape)
        self.set_gains(np.arange(self.N), gains)
        self.excluded = np.zeros((self.N, n), dtype=bool)
        self.locked = np.zeros((self.N, n), dtype=bool)
        self.moving = np.ones((self.N, n))     # 0.0 for a locked joint: it does not accelerate
        self.set_ring(np.arange(self.N),
                      self.excluded if excluded is None else excluded,
                      self.locked if locked is None else locked)
        self.reset()

    def set_gains(self, runs: ArrayLike, gains: Sequence[ControllerGains]) -> None:
        """Give the runs `runs` (indices) the gains `gains` (one per run; integral kept)."""
        runs = np.asarray(runs, dtype=int).reshape(-1)
        rows = gain_rows(gains, self.n)
        for name, value in rows.items():
            getattr(self, name)[runs] = value
        for r, g in zip(runs.tolist(), gains):
            self.laws[r] = g.law
            self.compensation[r] = 1.0 if compensates(g.law) else 0.0
        self.use_estimate = self.compensation[:, 0] > 0.0
        # the gains of the planes (e, de) of compute, contiguous (broadcasting costs a ufunc)
        self._stacked = tuple(np.concatenate((g, g)).reshape(2, self.N, self.n)
                              for g in (self.psi, self.gamma, self.c, self.alpha))
        self._any_compensation = bool(np.count_nonzero(self.compensation))
        self._all_compensation = bool(np.count_nonzero(self.compensation) == self.N)

    def set_ring(self, runs: ArrayLike, excluded: ArrayLike, locked: ArrayLike) -> None:
        """Exclude the joints `excluded` of runs `runs` ((len(runs), n) bool each) from their
        ring, `locked` those of them that do not move (integral kept: reset() it if wanted)."""
        runs = np.asarray(runs, dtype=int).reshape(-1)
        shape = (runs.size, self.n)
        excluded = np.broadcast_to(np.asarray(excluded, dtype=bool), shape)
        locked = np.broadcast_to(np.asarray(locked, dtype=bool), shape)
        if np.count_nonzero(locked & ~excluded):
            raise ValueError(f'a locked joint must be excluded: locked {locked.tolist()}, '
                             f'excluded {excluded.tolist()}')
        self.excluded[runs], self.locked[runs] = excluded, locked
        self.moving[runs] = np.where(locked, 0.0, 1.0)
        self.any_locked = bool(np.count_nonzero(self.locked))
        nxt, prev = ring_index(self.excluded)
        # e and de are stacked as (2, N, n): Eq. 18 and 20 run once for xi and dxi
        self._next, self._prev = flat_index(nxt, 2), flat_index(prev, 2)

    def reset(self, xi_integral: ArrayLike | None = None, runs: ArrayLike | None = None) -> None:
        """Set the integral of xi of `runs` (default all) to `xi_integral` (default 0)."""
        value = 0.0 if xi_integral is None else np.asarray(xi_integral, dtype=float)
        if runs is None:
            self.xi_integral = np.empty((self.N, self.n))
            self.xi_integral[...] = value
        else:
            self.xi_integral = self.xi_integral.copy()
            self.xi_integral[np.asarray(runs, dtype=int)] = value

    def compute(self, q: np.ndarray, dq: np.ndarray, qd: np.ndarray, dqd: np.ndarray,
                qdd: np.ndarray, phi_hat: np.ndarray,
                dynamics: BatchModel) -> tuple[np.ndarray, LawState]:
        """Torque tau_k [N m] (N, n) and its LawState from the measured and desired state at t_k
        ((N, n) each) through `dynamics`; advances the xi integral (call once per sample)."""
        err = np.empty((2, self.N, self.n))
        e, de = np.subtract(qd, q, out=err[0]), np.subtract(dqd, dq, out=err[1])
        psi, gamma, c, alpha = self._stacked
        eps = sync_error(psi, err, self._next)                        # Eq. 18 for e and de
        xis = cross_coupling(gamma, eps, self._prev)                  # Eq. 20, xi linear in e
        xi = xis[0]
        # c e + alpha xi (Eq. 24) and its derivative c de + alpha dxi (Eq. 25), at once
        c_err = c * err + alpha * xis
        c_e, c_de = c_err[0], c_err[1]
        integral = self.xi_integral
        s = de + c_e + self.kappa * integral                                        # Eq. 24
        acc = qdd + c_de
        if self.any_locked:
            acc *= self.moving
        phi = None
        if self._any_compensation:
            phi = phi_hat if self._all_compensation else self.compensation * phi_hat
            acc -= phi
        # Eq. 25: M (qdd_d + c de + alpha dxi) + H - M phi_hat as one RNEA
        tau = dynamics.inverse_dynamics(q, dq, acc)
        tau += self.k1 * sat(s, self.lam)
        tau += self.k2 * s
        tau += self.k3 * xi
        tau_ob = (np.zeros((self.N, self.n)) if phi is None
                  else np.negative(dynamics.mass_times(q, phi)))
        self.xi_integral = integral + self.dt * xi
        return tau, LawState(e, de, eps[0], xi, integral, s, tau_ob, self.use_estimate)


def batch_model(model: RobotModel) -> BatchDynamics | RowModel:
    """`model` seen as a batch of one run: a RobotDynamics as its BatchDynamics (the very
    operations of a batch, so that a run alone and the same run in a batch are equal bit for
    bit), any other RobotModel (a test's known plant) through RowModel."""
    if isinstance(model, RobotDynamics):
        return BatchDynamics(model)
    return RowModel(model)


class RowModel:
    """A RobotModel ((n,) arrays) that is not a RobotDynamics (a test's known plant, the
    linearised model of gains.py) seen as a batch of one run (`batch_model`): M a + H is the
    model's inverse_dynamics where it has one, else M(q) a + H(q, dq) from the protocol's
    terms."""

    def __init__(self, model: RobotModel) -> None:
        self.model = model
        self._inverse = getattr(model, 'inverse_dynamics', None)

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        if self._inverse is not None:
            return self._inverse(q[0], dq[0], ddq[0]).reshape(1, -1)
        return (self.model.mass_matrix(q[0]).dot(ddq[0]) + self.model.bias(q[0], dq[0])).reshape(1, -1)

    def mass_times(self, q: np.ndarray, a: np.ndarray) -> np.ndarray:
        return self.model.mass_matrix(q[0]).dot(a[0]).reshape(1, -1)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q) of Eq. 1 (a model with gravity(q), RobotDynamics)."""
        gravity = getattr(self.model, 'gravity')
        return gravity(q[0]).reshape(1, -1)


class SlidingModeLaw:
    """One of LAWS for one run: BatchSlidingModeLaw at N = 1 on (n,) arrays.

    gains: as for BatchSlidingModeLaw; excluded: (n,) bool, joints out of the ring; locked:
    (n,) bool, those of them that do not move (module docstring; default none).
    """

    def __init__(self, gains: ControllerGains, dt: float, n: int,
                 excluded: ArrayLike | None = None, locked: ArrayLike | None = None) -> None:
        row = lambda x: None if x is None else np.asarray(x, dtype=bool).reshape(1, n)  # noqa: E731
        self.batch = BatchSlidingModeLaw([gains], dt, n, row(excluded), row(locked))
        self.law, self.dt, self.n = gains.law, float(dt), n
        self.use_estimate = compensates(gains.law)
        self._rows: BatchModel | None = None
        self._model: RobotModel | None = None

    @property
    def xi_integral(self) -> np.ndarray:
        """The integral of xi (n,)."""
        return self.batch.xi_integral[0]

    @xi_integral.setter
    def xi_integral(self, value: ArrayLike) -> None:
        self.batch.reset(value)

    def reset(self, xi_integral: ArrayLike | None = None) -> None:
        """Set the integral of xi (default 0)."""
        self.batch.reset(xi_integral)

    def compute(self, q: Vector, dq: Vector, qd: Vector, dqd: Vector, qdd: Vector,
                phi_hat: Vector, model: RobotModel) -> tuple[Vector, LawState]:
        """Torque tau_k [N m] and its LawState from the measured and desired state at t_k."""
        if self._rows is None or self._model is not model:
            self._rows, self._model = batch_model(model), model
        n = self.n
        tau, st = self.batch.compute(q.reshape(1, n), dq.reshape(1, n), qd.reshape(1, n),
                                     dqd.reshape(1, n), qdd.reshape(1, n),
                                     phi_hat.reshape(1, n), self._rows)
        return tau[0], LawState(st.e[0], st.de[0], st.sync_error[0], st.xi[0], st.xi_integral[0],
                                st.s[0], st.tau_ob[0], self.use_estimate)
