"""Incremental quadrature encoders behind the gearboxes (paper Sec. 6.1).

The FARA-AT2 has a 2048-line incremental encoder on each motor, read with x4 quadrature
decoding, behind gearboxes of 120:1, 120:1 and 100:1. One count therefore is, on the joint side,

    resolution_i = 2 pi / (quadrature * lines_i * ratio_i)      [rad]

The line counts and gear ratios are constructor arguments (the robot description is their single
source). The model of a sample y_k = (q_meas_k, dq_meas_k) is (docs/core_models.md, "encoder"):

    c_k       = floor((q_k - q_home) / resolution + 1/2)        integer count since reset
    q_meas_k  = q_home + c_k * resolution
    v_k       = (c_k - c_{k-1}) * resolution / dt               backward difference
    dq_meas_k = a * dq_meas_{k-1} + (1 - a) * v_k               first-order IIR low-pass
    a         = exp(-2 pi f_c dt)   (a = 0, unfiltered, for f_c = 0)

The encoder is incremental: it is homed at the start pose `q_home` (`reset`), which lies in the
middle of a count cell, so |q_meas - q| <= resolution / 2. `ideal=True` passes the true position
and velocity through (the paper's MATLAB simulation has no encoder).

Per-joint arithmetic runs on Python floats: for n = 3 that is about twice as fast as a chain of
numpy calls on 3-element arrays, and the simulator samples the encoder at every control step.
"""
import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ftc_core.model_protocol import Vector


class Encoder:
    """Encoders of all n joints, sampled every `dt` seconds.

    lines, gear_ratios: (n,) encoder lines per motor revolution and gearbox ratios (motor/joint).
    cutoff_hz: cut-off frequency f_c of the velocity low-pass filter, scalar or (n,); 0 = none.
    ideal: pass the true (q, dq) through unchanged.
    """

    def __init__(self, lines: ArrayLike, gear_ratios: ArrayLike, dt: float, cutoff_hz: float = 0.0,
                 quadrature: int = 4, ideal: bool = False) -> None:
        lines = np.asarray(lines, dtype=float)
        ratios = np.asarray(gear_ratios, dtype=float)
        if lines.ndim != 1 or lines.shape != ratios.shape:
            raise ValueError(f'lines {lines.shape} and gear_ratios {ratios.shape} must be '
                             'matching 1-D arrays')
        cutoff = np.broadcast_to(np.asarray(cutoff_hz, dtype=float), lines.shape)
        for name, value in (('lines', lines), ('gear_ratios', ratios),
                            ('quadrature', np.asarray(quadrature, dtype=float)),
                            ('dt', np.asarray(dt, dtype=float))):
            if not np.all(np.isfinite(value) & (value > 0)):
                raise ValueError(f'{name} must be finite and > 0, got {value}')
        if not np.all(np.isfinite(cutoff) & (cutoff >= 0)):
            raise ValueError(f'cutoff_hz must be finite and >= 0, got {cutoff}')
        self.n = lines.size
        self.dt = float(dt)
        self.ideal = bool(ideal)
        self.resolution = 2.0 * np.pi / (quadrature * lines * ratios)
        self.a = np.where(cutoff > 0, np.exp(-2.0 * np.pi * cutoff * self.dt), 0.0)
        self.a.flags.writeable = False
        self.resolution.flags.writeable = False
        self._inv_res = (1.0 / self.resolution).tolist()
        self._res = self.resolution.tolist()
        self._a = self.a.tolist()
        # dq_meas_k = a dq_meas_{k-1} + b (c_k - c_{k-1}) with b = (1 - a) resolution / dt
        self._b = ((1.0 - self.a) * self.resolution / self.dt).tolist()
        self.reset(np.zeros(self.n))

    def reset(self, q_home: ArrayLike) -> None:
        """Home the encoders at the pose `q_home` (n,): counts and filtered velocity become 0."""
        q_home = np.asarray(q_home, dtype=float)
        if q_home.shape != (self.n,) or not np.all(np.isfinite(q_home)):
            raise ValueError(f'q_home must be a finite array of shape ({self.n},)')
        self._home = q_home.tolist()
        self._counts = [0] * self.n
        self._vel = [0.0] * self.n

    @property
    def counts(self) -> NDArray[np.int64]:
        """Integer counts since the last reset, (n,) int64."""
        return np.array(self._counts, dtype=np.int64)

    def measure(self, q: Vector, dq: Vector) -> tuple[Vector, Vector]:
        """Sample the true joint state (q, dq), (n,) each; returns (q_meas, dq_meas), (n,) each.

        `dq` is used only in ideal mode; otherwise the velocity comes from the counts.
        """
        if self.ideal:
            return np.array(q, dtype=float), np.array(dq, dtype=float)
        floor, home, inv_res, res = math.floor, self._home, self._inv_res, self._res
        a, b, counts, vel = self._a, self._b, self._counts, self._vel
        q_meas = q.tolist()
        for j, x in enumerate(q_meas):
            c = floor((x - home[j]) * inv_res[j] + 0.5)
            q_meas[j] = home[j] + c * res[j]
            vel[j] = a[j] * vel[j] + b[j] * (c - counts[j])
            counts[j] = c
        return np.array(q_meas), np.array(vel)
