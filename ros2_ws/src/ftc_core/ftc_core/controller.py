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

Batch axis: `BatchController` does this for N runs at once (N fixed when it is built): the
measured state, the estimate and the command are (N, n) arrays, each run has its own law and
preset (`configure(..., runs)`), its own estimate availability, reconfiguration (the
classification as an (N, n) int array of indices into classification.CLASSES), bumpless offset
and pending change, all as per-run masks, over one BatchSlidingModeLaw and one batch dynamics
shared by the runs (ftc_core.dynamics.BatchDynamics). `Controller` is its N = 1 case on (n,)
arrays, with the names and strings of its Command; the nodes and the offline simulator use it.
"""
from collections.abc import Sequence
import copy
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np
from numpy.typing import ArrayLike

from ftc_core.classification import CLASSES, FAILED_CLASSES, NONE, STUCK, TOTAL_FAILURE
from ftc_core.control_laws import LAWS, BatchModel, BatchSlidingModeLaw, LawState, batch_model
from ftc_core.dynamics import RobotDynamics
from ftc_core.gains import (GainError, GainPreset, configuration_grid,
                            mass_matrices_at, validate_closed_loop)
from ftc_core.model_protocol import Vector
from ftc_core.trajectories import Trajectory

DEFAULT_SWITCH_TIME_CONSTANT = 0.05  # s: 25 samples at 500 Hz, short next to the trajectories
# The command of a joint taken out of the ring, by the class it was taken out for (module
# docstring): `hold` its gravity torque, `own` its own SMC law.
POLICIES = {STUCK: 'hold', TOTAL_FAILURE: 'own'}
HOLD_PUSH = 0.05    # of the torque limit: 11.5 N m on joints 1 and 2, 4.75 N m on joint 3
_FAILED = np.array([kind in FAILED_CLASSES for kind in CLASSES])   # by class index
_CODE = {kind: i for i, kind in enumerate(CLASSES)}
_STUCK = _CODE[STUCK]


class BatchControllerModel(BatchModel, Protocol):
    """What the batch controller asks of the dynamics: the law's terms and G(q) (the hold
    policy), on (N, n) arrays (ftc_core.dynamics.BatchDynamics)."""

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G(q) of Eq. 1 [N m]."""
        ...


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


class BatchCommand(NamedTuple):
    """What the batch controller produced for one step, per run (N, n) unless said."""

    step: int
    t: float
    tau: np.ndarray          # torque command [N m], bumpless offset included
    law: tuple               # (N,) law names
    estimate_used: np.ndarray          # (N,) bool
    state: LawState          # (N, n) arrays, estimate_used (N,)
    qd: np.ndarray           # desired position [rad], (n,) or (N, n) as the trajectory gives
    dqd: np.ndarray          # desired velocity [rad/s], likewise
    excluded: np.ndarray     # bool: joints out of the law (reconfigured)
    reconfiguration_time: np.ndarray   # s of the step each was taken out, NaN if not
    reconfiguration_reason: np.ndarray  # int index into CLASSES of the class it was taken
    # out for (that of NONE for a joint in the law)


# (mass matrices, dt, EsoGains, ControllerGains) that passed check_gains
_PASSED: set[tuple] = set()


def check_gains(model: RobotDynamics, trajectory: Trajectory, preset: GainPreset, law: str,
                dt: float) -> None:
    """Raise GainError unless `law` of `preset` is a valid set for the loop of `model` following
    `trajectory` at sample time dt.

    The sampled-loop check takes about 0.1 s (a stall of 50 periods at 500 Hz), so a gain set
    that passed is remembered for the process: checking it again (switching back to it, or
    another run with it) costs nothing.
    """
    if law not in LAWS:
        raise GainError(f'unknown controller {law!r}; expected one of {", ".join(LAWS)}')
    if law not in preset.controllers:
        raise GainError(f'preset {preset.name!r} has no gains for {law}')
    configurations = configuration_grid(model.position_lower, model.position_upper)
    configurations.extend(np.unique(np.atleast_2d(trajectory.evaluate(0.0)[0]), axis=0))
    masses = mass_matrices_at(model, configurations)    # what the check depends on, 30 us
    key = (np.asarray(masses).tobytes(), float(dt), preset.eso, preset.controllers[law])
    if key in _PASSED:
        return
    validate_closed_loop(preset.eso, preset.controllers[law], masses, dt,
                         where=f'{preset.name}.controllers.{law}')
    _PASSED.add(key)


class BatchController:
    """Sliding mode controllers on the nominal model, one per run, following a trajectory.

    model: nominal RobotDynamics (limits, gain check); dynamics: the terms of Eq. 1 on (N, n)
    arrays (inverse_dynamics, mass_times, gravity: ftc_core.dynamics.BatchDynamics, shared);
    trajectory: evaluate(t) -> (qd, dqd, qdd), (n,) or (N, n) each; presets, laws: one per run
    (gains.GainPreset, one of LAWS); dt: sample time [s] shared by the runs; reconfiguration:
    act on a classified stuck or failed joint (module docstring), one bool for all runs.
    Each distinct gain set is checked once (`check`).
    """

    def __init__(self, model: RobotDynamics, dynamics: BatchControllerModel, trajectory: Trajectory,
                 presets: Sequence[GainPreset], laws: Sequence[str], dt: float,
                 switch_time_constant: float = DEFAULT_SWITCH_TIME_CONSTANT,
                 reconfiguration: bool = True) -> None:
        if not switch_time_constant > 0:
            raise ValueError(f'switch_time_constant must be > 0 s, got {switch_time_constant}')
        if len(presets) != len(laws) or not laws:
            raise ValueError(f'need one preset per law and at least one run, got {len(presets)} '
                             f'presets and {len(laws)} laws')
        self.model, self.dynamics, self.trajectory = model, dynamics, trajectory
        self.N, self.n = len(laws), model.n
        self.dt = float(dt)
        self.switch_time_constant = float(switch_time_constant)
        self.reconfiguration = bool(reconfiguration)
        self._decay = np.exp(-self.dt / self.switch_time_constant)
        self._push = HOLD_PUSH * np.asarray(model.torque_limit, dtype=float)
        for preset, law in zip(presets, laws):
            self.check(preset, law)
        self.presets = list(presets)
        self._law = BatchSlidingModeLaw([p.controllers[law] for p, law in zip(presets, laws)],
                                        self.dt, self.n)
        self._clear_reconfiguration()
        self._offset = np.zeros((self.N, self.n))
        self._bumpless = False        # an offset was taken since reset (else it is exactly 0)
        # the law as it was before an unapplied change, and the runs that changed
        self._pending: BatchSlidingModeLaw | None = None
        self._pending_runs = np.zeros(self.N, dtype=bool)
        self._last_used: np.ndarray | None = None   # (N,) whether the last command used it
        self._last_tau_ob = np.zeros((self.N, self.n))

    @property
    def laws(self) -> tuple:
        """The law of each run."""
        return tuple(self._law.laws)

    def check(self, preset: GainPreset, law: str) -> None:
        """Raise GainError unless `law` of `preset` is a valid set for this loop at dt
        (`check_gains`)."""
        check_gains(self.model, self.trajectory, preset, law, self.dt)

    def configure(self, preset: GainPreset, law: str, runs: ArrayLike | None = None) -> None:
        """Switch runs `runs` (indices, default all) to `law` of `preset` (validated first;
        bumpless from the next command; their xi integrals start at 0, the exclusion is kept)."""
        self.check(preset, law)
        runs = np.arange(self.N) if runs is None else np.asarray(runs, dtype=int).reshape(-1)
        self._snapshot(runs)
        for r in runs.tolist():
            self.presets[r] = preset
        self._law.set_gains(runs, [preset.controllers[law]] * runs.size)
        self._law.reset(runs=runs)

    def reset(self) -> None:
        """Forget the integrals, any bumpless offset, pending change and reconfiguration."""
        self._clear_reconfiguration()
        self._law.set_ring(np.arange(self.N), self._excluded, self._excluded)
        self._law.reset()
        self._offset[:] = 0.0
        self._bumpless = False
        self._pending = None
        self._pending_runs[:] = False
        self._last_used = None

    def _snapshot(self, runs: np.ndarray) -> None:
        """Keep the law as it is before runs `runs` change (the first change since the last
        command: the bumpless offset is taken against it)."""
        if self._pending is None:
            self._pending = copy.deepcopy(self._law)
        self._pending_runs[runs] = True

    def _clear_reconfiguration(self) -> None:
        self._excluded = np.zeros((self.N, self.n), dtype=bool)
        self._reconf_time = np.full((self.N, self.n), np.nan)
        self._reconf_reason = np.full((self.N, self.n), _CODE[NONE])

    def _reconfigure(self, t: float, fault_class: np.ndarray) -> None:
        """Take the joints newly classified as failed out of the law, and those the classifier
        released back in, per run (module docstring)."""
        failed = _FAILED.take(fault_class)
        if not np.count_nonzero(failed != self._excluded):
            return
        changed = []
        # copy on write: the arrays handed out in earlier commands stay as they were
        self._excluded, self._reconf_time = self._excluded.copy(), self._reconf_time.copy()
        self._reconf_reason = self._reconf_reason.copy()
        for r in np.flatnonzero((failed != self._excluded).any(axis=1)).tolist():
            old = self._excluded[r].copy()
            excluded = old & failed[r]                   # the released joints come back
            for j in np.flatnonzero(failed[r] & ~old).tolist():
                if np.count_nonzero(excluded) + 1 >= self.n:
                    break                       # the last joint stays in the law
                excluded[j] = True
            if (excluded == old).all():
                continue
            released, newly = old & ~excluded, excluded & ~old
            self._reconf_time[r, released], self._reconf_reason[r, released] = np.nan, _CODE[NONE]
            self._reconf_time[r, newly], self._reconf_reason[r, newly] = t, fault_class[r, newly]
            self._excluded[r] = excluded
            changed.append(r)
        if changed:
            self._snapshot(np.array(changed))
            self._law.set_ring(changed, self._excluded[changed],
                               self._reconf_reason[changed] == _STUCK)
            self._law.reset(runs=changed)

    def _hold(self, tau: np.ndarray, law: BatchSlidingModeLaw, q_meas: np.ndarray) -> None:
        """The `hold` policy in place on the law's torque `tau`, for the stuck (locked) joints
        of `law`: G_i(q) plus the joint's own law limited to HOLD_PUSH of its torque limit."""
        if law.any_locked:
            hold = self.dynamics.gravity(q_meas)
            held = hold + np.minimum(np.maximum(tau - hold, -self._push), self._push)
            np.copyto(tau, held, where=law.locked)

    def command(self, step: int, t: float, q_meas: np.ndarray, dq_meas: np.ndarray,
                phi_hat_filtered: np.ndarray | None, available: np.ndarray | None = None,
                fault_class: np.ndarray | None = None) -> BatchCommand:
        """Torques for step k from y_k ((N, n) each), the newest estimate (N, n) (None: every
        run uncompensated; `available` (N,) bool: the runs that have it, default all) and the
        classification that came with it ((N, n) int indices into CLASSES; None: none)."""
        if self.reconfiguration and fault_class is not None:
            self._reconfigure(t, fault_class)
        qd, dqd, qdd = self.trajectory.evaluate(t)
        law = self._law
        if phi_hat_filtered is None:
            phi = np.zeros((self.N, self.n))
            available = np.zeros(self.N, dtype=bool)
        elif available is None:
            phi = phi_hat_filtered
        else:
            phi = np.where(available[:, None], phi_hat_filtered, 0.0)
        tau, state = law.compute(q_meas, dq_meas, qd, dqd, qdd, phi, self.dynamics)
        self._hold(tau, law, q_meas)
        used = law.use_estimate if available is None else law.use_estimate & available
        if available is not None:
            # no estimate: the law ran with phi = 0, so tau_ob is 0 and tau has none of it
            tau_ob = np.where(used[:, None], state.tau_ob, 0.0)
            state = state._replace(tau_ob=tau_ob, estimate_used=used)
        if self._bumpless:
            self._offset *= self._decay
        runs = None
        if self._pending is not None:
            # With no estimate phi is 0, so the old law is evaluated uncompensated as well.
            before, _ = self._pending.compute(q_meas, dq_meas, qd, dqd, qdd, phi, self.dynamics)
            self._hold(before, self._pending, q_meas)
            runs = self._pending_runs.copy()
            self._offset[runs] += (before - tau)[runs]
            self._pending, self._bumpless = None, True
            self._pending_runs[:] = False
        if self._last_used is not None and used is not self._last_used:
            # The compensation dropped out (or came back): keep the torque continuous.
            switched = used != self._last_used
            if runs is not None:
                switched &= ~runs
            if np.count_nonzero(switched):
                delta = np.where(used[:, None], state.tau_ob, -self._last_tau_ob)
                self._offset[switched] -= delta[switched]
                self._bumpless = True
        self._last_used, self._last_tau_ob = used, state.tau_ob
        if self._bumpless:
            self._offset[self._excluded] = 0.0  # an excluded joint gets its policy torque exactly
            tau = tau + self._offset
        # the reconfiguration arrays are replaced, never changed in place (_reconfigure)
        return BatchCommand(step, t, tau, self.laws, used, state, qd, dqd, self._excluded,
                            self._reconf_time, self._reconf_reason)


class Controller:
    """Sliding mode controller on the nominal model following one trajectory: BatchController
    at N = 1 on (n,) arrays.

    model: nominal RobotDynamics; trajectory: an object with evaluate(t) -> (qd, dqd, qdd);
    preset: a gains.GainPreset; law: one of LAWS; dt: sample time [s]; reconfiguration: act on
    a classified stuck or failed joint (module docstring).
    """

    def __init__(self, model: RobotDynamics, trajectory: Trajectory, preset: GainPreset, law: str,
                 dt: float, switch_time_constant: float = DEFAULT_SWITCH_TIME_CONSTANT,
                 reconfiguration: bool = True) -> None:
        self.batch = BatchController(model, batch_model(model), trajectory, [preset], [law], dt,
                                     switch_time_constant, reconfiguration)
        self.model, self.trajectory = model, trajectory
        self.dt, self.switch_time_constant = self.batch.dt, self.batch.switch_time_constant
        self.reconfiguration = self.batch.reconfiguration
        self._reasons: tuple = ('',) * model.n       # the Command's strings of ...
        self._reasons_of: np.ndarray | None = None   # ... this reason array of the batch
        self._classes: tuple | None = None           # the last classification, as strings
        self._codes: np.ndarray | None = None        # ... and as class indices (1, n)

    @property
    def law(self) -> str:
        return self.batch.laws[0]

    @property
    def preset(self) -> GainPreset:
        return self.batch.presets[0]

    def check(self, preset: GainPreset, law: str) -> None:
        """BatchController.check."""
        self.batch.check(preset, law)

    def configure(self, preset: GainPreset, law: str) -> None:
        """Switch to `law` of `preset` (validated first; bumpless from the next command)."""
        self.batch.configure(preset, law)

    def reset(self) -> None:
        """Forget the integral, any bumpless offset, pending change and reconfiguration."""
        self.batch.reset()

    def command(self, step: int, t: float, q_meas: Vector, dq_meas: Vector,
                phi_hat_filtered: Vector | None,
                fault_class: Sequence[str] | None = None) -> Command:
        """Torque for step k from y_k, the newest estimate (None: run uncompensated) and the
        classification that came with it (per joint, classification.CLASSES; None: none)."""
        n = self.model.n
        codes = None
        if fault_class is not None and self.reconfiguration:   # else the batch ignores it
            classes = tuple(fault_class)
            if classes != self._classes:
                self._classes, self._codes = classes, np.array([[_CODE[c] for c in classes]])
            codes = self._codes
        cmd = self.batch.command(
            step, t, q_meas.reshape(1, n), dq_meas.reshape(1, n),
            None if phi_hat_filtered is None else phi_hat_filtered.reshape(1, n), None, codes)
        st = cmd.state
        if cmd.reconfiguration_reason is not self._reasons_of:
            self._reasons_of = cmd.reconfiguration_reason
            self._reasons = tuple('' if i == _CODE[NONE] else CLASSES[i]
                                  for i in cmd.reconfiguration_reason[0].tolist())
        return Command(step, t, cmd.tau[0], cmd.law[0], bool(cmd.estimate_used[0]),
                       LawState(st.e[0], st.de[0], st.sync_error[0], st.xi[0],
                                st.xi_integral[0], st.s[0], st.tau_ob[0],
                                bool(cmd.estimate_used[0])),
                       cmd.qd, cmd.dqd, cmd.excluded[0], cmd.reconfiguration_time[0],
                       self._reasons)
