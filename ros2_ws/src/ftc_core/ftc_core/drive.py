"""The simulated FARA-AT2 drive: plant, encoders and the safety a real drive has, without ROS.

The driver node (fara_sim_driver) and the offline simulator both step a `SimulatedDrive`, so the
two produce the same trajectory. One period k (docs/architecture.md, step order):

    sample()      -> the encoder reading y_k and the true state at t_k
    apply(tau_k)  -> integrate [t_k, t_{k+1}) with tau_k held, saturated, changed by the faults

Safety, as a real drive has it:
- torque limits: the plant saturates the command to motor peak torque x gear ratio, counted;
- position limits: a joint that reaches a limit is stopped there (an inelastic end stop: its
  position is clamped and its velocity towards the limit zeroed) and reported;
- `actuator_limits = False` (ideal actuators, the paper's Section 5 setting) removes both: no
  torque saturation and no end stops;
- a command watchdog (`CommandWatchdog`): after `limit` cycles without a valid command the holding
  brakes engage and every joint is held; the first valid command releases them;
- invalid commands (wrong length, NaN or Inf, a stamp that does not answer the current state) are
  rejected by `check_command` and counted by the caller; the previous command stays applied;
  `command_order` maps a command's joint names onto the drive's joint order.

`LoopTiming` keeps the wall-clock statistics of a driver's run (tick periods, command latencies)
for its summary; it never feeds back into the arithmetic.
"""
import math
from array import array
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ftc_core.dynamics import RobotDynamics
from ftc_core.encoder import Encoder
from ftc_core.faults import FaultSet
from ftc_core.model_protocol import Vector
from ftc_core.plant import Plant


@dataclass(frozen=True)
class JointSample:
    """What the drive reports at t_k: the encoder reading and, for the record, the truth."""

    step: int
    t: float
    q_meas: np.ndarray     # encoder position [rad]
    dq_meas: np.ndarray    # count-difference velocity [rad/s]
    effort: np.ndarray     # command applied over [t_{k-1}, t_k) after saturation [N m]; NaN
                           # if the holding brakes held the joints over that period
    q: np.ndarray          # true position [rad]
    dq: np.ndarray         # true velocity [rad/s]
    tau_applied: np.ndarray  # torque truly applied over the last period, at its start [N m]


class SimulatedDrive:
    """Plant + encoders + end stops of the arm, stepped once per control period.

    dynamics: the plant's RobotDynamics (with its model error); faults: the FaultSet the drive
    applies; encoder: an Encoder sampled every period; dt: period [s]; actuator_limits: False
    for ideal actuators (no torque saturation, no end stops: `lower`, `upper` are -inf, +inf).
    """

    def __init__(self, dynamics: RobotDynamics, faults: FaultSet, encoder: Encoder,
                 dt: float, substeps: int = 1, actuator_limits: bool = True) -> None:
        self.plant = Plant(dynamics, faults, dt, substeps, torque_limits=actuator_limits)
        self.encoder = encoder
        self.dt = float(dt)
        self.actuator_limits = bool(actuator_limits)
        unlimited = np.full(dynamics.n, np.inf)
        self.lower = (np.asarray(dynamics.position_lower, dtype=float) if actuator_limits
                      else -unlimited)
        self.upper = (np.asarray(dynamics.position_upper, dtype=float) if actuator_limits
                      else unlimited)
        self._lower, self._upper = self.lower.tolist(), self.upper.tolist()
        self._no_joint = np.zeros(dynamics.n, dtype=bool)
        self._no_joint.setflags(write=False)
        self.reset(np.zeros(dynamics.n))

    def reset(self, q0: ArrayLike, dq0: ArrayLike | None = None) -> None:
        """Start at rest (or dq0) at q0, t = 0, encoders homed at q0."""
        self.plant.reset(q0, dq0)
        self.encoder.reset(self.plant.q)
        self.step_index = 0
        n = self.plant.q.size
        self.effort: Vector = np.zeros(n)
        self.tau_applied: Vector = np.zeros(n)
        self.position_limit_hit = np.zeros(n, dtype=bool)   # latched since reset
        self.saturated = np.zeros(n, dtype=bool)            # last period: command clipped
        self.at_limit = np.zeros(n, dtype=bool)             # last period: end stop acted
        self._measured = self.encoder.measure(self.plant.q, self.plant.dq)

    @property
    def t(self) -> float:
        return self.plant.t

    @property
    def faults(self) -> FaultSet:
        """The FaultSet the plant applies."""
        return self.plant.faults

    @faults.setter
    def faults(self, faults: FaultSet) -> None:
        """Replace the FaultSet (between periods: the plant reads it throughout `apply`)."""
        if faults.n != self.plant.q.size:
            raise ValueError(f'fault set for {faults.n} joints, the drive has {self.plant.q.size}')
        self.plant.faults = faults

    @property
    def saturation_count(self) -> NDArray[np.int64]:
        """Per joint, periods since reset with the command clipped to the torque limit (n,)."""
        return self.plant.saturation_count.copy()

    @property
    def brakes(self) -> bool:
        return self.plant.brakes

    @brakes.setter
    def brakes(self, engaged: bool) -> None:
        self.plant.brakes = bool(engaged)

    def sample(self) -> JointSample:
        """The drive's report for the current step k (the encoder is read once per step)."""
        q_meas, dq_meas = self._measured
        return JointSample(self.step_index, self.plant.t, q_meas, dq_meas, self.effort.copy(),
                           self.plant.q.copy(), self.plant.dq.copy(), self.tau_applied.copy())

    def apply(self, tau_cmd: ArrayLike) -> None:
        """Integrate the current period with tau_cmd held; then sample the encoders at t_{k+1}."""
        self.tau_applied = self.plant.step(tau_cmd)
        # effort = clip(tau_cmd, -limit, limit), fresh; NaN for a braked period: the holding
        # brakes, not the commanded torque, held the joints (the observer excludes the period)
        self.effort = self.plant.tau_saturated if not self.plant.brakes else np.full(
            self.plant.q.size, np.nan)
        self.saturated = self.plant.saturated       # = effort != tau_cmd
        self._end_stops()
        self.step_index += 1
        self._measured = self.encoder.measure(self.plant.q, self.plant.dq)

    def _end_stops(self) -> None:
        q, dq = self.plant.q, self.plant.dq
        if all([lo <= x <= hi for x, lo, hi in zip(q.tolist(), self._lower, self._upper)]):
            self.at_limit = self._no_joint   # the common case, on Python floats (NaN falls through)
            return
        below, above = q < self.lower, q > self.upper
        self.at_limit = below | above
        if below.any() or above.any():
            q[below], q[above] = self.lower[below], self.upper[above]
            dq[below] = np.maximum(dq[below], 0.0)
            dq[above] = np.minimum(dq[above], 0.0)
            self.position_limit_hit |= below | above


def check_command(tau: np.ndarray, n: int, step: int | None = None,
                  current_step: int | None = None) -> str | None:
    """None if tau is a valid torque command for n joints, else the reason it is rejected.

    With `current_step` given, the command must also answer the state of that step: `step` is the
    step of its stamp (None for a stamp off the control grid); an older step is stale, a later
    one is from the future.
    """
    tau = np.asarray(tau, dtype=float)
    if tau.shape != (n,):
        return f'expected {n} efforts, got {tau.size}'
    if not np.all(np.isfinite(tau)):
        return f'non-finite effort {tau.tolist()}'
    if current_step is not None:
        if step is None:
            return 'stamp is not on the control grid'
        if step < current_step:
            return f'stale stamp: answers step {step}, the current step is {current_step}'
        if step > current_step:
            return f'stamp from the future: step {step}, the current step is {current_step}'
    return None


def command_order(names: Sequence[str],
                  joint_names: Sequence[str]) -> tuple[list[int] | None, str | None]:
    """(order, reason) for a command naming its efforts `names`, for a drive with `joint_names`.

    order: None if the efforts are already in the drive's order (names equal joint_names, or no
    names at all), else the index list with tau[i] = effort[order[i]] (names a permutation).
    reason: None, or why the names are refused (unknown, repeated or missing joints); order is
    then None too.
    """
    names, joint_names = list(names), list(joint_names)
    if not names or names == joint_names:
        return None, None
    unknown = [x for x in names if x not in joint_names]
    if unknown:
        return None, f'unknown joint name(s) {unknown}; valid: {joint_names}'
    if len(set(names)) != len(names) or len(names) != len(joint_names):
        return None, f'joint names {names} are not a permutation of {joint_names}'
    return [names.index(x) for x in joint_names], None


class CommandWatchdog:
    """Counts cycles without a valid command; brakes engage after `limit` of them in a row."""

    def __init__(self, limit: int) -> None:
        if int(limit) != limit or limit < 1:
            raise ValueError(f'watchdog limit must be an integer >= 1 cycles, got {limit}')
        self.limit = int(limit)
        self.missed_in_a_row = 0

    def cycle(self, got_valid_command: bool) -> bool:
        """Record one cycle; returns True while the brakes must be engaged."""
        self.missed_in_a_row = 0 if got_valid_command else self.missed_in_a_row + 1
        return self.missed_in_a_row >= self.limit


def _percentile(values: array, q: float) -> float:
    return float(np.percentile(np.frombuffer(values, dtype=float), q)) if values else math.nan


class LoopTiming:
    """Wall-clock statistics of one driver run: tick periods, in-time share, command latencies.

    `tick(period, in_time)` once per step the driver takes (period None for the first tick or
    when not measured); `latency(seconds)` for each command answering a published state.
    Values are kept in compact float arrays (8 bytes each, 14 MB per hour at 500 Hz).
    """

    def __init__(self, dt: float) -> None:
        self.dt = float(dt)
        self.ticks = 0
        self.in_time = 0
        self._periods = array('d')
        self._latencies = array('d')

    def tick(self, period: float, in_time: bool) -> None:
        self.ticks += 1
        self.in_time += bool(in_time)
        if period is not None:
            self._periods.append(period)

    def latency(self, seconds: float) -> None:
        self._latencies.append(seconds)

    def summary(self) -> dict[str, float]:
        """Dict: ticks, in_time_share, period p50/p99/max, jitter p99 (|period - dt|), latency
        p50/p99/max [s]; NaN where nothing was recorded."""
        periods = np.frombuffer(self._periods, dtype=float) if self._periods else np.array([])
        jitter = np.abs(periods - self.dt)
        return {
            'ticks': self.ticks,
            'in_time_share': self.in_time / self.ticks if self.ticks else math.nan,
            'period_p50': _percentile(self._periods, 50),
            'period_p99': _percentile(self._periods, 99),
            'period_max': float(periods.max()) if periods.size else math.nan,
            'jitter_p99': float(np.percentile(jitter, 99)) if jitter.size else math.nan,
            'latency_p50': _percentile(self._latencies, 50),
            'latency_p99': _percentile(self._latencies, 99),
            'latency_max': max(self._latencies) if self._latencies else math.nan,
        }
