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
the estimate of step 0 is zero.

`period_valid` (default True; always True in the offline simulator) is False for a step whose
period was degraded (braked, held, or a step the observer never received): the ESO, filter and
detection run as usual, and the classifier takes no decision on it and for its settle window
after it (classification.py).
"""
from dataclasses import dataclass

import numpy as np

from ftc_core.classification import FaultClassifier
from ftc_core.detection import FaultDetector
from ftc_core.eso import ExtendedStateObserver, LowPassFilter, torque_equivalent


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
    fault_class: tuple           # per joint, one of classification.CLASSES
    class_time: tuple            # s of each joint's classification decision, NaN while none
    class_margin: tuple          # margin of that decision's test, NaN while none


class FaultObserver:
    """ESO + filter + detection + classification on the nominal model.

    model: the nominal RobotDynamics; eso: ftc_core.gains.EsoGains; detection: a
    ftc_core.gains.DetectionSettings (thresholds [N m] and persistence); dt: sample time [s];
    classification: a classification.ClassificationSettings (default: its defaults).
    """

    def __init__(self, model, eso, detection, dt, classification=None):
        n = model.n
        self.model = model
        self.eso = ExtendedStateObserver(eso.alpha, eso.eps, dt, n)
        self.filter = LowPassFilter(eso.v, n)
        self.detector = FaultDetector(detection.lower, detection.upper, detection.persistence)
        self.classifier = FaultClassifier(detection.lower, detection.upper, dt, classification)
        self.reset()

    def reset(self):
        """Start over: the next update is the first sample."""
        self.filter.reset()
        self.detector.reset()
        self.classifier.reset()
        self._started = False

    def update(self, step, t, q_meas, tau_prev, period_valid=True):
        """Advance to step k with q_k and the torque applied over [t_{k-1}, t_k);
        period_valid=False for a degraded period (module docstring)."""
        if self._started:
            phi = self.eso.update(q_meas, tau_prev, self.model)
        else:
            self.eso.reset(q_meas)
            self._started = True
            phi = self.eso.phi_hat.copy()
        phi_f = self.filter.update(phi)
        torque = torque_equivalent(self.model, q_meas, phi_f)
        detected = self.detector.update(t, torque)
        kind, when, margin = self.classifier.update(t, q_meas, tau_prev, torque, detected,
                                                    period_valid)
        return Estimate(step, t, phi, phi_f, torque, detected,
                        self.detector.detection_time.copy(), self.detector.isolated,
                        kind, when, margin)
