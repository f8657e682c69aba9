"""The robot model as the observer and the control laws use it, a :class:`typing.Protocol`.

The ESO (Eq. 10) needs the nominal forward dynamics f = M^-1 (tau - H) of Eq. 8, the sliding mode
laws (Eq. 24-25, 46-48) need M(q) and H(q, dq), and the gain check linearises the loop at one
M(q). Any object with these members will do: :class:`~ftc_core.dynamics.RobotDynamics` (the
Pinocchio model of the arm), the linearised model of :mod:`ftc_core.gains` and the known plants
of the unit tests. Arrays are float64 of shape (n,), M of shape (n, n), SI units.
"""
from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

__all__ = ['RobotModel', 'Vector', 'Matrix']

Vector = NDArray[np.floating[Any]]
"""A per-joint array of shape (n,) (rad, rad/s, rad/s^2 or N m)."""
Matrix = NDArray[np.floating[Any]]
"""An (n, n) array, e.g. the inertia matrix M(q) [kg m^2]."""


class RobotModel(Protocol):
    """What the ESO and the sliding mode laws ask of a robot model (Eq. 1 and 8)."""

    n: int
    """Number of joints."""

    def mass_matrix(self, q: Vector) -> Matrix:
        """Inertia matrix M(q) of Eq. 1, (n, n), symmetric positive definite."""
        ...

    def bias(self, q: Vector, dq: Vector) -> Vector:
        """H(q, dq) = C(q, dq) dq + G(q) + F_f(dq) of Eq. 8 [N m]."""
        ...

    def forward_dynamics(self, q: Vector, dq: Vector, tau: Vector) -> Vector:
        """ddq = M(q)^-1 (tau - H(q, dq)) of Eq. 1 [rad/s^2]."""
        ...
