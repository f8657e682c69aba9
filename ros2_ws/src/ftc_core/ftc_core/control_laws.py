"""Sliding mode control laws: PFTC-SMC (Eq. 48), AFTC-SMC (Eq. 46-47), AFTC-SSMC (Eq. 18-25).

All three are one law with e = q_d - q,
    eps_i = psi_i e_i - psi_{i+1} e_{i+1}            (Eq. 18, eps_n = psi_n e_n - psi_1 e_1)
    xi_i  = gamma_i eps_i - gamma_{i-1} eps_{i-1}    (Eq. 20, xi_1 = gamma_1 eps_1 - gamma_n eps_n)
    s     = de + c e + alpha xi + kappa int(xi) dt   (Eq. 24)
    tau   = M qdd_d + H + M (c de + alpha dxi) + k1 sat(s) + k2 s + k3 xi - M phi_hat  (Eq. 25)
with sgn replaced by sat (Eq. 49). AFTC-SMC is the case alpha = kappa = k3 = 0 (Eq. 46-47) and
PFTC-SMC is AFTC-SMC without tau_ob = -M phi_hat (Eq. 48). xi is linear in e (xi = X e), so
dxi = X de exactly, without differencing.

With exact model cancellation and the plant of Eq. 8 (qdd = M^-1(tau - H) + phi),
    ds/dt = -M^-1 (k1 sat(s) + k2 s) - (M^-1 k3 - kappa) xi - (phi - phi_hat),
which is where Theorem 2's condition k3 > kappa comes from (Eq. 30 has the sign of the kappa term
slipped; Eq. 31 is right up to writing M^-1 (k3 - kappa) for M^-1 k3 - kappa).

The law owns one state, the integral of xi (forward Euler at the sample time: s_k uses
int_k and then int_{k+1} = int_k + dt xi_k), so call compute() exactly once per sample.
Bumpless switching: the laws differ in the memoryless terms M alpha dxi + k3 xi and in s, so
switching between them makes a torque step even with the integral carried over. The node should
keep int(xi) of the SSMC law running (or reset() it to 0 when switching to SSMC) and add a
decaying torque offset tau_old - tau_new, taken at the switching sample, to the new law's
output; the xi_integral attribute is public (read, write, reset) for that.

Reconfiguration (controller.py): `excluded` marks joints taken out of the law (a joint that cannot
follow). The ring of Eq. 18 and 20 then runs over the remaining joints A = (a_1 < ... < a_m),
cyclic in that order, each with its own psi and gamma (`ring_matrices`): eps_a = psi_a e_a -
psi_a' e_a' with a' the next joint of A, xi_a = gamma_a eps_a - gamma_a'' eps_a'' with a'' the
previous one. With the paper's unit weights the diagonal of X stays 2 psi_a gamma_a, so the
shrunk law keeps the per-joint gains Theorem 2's condition k3 > kappa is about; for m = 2 the
ring is eps_a = -eps_a' and xi_a = 2 eps_a, for m = 1 it vanishes (xi = 0: AFTC-SMC). An
excluded joint's rows of S and X are zero (its xi integral stops), so its e and de enter no other
joint's synchronisation terms, and its own row is its SMC law outside the ring (Eq. 46 for that
joint: s_i = de_i + c_i e_i + kappa_i int(xi_i)). `locked` marks the excluded joints that do not
move (stuck): the model's acceleration M (qdd_d + c de + alpha dxi) takes 0 for them in every
row, since a locked joint does not accelerate, and their torque is left to the controller's
policy. A failed joint that still moves keeps its acceleration term (the inertia coupling of
Eq. 1 that the computed-torque part of the law cancels).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from ftc_core.model_protocol import Matrix, RobotModel, Vector

if TYPE_CHECKING:  # pragma: no cover - typing only, ftc_core.gains imports this module
    from ftc_core.gains import ControllerGains

LAWS = ('pftc_smc', 'aftc_smc', 'aftc_ssmc')


def compensates(law: str) -> bool:
    """Whether `law` uses the fault estimate: AFTC-SMC and AFTC-SSMC do (Eq. 46-47, 25),
    PFTC-SMC does not (Eq. 48)."""
    return law != 'pftc_smc'


def sat(s: float, lam: float) -> float:
    """Eq. 49 for one joint: sgn(s) where |s| >= lam, s / lam otherwise (lam > 0; NaN stays NaN).
    On Python floats: the law sums its torque per joint (see SlidingModeLaw.compute)."""
    return -1.0 if s <= -lam else 1.0 if s >= lam else s / lam


def sync_matrices(psi: ArrayLike, gamma: ArrayLike) -> tuple[Matrix, Matrix]:
    """(S, X) with eps = S e (Eq. 18) and xi = X e (Eq. 20), cyclic in the joint index."""
    psi = np.asarray(psi, dtype=float)
    n = psi.size
    shift = np.roll(np.eye(n), 1, axis=1)      # (shift @ v)_i = v_{i+1}
    s_mat = np.diag(psi) - shift @ np.diag(psi)
    g_eps = np.diag(np.asarray(gamma, dtype=float)) @ s_mat
    return s_mat, g_eps - shift.T @ g_eps        # (shift.T @ v)_i = v_{i-1}


def ring_matrices(psi: ArrayLike, gamma: ArrayLike,
                  excluded: ArrayLike) -> tuple[Matrix, Matrix]:
    """(S, X) of Eq. 18 and 20 over the joints not `excluded` ((n,) bool), as n x n matrices:
    the `sync_matrices` of the remaining joints' psi and gamma (cyclic in index order) in their
    rows and columns, zero in the excluded joints' rows and columns."""
    psi = np.asarray(psi, dtype=float)
    keep = np.flatnonzero(~np.asarray(excluded, dtype=bool))
    s_full, x_full = np.zeros((psi.size, psi.size)), np.zeros((psi.size, psi.size))
    if keep.size:
        s_sub, x_sub = sync_matrices(psi[keep], np.asarray(gamma, dtype=float)[keep])
        s_full[np.ix_(keep, keep)], x_full[np.ix_(keep, keep)] = s_sub, x_sub
    return s_full, x_full


class LawState(NamedTuple):
    """What one compute() used and produced (all (n,) arrays)."""

    e: np.ndarray
    de: np.ndarray
    sync_error: np.ndarray       # epsilon of Eq. 18
    xi: np.ndarray               # the cross-coupling error of Eq. 20
    xi_integral: np.ndarray
    s: np.ndarray
    tau_ob: np.ndarray
    estimate_used: bool


class SlidingModeLaw:
    """One of LAWS with per-joint diagonal gains given as (n,) vectors or scalars.

    gains: an object with law, c, alpha, kappa, k1, k2, k3, lam, psi, gamma (e.g.
    ftc_core.gains.ControllerGains); for the SMC laws alpha, kappa and k3 are ignored (taken 0).
    excluded: (n,) bool, joints out of the ring; locked: (n,) bool, those of them that do not
    move (module docstring; default none).
    All the terms linear in (e, de, int xi) come from one precomputed matrix product.
    """

    def __init__(self, gains: ControllerGains, dt: float, n: int,
                 excluded: ArrayLike | None = None, locked: ArrayLike | None = None) -> None:
        if gains.law not in LAWS:
            raise ValueError(f'unknown law {gains.law!r}; expected one of {LAWS}')
        self.law, self.dt, self.n = gains.law, float(dt), n
        vec = lambda x: np.array(np.broadcast_to(np.asarray(x, dtype=float), (n,)))  # noqa: E731
        ssmc = gains.law == 'aftc_ssmc'
        c, k2 = vec(gains.c), vec(gains.k2)
        alpha, kappa, k3 = (vec(g if ssmc else 0.0) for g in (gains.alpha, gains.kappa, gains.k3))
        self.k1, self.lam = vec(gains.k1), vec(gains.lam)
        self._k1_lam = tuple(zip(self.k1.tolist(), self.lam.tolist()))
        self.use_estimate = compensates(gains.law)
        self.excluded = np.zeros(n, dtype=bool) if excluded is None else np.array(excluded,
                                                                                   dtype=bool)
        self.excluded_index = np.flatnonzero(self.excluded)
        self.locked = np.zeros(n, dtype=bool) if locked is None else np.array(locked, dtype=bool)
        if (self.locked & ~self.excluded).any():
            raise ValueError(f'a locked joint must be excluded: locked {self.locked.tolist()}, '
                             f'excluded {self.excluded.tolist()}')
        self.locked_index = np.flatnonzero(self.locked)
        if self.excluded_index.size:
            sync, cross = ring_matrices(vec(gains.psi), vec(gains.gamma), self.excluded)
        else:
            sync, cross = sync_matrices(vec(gains.psi), vec(gains.gamma))
        surf = np.diag(c) + alpha[:, None] * cross            # s = de + surf e + kappa int(xi)
        eye, zero = np.eye(n), np.zeros((n, n))
        s_row = np.hstack([surf, eye, np.diag(kappa)])
        # rows: s; xi; k2 s + k3 xi; c de + alpha dxi; epsilon   columns: e, de, int(xi)
        self._lin = np.vstack([s_row, np.hstack([cross, zero, zero]),
                               k2[:, None] * s_row + np.hstack([k3[:, None] * cross, zero, zero]),
                               np.hstack([zero, surf, zero]), np.hstack([sync, zero, zero])])
        self.reset()

    def reset(self, xi_integral: ArrayLike | None = None) -> None:
        """Set the integral of xi (default 0)."""
        self.xi_integral = np.zeros(self.n) if xi_integral is None else np.array(xi_integral, dtype=float)

    def compute(self, q: Vector, dq: Vector, qd: Vector, dqd: Vector, qdd: Vector,
                phi_hat: Vector, model: RobotModel) -> tuple[Vector, LawState]:
        """Torque tau_k [N m] and its LawState from the measured and desired state at t_k."""
        n = self.n
        x = np.concatenate((qd - q, dqd - dq, self.xi_integral))
        y = self._lin.dot(x)
        s, xi, lin, cacc, sync_error = y.reshape(5, n)
        m = model.mass_matrix(q)
        acc = qdd + cacc
        if self.locked_index.size:
            acc[self.locked_index] = 0.0
        tau_ob = -m.dot(phi_hat) if self.use_estimate else np.zeros(n)
        # tau = M (qdd + cacc) + H + lin + tau_ob + k1 sat(s), summed per joint on Python floats
        # (for n = 3 half the time of the eight numpy calls).
        yl = y.tolist()
        tau = np.array([
            mw + h + ln + ob + k1 * sat(z, lam)
            for mw, h, ln, ob, z, (k1, lam) in zip(
                m.dot(acc).tolist(), model.bias(q, dq).tolist(), yl[2 * n:3 * n],
                tau_ob.tolist(), yl[:n], self._k1_lam)])
        integral, self.xi_integral = self.xi_integral, self.xi_integral + self.dt * xi
        return tau, LawState(x[:n], x[n:2 * n], sync_error, xi, integral, s, tau_ob, self.use_estimate)
