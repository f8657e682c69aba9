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

Batch axis: `BatchDrive` steps N runs of one plant model (one BatchDynamics, the same dt and
substeps) at once: `sample()` reports arrays (N, n), `apply(tau)` takes (N, n), and the counts,
flags and brakes are per run ((N, n), brakes (N,)); per-run position limits mix runs with and
without actuator limits. A run whose state is no longer finite does not raise: `finite` (N,)
says which runs still are, and the others' arithmetic goes on unchanged. `SimulatedDrive` is
the N = 1 case, arrays (n,), for the driver node and the simulator; it raises ValueError (the
encoder cannot count a non-finite position) as it always has.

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
from ftc_core.encoder import BatchEncoder, Encoder
from ftc_core.faults import FaultSet
from ftc_core.model_protocol import Vector
from ftc_core.plant import BatchPlant, Plant


@dataclass(frozen=True)
class JointSample:
    """What the drive reports at t_k: the encoder reading and, for the record, the truth;
    arrays (n,) from a SimulatedDrive, (N, n) from a BatchDrive."""

    step: int
    t: float
    q_meas: np.ndarray     # encoder position [rad]
    dq_meas: np.ndarray    # count-difference velocity [rad/s]
    effort: np.ndarray     # command applied over [t_{k-1}, t_k) after saturation [N m]; NaN
                           # if the holding brakes held the joints over that period
    q: np.ndarray          # true position [rad]
    dq: np.ndarray         # true velocity [rad/s]
    tau_applied: np.ndarray  # torque truly applied over the last period, at its start [N m]


class BatchDrive:
    """Plant + encoders + end stops of N runs of the arm, stepped once per control period.

    plant: the BatchPlant of the N runs (its faults, torque limits and brakes); encoder: their
    BatchEncoder; lower, upper: position limits [rad], broadcastable to (N, n) (-inf, +inf: no
    end stops, ideal actuators).
    """

    def __init__(self, plant: BatchPlant, encoder: BatchEncoder, lower: ArrayLike,
                 upper: ArrayLike) -> None:
        if (encoder.N, encoder.n) != (plant.N, plant.n):
            raise ValueError(f'encoder for {encoder.N} runs of {encoder.n} joints, the plant has '
                             f'{plant.N} of {plant.n}')
        self.plant, self.encoder = plant, encoder
        self.N, self.n, self.dt = plant.N, plant.n, plant.dt
        shape = (self.N, self.n)
        self.lower = np.array(np.broadcast_to(np.asarray(lower, dtype=float), shape))
        self.upper = np.array(np.broadcast_to(np.asarray(upper, dtype=float), shape))
        if not np.all(self.lower <= self.upper):
            raise ValueError('position limits: need lower <= upper on every joint')
        self.reset(np.zeros(shape))

    def reset(self, q0: ArrayLike, dq0: ArrayLike | None = None) -> None:
        """Start every run at rest (or dq0) at q0 (N, n), t = 0, encoders homed at q0."""
        self.plant.reset(q0, dq0)
        self.encoder.reset(self.plant.q)
        self.step_index = 0
        shape = (self.N, self.n)
        self.effort = np.zeros(shape)
        self.tau_applied = np.zeros(shape)
        self.position_limit_hit = np.zeros(shape, dtype=bool)   # latched since reset
        self.saturated = np.zeros(shape, dtype=bool)            # last period: command clipped
        self.at_limit = np.zeros(shape, dtype=bool)             # last period: end stop acted
        self._measured = self.encoder.measure(self.plant.q, self.plant.dq)

    @property
    def t(self) -> float:
        return self.plant.t

    @property
    def saturation_count(self) -> NDArray[np.int64]:
        """Per run and joint, periods since reset with the command clipped (N, n), a copy."""
        return self.plant.saturation_count.copy()

    @property
    def brakes(self) -> NDArray[np.bool_]:
        """(N,) bool: the runs whose holding brakes are engaged (set its items, or assign)."""
        return self.plant.brakes

    @brakes.setter
    def brakes(self, engaged: ArrayLike) -> None:
        self.plant.brakes[:] = engaged

    @property
    def finite(self) -> NDArray[np.bool_]:
        """(N,) bool: the runs whose state (q, dq) is finite (computed when asked)."""
        return np.isfinite(self.plant.q).all(axis=1) & np.isfinite(self.plant.dq).all(axis=1)

    def sample(self) -> JointSample:
        """The drive's report for the current step k (the encoders are read once per step)."""
        q_meas, dq_meas = self._measured
        return JointSample(self.step_index, self.plant.t, q_meas, dq_meas, self.effort.copy(),
                           self.plant.q.copy(), self.plant.dq.copy(), self.tau_applied.copy())

    def apply(self, tau_cmd: NDArray[np.float64]) -> None:
        """Integrate the current period with tau_cmd (N, n) held; then sample the encoders at
        t_{k+1}. Never raises for a non-finite run: `finite` reports it."""
        plant = self.plant
        self.tau_applied = plant.step(tau_cmd)
        # effort = clip(tau_cmd, -limit, limit); NaN for a braked period: the holding brakes,
        # not the commanded torque, held the joints (the observer excludes the period)
        self.effort = plant.tau_saturated
        if np.count_nonzero(plant.brakes):
            self.effort = np.where(plant.brakes[:, None], np.nan, self.effort)
        self.saturated = plant.saturated            # = effort != tau_cmd
        self._end_stops()
        self.step_index += 1
        self._measured = self.encoder.measure(plant.q, plant.dq)

    def _end_stops(self) -> None:
        """An inelastic end stop: the position clamped to its limit, the velocity towards it
        zeroed (NaN compares false and passes through)."""
        q, dq = self.plant.q, self.plant.dq
        below, above = q < self.lower, q > self.upper
        self.at_limit = below | above
        if np.count_nonzero(self.at_limit):     # ndarray.any() costs more on (1, n)
            self.plant.q = np.where(below, self.lower, np.where(above, self.upper, q))
            self.plant.dq = np.where(below, np.maximum(dq, 0.0),
                                     np.where(above, np.minimum(dq, 0.0), dq))
            self.position_limit_hit |= self.at_limit


class SimulatedDrive:
    """Plant + encoders + end stops of the arm, stepped once per control period: the N = 1
    case of BatchDrive, arrays (n,).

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
        self.batch = BatchDrive(self.plant.batch, encoder.batch, self.lower, self.upper)
        self.reset(np.zeros(dynamics.n))

    def reset(self, q0: ArrayLike, dq0: ArrayLike | None = None) -> None:
        """Start at rest (or dq0) at q0, t = 0, encoders homed at q0."""
        n = self.plant.dynamics.n
        self.batch.reset(np.asarray(q0, dtype=float).reshape(1, n),
                         None if dq0 is None else np.asarray(dq0, dtype=float).reshape(1, n))

    @property
    def t(self) -> float:
        return self.plant.t

    @property
    def step_index(self) -> int:
        return self.batch.step_index

    @property
    def effort(self) -> Vector:
        """Command applied over the last period after saturation (n,) [N m]; NaN if braked."""
        return self.batch.effort[0]

    @property
    def tau_applied(self) -> Vector:
        """Torque truly applied over the last period, at its start (n,) [N m]."""
        return self.batch.tau_applied[0]

    @property
    def position_limit_hit(self) -> NDArray[np.bool_]:
        """Joints that reached a position limit since reset (n,) bool."""
        return self.batch.position_limit_hit[0]

    @property
    def saturated(self) -> NDArray[np.bool_]:
        """Joints whose command was clipped in the last period (n,) bool."""
        return self.batch.saturated[0]

    @property
    def at_limit(self) -> NDArray[np.bool_]:
        """Joints an end stop acted on in the last period (n,) bool."""
        return self.batch.at_limit[0]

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
        s = self.batch.sample()
        return JointSample(s.step, s.t, s.q_meas[0], s.dq_meas[0], s.effort[0], s.q[0], s.dq[0],
                           s.tau_applied[0])

    def apply(self, tau_cmd: ArrayLike) -> None:
        """Integrate the current period with tau_cmd held; then sample the encoders at t_{k+1}.
        A non-finite position raises ValueError (the encoder cannot count it)."""
        self.plant.batch.faults = self.plant.faults.table
        self.batch.apply(np.asarray(tau_cmd, dtype=float).reshape(1, -1))
        if not self.encoder.ideal and not all(map(math.isfinite, self.plant.q.tolist())):
            raise ValueError(f'encoder: joint position not finite at step {self.step_index}, q = '
                             f'{self.plant.q.tolist()}, dq = {self.plant.dq.tolist()}')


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
