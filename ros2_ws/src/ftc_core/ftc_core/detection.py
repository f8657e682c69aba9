"""Threshold fault detection and isolation for monitoring (Figs. 10 and 13).

The paper monitors the filtered torque-equivalent fault estimate (tau_ob = -M phi_hat, Eq. 25,
filtered by Eq. 54) against per-joint lower/upper thresholds. Here a joint is detected when its
estimate lies outside [lower_i, upper_i] for `persistence` consecutive samples (default 5, i.e.
10 ms at 500 Hz: long enough to reject single-sample spikes of the estimate, short next to the
40 ms filter time constant). The flag is latched until reset(); the detection time is the time of
the sample that completes the run; a NaN estimate counts as outside. The isolated joint is the first joint detected (lowest index
on a tie), -1 while none is.

The batch axis. `BatchDetector` is the one implementation, for N runs of n joints at once: the
estimates, the runs, the flags and the detection times are arrays (N, n) (run i in row i), the
bands broadcast to (N, n) and the persistence to (N, 1), so each run has its own; `isolated` is
(N,). `FaultDetector`, which the single-case code uses on (n,) vectors, is its N = 1 case.
"""

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ftc_core.eso import per_run

DEFAULT_PERSISTENCE = 5


def _persistence(value: ArrayLike, batch: int, name: str = 'persistence') -> NDArray[np.int64]:
    """`value` as integer samples >= 1 per run (N, 1), or ValueError naming it."""
    p = np.asarray(value)
    if p.dtype == bool or p.size not in (1, batch) or not np.all(p == np.round(p)) \
            or not np.all(p >= 1):
        raise ValueError(f'{name} must be an integer >= 1, one or one per run ({batch}), '
                         f'got {value!r}')
    return np.broadcast_to(p.astype(np.int64).reshape(-1, 1), (batch, 1)).copy()


class BatchDetector:
    """Per-joint band detector on torque-equivalent estimates [N m] of N runs (N, n).

    lower, upper: the band, broadcastable to (N, n); persistence: samples, a scalar or one per
    run. The state is public, arrays updated in place: run (N, n) int (consecutive samples
    outside up to now), detected (N, n) bool (latched), detection_time (N, n) [s] (NaN while not
    detected) and isolated (N,) int (the first joint detected, -1 while none).
    """

    def __init__(self, lower: ArrayLike, upper: ArrayLike, n: int, batch: int,
                 persistence: ArrayLike = DEFAULT_PERSISTENCE) -> None:
        shape = (batch, n)
        self.lower, self.upper = per_run(lower, shape, 'lower'), per_run(upper, shape, 'upper')
        if np.any(~(self.lower < self.upper)):
            raise ValueError(f'need per-joint lower < upper, got {self.lower} and {self.upper}')
        self.persistence = _persistence(persistence, batch)
        self.n, self.batch = n, batch
        self.run = np.zeros(shape, dtype=np.int64)
        self.detected = np.zeros(shape, dtype=bool)
        self.detection_time = np.full(shape, np.nan)
        self.isolated = np.full(batch, -1)
        self._inside, self._upper_ok = np.empty(shape, dtype=bool), np.empty(shape, dtype=bool)
        self.reset()

    def reset(self) -> None:
        self.run.fill(0)
        self._counting = False
        self.detected.fill(False)
        self.detection_time.fill(np.nan)
        self.isolated.fill(-1)

    def update(self, t: float, estimate: NDArray[np.floating],
               persistence: int | NDArray[np.int64] | None = None,
               hold: NDArray[np.bool_] | None = None) -> NDArray[np.bool_]:
        """Feed the estimates (N, n) of the sample at time t [s]; return the latched flags (N, n),
        the state array itself.

        persistence: the run that detects at this sample, per run (N, 1) or one for all
        (default: self.persistence); hold: (N,) bool, the runs whose sample must not count
        (detection suspended): their runs restart and none of their joints is newly detected.
        """
        inside = self._inside
        np.less_equal(self.lower, estimate, out=inside)            # NaN counts as outside
        np.less_equal(estimate, self.upper, out=self._upper_ok)
        np.logical_and(inside, self._upper_ok, out=inside)
        if np.count_nonzero(inside) == inside.size:                # the common case: all inside
            if self._counting:
                self.run.fill(0)
                self._counting = False
            return self.detected
        self._counting = True                                      # some run may be > 0
        self.run += 1
        self.run[inside] = 0
        if hold is not None:
            self.run[hold] = 0
        newly = (self.run >= (self.persistence if persistence is None else persistence)) \
            & ~self.detected
        if np.count_nonzero(newly):
            self.detection_time[newly] = t
            self.detected |= newly
            first = newly.any(axis=1) & (self.isolated < 0)
            self.isolated[first] = np.argmax(newly[first], axis=1)   # lowest index on a tie
        return self.detected


class FaultDetector:
    """Per-joint band detector on a torque-equivalent estimate [N m]: the N = 1 case of
    BatchDetector on (n,) vectors (`detected`, `detection_time` (n,) are views of its state)."""

    def __init__(self, lower: ArrayLike, upper: ArrayLike,
                 persistence: int = DEFAULT_PERSISTENCE) -> None:
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.broadcast_to(np.asarray(upper, dtype=float), self.lower.shape).copy()
        if self.lower.ndim != 1 or np.any(~(self.lower < self.upper)):
            raise ValueError(f'need per-joint lower < upper, got {self.lower} and {self.upper}')
        if int(persistence) != persistence or persistence < 1:
            raise ValueError(f'persistence must be an integer >= 1, got {persistence}')
        self.persistence = int(persistence)
        self.batch = BatchDetector(self.lower, self.upper, self.lower.size, 1, self.persistence)
        self.detected = self.batch.detected[0]
        self.detection_time = self.batch.detection_time[0]

    def reset(self) -> None:
        self.batch.reset()

    @property
    def isolated(self) -> int:
        return int(self.batch.isolated[0])

    @property
    def run(self) -> NDArray[np.int64]:
        """Per joint, the consecutive samples outside the band up to now (n,) int."""
        return self.batch.run[0].copy()

    def update(self, t: float, estimate: ArrayLike,
               persistence: int | None = None) -> NDArray[np.bool_]:
        """Feed the estimate of the sample at time t [s]; return the latched flags (n,) bool.
        persistence: the run that detects at this sample (default: self.persistence)."""
        return self.batch.update(t, np.asarray(estimate, dtype=float), persistence)[0].copy()

    def hold(self) -> NDArray[np.bool_]:
        """A sample that must not count (detection suspended): the runs restart
        and no joint is newly detected; return the latched flags (n,) bool."""
        self.batch.run.fill(0)
        return self.detected.copy()
