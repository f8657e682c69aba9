"""The step protocol of the driver, without ROS or wall time: which command drives which period.

The driver node (fara_sim_driver) wraps one `DriveLoop`; the node only converts messages, keeps
the wall clock (threads, timers) and publishes. Times are passed in as integers of nanoseconds on
a monotonic clock, so every rule is unit-tested without processes (tests/core/test_drive_loop.py).

State k is the drive's current step: its state has been published and the period [t_k, t_{k+1})
waits for a command. A command is a torque vector with the step of the state it answers.

Admission (`offer`), in both clock modes:
- invalid (wrong length, NaN or Inf, stamp off the grid): rejected and counted;
- from the future (answers a step after k): rejected;
- the same answer again (to a republished state): ignored, not counted;
- a second, different answer to a step already answered: rejected ("one commander": the first
  answer to a step wins, so a second publisher cannot take over the loop by answering too);
- lockstep: only an answer to state k is applied, at once (`advance`); an older one is stale.
  Braked, a valid stale answer shows a controller answering again (a restarted one catching up):
  the loop then holds state k for its answer, up to the lockstep timeout (`watchdog_due`);
- realtime: the newest answer to a state in [k - max_command_age, k] is kept and applied at the
  next tick; an older one, or one older than the command applied, is stale.

A period (`tick` in realtime, `advance` or a braked `tick` in lockstep) integrates
[t_k, t_{k+1}) with:
- the command answering state k: in time;
- else the newest command (a late answer, or the previous one held): a *late* period;
- with the holding brakes on once `watchdog_cycles` periods in a row had no new command (realtime)
  or the lockstep timeout passed: a *missed* period (also late). The first accepted command
  releases them.
The drive reports each period in `Period`; a braked period's effort is NaN (ftc_core.drive), so
the observer excludes it (ftc_core.fault_observer).
"""
from dataclasses import dataclass

import numpy as np

from ftc_core.drive import CommandWatchdog, check_command

OK, WARN, ERROR = b'\x00', b'\x01', b'\x02'   # diagnostic_msgs/DiagnosticStatus levels (byte)
CLOCK_MODES = ('realtime', 'lockstep')

APPLY = 'apply'          # lockstep: the answer to state k; call advance(tau) now
PENDING = 'pending'      # realtime: kept for the next tick
REPEAT = 'repeat'        # the same answer again: nothing to do
REJECTED = 'rejected'    # counted; the reason says why


@dataclass(frozen=True)
class Period:
    """How the period [t_{k}, t_{k+1}) just integrated was driven (k = step)."""

    step: int               # k; the drive is now at state k + 1
    command_step: int       # the state the applied command answers (-1: none yet)
    late: bool              # the command answering state k was not applied
    braked: bool            # the holding brakes held the joints
    released: bool          # the brakes were on in the period before and are off now
    saturated: np.ndarray   # (n,) bool: the command was clipped to the torque limit

    max_command_age: int = 0   # the loop's admission window

    @property
    def command_age(self):
        """Periods between the state the command answers and this period (0: in time)."""
        return self.step - self.command_step if self.command_step >= 0 else -1

    @property
    def held(self):
        """No answer within the admission window came: an older command was held (a loop
        fault: the controller did not answer for more than max_command_age + 1 periods)."""
        return self.command_age > self.max_command_age

class DriveLoop:
    """The driver's periods: admission of commands, hold, watchdog, brakes, counters.

    drive: a reset ftc_core.drive.SimulatedDrive; mode: 'realtime' or 'lockstep';
    watchdog_cycles: realtime periods without a new command before the brakes engage;
    lockstep_timeout_ns: lockstep wall time waiting for a command before they engage;
    max_command_age: realtime, the oldest state (in periods before k) whose answer is applied;
    final_step: the step at which the run is finished (None: never).
    """

    def __init__(self, drive, mode, watchdog_cycles=25, lockstep_timeout_ns=1_000_000_000,
                 max_command_age=2, final_step=None):
        if mode not in CLOCK_MODES:
            raise ValueError(f'clock mode must be one of {", ".join(CLOCK_MODES)}, got {mode!r}')
        if int(max_command_age) != max_command_age or max_command_age < 0:
            raise ValueError(f'max_command_age must be an integer >= 0 periods, got '
                             f'{max_command_age}')
        if not lockstep_timeout_ns > 0:
            raise ValueError(f'lockstep timeout must be > 0 ns, got {lockstep_timeout_ns}')
        self.drive = drive
        self.mode = mode
        self.watchdog = CommandWatchdog(watchdog_cycles)
        self.lockstep_timeout_ns = int(lockstep_timeout_ns)
        self.max_command_age = int(max_command_age) if mode == 'realtime' else 0
        self.final_step = final_step
        n = drive.plant.q.size
        self.n = n
        self.held = np.zeros(n)          # the command applied (held) over the next period
        self.applied_step = -1           # the state the held command answers
        self.pending = None              # realtime: (tau, step answered) for the next tick
        self.started = False             # a valid command answered step 0
        self.finished = False            # the run reached final_step; no more periods
        self.late = self.missed = self.rejected = 0
        self.braked_streak = 0           # braked periods since the brakes last engaged
        self.last_rejection = ''
        self.waiting_since_ns = None     # lockstep: the wait for state k's answer began then
        self.holding_since_ns = None     # lockstep, braked: holding state k for a controller
                                         # that answers again, since then

    @property
    def step(self):
        return self.drive.step_index

    @property
    def brakes(self):
        return self.drive.brakes

    # -- admission -------------------------------------------------------------------------------

    def offer(self, tau, step, now_ns=0):
        """Admit a command answering state `step` (None: stamp off the grid); returns
        (APPLY | PENDING | REPEAT | REJECTED, reason or None)."""
        if self.finished:
            return REJECTED, 'the run is finished'
        tau = np.asarray(tau, dtype=float)
        current = self.step
        reason = check_command(tau, self.n)
        if reason is None and step is None:
            reason = 'stamp is not on the control grid'
        if reason is None and step > current:
            reason = f'stamp from the future: step {step}, the current step is {current}'
        if reason is None:
            answered = self._answer_to(step)
            if answered is not None:
                if np.array_equal(answered, tau):
                    return REPEAT, None
                reason = (f'a second, different answer to step {step}: the first answer to a '
                          'step is applied (one commander)')
        if reason is None and step < self.applied_step:
            reason = (f'stale stamp: answers step {step}, the command applied answers step '
                      f'{self.applied_step}')
        elif reason is None and step < current - self.max_command_age:
            reason = (f'stale stamp: answers step {step}, the current step is {current}'
                      + (f' (at most {self.max_command_age} periods old)'
                         if self.max_command_age else ''))
        if (reason is not None and reason.startswith('stale') and self.mode == 'lockstep'
                and self.brakes and self.holding_since_ns is None):
            self.holding_since_ns = now_ns     # a controller answers again: hold for it
        if reason is not None:
            self.rejected += 1
            self.last_rejection = reason
            return REJECTED, reason
        if self.mode == 'lockstep':
            return APPLY, None
        if self.pending is not None and step < self.pending[1]:
            self.rejected += 1
            self.last_rejection = (f'stale stamp: answers step {step}, an answer to step '
                                   f'{self.pending[1]} is waiting')
            return REJECTED, self.last_rejection
        self.pending = (tau, step)
        return PENDING, None

    def _answer_to(self, step):
        """The command already accepted for `step`, or None."""
        if self.pending is not None and self.pending[1] == step:
            return self.pending[0]
        if self.applied_step == step and self.started:
            return self.held
        return None

    # -- periods ---------------------------------------------------------------------------------

    def tick(self):
        """Realtime: the deadline of period k; lockstep: a braked period (the timeout passed).
        Integrate [t_k, t_{k+1}) with the newest command; returns the Period."""
        pending, self.pending = self.pending, None
        if pending is not None:
            self.held, self.applied_step = pending
            self.started = True
        got = pending is not None
        brakes = self.watchdog.cycle(got) if self.mode == 'realtime' else True
        return self._integrate(brakes)

    def advance(self, tau, now_ns=0):
        """Lockstep: apply the command answering state k (offer gave APPLY) and integrate."""
        self.held, self.applied_step = np.asarray(tau, dtype=float), self.step
        self.started = True
        self.holding_since_ns = None
        period = self._integrate(False)
        self.waiting_since_ns = now_ns
        return period

    def _integrate(self, brakes):
        k = self.step
        released = self.brakes and not brakes
        if brakes and not self.brakes:
            self.braked_streak = 0
        self.drive.brakes = brakes
        late = self.applied_step != k
        if late:
            self.late += 1
        if brakes:
            self.missed += 1
            self.braked_streak += 1
        self.drive.apply(self.held)    # may raise for a non-finite plant (the caller's to report)
        self.finished = self.final_step is not None and self.step >= self.final_step
        return Period(k, self.applied_step, late, brakes, released, self.drive.saturated.copy(),
                      self.max_command_age)

    def drive_status(self, failed=None, armed=True):
        """(OK | WARN | ERROR, message) of the drive: the plant (failed: why it stopped), the
        brakes, the end stops, saturation and the run's phase; the loop's own health is
        LoopHealth's."""
        drive, names = self.drive, self.drive.plant.dynamics.joint_names
        if failed:
            return ERROR, f'plant stopped: {failed}'
        if drive.brakes:
            limit = (f'{self.watchdog.limit} periods' if self.mode == 'realtime' else
                     f'{self.lockstep_timeout_ns / 1e9:g} s')
            return ERROR, f'brakes engaged: no valid command for {limit} or more'
        if drive.at_limit.any():
            return ERROR, 'position limit hit: ' + ', '.join(
                names[j] for j in np.flatnonzero(drive.at_limit))
        if drive.saturated.any():
            return WARN, 'command saturated: ' + ', '.join(
                names[j] for j in np.flatnonzero(drive.saturated))
        if self.finished:
            return OK, f'run finished at step {self.step}'
        if not self.started:
            return OK, ('waiting for the first command answering step 0' if armed else
                        'holding step 0 until ~/start')
        return OK, f'running ({self.mode})'

    def watchdog_due(self, now_ns):
        """Lockstep: True when a braked period must be taken now (no answer to state k within the
        timeout, or, braked, no answer while holding state k for a controller answering again)."""
        if not self.started or self.finished:
            return False
        if self.holding_since_ns is not None:
            if now_ns - self.holding_since_ns < self.lockstep_timeout_ns:
                return False
            self.holding_since_ns = None
            return True
        if self.brakes:
            return True
        return (self.waiting_since_ns is not None
                and now_ns - self.waiting_since_ns >= self.lockstep_timeout_ns)


class LoopHealth:
    """The loop's own diagnosis over the last `window` periods (a loop fault is not an actuator
    fault): the share of late and of braked periods, and the command latency.

    Levels: ERROR while the brakes are engaged or more than `error_share` of the window was late;
    WARN when any period of the window was braked or more than `warn_share` was late; else OK.
    """

    def __init__(self, window, warn_share=0.01, error_share=0.10):
        if int(window) != window or window < 1:
            raise ValueError(f'window must be an integer >= 1 periods, got {window}')
        if not 0.0 <= warn_share <= error_share <= 1.0:
            raise ValueError(f'need 0 <= warn_share <= error_share <= 1, got {warn_share}, '
                             f'{error_share}')
        self.window, self.warn_share, self.error_share = int(window), warn_share, error_share
        self._late = bytearray(self.window)
        self._braked = bytearray(self.window)
        self._latency = np.full(self.window, np.nan)
        self._i = self.periods = self.late_in_window = self.braked_in_window = 0
        self.brakes = False

    def record(self, period, latency=float('nan')):
        """Count one Period with its command latency [s] (NaN if none arrived in time)."""
        i = self._i
        self.late_in_window += period.late - self._late[i]
        self.braked_in_window += period.braked - self._braked[i]
        self._late[i], self._braked[i] = period.late, period.braked
        self._latency[i] = latency
        self._i = (i + 1) % self.window
        self.periods += 1
        self.brakes = period.braked

    def values(self):
        """Key figures of the window, for diagnostics."""
        n = min(self.periods, self.window)
        lat = self._latency[np.isfinite(self._latency)] if n else self._latency[:0]
        return dict(window_periods=n,
                    late_share=self.late_in_window / n if n else 0.0,
                    braked_share=self.braked_in_window / n if n else 0.0,
                    latency_p99=float(np.percentile(lat, 99)) if lat.size else float('nan'))

    def level(self):
        """(OK | WARN | ERROR, message)."""
        n = min(self.periods, self.window)
        if not n:
            return OK, 'no period yet'
        late, braked = self.late_in_window / n, self.braked_in_window / n
        text = (f'{100 * late:.1f} % of the last {n} periods late, {100 * braked:.1f} % braked')
        if self.brakes:
            return ERROR, f'loop fault: brakes engaged (no valid command); {text}'
        if late > self.error_share:
            return ERROR, f'loop fault: {text}'
        if braked > 0 or late > self.warn_share:
            return WARN, f'loop degraded: {text}'
        return OK, f'loop closes in time: {text}'


def unexpected_publishers(commanders, fault_publishers, injector='ftc_fault_injector'):
    """A description of who should not publish the driver's inputs, or '': more than one node
    on the torque command topic, or a node other than the injector on the active faults."""
    others = [x for x in fault_publishers if x.rsplit('/', 1)[-1] != injector]
    parts = []
    if len(commanders) > 1:
        parts.append(f'{len(commanders)} commanders ({", ".join(commanders)})')
    if others:
        parts.append(f'active faults from {", ".join(others)}')
    return '; '.join(parts)


def start_refusal(topics, wanted, matched):
    """Why a run cannot begin yet (ftc_interfaces/StartRun), or '' when it can.

    `topics` and `wanted` are the request's parallel arrays: each topic must have at least that
    many subscriptions matched by the driver's publisher; `matched` is {output topic: subscriptions
    matched now}. A topic the driver does not publish, or arrays of different lengths, are refused
    with the reason (the caller's mistake, not a wait).
    """
    if len(topics) != len(wanted):
        return f'invalid request: {len(topics)} topics but {len(wanted)} subscription counts'
    unknown = [t for t in topics if t not in matched]
    if unknown:
        return (f'invalid request: the driver does not publish {", ".join(unknown)} '
                f'(its outputs: {", ".join(sorted(matched))})')
    short = [f'{t} {matched[t]} of {n}' for t, n in zip(topics, wanted) if matched[t] < n]
    return f'waiting for subscriptions to match: {", ".join(short)}' if short else ''
