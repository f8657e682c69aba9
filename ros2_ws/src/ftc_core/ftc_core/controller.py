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
- Reconfiguration (`reconfiguration=True`, the default; the paper's scenario presets set it off):
  when the classification that comes with the estimate (the observer's, of step k-1,
  classification.py) names joint i stuck or total_failure, the controller takes joint i out of
  the law from step k on, until reset() or until the classifier releases the joint (its lock
  ended, or its actuator responds again: classification.py, rules 4 and 5), when it comes back
  into the law the same way:
    * the law runs over the remaining joints (control_laws.py, "Reconfiguration": the ring of
      Eq. 18 and 20 over them with their own psi and gamma, joint i's xi integral stopped, its
      e and de in no other joint's synchronisation terms; a stuck joint's acceleration is 0 in
      every row); the new law's xi integrals start at 0, as after a switch of law;
    * joint i's command follows a bounded policy (POLICIES; no windup into a joint that cannot
      follow): `hold` for stuck, tau_i = G_i(q) of the nominal model (Eq. 1: the torque that
      holds the joint where it is) plus the joint's own SMC law limited to +-HOLD_PUSH of its
      torque limit (a bounded push toward its reference: little goes into the lock, and a lock
      that releases lets the joint move at once, which is how the classifier sees the release;
      with G_i alone a joint without gravity, joint 1, stays where friction holds it); `own` for total_failure, joint i's own SMC law outside the ring
      (no integral: memoryless, so bounded by the drive's torque limit without windup). An
      actuator classified as failed may still give part of its torque (a loss or a bias beyond
      its capacity, classification.py); released with zero torque such a joint falls faster
      and its fall reaches the healthy joints (docs/core_models.md sec. 7 has the figures);
    * bumpless for the healthy joints: their torque offset takes tau_before - tau_after at the
      sample of the change and decays as for a switch of law; joint i gets its policy torque at
      once;
    * reported in every Command (`excluded`, `reconfiguration_time`, `reconfiguration_reason`).
  At least one joint stays in the law: a classification of the last remaining joint is reported
  by the observer but not acted on. A switch of law or preset keeps the exclusion.
"""
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ftc_core.classification import FAILED_CLASSES, STUCK, TOTAL_FAILURE
from ftc_core.control_laws import LAWS, LawState, SlidingModeLaw
from ftc_core.dynamics import RobotDynamics
from ftc_core.gains import (ControllerGains, EsoGains, GainError, GainPreset, configuration_grid,
                            mass_matrices_at, validate_closed_loop)
from ftc_core.model_protocol import Vector
from ftc_core.trajectories import Trajectory

DEFAULT_SWITCH_TIME_CONSTANT = 0.05  # s: 25 samples at 500 Hz, short next to the trajectories
# The command of a joint taken out of the ring, by the class it was taken out for (module
# docstring): `hold` its gravity torque, `own` its own SMC law.
POLICIES = {STUCK: 'hold', TOTAL_FAILURE: 'own'}
HOLD_PUSH = 0.05    # of the torque limit: 11.5 N m on joints 1 and 2, 4.75 N m on joint 3


@dataclass(frozen=True)
class Command:
    """What the controller produced for one step."""

    step: int
    t: float
    tau: np.ndarray          # torque command [N m], bumpless offset included
    law: str
    estimate_used: bool
    state: LawState          # e, de, sync_error, xi, xi_integral, s, tau_ob
    qd: np.ndarray           # desired position [rad]
    dqd: np.ndarray          # desired velocity [rad/s]
    excluded: np.ndarray     # (n,) bool: joints out of the law (reconfigured)
    reconfiguration_time: np.ndarray   # (n,) s of the step each was taken out, NaN if not
    reconfiguration_reason: tuple      # per joint: the class it was taken out for, or ''


class Controller:
    """Sliding mode controller on the nominal model following one trajectory.

    model: nominal RobotDynamics; trajectory: an object with evaluate(t) -> (qd, dqd, qdd);
    preset: a gains.GainPreset; law: one of LAWS; dt: sample time [s]; reconfiguration: act on
    a classified stuck or failed joint (module docstring).
    """

    preset: GainPreset
    _law: SlidingModeLaw

    def __init__(self, model: RobotDynamics, trajectory: Trajectory, preset: GainPreset, law: str,
                 dt: float, switch_time_constant: float = DEFAULT_SWITCH_TIME_CONSTANT,
                 reconfiguration: bool = True) -> None:
        if not switch_time_constant > 0:
            raise ValueError(f'switch_time_constant must be > 0 s, got {switch_time_constant}')
        self.model = model
        self.trajectory = trajectory
        self.dt = float(dt)
        self.switch_time_constant = float(switch_time_constant)
        self.reconfiguration = bool(reconfiguration)
        self._clear_reconfiguration()
        self._decay = np.exp(-self.dt / self.switch_time_constant)
        # (EsoGains, ControllerGains) that passed check() here
        self._passed: set[tuple[EsoGains, ControllerGains]] = set()
        self.configure(preset, law)
        self._offset = np.zeros(model.n)
        self._bumpless = False        # an offset was taken since reset (else it is exactly 0)
        # the law that was active before an unapplied change
        self._pending: SlidingModeLaw | None = None
        self._last_used: bool | None = None     # whether the last command used the estimate
        self._last_tau_ob: Vector | None = None

    @property
    def law(self) -> str:
        return self._law.law

    def check(self, preset: GainPreset, law: str) -> None:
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

    def configure(self, preset: GainPreset, law: str) -> None:
        """Switch to `law` of `preset` (validated first; bumpless from the next command)."""
        self.check(preset, law)
        if hasattr(self, '_law'):       # not the first law, set by the constructor
            self._pending = self._pending or self._law
        self.preset = preset
        self._law = self._make_law(law)

    def reset(self) -> None:
        """Forget the integral, any bumpless offset, pending change and reconfiguration."""
        self._clear_reconfiguration()
        if self._law.excluded.any():
            self._law = self._make_law(self._law.law)
        self._law.reset()
        self._offset[:] = 0.0
        self._bumpless = False
        self._pending = None
        self._last_used = None

    def _make_law(self, law: str) -> SlidingModeLaw:
        """`law` of the preset over the joints not excluded (integral 0)."""
        locked = [reason == STUCK for reason in self._reconf_reason]
        return SlidingModeLaw(self.preset.controllers[law], self.dt, self.model.n,
                              self._excluded, locked)

    def _clear_reconfiguration(self) -> None:
        n = self.model.n
        self._excluded = np.zeros(n, dtype=bool)
        self._reconf_time = np.full(n, np.nan)
        self._reconf_reason = ('',) * n

    def _reconfigure(self, t: float, fault_class: Sequence[str]) -> None:
        """Take the joints newly classified as failed out of the law, and those the classifier
        released back in (module docstring)."""
        released = [j for j, kind in enumerate(fault_class)
                    if self._excluded[j] and kind not in FAILED_CLASSES]
        newly = [j for j, kind in enumerate(fault_class)
                 if kind in FAILED_CLASSES and not self._excluded[j]]
        if not newly and not released:
            return
        excluded = self._excluded.copy()
        excluded[released] = False
        for j in newly:
            if excluded.sum() + 1 >= self.model.n:
                break                       # the last joint stays in the law
            excluded[j] = True
        if (excluded == self._excluded).all():
            return
        reason = list(self._reconf_reason)
        for j in released:
            self._reconf_time[j], reason[j] = np.nan, ''
        for j in np.flatnonzero(excluded & ~self._excluded).tolist():
            self._reconf_time[j], reason[j] = t, fault_class[j]
        self._reconf_reason = tuple(reason)
        self._excluded = excluded
        old = self._law
        self._law = self._make_law(old.law)
        self._pending = self._pending or old

    def _hold(self, tau: Vector, law: SlidingModeLaw, q_meas: Vector) -> None:
        """The `hold` policy in place on the law's torque `tau`, for the stuck (locked) joints
        of `law`: G_i(q) plus the joint's own law limited to HOLD_PUSH of its torque limit."""
        j = law.locked_index
        if j.size:
            hold = self.model.gravity(q_meas)[j]
            push = HOLD_PUSH * np.asarray(self.model.torque_limit, dtype=float)[j]
            tau[j] = hold + np.clip(tau[j] - hold, -push, push)

    def command(self, step: int, t: float, q_meas: Vector, dq_meas: Vector,
                phi_hat_filtered: Vector | None,
                fault_class: Sequence[str] | None = None) -> Command:
        """Torque for step k from y_k, the newest estimate (None: run uncompensated) and the
        classification that came with it (per joint, classification.CLASSES; None: none)."""
        if self.reconfiguration and fault_class is not None:
            self._reconfigure(t, fault_class)
        qd, dqd, qdd = self.trajectory.evaluate(t)
        phi = np.zeros(self.model.n) if phi_hat_filtered is None else phi_hat_filtered
        tau, state = self._law.compute(q_meas, dq_meas, qd, dqd, qdd, phi, self.model)
        out = self._law.excluded_index
        self._hold(tau, self._law, q_meas)
        used = state.estimate_used and phi_hat_filtered is not None
        if not used and state.estimate_used:
            tau = tau - state.tau_ob
            state = state._replace(tau_ob=np.zeros(self.model.n), estimate_used=False)
        if self._bumpless:
            self._offset *= self._decay
        if self._pending is not None:
            # With no estimate phi is 0, so the old law is evaluated uncompensated as well.
            before, _ = self._pending.compute(q_meas, dq_meas, qd, dqd, qdd, phi, self.model)
            self._hold(before, self._pending, q_meas)
            self._offset += before - tau
            self._pending, self._bumpless = None, True
        elif self._last_used is not None and used != self._last_used:
            # The compensation dropped out (or came back): keep the torque continuous.
            assert self._last_tau_ob is not None     # set with _last_used
            self._offset -= state.tau_ob if used else -self._last_tau_ob
            self._bumpless = True
        self._last_used, self._last_tau_ob = used, state.tau_ob
        if self._bumpless:
            self._offset[out] = 0.0         # an excluded joint gets its policy torque exactly
            tau = tau + self._offset
        return Command(step, t, tau, self._law.law, used, state, qd, dqd, self._excluded.copy(),
                       self._reconf_time.copy(), self._reconf_reason)
