"""Threshold fault detection and isolation for monitoring (Figs. 10 and 13).

The paper monitors the filtered torque-equivalent fault estimate (tau_ob = -M phi_hat, Eq. 25,
filtered by Eq. 54) against per-joint lower/upper thresholds. Here a joint is detected when its
estimate lies outside [lower_i, upper_i] for `persistence` consecutive samples (default 5, i.e.
10 ms at 500 Hz: long enough to reject single-sample spikes of the estimate, short next to the
40 ms filter time constant). The flag is latched until reset(); the detection time is the time of
the sample that completes the run; a NaN estimate counts as outside. The isolated joint is the first joint detected (lowest index
on a tie), -1 while none is.
"""

import numpy as np
from numpy.typing import ArrayLike, NDArray

DEFAULT_PERSISTENCE = 5


class FaultDetector:
    """Per-joint band detector on a torque-equivalent estimate [N m]."""

    def __init__(self, lower: ArrayLike, upper: ArrayLike,
                 persistence: int = DEFAULT_PERSISTENCE) -> None:
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.broadcast_to(np.asarray(upper, dtype=float), self.lower.shape).copy()
        if self.lower.ndim != 1 or np.any(~(self.lower < self.upper)):
            raise ValueError(f'need per-joint lower < upper, got {self.lower} and {self.upper}')
        if int(persistence) != persistence or persistence < 1:
            raise ValueError(f'persistence must be an integer >= 1, got {persistence}')
        self.persistence = int(persistence)
        self._lower, self._upper = self.lower.tolist(), self.upper.tolist()
        self.reset()

    def reset(self) -> None:
        n = self.lower.size
        self._run = [0] * n
        self.detected = np.zeros(n, dtype=bool)
        self.detection_time = np.full(n, np.nan)
        self.isolated = -1

    @property
    def run(self) -> NDArray[np.int64]:
        """Per joint, the consecutive samples outside the band up to now (n,) int."""
        return np.array(self._run)

    def update(self, t: float, estimate: ArrayLike,
               persistence: int | None = None) -> NDArray[np.bool_]:
        """Feed the estimate of the sample at time t [s]; return the latched flags (n,) bool.
        persistence: the run that detects at this sample (default: self.persistence)."""
        persistence = self.persistence if persistence is None else persistence
        # Per joint on Python floats (n = 3: far cheaper than ten numpy calls on 3 elements).
        self._run = run = [0 if lo <= x <= hi else r + 1  # NaN counts as outside
                           for x, lo, hi, r in zip(np.asarray(estimate, dtype=float).tolist(),
                                                   self._lower, self._upper, self._run)]
        if max(run) >= persistence:
            new = [j for j, r in enumerate(run) if r >= persistence and not self.detected[j]]
            if new:
                self.detection_time[new] = t
                self.detected[new] = True
                if self.isolated < 0:
                    self.isolated = new[0]
        return self.detected.copy()

    def hold(self) -> NDArray[np.bool_]:
        """A sample that must not count (detection suspended): the runs restart
        and no joint is newly detected; return the latched flags (n,) bool."""
        self._run = [0] * self.lower.size
        return self.detected.copy()
