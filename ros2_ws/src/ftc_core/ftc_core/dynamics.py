"""Rigid-body dynamics of the arm (paper Eq. 1, 8 and 44), a thin fast layer over Pinocchio.

    M(q) ddq + C(q, dq) dq + G(q) + F_f(dq) = tau                      (Eq. 1)
    H(q, dq) = C(q, dq) dq + G(q) + F_f(dq)                            (H of Eq. 8)
    F_f(dq)  = F_c sgn(dq) + F_v dq,  sgn(0) = 0                       (Eq. 44)

M includes the reflected rotor inertia of the drive train (``model.armature``, a constant
diagonal term that Pinocchio >= 3 adds in crba, rnea and aba). Friction coefficients are read from
the Pinocchio model (``model.friction`` = Coulomb, ``model.damping`` = viscous, both from the
URDF ``<dynamics>`` tags), so there is exactly one copy of them.

Build instances with :func:`ftc_core.robot_model.load_robot`; this module does not read files.

Inputs are float64 numpy arrays of shape (n,) for RobotDynamics and (N, n) for BatchDynamics,
the same terms over a batch of N runs of one model (the offline simulator's and the campaigns'
batch axis; the nodes' components are its N = 1 case). Every returned array is freshly
allocated, so the caller may keep it.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:  # pragma: no cover - typing only, avoids an import cycle
    from ftc_core.robot_model import DriveTrain, ModelError

__all__ = ['RobotDynamics', 'BatchDynamics', 'friction']


def friction(dq: np.ndarray, coulomb: np.ndarray, viscous: np.ndarray) -> np.ndarray:
    """F_f(dq) = F_c sgn(dq) + F_v dq of Eq. 44 (sgn(0) = 0), for (n,) or (N, n) velocities."""
    return np.sign(dq) * coulomb + viscous * dq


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
        return friction(dq, self.coulomb, self.viscous)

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
        return pin.aba(self.model, self.data, q, dq, tau - self.friction(dq),
                       self.aba_convention)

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
        self._zero = np.zeros(self.n)      # read only by Pinocchio

    def friction(self, dq: np.ndarray) -> np.ndarray:
        """F_f(dq) of Eq. 44, per run."""
        return friction(dq, self.coulomb, self.viscous)

    def forward_dynamics(self, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """ddq = M(q)^-1 (tau - H(q, dq)) of Eq. 1, per run."""
        u = tau - self.friction(dq)
        if q.shape[0] == 1:
            return pin.aba(self.model, self.data, q[0], dq[0], u[0],
                           RobotDynamics.aba_convention)[None]
        return pin.abaInParallel(self.threads, self.pool, q.T, dq.T, u.T).T

    def _rnea(self, q: np.ndarray, dq: np.ndarray | None, a: np.ndarray | None) -> np.ndarray:
        """RNEA per run; None for dq or a: zero."""
        if q.shape[0] == 1:
            zero = self._zero
            return pin.rnea(self.model, self.data, q[0], zero if dq is None else dq[0],
                            zero if a is None else a[0])[None]
        zeros = np.zeros_like(q.T)
        return pin.rneaInParallel(self.threads, self.pool, q.T, zeros if dq is None else dq.T,
                                  zeros if a is None else a.T).T

    def inverse_dynamics(self, q: np.ndarray, dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """tau = M(q) ddq + H(q, dq) of Eq. 1, per run."""
        return self._rnea(q, dq, ddq) + self.friction(dq)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q) of Eq. 1, per run."""
        return self._rnea(q, None, None)

    def mass_times(self, q: np.ndarray, a: np.ndarray) -> np.ndarray:
        """M(q) a, per run (the armature included)."""
        return self._rnea(q, None, a) - self._rnea(q, None, None)

    def __repr__(self) -> str:
        return f'BatchDynamics({self.dynamics!r}, threads={self.threads})'
