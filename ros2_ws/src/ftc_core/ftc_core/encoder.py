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

Batch axis: `BatchEncoder` samples N runs at once, arrays (N, n); its resolution and filter
coefficient are (N, n) (per-run cut-off frequencies), `ideal` is (N,) bool. A non-finite position
gives NaN counts in its run only. `Encoder` is the N = 1 case, arrays (n,), which refuses a
non-finite position (ValueError): the simulator and the driver node take that as divergence.
"""
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ftc_core.model_protocol import Matrix, Vector


class BatchEncoder:
    """Encoders of all n joints of N runs, sampled every `dt` seconds; arrays (N, n).

    lines, gear_ratios: (n,) encoder lines per motor revolution and gearbox ratios (motor/joint),
    shared by the runs (one robot). cutoff_hz: cut-off frequency f_c of the velocity low-pass
    filter, broadcastable to (N, n); 0 = none. ideal: (N,) bool (or one bool), runs whose true
    (q, dq) pass through. N: number of runs.
    """

    def __init__(self, lines: ArrayLike, gear_ratios: ArrayLike, dt: float,
                 cutoff_hz: ArrayLike = 0.0, quadrature: int = 4, ideal: ArrayLike = False,
                 N: int = 1) -> None:
        lines = np.asarray(lines, dtype=float)
        ratios = np.asarray(gear_ratios, dtype=float)
        if lines.ndim != 1 or lines.shape != ratios.shape:
            raise ValueError(f'lines {lines.shape} and gear_ratios {ratios.shape} must be '
                             'matching 1-D arrays')
        if isinstance(N, bool) or int(N) != N or N < 1:
            raise ValueError(f'N must be an integer >= 1 runs, got {N!r}')
        self.N, self.n = int(N), lines.size
        full = (self.N, self.n)
        try:
            cutoff = np.broadcast_to(np.asarray(cutoff_hz, dtype=float), full)
            self.ideal = np.array(np.broadcast_to(np.asarray(ideal, dtype=bool), (self.N,)))
        except ValueError:
            raise ValueError(f'cutoff_hz {np.shape(cutoff_hz)} and ideal {np.shape(ideal)} must '
                             f'broadcast to ({self.N}, {self.n}) and ({self.N},)') from None
        for name, value in (('lines', lines), ('gear_ratios', ratios),
                            ('quadrature', np.asarray(quadrature, dtype=float)),
                            ('dt', np.asarray(dt, dtype=float))):
            if not np.all(np.isfinite(value) & (value > 0)):
                raise ValueError(f'{name} must be finite and > 0, got {value}')
        if not np.all(np.isfinite(cutoff) & (cutoff >= 0)):
            raise ValueError(f'cutoff_hz must be finite and >= 0, got {cutoff}')
        self.dt = float(dt)
        self.resolution = np.array(np.broadcast_to(2.0 * np.pi / (quadrature * lines * ratios),
                                                   full))
        self.a = np.where(cutoff > 0, np.exp(-2.0 * np.pi * cutoff * self.dt), 0.0)
        self._inv_res = 1.0 / self.resolution
        # dq_meas_k = a dq_meas_{k-1} + b (c_k - c_{k-1}) with b = (1 - a) resolution / dt
        self._b = (1.0 - self.a) * self.resolution / self.dt
        self._any_ideal = bool(np.count_nonzero(self.ideal))
        self._ideal = self.ideal[:, None]
        self.reset(np.zeros(full))

    def reset(self, q_home: ArrayLike) -> None:
        """Home the encoders at the poses `q_home` (N, n): counts and filtered velocity 0."""
        self.home = np.array(np.broadcast_to(np.asarray(q_home, dtype=float), (self.N, self.n)))
        self.counts = np.zeros((self.N, self.n))   # integer valued (exact below 2**53)
        self.vel = np.zeros((self.N, self.n))

    def measure(self, q: Matrix, dq: Matrix) -> tuple[Matrix, Matrix]:
        """Sample the true joint states (q, dq), (N, n) each; returns fresh (q_meas, dq_meas).

        `dq` is used only by ideal runs; the others' velocity comes from the counts."""
        c = np.floor((q - self.home) * self._inv_res + 0.5)
        q_meas = self.home + c * self.resolution
        self.vel = self.a * self.vel + self._b * (c - self.counts)
        self.counts = c
        if self._any_ideal:
            return np.where(self._ideal, q, q_meas), np.where(self._ideal, dq, self.vel)
        return q_meas, self.vel.copy()


class Encoder:
    """Encoders of all n joints, sampled every `dt` seconds.

    lines, gear_ratios: (n,) encoder lines per motor revolution and gearbox ratios (motor/joint).
    cutoff_hz: cut-off frequency f_c of the velocity low-pass filter, scalar or (n,); 0 = none.
    ideal: pass the true (q, dq) through unchanged.
    """

    def __init__(self, lines: ArrayLike, gear_ratios: ArrayLike, dt: float, cutoff_hz: float = 0.0,
                 quadrature: int = 4, ideal: bool = False) -> None:
        # cut-offs per joint (n,) or one, as (1, n) or (1, 1) for the one run
        cutoff = np.asarray(cutoff_hz, dtype=float).reshape(1, -1)
        self.batch = BatchEncoder(lines, gear_ratios, dt, cutoff, quadrature, ideal, 1)
        self.n, self.dt, self.ideal = self.batch.n, self.batch.dt, bool(ideal)
        self.resolution = self.batch.resolution[0].copy()
        self.a = self.batch.a[0].copy()
        self.a.flags.writeable = False
        self.resolution.flags.writeable = False
        self.reset(np.zeros(self.n))

    def reset(self, q_home: ArrayLike) -> None:
        """Home the encoders at the pose `q_home` (n,): counts and filtered velocity become 0."""
        q_home = np.asarray(q_home, dtype=float)
        if q_home.shape != (self.n,) or not np.all(np.isfinite(q_home)):
            raise ValueError(f'q_home must be a finite array of shape ({self.n},)')
        self.batch.reset(q_home.reshape(1, -1))

    @property
    def counts(self) -> NDArray[np.int64]:
        """Integer counts since the last reset, (n,) int64."""
        return self.batch.counts[0].astype(np.int64)

    def measure(self, q: Vector, dq: Vector) -> tuple[Vector, Vector]:
        """Sample the true joint state (q, dq), (n,) each; returns (q_meas, dq_meas), (n,) each.

        `dq` is used only in ideal mode; otherwise the velocity comes from the counts, and a
        non-finite position raises ValueError (an encoder cannot count it).
        """
        if not self.ideal and not np.isfinite(q).all():
            raise ValueError(f'encoder: joint position not finite, {np.asarray(q).tolist()}')
        q_meas, dq_meas = self.batch.measure(q.reshape(1, -1), dq.reshape(1, -1))
        return q_meas[0], dq_meas[0]
