"""Rigid-body dynamics of the arm (paper Eq. 1, 8 and 44), a thin fast layer over Pinocchio.

    M(q) ddq + C(q, dq) dq + G(q) + F_f(dq) = tau                      (Eq. 1)
    H(q, dq) = C(q, dq) dq + G(q) + F_f(dq)                            (H of Eq. 8)
    F_f(dq)  = F_c sgn(dq) + F_v dq,  sgn(0) = 0                       (Eq. 44)

M includes the reflected rotor inertia of the drive train (``model.armature``, a constant
diagonal term that Pinocchio >= 3 adds in crba, rnea and aba). Friction coefficients are read from
the Pinocchio model (``model.friction`` = Coulomb, ``model.damping`` = viscous, both from the
URDF ``<dynamics>`` tags), so there is exactly one copy of them.

Build instances with :func:`ftc_core.robot_model.load_robot`; this module does not read files.

Speed: one control step of the offline simulator makes eight calls into this class (four
forward dynamics for the plant's RK4 step, one for the ESO, two mass matrices and one bias), so
every method is a direct Pinocchio call plus, for friction, per-joint arithmetic on Python floats
(for n = 3 cheaper than numpy ufuncs on 3-element arrays). Inputs must be float64 numpy arrays of
shape (n,), except for `forward_dynamics_list` (lists of floats). Every returned array is freshly
allocated (the Pinocchio bindings return copies of ``data``'s buffers), so the caller may keep it.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:  # pragma: no cover - typing only, avoids an import cycle
    from ftc_core.robot_model import DriveTrain, ModelError

__all__ = ['RobotDynamics', 'BatchDynamics']


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)  # own copy, detached from the Pinocchio model
    a.setflags(write=False)
    return a


class RobotDynamics:
    """Dynamics of one instance of the arm (plant, nominal controller model or observer model).

    Attributes
    ----------
    n : number of joints (3).
    joint_names : joint names in URDF order, ``('joint_1', 'joint_2', 'joint_3')``.
    position_lower, position_upper : joint position limits [rad].
    velocity_limit : joint velocity limits [rad/s].
    torque_limit : joint torque limits [N m] (peak motor torque x gear ratio), for Eq. 49 saturation.
    coulomb, viscous : F_c [N m] and F_v [N m s/rad] of Eq. 44 (after any ModelError scaling).
    armature : reflected rotor inertia on the diagonal of M [kg m^2].
    aba_convention : Pinocchio's frame convention of the ABA (class attribute): WORLD, what
        pin.abaInParallel computes, so that a run alone and the same run inside a batch
        (BatchDynamics) are equal bit for bit. pin.aba's default, LOCAL, differs by about
        3e-13 (scripts/bench/bench_reference_sensitivity.py measures what that changes in a
        campaign, docs/campaigns.md "default: the reference table").
    drive_train : the :class:`~ftc_core.robot_model.DriveTrain`.
    model_error : the :class:`~ftc_core.robot_model.ModelError` applied (nominal if no error).
    model, data : the Pinocchio model and this instance's private data (not thread-safe; one
        RobotDynamics per user).
    All array attributes are read-only copies.
    """

    aba_convention = pin.Convention.WORLD

    def __init__(self, model: pin.Model, drive_train: 'DriveTrain',
                 model_error: 'ModelError | None' = None) -> None:
        if model.nq != model.nv:
            raise ValueError('only revolute/prismatic joints (nq == nv) are supported')
        self.model = model
        self.data = model.createData()
        self.n = int(model.nv)
        self.joint_names = tuple(model.names[1:])
        self.drive_train = drive_train
        self.model_error = model_error
        self.position_lower = _frozen(model.lowerPositionLimit)
        self.position_upper = _frozen(model.upperPositionLimit)
        self.velocity_limit = _frozen(model.velocityLimit)
        self.torque_limit = _frozen(model.effortLimit)
        self.coulomb = _frozen(model.friction)
        self.viscous = _frozen(model.damping)
        self.armature = _frozen(model.armature)
        self._coulomb = self.coulomb.tolist()   # Python floats for the per-step friction
        self._viscous = self.viscous.tolist()
        # The Pinocchio 4 Python binding of crba already returns the symmetrised M (the C++
        # algorithm fills only the upper triangle); check once so a binding that does not is
        # still handled correctly, at ~1 us per call.
        q = 0.5 * (self.position_lower + self.position_upper) + 0.1
        m = pin.crba(model, self.data, q)
        self._symmetrise = not np.array_equal(m, m.T)
        self._lower = np.tril_indices(self.n, -1)

    # -- terms of Eq. 1 -------------------------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Inertia matrix M(q) of Eq. 1, including the armature (n, n), symmetric."""
        m = pin.crba(self.model, self.data, q)
        if self._symmetrise:
            m[self._lower] = m.T[self._lower]
        return m

    def coriolis(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Centripetal and Coriolis torques, the vector C(q, dq) dq of Eq. 1."""
        return (pin.nonLinearEffects(self.model, self.data, q, dq)
                - pin.computeGeneralizedGravity(self.model, self.data, q))

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity torques G(q) of Eq. 1 (the torque that holds the arm at rest)."""
        return pin.computeGeneralizedGravity(self.model, self.data, q)

    def friction(self, dq: np.ndarray) -> np.ndarray:
        """Joint friction F_f(dq) = F_c sgn(dq) + F_v dq of Eq. 44, with sgn(0) = 0."""
        return np.array(self._friction_list(dq.tolist()))

    def _friction_list(self, dq: list[float]) -> list[float]:
        """Eq. 44 on Python floats (for n = 3 about 3x faster than four numpy ufuncs on 3-element
        arrays, with the same IEEE operations in the same order: sgn(dq) F_c + F_v dq). sgn is
        written out (as np.sign: -1, 0 or 1, NaN for NaN); a function call per joint would cost
        a third of the whole."""
        return [(1.0 if x > 0.0 else -1.0 if x < 0.0 else 0.0 if x == x else x) * c + v * x
                for x, c, v in zip(dq, self._coulomb, self._viscous)]

    def bias(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """H(q, dq) = C(q, dq) dq + G(q) + F_f(dq) of Eq. 8."""
        h = pin.nonLinearEffects(self.model, self.data, q, dq)
        h += self.friction(dq)
        return h

    # -- Eq. 1 solved both ways -----------------------------------------------------------------
    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """ddq = M(q)^-1 (tau - H(q, dq)) from Eq. 1.

        Articulated-body algorithm with friction folded into the joint torque (ABA itself has no
        friction; it does include the armature)."""
        return pin.aba(self.model, self.data, q, dq,
                       np.array(self._friction_free_torque(tau.tolist(), dq.tolist())),
                       self.aba_convention)

    def forward_dynamics_list(self, q: list[float], dq: list[float],
                              tau: list[float]) -> list[float]:
        """`forward_dynamics` on lists of Python floats, returning a list: the plant's RK4
        stages are list arithmetic, and this saves the conversions in between."""
        return pin.aba(self.model, self.data, np.array(q), np.array(dq),
                       np.array(self._friction_free_torque(tau, dq)),
                       self.aba_convention).tolist()

    def _friction_free_torque(self, tau: list[float], dq: list[float]) -> list[float]:
        """tau - F_f(dq) on Python floats, the torque ABA sees."""
        return [t - f for t, f in zip(tau, self._friction_list(dq))]

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """tau = M(q) ddq + H(q, dq) from Eq. 1 (RNEA, which includes the armature, + Eq. 44)."""
        tau = pin.rnea(self.model, self.data, q, dq, ddq)
        tau += self.friction(dq)
        return tau

    # -- energies (tests and diagnostics) -------------------------------------------------------
    def kinetic_energy(self, q: np.ndarray, dq: np.ndarray) -> float:
        """0.5 dq^T M(q) dq [J], rotor kinetic energy (armature) included."""
        return 0.5 * float(dq @ (self.mass_matrix(q) @ dq))

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravitational potential energy [J] of the links, zero at the base-frame origin height."""
        return float(pin.computePotentialEnergy(self.model, self.data, q))

    def __repr__(self) -> str:
        return (f'RobotDynamics(n={self.n}, joints={self.joint_names}, '
                f'model_error={self.model_error!r})')


class BatchDynamics:
    """The terms of Eq. 1 for a batch of N runs of one model: arrays (N, n) in, (N, n) out.

    Pinocchio's batched algorithms (one ``pin.ModelPool`` per instance, `threads` threads per
    call) compute N cases per call; for N = 1 the single-case algorithms are called instead,
    which give the same bits (ABA in the WORLD convention, RNEA in either) at a fifth of the
    cost (about 1 us against 5 us per call). The mass matrix enters only as a product, through
    RNEA (there is no batched CRBA):

        M(q) a          = RNEA(q, 0, a) - G(q)                     (Eq. 1 at dq = 0)
        M(q) a + H      = RNEA(q, dq, a) + F_f(dq)                 (Eq. 1, 8)
        M(q)^-1 (tau - H) = ABA(q, dq, tau - F_f(dq))              (Eq. 1)

    `dynamics` is the RobotDynamics whose model, friction and limits the batch shares.
    """

    def __init__(self, dynamics: RobotDynamics, threads: int = 1) -> None:
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise ValueError(f'threads must be an integer >= 1, got {threads!r}')
        self.dynamics = dynamics
        self.model, self.data = dynamics.model, dynamics.data
        self.n, self.threads = dynamics.n, threads
        self.pool = pin.ModelPool(dynamics.model, threads)
        # (1, n): broadcast against (N, n)
        self.coulomb = dynamics.coulomb.reshape(1, -1)
        self.viscous = dynamics.viscous.reshape(1, -1)

    def friction(self, dq: np.ndarray) -> np.ndarray:
        """F_f(dq) = F_c sgn(dq) + F_v dq of Eq. 44 (the operations of RobotDynamics.friction)."""
        return np.sign(dq) * self.coulomb + self.viscous * dq

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """ddq = M(q)^-1 (tau - H(q, dq)) of Eq. 1, per run."""
        u = tau - self.friction(dq)
        if q.shape[0] == 1:
            return pin.aba(self.model, self.data, q[0], dq[0], u[0],
                           RobotDynamics.aba_convention).reshape(1, -1)
        return pin.abaInParallel(self.threads, self.pool, q.T, dq.T, u.T).T

    def _rnea(self, q: np.ndarray, dq: np.ndarray, a: np.ndarray) -> np.ndarray:
        if q.shape[0] == 1:
            return pin.rnea(self.model, self.data, q[0], dq[0], a[0]).reshape(1, -1)
        return pin.rneaInParallel(self.threads, self.pool, q.T, dq.T, a.T).T

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """tau = M(q) ddq + H(q, dq) of Eq. 1, per run."""
        return self._rnea(q, dq, ddq) + self.friction(dq)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q) of Eq. 1, per run."""
        zero = np.zeros_like(q)
        return self._rnea(q, zero, zero)

    def mass_times(self, q: np.ndarray, a: np.ndarray) -> np.ndarray:
        """M(q) a, per run (the armature included)."""
        zero = np.zeros_like(q)
        return self._rnea(q, zero, a) - self._rnea(q, zero, zero)

    def __repr__(self) -> str:
        return f'BatchDynamics({self.dynamics!r}, threads={self.threads})'
