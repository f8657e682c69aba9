"""The observer's work for one control step, without ROS: ESO, filter, torque estimate, detection.

The observer node (ftc_observer) and the offline simulator both call `FaultObserver.update` once
per step k with the encoder position q_k and the torque the drive applied over [t_{k-1}, t_k)
(docs/architecture.md), so they compute the same estimates:

    phi_hat_k           ESO of Eq. 10 (eso.py)
    phi_hat_filtered_k  low-pass filter of Eq. 54
    torque_estimate_k   -M(q_k) phi_hat_filtered_k [N m], the estimate of zeta (Eq. 8), which
                        is the compensation tau_ob of Eq. 25 and what detection watches
    detected_k          per-joint threshold detection (Figs. 10, 13; detection.py)
    fault_class_k       per-joint kind of the detected fault, with the time and margin of its
                        decision (classification.py)

The first sample has no period before it: it homes the ESO at q_0 (x2_hat = 0, phi_hat = 0) and
the estimate of step 0 is zero (`reset(initial_error)` offsets that homing).

Loop faults are not actuator faults. The ESO is exact only for a period in which the arm was
driven by the torque it is given. That holds for a late period (the drive applied a late answer
or the previous command and reports it as the effort) and a saturated one (the effort is the
clipped command). It does not hold for an *unobserved* period:
- a braked period: the holding brakes held the joints, no commanded torque acted, and the drive
  reports its effort as NaN (ftc_core.drive); the brake's torque is not the actuators';
- a period whose state the observer never received (`period_valid=False`, a gap in the steps).
Rule: an unobserved period does not advance the ESO or the filter. At the next sample the ESO is
re-homed at the measurement (x1_hat = q_meas, x2_hat = dq_meas) and keeps phi_hat (the fault it
estimates has not gone away), and detection is suspended during the unobserved periods and for
`settle_time` after the last one: the run counters restart and no joint is newly detected, since
the estimate re-converges and the arm, released, moves faster than in any calibration run.
Joints already detected stay detected. `Estimate.suspended` says which steps were suspended.

A late period is accounted for exactly in the estimate: the effort is the torque the drive
applied, whether a late answer (up to the driver's max_command_age, 2 periods by default) or the
previous command held. A late answer only adds a period or two of loop delay, which left
detection untouched offline (tests/core/test_fault_observer.py). A *held* period is different:
the controller did not answer for longer than that (starved of CPU), and when its answer comes
the arm has drifted, so the sliding mode law acts hard and saturates. Over such a violent,
saturated transient the ESO's model of the period (f_hat held at its start) is not exact, and
its estimate left the bands on healthy joints (9 N m on joint_1, band 3 N m, seen in a realtime
run on a loaded machine). So a held or braked period reported by the drive
(`note_loop_fault(step)`, from its DriverStatus: command_held, brakes_engaged) suspends
detection for `settle_time` as well; the ESO runs on. A loop that stays degraded (a starved
controller holds every few tens of periods) would keep detection suspended for good, so during
a suspension that follows observed periods a joint is still detected once its estimate has
stayed outside the band for `suspended_persistence_time` (0.5 s, against 10 ms normally): the
transients after held periods are shorter, a real fault is not.

The classifier (classification.py) takes no decision on an unobserved or braked period, nor
while detection is suspended (the loop-fault rule above), and for its own settle window after.

The batch axis. `BatchFaultObserver` is the one implementation, for N runs of n joints at once
on one shared BatchDynamics of the nominal model: its update takes q_meas and tau_prev (N, n)
and period_valid (N,), every run has its own gains, bands and loop-fault state, and it returns a
`BatchEstimate` of arrays (N, n) (the classes as codes into classification.CLASSES). All runs
take their first sample at the same step. `FaultObserver`, which the observer node and the
single-case simulator use on (n,) vectors, is its N = 1 case and returns an `Estimate`.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ftc_core.classification import BatchClassifier, ClassificationSettings, FaultClassifier
from ftc_core.detection import BatchDetector
from ftc_core.dynamics import BatchDynamics, RobotDynamics
from ftc_core.eso import BatchEso, BatchLowPassFilter, ExtendedStateObserver, torque_equivalent
from ftc_core.gains import DetectionSettings, EsoGains
from ftc_core.model_protocol import Vector

# s of detection hold-off after an unobserved period: the slowest ESO pole of the experiment
# gains (-10.7 rad/s, eso.py) decays to 1/e in 93 ms and the filter's 39 ms lag follows. On the
# exp_single_fault trajectory with AFTC-SSMC and no fault, a 0.5 s brake window at t = 2, 5 s
# peaked after the hold-off at 1.08 / 0.59 of 3 / 13 / 9 N m bands with 0.1 s, 0.76 / 0.59 with
# 0.2 s and 0.68 / 0.59 with 0.3 s (tests/core/test_fault_observer.py checks 0.3 s).
DEFAULT_SETTLE_TIME = 0.3
DEFAULT_SUSPENDED_PERSISTENCE_TIME = 0.5   # s outside the band that detects while suspended


@dataclass(frozen=True)
class Estimate:
    """The observer's output for one step (all arrays (n,))."""

    step: int
    t: float
    phi_hat: np.ndarray
    phi_hat_filtered: np.ndarray
    torque_estimate: np.ndarray
    detected: np.ndarray
    detection_time: np.ndarray   # s, NaN while not detected
    isolated_joint: int          # 0-based, -1 if none
    fault_class: tuple[str, ...]     # per joint, one of classification.CLASSES
    class_time: tuple[float, ...]    # s of each joint's classification decision, NaN while none
    class_margin: tuple[float, ...]  # margin of that decision's test, NaN while none
    suspended: bool = False      # detection suspended: an unobserved period or its settle time


class BatchEstimate(NamedTuple):
    """The observer's output for one step of N runs: arrays (N, n) unless said otherwise. They
    are the observer's own state arrays, valid until its next update: copy what you keep."""

    step: int
    t: float
    phi_hat: np.ndarray
    phi_hat_filtered: np.ndarray
    torque_estimate: np.ndarray
    detected: np.ndarray         # bool
    detection_time: np.ndarray   # s, NaN while not detected
    isolated_joint: np.ndarray   # (N,) 0-based, -1 if none
    fault_class: np.ndarray      # int, indices into classification.CLASSES
    class_time: np.ndarray       # s of each decision, NaN while none
    class_margin: np.ndarray     # margin of that decision's test, NaN while none
    suspended: np.ndarray        # (N,) bool: detection suspended


def _per_run(values: object, batch: int, what: str) -> list:
    """One settings object for every run, or a sequence of `batch` of them."""
    if not isinstance(values, Sequence):
        return [values] * batch
    if len(values) != batch:
        raise ValueError(f'{what}: need one or {batch} (one per run), got {len(values)}')
    return list(values)


class BatchFaultObserver:
    """ESO + filter + detection + classification of N runs on the nominal model.

    dynamics: the BatchDynamics of the nominal model (shared); eso: an EsoGains, or one per run;
    detection: a DetectionSettings (thresholds [N m] and persistence), or one per run; dt: sample
    time [s]; batch: N; classification: a ClassificationSettings (default: its defaults);
    actuator_limits: the drive saturates the command to the model's torque limits (the
    classification's no-response test looks for a saturated command; False: it never runs).
    """

    def __init__(self, dynamics: BatchDynamics, eso: EsoGains | Sequence[EsoGains],
                 detection: DetectionSettings | Sequence[DetectionSettings], dt: float,
                 batch: int, settle_time: float = DEFAULT_SETTLE_TIME,
                 suspended_persistence_time: float = DEFAULT_SUSPENDED_PERSISTENCE_TIME,
                 classification: ClassificationSettings | None = None,
                 actuator_limits: bool = True) -> None:
        for name, value in (('settle_time', settle_time),
                            ('suspended_persistence_time', suspended_persistence_time)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0 s, got {value}')
        n = dynamics.n
        self.dynamics, self.n, self.batch = dynamics, n, batch
        esos = _per_run(eso, batch, 'eso')
        dets = _per_run(detection, batch, 'detection')
        lower = np.array([d.lower for d in dets], dtype=float)
        upper = np.array([d.upper for d in dets], dtype=float)
        persistence = np.array([[d.persistence] for d in dets])
        self.suspended_persistence = np.maximum(persistence,
                                                round(suspended_persistence_time / dt))
        self.settle_steps = round(settle_time / dt)
        self.eso = BatchEso([e.alpha for e in esos], [e.eps for e in esos], dt, n, batch)
        self.filter = BatchLowPassFilter([e.v for e in esos], n, batch)
        self.detector = BatchDetector(lower, upper, n, batch, persistence)
        self.classifier = BatchClassifier(
            lower, upper, dt, n, batch, classification,
            dynamics.dynamics.drive_train.joint_peak_torque if actuator_limits else None)
        self._suspended_until = np.full(batch, -1)   # last step of the detection hold-off
        self._unobserved_until = np.full(batch, -1)  # last step of the hold-off after an
        #                                              unobserved period
        self.unobserved_periods = np.zeros(batch, dtype=np.int64)   # periods excluded
        self.loop_faults = np.zeros(batch, dtype=np.int64)          # degraded periods noted
        self._none_suspended = np.zeros(batch, dtype=bool)
        self._none_suspended.setflags(write=False)
        self.reset()

    def reset(self, initial_error: ArrayLike | None = None) -> None:
        """Start over: the next update is the first sample of every run.

        initial_error: None (the ESO is homed at the true state of a start at rest: x1_hat = q_0,
        x2_hat = 0), or offsets [rad, rad/s] (2, n) or per run (2, N, n) added to x1_hat and
        x2_hat at that homing, an ESO that does not start at the true state (the initial observer
        error the high gains of Eq. 10 amplify into the peaking of Fig. 2b).
        """
        self.filter.reset()
        self.detector.reset()
        self._initial_error = None if initial_error is None else np.asarray(initial_error, float)
        self.classifier.reset()
        self._started = False
        self._suspended_until.fill(-1)
        self._unobserved_until.fill(-1)
        self._last_suspended = -1       # max of _suspended_until: no run suspended after it
        self.unobserved_periods.fill(0)
        self.loop_faults.fill(0)

    def note_loop_fault(self, step: int, runs: NDArray[np.bool_] | None = None) -> None:
        """The period ending at state `step` was a loop fault (held or braked, as the drive
        reports it) in `runs` (N,) bool (default: all): suspend their detection until
        `settle_time` after it."""
        runs = np.ones(self.batch, dtype=bool) if runs is None else runs
        self.loop_faults[runs] += 1
        self._suspend(runs, step)

    def _suspend(self, runs: NDArray[np.bool_], step: int) -> None:
        until = self._suspended_until
        until[runs] = np.maximum(until[runs], step + self.settle_steps)
        self._last_suspended = max(self._last_suspended, step + self.settle_steps)

    def update(self, step: int, t: float, q_meas: NDArray[np.floating],
               tau_prev: NDArray[np.floating], dq_meas: NDArray[np.floating] | None = None,
               period_valid: bool | NDArray[np.bool_] = True) -> BatchEstimate:
        """Advance every run to step k with q_k and the torque applied over [t_{k-1}, t_k)
        (N, n).

        period_valid (N,) or one for all, False: the period [t_{k-1}, t_k) of that run was not
        observed (the caller missed states); a non-finite tau_prev (a braked period) counts the
        same. dq_meas (N, n), the measured velocity, re-homes the ESO after such a period (0 if
        not given).
        """
        eso, filt = self.eso, self.filter
        phi: np.ndarray
        phi_f: np.ndarray
        finite = False                           # every tau_prev known finite
        if not self._started:
            eso.reset(q_meas)
            if self._initial_error is not None:
                eso.x1 += self._initial_error[0]
                eso.x2 += self._initial_error[1]
            self._started = True
            phi = eso.phi
            phi_f = filt.update(phi)
        else:
            known = np.isfinite(tau_prev)
            finite = np.count_nonzero(known) == known.size
            if finite and (period_valid is True or np.count_nonzero(period_valid) == self.batch):
                phi = eso.update(q_meas, tau_prev, self.dynamics)
                phi_f = filt.update(phi)
            else:
                phi, phi_f = self._unobserved(step, q_meas, tau_prev, dq_meas,
                                              ~(known.all(axis=1) & period_valid))
        torque = torque_equivalent(self.dynamics, q_meas, phi_f)
        if step > self._last_suspended:          # the common case: no run suspended
            suspended = self._none_suspended
            detected = self.detector.update(t, torque)
            classify = period_valid
        else:
            suspended = step <= self._suspended_until
            # observed, but after a held or braked period: the longer persistence; unobserved,
            # or re-converging after one: held
            held = suspended & (self._unobserved_until >= step)
            persistence = np.where(suspended[:, None], self.suspended_persistence,
                                   self.detector.persistence)
            detected = self.detector.update(t, torque, persistence, held)
            classify = period_valid & ~suspended
        codes = self.classifier.update(t, q_meas, tau_prev, torque, detected, classify, finite)
        c = self.classifier
        return BatchEstimate(step, t, phi, phi_f, torque, detected,
                             self.detector.detection_time, self.detector.isolated,
                             codes, c.time, c.margin, suspended)

    def _unobserved(self, step: int, q_meas: NDArray[np.floating], tau_prev: NDArray[np.floating],
                    dq_meas: NDArray[np.floating] | None,
                    unobserved: NDArray[np.bool_]) -> tuple[np.ndarray, np.ndarray]:
        """The step of a batch in which the runs `unobserved` (N,) had a period the observer did
        not see: the others advance; these keep phi_hat and the filter, and re-home the ESO at
        the measurement (module docstring)."""
        eso, filt = self.eso, self.filter
        kept_phi, kept_y = eso.phi[unobserved], filt.y[unobserved]
        if np.count_nonzero(unobserved) < self.batch:
            # the others advance (the unobserved runs' efforts may be NaN: not passed on)
            filt.update(eso.update(q_meas, np.where(unobserved[:, None], 0.0, tau_prev),
                                   self.dynamics))
        eso.phi[unobserved], filt.y[unobserved] = kept_phi, kept_y
        eso.rehome(unobserved, q_meas, np.zeros_like(q_meas) if dq_meas is None else dq_meas)
        self.unobserved_periods[unobserved] += 1
        self._suspend(unobserved, step)
        self._unobserved_until[unobserved] = step + self.settle_steps
        return eso.phi, filt.y


class FaultObserver:
    """ESO + filter + detection + classification on the nominal model: the N = 1 case of
    BatchFaultObserver on (n,) vectors, returning an Estimate.

    model: the nominal RobotDynamics; eso: ftc_core.gains.EsoGains; detection: a
    ftc_core.gains.DetectionSettings (thresholds [N m] and persistence); dt: sample time [s];
    classification: a classification.ClassificationSettings (default: its defaults);
    actuator_limits: the drive saturates the command to the model's torque limits (the
    classification's no-response test looks for a saturated command; False: it never runs).
    `eso` and `classifier` are (n,) views of the batch's ESO and classifier.
    """

    def __init__(self, model: RobotDynamics, eso: EsoGains, detection: DetectionSettings,
                 dt: float, settle_time: float = DEFAULT_SETTLE_TIME,
                 suspended_persistence_time: float = DEFAULT_SUSPENDED_PERSISTENCE_TIME,
                 classification: ClassificationSettings | None = None,
                 actuator_limits: bool = True) -> None:
        self.model = model
        self.batch = BatchFaultObserver(BatchDynamics(model), eso, detection, dt, 1,
                                        settle_time, suspended_persistence_time,
                                        classification, actuator_limits)
        self.settle_steps = self.batch.settle_steps
        self.suspended_persistence = int(self.batch.suspended_persistence[0, 0])
        self.eso = ExtendedStateObserver.of(self.batch.eso)
        self.classifier = FaultClassifier.of(self.batch.classifier)
        self._row = (1, model.n)

    @property
    def unobserved_periods(self) -> int:
        """Periods excluded since reset."""
        return int(self.batch.unobserved_periods[0])

    @property
    def loop_faults(self) -> int:
        """Degraded periods noted since reset."""
        return int(self.batch.loop_faults[0])

    def reset(self, initial_error: ArrayLike | None = None) -> None:
        """Start over (BatchFaultObserver.reset; initial_error: None or (2, n))."""
        self.batch.reset(initial_error)

    def note_loop_fault(self, step: int) -> None:
        """The period ending at state `step` was a loop fault (held or braked, as the drive
        reports it): suspend detection until `settle_time` after it."""
        self.batch.note_loop_fault(step)

    def update(self, step: int, t: float, q_meas: Vector, tau_prev: Vector,
               dq_meas: Vector | None = None, period_valid: bool = True) -> Estimate:
        """Advance to step k with q_k and the torque applied over [t_{k-1}, t_k).

        period_valid=False: the period [t_{k-1}, t_k) was not observed (the caller missed
        states); a non-finite tau_prev (a braked period) counts the same. dq_meas (the measured
        velocity) re-homes the ESO after such a period (0 if not given).
        """
        row = self._row
        est = self.batch.update(step, t, np.asarray(q_meas, dtype=float).reshape(row),
                                np.asarray(tau_prev, dtype=float).reshape(row),
                                None if dq_meas is None else np.reshape(dq_meas, row),
                                period_valid)
        kind, when, margin = self.classifier.result()
        return Estimate(step, t, est.phi_hat[0].copy(), est.phi_hat_filtered[0].copy(),
                        est.torque_estimate[0], est.detected[0].copy(),
                        est.detection_time[0].copy(), int(est.isolated_joint[0]),
                        kind, when, margin, bool(est.suspended[0]))
