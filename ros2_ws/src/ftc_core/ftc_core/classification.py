"""Fault classification: per detected joint, the kind of actuator fault the evidence supports.

The observer (fault_observer.py) estimates zeta = rho tau + psi - f of Eq. 8 as the torque
estimate z = -M(q) phi_hat_filtered (Eq. 10, 54) and detects a joint when z leaves its band
(detection.py). The fault models of Eq. 4-6 leave distinct marks on z, the applied command
u = sat(tau) (Eq. 49's saturated command, the drive's effort) and the measured position q.

The model error psi (Delta M qdd + Delta H of the experiment setting) is not zero and follows the
command, so z is first corrected by the joint's healthy relation: a least-squares line
z = a0 + b0 u (the model error as an offset and a fraction of the torque the joint receives)
over `healthy_window` seconds that end `healthy_lag` seconds before the detection (a small fault
is detected seconds after its onset: a line fitted right up to the detection would take the
fault in). After the detection the fault torque is

    x = (z - a0 - b0 u) / (1 - b0)

which is -f for a bias (Eq. 4, 6: z = u - tau_t + psi, tau_t = u + f, psi = a0 + b0 tau_t),
rho u for a loss of effectiveness (Eq. 5, 6: tau_t = (1 - rho) u) and u for a total failure
(rho = 1). Classes (CLASSES, in the order of the tests):

    stuck           (lock in place)                 q does not move from the detection on,
                                                    although z, the torque the nominal model says
                                                    should move the joint (qdd = 0: z ~ u - H),
                                                    is outside the band
    total_failure   (rho = 1: no response)          the command is saturated and none of it
                                                    reaches the joint: |1 - x / u| <= failure_
                                                    tolerance (the joint falls or coasts while
                                                    the law pushes at its limit); or the joint
                                                    moved under the fault and came to rest while
                                                    the command should move it
    additive        (bias, Eq. 4)                   x ~ -f, an offset that does not follow u
    multiplicative  (loss of effectiveness, Eq. 5)  x ~ rho u, a gain on the command

(a large fault that the law compensates has u ~ u_0 + x, with u_0 the torque the motion needs,
so x / u -> 1 for a compensated bias as well; what tells a total failure apart is that the law
can no longer compensate: its command is saturated.)

Rule, per joint and per control step:

  1. Samples: before the detection, (u_k, z_k) of every valid period go into the joint's healthy
     history (the last healthy_window + healthy_lag seconds); at the detection step the line
     a0 + b0 u is fitted once to the history less its newest healthy_lag seconds (b0 clipped to
     +-max_model_slope: a steeper line is a fit already inside the fault; (mean z, 0) when u
     takes one value, (0, 0) without samples: a detection in the first healthy_lag seconds).
     From the detection on, (q_k, u_k, z_k) go into the motion window (the last `window`
     seconds), and from `compare_delay` seconds after the detection (the estimate converges on
     the fault first: the ESO's slowest pole and the filter, 0.1 + 0.04 s) (u_k, x_k) into the
     growing comparison window.
  2. Candidate of the step:
       at rest         on the full motion window: max q - min q < stuck_motion and every z is
                       outside the detection band; stuck if no full motion window since the
                       detection had a range >= stuck_motion, else total_failure; a joint whose
                       at-rest total_failure run has begun stays a candidate while it stays at
                       rest (the law's command of a joint held by friction passes through the
                       band at each reversal of the trajectory); margin 1 - range / stuck_motion
       no response     on the full motion window: every |u| >= saturation x the joint's torque
                       limit and every |1 - x / u| <= failure_tolerance: total_failure;
                       margin failure_tolerance - max |1 - x / u|
       models          on a comparison window of at least `compare_window` seconds, two
                       one-parameter models of x by least squares: an offset x = c (bias) and a
                       gain x = r u (loss of effectiveness), with residual sums of squares S_off
                       and S_gain: additive if S_off <= model_margin S_gain, multiplicative if
                       S_gain <= model_margin S_off, else no candidate (keep waiting: the window
                       grows until the command has moved enough to tell the models apart);
                       margin 1 - (the winner's S) / (the other's S)
  3. Decision: a candidate that holds for `persistence` consecutive steps is decided, with the
     time of the step that completes the run and its margin at that step (a step with no
     candidate neither counts nor breaks the run; another candidate starts a new one); an at-rest
     total_failure must hold for `failure_persistence` seconds (a joint with friction sticks at
     the reversal of its motion, and a weak one, rho = 0.95, for 0.35 s: a failed joint stays at
     rest). additive and multiplicative may be revised later by the same rule; stuck and
     total_failure hold until the joint is released (rules 4, 5) or reset(), because the
     controller reconfigures on them (controller.py).
  4. Release: a stuck joint whose measured q leaves the position it was decided stuck at by
     more than `release_motion` is free again (a lock with an end: the plant holds a locked
     joint exactly, so its reading does not change at all): its class goes back to none (time
     and margin NaN) and its motion window starts again, so the controller takes it back into
     the law. Its detection stays latched (detection.py), but it was the lock's: the joint's
     recovery (its error from the time it was held) would read as a bias or a loss, so after a
     release only the motion tests run (a second lock of it, having moved since its detection,
     is called total_failure after failure_persistence at rest, not stuck), and a bias or a
     loss that comes later on that joint is not classified (it stays none).
  5. Release of a failed joint: a total_failure joint whose command reaches it again, 1 - x / u
     >= `response` with u outside the detection band, on every step of a motion window and the
     persistence in a row (the actuator came back: x, the fault torque, drops to 0 while the
     law still commands), is released as in rule 4. Motion alone does not tell: a free joint is
     moved by the other joints' reaction. A loss beyond capacity (rho = 0.95: 1 - x / u = 0.05)
     or a bias the saturated command cannot beat (x / u > 1) stays failed.

Degraded loop (late, held or braked periods: a loop fault, not an actuator fault): a step given
with period_valid=False or with a non-finite effort (a braked period), and the `settle` seconds
after it (the ESO and its filter recover from the torque that was not applied as measured), adds
no sample, and the windows (healthy, motion, comparison) and persistence runs are emptied, so no
decision and no healthy fit uses a sample from or right after a degraded period; the decisions
taken before stay.

The batch axis. `BatchClassifier` is the one implementation, for N runs of n joints at once:
its inputs are arrays (N, n) (run i in row i; period_valid (N,)), the bands and torque limits
broadcast to (N, n), and its decisions are arrays (N, n): `codes` (indices into CLASSES),
`time` and `margin`. The healthy history of every (run, joint) before its detection is a ring
buffer (H, N, n), H = healthy_window + healthy_lag samples, filled with one array assignment per
step; the rules above run in Python only for the detected (run, joint) pairs. `FaultClassifier`,
which the single-case code uses on (n,) vectors, is its N = 1 case and returns a Classification
of strings.

Defaults (ClassificationSettings): a motion window of 0.03 s (15 samples at 500 Hz: the time to
reconfigure, detection + window + persistence, about 0.04 + 0.03 + 0.01 s after a lock, is what
lets the synchronised law drag the healthy joints; with 0.05 s and 20 ms the healthy joints'
error after a lock on joint 3 at 7 s was 1.8x AFTC-SMC's, with these 1.3x); a stuck joint moves
less than 5e-6 rad in it (under one count of the encoders, 6.4e-6 rad on joints 1 and 2: a
locked joint's reading does not change at all; a tracking joint at the turn of the slowest
preset trajectory, 0.5 sin(t / 2), still moves A w^2 W^2 / 8 = 1.4e-5 rad in W = 0.03 s, one of
Eq. 53 5.7e-5 rad); persistence 5 steps (10 ms at 500 Hz), 1 s for an at-rest total_failure;
settle 0.2 s (five filter time constants of 40 ms); release 1e-4 rad (about 15 counts of the
encoders: far above a locked joint's reading, which does not change, and reached within a few
milliseconds by a released joint under the hold policy's push, controller.py); response 0.5 (a
failed actuator passes under 7 % of the command, failure_tolerance, a healthy one all of it). A
healthy window of 3 s ending 2 s before
the detection (half the Eq. 53 period: the command sweeps its range; the fitted slopes of the
experiment setting are 0.05-0.3; over the 18 bias and loss cases of docs/core_models.md a window
of 2 s right up to the detection gave 10 right, this one 14). No response: saturation 0.99 and a
tolerance of 0.07 (a total failure of joints 2 and 3 from 4 s falls with x / u rising through
0.93 within 0.35 s of its detection, before the run diverges at |e| = 1 rad; from 7 s joint 2
falls faster and the run diverges first, at x / u = 0.87; a loss of 0.9 on joint 2 saturates as
well and levels off at x / u = 0.91: a loss above about 0.93 that saturates the command is
called total_failure).
Models: from 0.3 s after the detection, at least 0.3 s, margin 0.5 (one residual at most half
the other). docs/core_models.md gives the measured table over faults and joints. A joint already
detected for an earlier fault has moved since its detection, so a later lock of it is called
total_failure (after 1 s at rest) rather than stuck.
"""
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ftc_core.eso import per_run
from ftc_core.model_protocol import Vector

NONE, ADDITIVE, MULTIPLICATIVE, STUCK, TOTAL_FAILURE = CLASSES = (
    'none', 'additive', 'multiplicative', 'stuck', 'total_failure')
# The kinds the controller reconfigures on (controller.py): the joint cannot follow a command.
FAILED_CLASSES = (STUCK, TOTAL_FAILURE)
# The class that names each fault kind of ftc_core.faults.KINDS (for the metrics).
EXPECTED_CLASS = {'bias': ADDITIVE, 'loss_of_effectiveness': MULTIPLICATIVE,
                  'lock_in_place': STUCK, 'total_failure': TOTAL_FAILURE}


@dataclass(frozen=True)
class ClassificationSettings:
    """The rule's windows and thresholds (module docstring); times in s."""

    window: float = 0.03                   # the motion window
    persistence: int = 5                   # steps
    failure_persistence: float = 1.0       # s at rest before total_failure
    settle: float = 0.2
    stuck_motion: float = 5e-6             # rad over the motion window
    release_motion: float = 1e-4           # rad from where a stuck joint was held: released
    response: float = 0.5                  # of the command reaching a failed joint: released
    healthy_window: float = 3.0            # s of samples for the line z = a0 + b0 u
    healthy_lag: float = 2.0               # s between the end of those samples and the detection
    max_model_slope: float = 0.5           # |b0| clipped to it
    saturation: float = 0.99               # |u| >= this x the torque limit: saturated
    failure_tolerance: float = 0.07        # |1 - x / u| for no response
    compare_delay: float = 0.3             # s after the detection before the model comparison
    compare_window: float = 0.3            # s of comparison samples before a decision
    model_margin: float = 0.5              # S_winner <= margin x S_other

    def __post_init__(self) -> None:
        for name in ('window', 'failure_persistence', 'stuck_motion', 'release_motion',
                     'healthy_window', 'compare_window'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f'classification.{name} must be a finite number > 0, '
                                 f'got {value!r}')
        for name in ('settle', 'compare_delay', 'healthy_lag'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f'classification.{name} must be a finite number >= 0 s, '
                                 f'got {value!r}')
        for name in ('max_model_slope', 'saturation', 'failure_tolerance', 'model_margin',
                     'response'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0 < value < 1):
                raise ValueError(f'classification.{name} must be in (0, 1), got {value!r}')
        if isinstance(self.persistence, bool) or not isinstance(self.persistence, int) \
                or self.persistence < 1:
            raise ValueError(f'classification.persistence must be an integer >= 1, '
                             f'got {self.persistence!r}')


class Classification(NamedTuple):
    """The classifier's state after one step (per joint, tuples of n)."""

    kind: tuple[str, ...]       # one of CLASSES per joint
    time: tuple[float, ...]     # s of the decision, NaN while none
    margin: tuple[float, ...]   # margin of the deciding test at the decision, NaN while none


def healthy_line(u: Vector, z: Vector, max_slope: float) -> tuple[float, float]:
    """(a0, b0) of the least-squares line z = a0 + b0 u through the samples (u_k, z_k) [N m],
    b0 clipped to +-max_slope; (mean z, 0) when u takes a single value, (0, 0) without samples."""
    if not u.size:
        return 0.0, 0.0
    du = u - u.mean()
    spread = float(du.dot(du))
    b0 = float(np.clip(du.dot(z - z.mean()) / spread, -max_slope, max_slope)) if spread > 0 \
        else 0.0
    return float(z.mean()) - b0 * float(u.mean()), b0


class BatchClassifier:
    """The rule of the module docstring for N runs of n joints at sample time dt [s], on the
    detection bands [lower, upper] [N m] of the observer (broadcastable to (N, n));
    torque_limit (broadcastable to (N, n)) [N m] is the drive's limit on the command (None: no
    limit, so the no-response test never runs).

    Per (run, joint) pair the state of the rule is kept in flat lists indexed s = i n + j; the
    decisions are also the arrays (N, n) `codes`, `time` and `margin`, and `changed` says
    whether the last update changed any of them.
    """

    def __init__(self, lower: ArrayLike, upper: ArrayLike, dt: float, n: int, batch: int,
                 settings: ClassificationSettings | None = None,
                 torque_limit: ArrayLike | None = None) -> None:
        self.settings = s = settings or ClassificationSettings()
        self.n, self.batch = n, batch
        shape = (batch, n)
        self.lower = per_run(lower, shape, 'lower').ravel().tolist()
        self.upper = per_run(upper, shape, 'upper').ravel().tolist()
        if torque_limit is None:
            self.saturated = [math.inf] * (batch * n)
        else:
            limit = per_run(torque_limit, shape, 'torque_limit')
            if not np.all(limit > 0):
                raise ValueError(f'torque_limit must be > 0 N m, got {torque_limit!r}')
            self.saturated = [s.saturation * x for x in limit.ravel().tolist()]
        self.size = max(2, int(round(s.window / dt)))
        self.healthy_size = max(2, int(round(s.healthy_window / dt)))
        self.healthy_lag_steps = int(round(s.healthy_lag / dt))
        self.compare_delay_steps = int(round(s.compare_delay / dt))
        self.compare_size = max(2, int(round(s.compare_window / dt)))
        self.settle_steps = int(round(s.settle / dt))
        self.failure_steps = max(1, int(round(s.failure_persistence / dt)))
        h = self.healthy_size + self.healthy_lag_steps
        self._healthy_u, self._healthy_z = np.zeros((h, *shape)), np.zeros((h, *shape))
        self.codes = np.zeros(shape, dtype=np.int64)
        self.time, self.margin = np.full(shape, math.nan), np.full(shape, math.nan)
        self.reset()

    def reset(self) -> None:
        """No decisions, empty windows."""
        slots = self.batch * self.n
        self._written = 0                  # samples written into the healthy ring (every step)
        self._start = np.zeros(self.batch, dtype=np.int64)   # per run, the first of them in its
        #                                         current row of valid samples (after a clear)
        self._line: list[tuple[float, float] | None] = [None] * slots   # (a0, b0), fitted at
        #                                                                  the detection
        self._motion: list[deque[tuple[float, float, float]]] = [deque(maxlen=self.size)
                                                                 for _ in range(slots)]
        self._since = [0] * slots          # samples since the detection
        self._sums = [[0.0] * 6 for _ in range(slots)]   # count, x, x^2, u, u^2, x u
        self._candidate: list[str] = [NONE] * slots
        self._run = [0] * slots
        self._moved = [False] * slots      # a full window since the detection had motion
        self._kind: list[str] = [NONE] * slots
        self._held = [math.nan] * slots    # q where a stuck joint was decided stuck
        self._released = [False] * slots   # a stuck or failed joint freed again (rules 4, 5)
        self._responding = [0] * slots     # steps in a row a failed joint responded (rule 5)
        self._settling = np.zeros(self.batch, dtype=np.int64)
        self._settling_runs = 0            # runs with settling > 0
        self.codes.fill(0)
        self.time.fill(math.nan)
        self.margin.fill(math.nan)
        self.changed = True

    def _clear(self, i: int) -> None:
        """Run i had a degraded period at this step: empty its windows and runs (module
        docstring); its healthy history restarts after the settle window."""
        self._start[i] = self._written + 1 + self.settle_steps
        for s in range(i * self.n, (i + 1) * self.n):
            self._motion[s].clear()
            self._since[s], self._sums[s] = 0, [0.0] * 6
            self._candidate[s], self._run[s], self._responding[s] = NONE, 0, 0

    def _decide(self, s: int, kind: str, t: float, margin: float) -> None:
        """Pair s's decision becomes `kind` at time t [s] with `margin` (NaN for none)."""
        self._kind[s] = kind
        i, j = divmod(s, self.n)
        self.codes[i, j], self.time[i, j], self.margin[i, j] = CLASSES.index(kind), t, margin
        self.changed = True

    def _responds(self, s: int, u: float, z: float) -> bool:
        """Rule 5 for failed pair s at this step: whether it has responded to its command for
        a motion window and the persistence in a row."""
        line = self._line[s]
        assert line is not None        # fitted at the detection, before any decision
        a0, b0 = line
        x = (z - a0 - b0 * u) / (1.0 - b0)
        significant = u < self.lower[s] or u > self.upper[s]
        reaching = significant and 1.0 - x / u >= self.settings.response
        self._responding[s] = self._responding[s] + 1 if reaching else 0
        return self._responding[s] >= self.size + self.settings.persistence

    def _release(self, s: int) -> None:
        """Pair s, stuck or failed, is free again (rules 4 and 5 of the module docstring). Its
        decision goes back to none and its windows start again; it has moved since its
        detection."""
        self._decide(s, NONE, math.nan, math.nan)
        self._motion[s].clear()
        self._since[s], self._sums[s] = 0, [0.0] * 6
        self._candidate[s], self._run[s], self._responding[s] = NONE, 0, 0
        self._moved[s] = self._released[s] = True

    def _healthy_fit(self, i: int, j: int) -> tuple[float, float]:
        """The healthy line of pair (i, j) from its history less the newest healthy_lag."""
        h, end = self._healthy_u.shape[0], self._written
        count = min(end - int(self._start[i]), h)
        older = np.arange(end - count, end - count + max(0, count - self.healthy_lag_steps)) % h
        return healthy_line(self._healthy_u[older, i, j], self._healthy_z[older, i, j],
                            self.settings.max_model_slope)

    def _candidate_of(self, s: int, a0: float, b0: float) -> tuple[str | None, float, int]:
        """(kind, margin, steps needed) of pair s's windows, or (None, nan, 0) for none;
        a0, b0: the pair's healthy line."""
        st, lo, hi = self.settings, self.lower[s], self.upper[s]
        motion_window = self._motion[s]
        if len(motion_window) == self.size:
            qs = [q for q, _, _ in motion_window]
            motion = max(qs) - min(qs)
            if motion >= st.stuck_motion:
                self._moved[s] = True
            elif all(z < lo or z > hi for _, _, z in motion_window):
                if self._moved[s]:
                    return TOTAL_FAILURE, 1.0 - motion / st.stuck_motion, self.failure_steps
                return STUCK, 1.0 - motion / st.stuck_motion, st.persistence
            elif self._candidate[s] == TOTAL_FAILURE and self._moved[s]:
                return TOTAL_FAILURE, 1.0 - motion / st.stuck_motion, self.failure_steps
            limit = self.saturated[s]
            if all(abs(u) >= limit for _, u, _ in motion_window):
                worst = max(abs(1.0 - (z - a0 - b0 * u) / ((1.0 - b0) * u))
                            for _, u, z in motion_window)
                if worst <= st.failure_tolerance:
                    return TOTAL_FAILURE, st.failure_tolerance - worst, st.persistence
        count, sx, sxx, su, suu, sxu = self._sums[s]
        if count < self.compare_size or self._released[s]:
            return None, math.nan, 0
        s_off = max(0.0, sxx - sx * sx / count)
        s_gain = max(0.0, sxx - sxu * sxu / suu) if suu > 0 else s_off
        if s_gain > 0 and s_off <= st.model_margin * s_gain:
            return ADDITIVE, 1.0 - s_off / s_gain, st.persistence
        if s_off > 0 and s_gain <= st.model_margin * s_off:
            return MULTIPLICATIVE, 1.0 - s_gain / s_off, st.persistence
        return None, math.nan, 0       # the models fit alike: wait for the command to move

    def _step(self, s: int, t: float, q: float, u: float, z: float) -> None:
        """Rules 1-5 for detected pair s = (i, j) at this step (module docstring)."""
        if self._kind[s] == STUCK:
            if abs(q - self._held[s]) > self.settings.release_motion:
                self._release(s)
            return
        if self._kind[s] == TOTAL_FAILURE:
            if self._responds(s, u, z):
                self._release(s)
            return
        line = self._line[s]
        if line is None:
            line = self._line[s] = self._healthy_fit(*divmod(s, self.n))
        self._motion[s].append((q, u, z))
        self._since[s] += 1
        a0, b0 = line
        if self._since[s] > self.compare_delay_steps:
            x = (z - a0 - b0 * u) / (1.0 - b0)
            sums = self._sums[s]
            for k, v in enumerate((1.0, x, x * x, u, u * u, x * u)):
                sums[k] += v
        kind, margin, needed = self._candidate_of(s, a0, b0)
        if kind is None:
            return
        self._run[s] = self._run[s] + 1 if kind == self._candidate[s] else 1
        self._candidate[s] = kind
        if self._run[s] >= needed and kind != self._kind[s]:
            self._decide(s, kind, float(t), float(margin))
            self._held[s] = q

    def update(self, t: float, q_meas: NDArray[np.floating], effort: NDArray[np.floating],
               torque_estimate: NDArray[np.floating], detected: NDArray[np.bool_],
               period_valid: bool | NDArray[np.bool_] = True,
               finite: bool = False) -> NDArray[np.int64]:
        """Feed step k at time t [s]: measured q [rad], applied command u = sat(tau) [N m],
        torque estimate z [N m] and the detection flags, all (N, n); period_valid (N,) or one
        for all: False for a degraded period (module docstring). finite: the caller knows every
        effort is finite (not checked again). Returns `codes` (N, n)."""
        self.changed = False
        degraded = None
        if finite:
            if period_valid is not True and np.count_nonzero(period_valid) < self.batch:
                degraded = np.broadcast_to(~np.asarray(period_valid), (self.batch,))
        else:
            valid = np.isfinite(effort)
            if np.count_nonzero(valid) < valid.size or np.count_nonzero(period_valid) < self.batch:
                degraded = ~(valid.all(axis=1) & period_valid)
        active = None                         # None: every run takes this step
        if degraded is not None or self._settling_runs:
            settling = self._settling > 0
            active = ~settling
            self._settling[settling] -= 1
            if degraded is not None:
                active &= ~degraded
                for i in np.flatnonzero(degraded).tolist():
                    self._clear(i)
                self._settling[degraded] = self.settle_steps
            self._settling_runs = int(np.count_nonzero(self._settling))
        pairs = detected if active is None else detected & active[:, None]
        if np.count_nonzero(pairs):
            rows, cols = np.nonzero(pairs)
            for s, tq, tu, tz in zip((rows * self.n + cols).tolist(),
                                     q_meas[rows, cols].tolist(), effort[rows, cols].tolist(),
                                     torque_estimate[rows, cols].tolist()):
                self._step(s, t, tq, tu, tz)
        # the healthy history of every pair (those already detected are not read again; a
        # run's samples from a degraded or settling step come before its _start)
        pos = self._written % self._healthy_u.shape[0]
        self._healthy_u[pos] = effort
        self._healthy_z[pos] = torque_estimate
        self._written += 1
        return self.codes


class FaultClassifier:
    """The rule of the module docstring for n joints at sample time dt [s], on the detection
    band [lower, upper] [N m] of the observer; torque_limit (n,) [N m] is the drive's limit on
    the command (None: no limit, so the no-response test never runs). The N = 1 case of
    BatchClassifier on (n,) vectors, returning a Classification of strings."""

    def __init__(self, lower: Sequence[float] | Vector, upper: Sequence[float] | Vector,
                 dt: float, settings: ClassificationSettings | None = None,
                 torque_limit: Sequence[float] | Vector | None = None) -> None:
        n = len(lower)
        if torque_limit is not None and (len(torque_limit) != n
                                         or not all(float(x) > 0 for x in torque_limit)):
            raise ValueError(f'torque_limit must be {n} numbers > 0 N m, got {torque_limit!r}')
        self._attach(BatchClassifier(lower, upper, dt, n, 1, settings, torque_limit))
        self.reset()

    @classmethod
    def of(cls, batch: BatchClassifier) -> 'FaultClassifier':
        """The (n,) view of `batch`, a BatchClassifier of one run, sharing its state."""
        if batch.batch != 1:
            raise ValueError(f'FaultClassifier.of needs a batch of one run, got {batch.batch}')
        clf = cls.__new__(cls)
        clf._attach(batch)
        clf._result = clf._classification()
        return clf

    def _attach(self, b: BatchClassifier) -> None:
        self.batch, self.n, self.settings = b, b.n, b.settings
        self.size, self.healthy_size = b.size, b.healthy_size
        self.healthy_lag_steps, self.compare_delay_steps = b.healthy_lag_steps, \
            b.compare_delay_steps
        self.compare_size, self.settle_steps = b.compare_size, b.settle_steps
        self.failure_steps = b.failure_steps

    @property
    def _line(self) -> list[tuple[float, float] | None]:
        return self.batch._line          # per joint: at N = 1 the pair index is the joint

    def reset(self) -> None:
        """No decisions, empty windows."""
        self.batch.reset()
        self._result = self._classification()

    def _classification(self) -> Classification:
        b = self.batch
        return Classification(tuple(b._kind), tuple(b.time[0].tolist()),
                              tuple(b.margin[0].tolist()))

    def result(self) -> Classification:
        """The Classification after the batch's last update (rebuilt only when it changed)."""
        if self.batch.changed:
            self._result = self._classification()
        return self._result

    def update(self, t: float, q_meas: ArrayLike, effort: ArrayLike,
               torque_estimate: ArrayLike, detected: ArrayLike,
               period_valid: bool = True) -> Classification:
        """Feed step k at time t [s]: measured q [rad], applied command u = sat(tau) [N m], torque
        estimate z [N m] and the detection flags, all (n,); period_valid=False for a degraded
        period (module docstring). Returns the Classification after this step."""
        row = (1, self.n)
        self.batch.update(t, np.asarray(q_meas, dtype=float).reshape(row),
                          np.asarray(effort, dtype=float).reshape(row),
                          np.asarray(torque_estimate, dtype=float).reshape(row),
                          np.asarray(detected, dtype=bool).reshape(row), period_valid)
        return self.result()
