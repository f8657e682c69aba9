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
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ftc_core.classification import ClassificationSettings, FaultClassifier
from ftc_core.detection import FaultDetector
from ftc_core.dynamics import RobotDynamics
from ftc_core.eso import ExtendedStateObserver, LowPassFilter, torque_equivalent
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


class FaultObserver:
    """ESO + filter + detection + classification on the nominal model.

    model: the nominal RobotDynamics; eso: ftc_core.gains.EsoGains; detection: a
    ftc_core.gains.DetectionSettings (thresholds [N m] and persistence); dt: sample time [s];
    classification: a classification.ClassificationSettings (default: its defaults);
    actuator_limits: the drive saturates the command to the model's torque limits (the
    classification's no-response test looks for a saturated command; False: it never runs).
    """

    def __init__(self, model: RobotDynamics, eso: EsoGains, detection: DetectionSettings,
                 dt: float, settle_time: float = DEFAULT_SETTLE_TIME,
                 suspended_persistence_time: float = DEFAULT_SUSPENDED_PERSISTENCE_TIME,
                 classification: ClassificationSettings | None = None,
                 actuator_limits: bool = True) -> None:
        for name, value in (('settle_time', settle_time),
                            ('suspended_persistence_time', suspended_persistence_time)):
            if not (math.isfinite(value) and value >= 0.0):
                raise ValueError(f'{name} must be finite and >= 0 s, got {value}')
        self.suspended_persistence = max(detection.persistence,
                                         round(suspended_persistence_time / dt))
        n = model.n
        self.model = model
        self.settle_steps = round(settle_time / dt)
        self.eso = ExtendedStateObserver(eso.alpha, eso.eps, dt, n)
        self.filter = LowPassFilter(eso.v, n)
        self.detector = FaultDetector(detection.lower, detection.upper, detection.persistence)
        self.classifier = FaultClassifier(
            detection.lower, detection.upper, dt, classification,
            model.drive_train.joint_peak_torque if actuator_limits else None)
        self.reset()

    def reset(self, initial_error: ArrayLike | None = None) -> None:
        """Start over: the next update is the first sample.

        initial_error: None (the ESO is homed at the true state of a start at rest: x1_hat = q_0,
        x2_hat = 0), or (2, n) offsets [rad, rad/s] added to x1_hat and x2_hat at that homing, an
        ESO that does not start at the true state (the initial observer error the high gains of
        Eq. 10 amplify into the peaking of Fig. 2b).
        """
        self.filter.reset()
        self.detector.reset()
        self._initial_error = None if initial_error is None else np.asarray(initial_error, float)
        self.classifier.reset()
        self._started = False
        self._suspended_until = -1      # last step of the current detection hold-off
        self._unobserved_until = -1     # last step of the hold-off after an unobserved period
        self.unobserved_periods = 0     # periods excluded since reset
        self.loop_faults = 0            # degraded periods noted since reset

    def note_loop_fault(self, step: int) -> None:
        """The period ending at state `step` was a loop fault (held or braked, as the drive
        reports it): suspend detection until `settle_time` after it."""
        self.loop_faults += 1
        self._suspended_until = max(self._suspended_until, step + self.settle_steps)

    def update(self, step: int, t: float, q_meas: Vector, tau_prev: Vector,
               dq_meas: Vector | None = None, period_valid: bool = True) -> Estimate:
        """Advance to step k with q_k and the torque applied over [t_{k-1}, t_k).

        period_valid=False: the period [t_{k-1}, t_k) was not observed (the caller missed
        states); a non-finite tau_prev (a braked period) counts the same. dq_meas (the measured
        velocity) re-homes the ESO after such a period (0 if not given).
        """
        if not self._started:
            self.eso.reset(q_meas)
            if self._initial_error is not None:
                self.eso.state = self.eso.state + np.vstack([self._initial_error,
                                                             np.zeros(self.model.n)])
            self._started = True
            phi = self.eso.phi_hat
            phi_f = self.filter.update(phi)
        elif period_valid and all(map(math.isfinite, np.asarray(tau_prev, dtype=float).tolist())):
            phi = self.eso.update(q_meas, tau_prev, self.model)
            phi_f = self.filter.update(phi)
        else:
            self.unobserved_periods += 1
            phi = self.eso.phi_hat
            self.eso.state = (q_meas, np.zeros(self.model.n) if dq_meas is None else dq_meas, phi)
            self.eso.q_prev = np.array(q_meas, dtype=float)
            phi_f = self.filter.y
            self._suspended_until = max(self._suspended_until, step + self.settle_steps)
            self._unobserved_until = step + self.settle_steps
        torque = torque_equivalent(self.model, q_meas, phi_f)
        suspended = step <= self._suspended_until
        if not suspended:
            detected = self.detector.update(t, torque)
        elif self._unobserved_until < step:    # observed, but after a held or braked period
            detected = self.detector.update(t, torque, self.suspended_persistence)
        else:                                  # unobserved, or re-converging after one
            detected = self.detector.hold()
        kind, when, margin = self.classifier.update(t, q_meas, tau_prev, torque, detected,
                                                    period_valid and not suspended)
        return Estimate(step, t, phi, phi_f, torque, detected,
                        self.detector.detection_time.copy(), self.detector.isolated,
                        kind, when, margin, suspended)
