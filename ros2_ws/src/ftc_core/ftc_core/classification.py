"""Fault classification: per detected joint, the kind of actuator fault the evidence supports.

The observer (fault_observer.py) estimates zeta = rho tau + psi - f of Eq. 8 as the torque
estimate z = -M(q) phi_hat_filtered (Eq. 10, 54) and detects a joint when z leaves its band
(detection.py). The fault models of Eq. 4-6 leave distinct marks on z, the applied command
u = sat(tau) (Eq. 49's saturated command, the drive's effort) and the measured position q:

    additive        (bias, Eq. 4)                   z ~ -f, not proportional to u
    multiplicative  (loss of effectiveness, Eq. 5)  z ~ rho u: z scales with the command
    stuck           (lock in place)                 q does not move from the detection on,
                                                    although z, the torque the nominal model says
                                                    should move the joint (qdd = 0: z ~ u - H),
                                                    is outside the band
    total_failure   (rho = 1: no response)          the same, after the joint moved under the
                                                    fault: it fell or coasted to rest while the
                                                    command should move it (a joint still moving
                                                    has z ~ u, but so has any large fault that
                                                    the law compensates, u ~ u_0 + z, so a fit
                                                    of z on u alone cannot tell it from rho < 1)

Rule, per joint and per control step (CLASSES, in the order of the tests):

  1. Samples: from the step the joint is detected on, (q_k, u_k, z_k) of every valid period go
     into the joint's windows: the last `window` seconds (motion) and the last `fit_window`
     seconds (fit); a test runs only on a full window.
  2. Candidate of the step:
       at rest         on the motion window: max q - min q < stuck_motion and every z is outside
                       the detection band; stuck if no full motion window since the detection had
                       a range >= stuck_motion, else total_failure; margin = 1 - range /
                       stuck_motion
       on the full fit window (else no candidate), when the command moves: std(u) >=
       min_command_spread, a least-squares fit z = a + b u with coefficient of determination r2:
       multiplicative  r2 >= min_fit and |b| >= multiplicative_min;
                       margin = min(r2 - min_fit, |b| - multiplicative_min)
       additive        otherwise (also when the command does not move: the fit is undefined);
                       margin = |mean z| / band - 1, how far the offset lies outside the band
                       (negative once the estimate is back inside it)
  3. Decision: a candidate that holds for `persistence` consecutive steps is decided, with the
     time of the step that completes the run and its margin at that step; total_failure must
     hold for `failure_persistence` seconds (a joint with friction sticks at the reversal of its
     motion, and a weak one, rho = 0.95, for 0.35 s: a failed joint stays at rest). additive and
     multiplicative may be revised later by the same rule (a fault that turns out to scale with
     the command); stuck and total_failure are latched until reset(), because the controller
     reconfigures on them (controller.py).

Degraded loop (late, held or braked periods: a loop fault, not an actuator fault): a step given
with period_valid=False or with a non-finite effort (a braked period), and the `settle` seconds
after it (the ESO and its filter recover from
the torque that was not applied as measured), adds no sample, and the windows and persistence
runs are emptied, so no decision uses a sample from or right after a degraded period; the
decisions taken before stay.

Defaults (ClassificationSettings): a motion window of 0.03 s (15 samples at 500 Hz: the time to
reconfigure, detection + window + persistence, about 0.04 + 0.03 + 0.01 s after a lock, is what
lets the synchronised law drag the healthy joints; with 0.05 s and 20 ms the healthy joints'
error after a lock on joint 3 at 7 s was 1.8x AFTC-SMC's, with these 1.3x); a stuck joint moves
less than 5e-6 rad in it (under one count of the encoders, 6.4e-6 rad on joints 1 and 2: a
locked joint's reading does not change at all; a tracking joint at the turn of the slowest
preset trajectory, 0.5 sin(t / 2), still moves A w^2 W^2 / 8 = 1.4e-5 rad in W = 0.03 s, one of
Eq. 53 5.7e-5 rad); persistence 5 steps (10 ms at 500 Hz), 1 s for total_failure; settle 0.2 s
(five filter time constants of 40 ms); a fit window of 0.5 s, a command spread of 1 N m,
r2 >= 0.9 and |b| >= 0.15 (with the model error of the experiment setting, psi = Delta M qdd +
Delta H also follows the command, so the slope of a window scatters around rho: the split
additive / multiplicative is the weaker half of the rule, and nothing acts on it). A joint
already detected for an earlier fault has moved since its detection, so a later lock of it is
called total_failure (after 1 s at rest) rather than stuck.
"""
import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

NONE, ADDITIVE, MULTIPLICATIVE, STUCK, TOTAL_FAILURE = CLASSES = (
    'none', 'additive', 'multiplicative', 'stuck', 'total_failure')
# The kinds the controller reconfigures on (controller.py): the joint cannot follow a command.
FAILED_CLASSES = (STUCK, TOTAL_FAILURE)
# The class that names each fault kind of ftc_core.faults.KINDS (for the metrics).
EXPECTED_CLASS = {'bias': ADDITIVE, 'loss_of_effectiveness': MULTIPLICATIVE,
                  'lock_in_place': STUCK, 'total_failure': TOTAL_FAILURE}


@dataclass(frozen=True)
class ClassificationSettings:
    """The rule's windows and thresholds (module docstring); times in s, torques in N m."""

    window: float = 0.03                   # the motion window
    fit_window: float = 0.5
    persistence: int = 5                   # steps
    failure_persistence: float = 1.0       # s at rest before total_failure
    settle: float = 0.2
    stuck_motion: float = 5e-6             # rad over the motion window
    min_command_spread: float = 1.0        # N m, std of u over the window for the fit
    min_fit: float = 0.9                   # r2 of z = a + b u
    multiplicative_min: float = 0.15       # |b|

    def __post_init__(self):
        for name in ('window', 'fit_window', 'failure_persistence', 'stuck_motion',
                     'min_command_spread', 'multiplicative_min'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f'classification.{name} must be a finite number > 0, '
                                 f'got {value!r}')
        if not (isinstance(self.settle, (int, float)) and math.isfinite(self.settle)
                and self.settle >= 0):
            raise ValueError(f'classification.settle must be a finite number >= 0 s, '
                             f'got {self.settle!r}')
        if not 0 < self.min_fit <= 1:
            raise ValueError(f'classification.min_fit must be in (0, 1], got {self.min_fit!r}')
        if isinstance(self.persistence, bool) or not isinstance(self.persistence, int) \
                or self.persistence < 1:
            raise ValueError(f'classification.persistence must be an integer >= 1, '
                             f'got {self.persistence!r}')


class Classification(NamedTuple):
    """The classifier's state after one step (per joint, tuples of n)."""

    kind: tuple           # one of CLASSES per joint
    time: tuple           # s of the decision, NaN while none
    margin: tuple         # margin of the deciding test at the decision, NaN while none


class FaultClassifier:
    """The rule of the module docstring for n joints at sample time dt [s], on the detection
    band [lower, upper] [N m] of the observer."""

    def __init__(self, lower, upper, dt, settings=None):
        self.settings = settings or ClassificationSettings()
        self.lower = [float(x) for x in lower]
        self.upper = [float(x) for x in upper]
        self.n = len(self.lower)
        self.size = max(2, int(round(self.settings.window / dt)))
        self.fit_size = max(2, int(round(self.settings.fit_window / dt)))
        self.settle_steps = int(round(self.settings.settle / dt))
        self.failure_steps = max(1, int(round(self.settings.failure_persistence / dt)))
        self.reset()

    def reset(self):
        """No decisions, empty windows."""
        n = self.n
        self._motion = [deque(maxlen=self.size) for _ in range(n)]
        self._windows = [deque(maxlen=self.fit_size) for _ in range(n)]
        self._candidate = [NONE] * n
        self._run = [0] * n
        self._moved = [False] * n        # a full window since the detection had motion
        self._kind = [NONE] * n
        self._time = [math.nan] * n
        self._margin = [math.nan] * n
        self._settling = 0
        self._result = Classification(tuple(self._kind), tuple(self._time), tuple(self._margin))

    def _clear(self):
        for w in self._motion + self._windows:
            w.clear()
        self._candidate = [NONE] * self.n
        self._run = [0] * self.n

    def _candidate_of(self, j):
        """(kind, margin) of joint j's full windows, or (None, nan) while they are not full."""
        s, lo, hi = self.settings, self.lower[j], self.upper[j]
        motion_window = self._motion[j]
        if len(motion_window) == self.size:
            qs = [q for q, _ in motion_window]
            motion = max(qs) - min(qs)
            if motion >= s.stuck_motion:
                self._moved[j] = True
            elif all(z < lo or z > hi for _, z in motion_window):
                return TOTAL_FAILURE if self._moved[j] else STUCK, 1.0 - motion / s.stuck_motion
        window = self._windows[j]
        if len(window) < self.fit_size:
            return None, math.nan
        u, z = (np.array(x) for x in zip(*window))
        if float(u.std()) >= s.min_command_spread:
            du, dz = u - u.mean(), z - z.mean()
            b = float(du.dot(dz) / du.dot(du))
            sz = float(dz.dot(dz))
            r2 = 1.0 - float(((dz - b * du) ** 2).sum()) / sz if sz > 0 else 0.0
            if r2 >= s.min_fit and abs(b) >= s.multiplicative_min:
                return MULTIPLICATIVE, min(r2 - s.min_fit, abs(b) - s.multiplicative_min)
        mean = float(z.mean())
        band = hi if mean > 0 else -lo
        return ADDITIVE, abs(mean) / band - 1.0 if band > 0 else math.inf

    def update(self, t, q_meas, effort, torque_estimate, detected, period_valid=True):
        """Feed step k at time t [s]: measured q [rad], applied command u = sat(tau) [N m], torque
        estimate z [N m] and the detection flags, all (n,); period_valid=False for a degraded
        period (module docstring). Returns the Classification after this step."""
        effort = np.asarray(effort, dtype=float)
        if not period_valid or not np.isfinite(effort).all():
            self._clear()
            self._settling = self.settle_steps
            return self._result
        if self._settling:
            self._settling -= 1
            return self._result
        changed = False
        rows = zip(np.asarray(q_meas, dtype=float).tolist(),
                   effort.tolist(),
                   np.asarray(torque_estimate, dtype=float).tolist(),
                   np.asarray(detected, dtype=bool).tolist())
        for j, (q, u, z, det) in enumerate(rows):
            if not det or self._kind[j] in FAILED_CLASSES:
                continue
            self._motion[j].append((q, z))
            self._windows[j].append((u, z))
            kind, margin = self._candidate_of(j)
            if kind is None:
                continue
            self._run[j] = self._run[j] + 1 if kind == self._candidate[j] else 1
            self._candidate[j] = kind
            needed = self.failure_steps if kind == TOTAL_FAILURE else self.settings.persistence
            if self._run[j] >= needed and kind != self._kind[j]:
                self._kind[j], self._time[j], self._margin[j] = kind, float(t), float(margin)
                changed = True
        if changed:
            self._result = Classification(tuple(self._kind), tuple(self._time),
                                          tuple(self._margin))
        return self._result
