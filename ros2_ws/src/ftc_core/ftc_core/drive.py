"""The simulated FARA-AT2 drive: plant, encoders and the safety a real drive has, without ROS.

The driver node (fara_sim_driver) and the offline simulator both step a `SimulatedDrive`, so the
two produce the same trajectory. One period k (docs/architecture.md, step order):

    sample()      -> the encoder reading y_k and the true state at t_k
    apply(tau_k)  -> integrate [t_k, t_{k+1}) with tau_k held, saturated, changed by the faults

Safety, as a real drive has it:
- torque limits: the plant saturates the command to motor peak torque x gear ratio, counted;
- position limits: a joint that reaches a limit is stopped there (an inelastic end stop: its
  position is clamped and its velocity towards the limit zeroed) and reported;
- a command watchdog (`CommandWatchdog`): after `limit` cycles without a valid command the holding
  brakes engage and every joint is held; the first valid command releases them;
- invalid commands (wrong length, NaN or Inf, a stamp that does not answer the current state) are
  rejected by `check_command` and counted by the caller; the previous command stays applied.
"""
from dataclasses import dataclass

import numpy as np

from ftc_core.plant import Plant


@dataclass(frozen=True)
class JointSample:
    """What the drive reports at t_k: the encoder reading and, for the record, the truth."""

    step: int
    t: float
    q_meas: np.ndarray     # encoder position [rad]
    dq_meas: np.ndarray    # count-difference velocity [rad/s]
    effort: np.ndarray     # command applied over [t_{k-1}, t_k) after saturation [N m]
    q: np.ndarray          # true position [rad]
    dq: np.ndarray         # true velocity [rad/s]
    tau_applied: np.ndarray  # torque truly applied over the last period, at its start [N m]


class SimulatedDrive:
    """Plant + encoders + end stops of the arm, stepped once per control period.

    dynamics: the plant's RobotDynamics (with its model error); faults: the FaultSet the drive
    applies; encoder: an Encoder sampled every period; dt: period [s].
    """

    def __init__(self, dynamics, faults, encoder, dt, substeps=1):
        self.plant = Plant(dynamics, faults, dt, substeps)
        self.encoder = encoder
        self.dt = float(dt)
        self.lower = np.asarray(dynamics.position_lower, dtype=float)
        self.upper = np.asarray(dynamics.position_upper, dtype=float)
        self.reset(np.zeros(dynamics.n))

    def reset(self, q0, dq0=None):
        """Start at rest (or dq0) at q0, t = 0, encoders homed at q0."""
        self.plant.reset(q0, dq0)
        self.encoder.reset(self.plant.q)
        self.step_index = 0
        n = self.plant.q.size
        self.effort = np.zeros(n)
        self.tau_applied = np.zeros(n)
        self.position_limit_hit = np.zeros(n, dtype=bool)
        self._measured = self.encoder.measure(self.plant.q, self.plant.dq)

    @property
    def t(self):
        return self.plant.t

    @property
    def brakes(self):
        return self.plant.brakes

    @brakes.setter
    def brakes(self, engaged):
        self.plant.brakes = bool(engaged)

    def sample(self):
        """The drive's report for the current step k (the encoder is read once per step)."""
        q_meas, dq_meas = self._measured
        return JointSample(self.step_index, self.plant.t, q_meas, dq_meas, self.effort.copy(),
                           self.plant.q.copy(), self.plant.dq.copy(), self.tau_applied.copy())

    def apply(self, tau_cmd):
        """Integrate the current period with tau_cmd held; then sample the encoders at t_{k+1}."""
        self.tau_applied = self.plant.step(tau_cmd)
        self.effort = np.clip(tau_cmd, -self.plant.torque_limit, self.plant.torque_limit)
        self._end_stops()
        self.step_index += 1
        self._measured = self.encoder.measure(self.plant.q, self.plant.dq)

    def _end_stops(self):
        q, dq = self.plant.q, self.plant.dq
        below, above = q < self.lower, q > self.upper
        if below.any() or above.any():
            q[below], q[above] = self.lower[below], self.upper[above]
            dq[below] = np.maximum(dq[below], 0.0)
            dq[above] = np.minimum(dq[above], 0.0)
            self.position_limit_hit |= below | above


def check_command(tau, n):
    """None if tau is a valid torque command for n joints, else the reason it is rejected."""
    tau = np.asarray(tau, dtype=float)
    if tau.shape != (n,):
        return f'expected {n} efforts, got {tau.size}'
    if not np.all(np.isfinite(tau)):
        return f'non-finite effort {tau.tolist()}'
    return None


class CommandWatchdog:
    """Counts cycles without a valid command; brakes engage after `limit` of them in a row."""

    def __init__(self, limit):
        if int(limit) != limit or limit < 1:
            raise ValueError(f'watchdog limit must be an integer >= 1 cycles, got {limit}')
        self.limit = int(limit)
        self.missed_in_a_row = 0

    def cycle(self, got_valid_command):
        """Record one cycle; returns True while the brakes must be engaged."""
        self.missed_in_a_row = 0 if got_valid_command else self.missed_in_a_row + 1
        return self.missed_in_a_row >= self.limit
