"""The controller's work for one control step, without ROS: trajectory, law, fallback, switching.

The controller node (ftc_controller) and the offline simulator both call `Controller.command`
once per step k with the encoder reading y_k and the newest filtered fault estimate (that of step
k-1, docs/architecture.md), so they compute the same torques.

- Laws: PFTC-SMC (Eq. 48), AFTC-SMC (Eq. 46-47), AFTC-SSMC (Eq. 25), from one gain preset
  (gains.py). A gain set is checked when it is created (static conditions, Theorem 2) and the
  sampled closed loop is checked at the sample time over a grid of configurations
  (`validate_closed_loop`); a set that fails is refused with the reason and nothing changes.
- Fallback: without a fault estimate (`phi_hat_filtered=None`: the observer is gone or late) the
  law runs without compensation, which is PFTC-SMC, and `estimate_used` says so.
- Bumpless transfer: a switch of law or preset, or the compensation dropping out or coming back,
  would step the torque (the laws differ in memoryless terms, control_laws.py). At the sample of
  the change the controller takes offset = tau_before - tau_after, the difference between what the
  old and the new configuration command at that sample, and adds offset * exp(-(t - t_change) / T)
  to the new output, so the torque is continuous and the new law takes over with time constant T.
  Switching to AFTC-SSMC starts its xi integral at 0.
"""
from dataclasses import dataclass

import numpy as np

from ftc_core.control_laws import LAWS, LawState, SlidingModeLaw
from ftc_core.gains import (GainError, configuration_grid, mass_matrices_at,
                            validate_closed_loop)

DEFAULT_SWITCH_TIME_CONSTANT = 0.05  # s: 25 samples at 500 Hz, short next to the trajectories


@dataclass(frozen=True)
class Command:
    """What the controller produced for one step."""

    step: int
    t: float
    tau: np.ndarray          # torque command [N m], bumpless offset included
    law: str
    estimate_used: bool
    state: LawState          # e, de, eps, xi, xi_integral, s, tau_ob
    qd: np.ndarray           # desired position [rad]
    dqd: np.ndarray          # desired velocity [rad/s]


class Controller:
    """Sliding mode controller on the nominal model following one trajectory.

    model: nominal RobotDynamics; trajectory: an object with evaluate(t) -> (qd, dqd, qdd);
    preset: a gains.GainPreset; law: one of LAWS; dt: sample time [s].
    """

    def __init__(self, model, trajectory, preset, law, dt,
                 switch_time_constant=DEFAULT_SWITCH_TIME_CONSTANT):
        if not switch_time_constant > 0:
            raise ValueError(f'switch_time_constant must be > 0 s, got {switch_time_constant}')
        self.model = model
        self.trajectory = trajectory
        self.dt = float(dt)
        self.switch_time_constant = float(switch_time_constant)
        self._decay = np.exp(-self.dt / self.switch_time_constant)
        self.preset = None
        self._law = None
        self._passed = set()          # (EsoGains, ControllerGains) that passed check() here
        self.configure(preset, law)
        self._offset = np.zeros(model.n)
        self._bumpless = False        # an offset was taken since reset (else it is exactly 0)
        self._pending = None          # the law that was active before an unapplied change
        self._last_used = None        # whether the last command used the estimate
        self._last_tau_ob = None

    @property
    def law(self):
        return self._law.law

    def check(self, preset, law):
        """Raise GainError unless `law` of `preset` is a valid set for this loop at dt.

        The sampled-loop check takes about 0.1 s (a stall of 50 periods at 500 Hz), so a gain set
        that passed is remembered: checking it again (switching back to it) costs nothing. The
        result depends only on the gains, since the model, trajectory and dt are fixed.
        """
        if law not in LAWS:
            raise GainError(f'unknown controller {law!r}; expected one of {", ".join(LAWS)}')
        if law not in preset.controllers:
            raise GainError(f'preset {preset.name!r} has no gains for {law}')
        key = (preset.eso, preset.controllers[law])
        if key in self._passed:
            return
        configurations = configuration_grid(self.model.position_lower,
                                            self.model.position_upper)
        configurations.append(self.trajectory.evaluate(0.0)[0])
        validate_closed_loop(preset.eso, preset.controllers[law],
                             mass_matrices_at(self.model, configurations), self.dt,
                             where=f'{preset.name}.controllers.{law}')
        self._passed.add(key)

    def configure(self, preset, law):
        """Switch to `law` of `preset` (validated first; bumpless from the next command)."""
        self.check(preset, law)
        if self._law is not None:
            self._pending = self._pending or self._law
        self.preset = preset
        self._law = SlidingModeLaw(preset.controllers[law], self.dt, self.model.n)

    def reset(self):
        """Forget the integral, any bumpless offset and pending change."""
        self._law.reset()
        self._offset[:] = 0.0
        self._bumpless = False
        self._pending = None
        self._last_used = None

    def command(self, step, t, q_meas, dq_meas, phi_hat_filtered):
        """Torque for step k from y_k and the newest estimate (None: run uncompensated)."""
        qd, dqd, qdd = self.trajectory.evaluate(t)
        phi = np.zeros(self.model.n) if phi_hat_filtered is None else phi_hat_filtered
        tau, state = self._law.compute(q_meas, dq_meas, qd, dqd, qdd, phi, self.model)
        used = state.estimate_used and phi_hat_filtered is not None
        if not used and state.estimate_used:
            tau = tau - state.tau_ob
            state = state._replace(tau_ob=np.zeros(self.model.n), estimate_used=False)
        if self._bumpless:
            self._offset *= self._decay
        if self._pending is not None:
            # With no estimate phi is 0, so the old law is evaluated uncompensated as well.
            before, _ = self._pending.compute(q_meas, dq_meas, qd, dqd, qdd, phi, self.model)
            self._offset += before - tau
            self._pending, self._bumpless = None, True
        elif self._last_used is not None and used != self._last_used:
            # The compensation dropped out (or came back): keep the torque continuous.
            self._offset -= state.tau_ob if used else -self._last_tau_ob
            self._bumpless = True
        self._last_used, self._last_tau_ob = used, state.tau_ob
        if self._bumpless:
            tau = tau + self._offset
        return Command(step, t, tau, self._law.law, used, state, qd, dqd)
