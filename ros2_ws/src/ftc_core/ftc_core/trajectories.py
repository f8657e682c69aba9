"""Desired joint trajectories with analytic derivatives (paper Eq. 43 and Eq. 53).

    q_d(t)   = offset + amplitude sin(omega t + phase)
    dq_d(t)  = amplitude omega cos(omega t + phase)
    ddq_d(t) = -amplitude omega^2 sin(omega t + phase)

per joint, t in seconds since the start of the run.
"""
import math
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from ftc_core.model_protocol import Vector

# Eq. 53 is written in the 500 Hz sample index k: sin(pi k / 1600) = sin(omega t), k = 500 t.
_EXPERIMENT_RATE = 500.0


class Trajectory(Protocol):
    """What the controller follows: the desired state at time t [s]."""

    def evaluate(self, t: float) -> tuple[Vector, Vector, Vector]:
        """(q_d, dq_d, ddq_d) at t, (n,) each [rad, rad/s, rad/s^2]."""
        ...


class SineTrajectory:
    """One sine per joint; amplitude [rad], omega [rad/s], phase [rad], offset [rad] are scalars
    or (n,) arrays, broadcast to a common (n,), or, for a batch of N runs each with its own
    sines, (N, n) arrays (broadcast to a common (N, n))."""

    def __init__(self, amplitude: ArrayLike, omega: ArrayLike, phase: ArrayLike = 0.0,
                 offset: ArrayLike = 0.0) -> None:
        arrays = np.broadcast_arrays(*(np.atleast_1d(np.asarray(x, dtype=float))
                                       for x in (amplitude, omega, phase, offset)))
        if arrays[0].ndim > 2 or not all(np.all(np.isfinite(a)) for a in arrays):
            raise ValueError('trajectory parameters must be finite scalars, (n,) or (N, n) '
                             'arrays')
        self.amplitude, self.omega, self.phase, self.offset = (a.copy() for a in arrays)
        self.n = self.amplitude.shape[-1]
        self._a_w = self.amplitude * self.omega
        self._minus_a_w2 = -self._a_w * self.omega
        # per joint, for the scalar-t path of (n,) parameters
        self._rows = () if self.amplitude.ndim == 2 else tuple(zip(*(
            x.tolist() for x in (self.amplitude, self.omega, self.phase, self.offset, self._a_w,
                                 self._minus_a_w2))))

    def evaluate(self, t: float) -> tuple[Vector, Vector, Vector]:
        """(q_d, dq_d, ddq_d) at time t [s]: (n,) each for a scalar t, (N, n) for an array t (N,);
        with (N, n) parameters (N, n) for a scalar t, (T, N, n) for an array t (T,).

        A scalar t with (n,) parameters (the control loop's case) is evaluated on Python floats,
        which for n = 3 is about twice as fast as numpy calls on 3-element arrays.
        """
        if isinstance(t, np.ndarray) or self.amplitude.ndim == 2:
            angle = np.multiply.outer(t, self.omega)
            angle += self.phase
            s = np.sin(angle)
            return (self.offset + self.amplitude * s, self._a_w * np.cos(angle),
                    self._minus_a_w2 * s)
        q, dq, ddq = [], [], []
        sin, cos = math.sin, math.cos
        for amplitude, omega, phase, offset, a_w, minus_a_w2 in self._rows:
            angle = omega * t + phase
            s = sin(angle)
            q.append(offset + amplitude * s)
            dq.append(a_w * cos(angle))
            ddq.append(minus_a_w2 * s)
        return np.array(q), np.array(dq), np.array(ddq)


def paper_simulation() -> SineTrajectory:
    """Eq. 43: q_1d = 0.5 sin(t/2), q_2d = 0.3 sin t, q_3d = 0.2 sin t."""
    return SineTrajectory([0.5, 0.3, 0.2], [0.5, 1.0, 1.0])


def paper_experiment() -> SineTrajectory:
    """Eq. 53: q_id = pi/6 sin(pi k / 1600) with k = 500 t, i.e. omega = 500 pi / 1600 rad/s."""
    return SineTrajectory(np.pi / 6, _EXPERIMENT_RATE * np.pi / 1600.0 * np.ones(3))


TRAJECTORY_PRESETS = {'paper_simulation': paper_simulation, 'paper_experiment': paper_experiment}


def trajectory(name: str) -> SineTrajectory:
    """The named preset trajectory (a key of TRAJECTORY_PRESETS)."""
    if name not in TRAJECTORY_PRESETS:
        raise KeyError(f'unknown trajectory {name!r}; valid: {", ".join(TRAJECTORY_PRESETS)}')
    return TRAJECTORY_PRESETS[name]()
