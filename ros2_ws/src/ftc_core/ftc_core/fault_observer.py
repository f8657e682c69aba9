"""The observer's work for one control step, without ROS: ESO, filter, torque estimate, detection.

The observer node (ftc_observer) and the offline simulator both call `FaultObserver.update` once
per step k with the encoder position q_k and the torque the drive applied over [t_{k-1}, t_k)
(docs/architecture.md), so they compute the same estimates:

    phi_hat_k           ESO of Eq. 10 (eso.py)
    phi_hat_filtered_k  low-pass filter of Eq. 54
    torque_estimate_k   -M(q_k) phi_hat_filtered_k [N m], the estimate of zeta (Eq. 8), which
                        is the compensation tau_ob of Eq. 25 and what detection watches
    detected_k          per-joint threshold detection (Figs. 10, 13; detection.py)

The first sample has no period before it: it homes the ESO at q_0 (x2_hat = 0, phi_hat = 0) and
the estimate of step 0 is zero (`reset(initial_error)` offsets that homing).
"""
from dataclasses import dataclass

import numpy as np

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


class FaultObserver:
    """ESO + filter + detection on the nominal model.

    model: the nominal RobotDynamics; eso: ftc_core.gains.EsoGains; detection: a
    ftc_core.gains.DetectionSettings (thresholds [N m] and persistence); dt: sample time [s].
    """

    def __init__(self, model, eso, detection, dt):
        n = model.n
        self.model = model
        self.eso = ExtendedStateObserver(eso.alpha, eso.eps, dt, n)
        self.filter = LowPassFilter(eso.v, n)
        self.detector = FaultDetector(detection.lower, detection.upper, detection.persistence)
        self.reset()

    def reset(self, initial_error=None):
        """Start over: the next update is the first sample.

        initial_error: None (the ESO is homed at the true state of a start at rest: x1_hat = q_0,
        x2_hat = 0), or (2, n) offsets [rad, rad/s] added to x1_hat and x2_hat at that homing, an
        ESO that does not start at the true state (the initial observer error the high gains of
        Eq. 10 amplify into the peaking of Fig. 2b).
        """
        self.filter.reset()
        self.detector.reset()
        self._initial_error = None if initial_error is None else np.asarray(initial_error, float)
        self._started = False

    def update(self, step, t, q_meas, tau_prev):
        """Advance to step k with q_k and the torque applied over [t_{k-1}, t_k)."""
        if self._started:
            phi = self.eso.update(q_meas, tau_prev, self.model)
        else:
            self.eso.reset(q_meas)
            if self._initial_error is not None:
                self.eso.state = self.eso.state + np.vstack([self._initial_error,
                                                             np.zeros(self.model.n)])
            self._started = True
            phi = self.eso.phi_hat.copy()
        phi_f = self.filter.update(phi)
        torque = torque_equivalent(self.model, q_meas, phi_f)
        detected = self.detector.update(t, torque)
        return Estimate(step, t, phi, phi_f, torque, detected,
                        self.detector.detection_time.copy(), self.detector.isolated)
