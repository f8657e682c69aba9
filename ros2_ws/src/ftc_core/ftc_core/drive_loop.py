"""The step protocol of the driver, without ROS or wall time: which command drives which period.

(About 600 lines: one protocol, `DriveLoop`, with the two small policies the driver applies with
it, `LoopHealth` and `ActiveFaultsGate`; its rules read together, so it is one module.)

The driver node (fara_sim_driver) wraps one `DriveLoop`; the node only converts messages, keeps
the wall clock (threads, timers) and publishes. Times are passed in as integers of nanoseconds on
a monotonic clock, so every rule is unit-tested without processes (tests/core/test_drive_loop.py).

State k is the drive's current step: its state has been published and the period [t_k, t_{k+1})
waits for a command. A command is a torque vector with the step of the state it answers.

Admission (`offer`), in both clock modes:
- invalid (wrong length, NaN or Inf, stamp off the grid): rejected and counted;
- from the future (answers a step after k): rejected;
- the same answer again (to a republished state): ignored, not counted;
- a second, different answer to a step answered in the last ANSWERS_KEPT steps: rejected ("one
  commander": the first answer to a step wins). With more than one publisher on the command topic
  (`commanders`, from the node's graph query) it also *contests* the loop, as does, in lockstep
  and unbraked, a stale answer (every earlier state was answered: by another commander): rclpy gives no
  publisher identity per message, so the driver cannot tell which answers are the controller's,
  and a second commander that answers first would otherwise drive the arm. While contested every
  command is rejected and every period is braked (realtime at once, as the command held may be
  the other's; lockstep by the watchdog): a loop fault the observer excludes;
  the contest ends when one commander remains, or after CONTEST_STEPS steps with no second
  answer (the other publisher is silent);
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

Also the driver's other policies, so that the node keeps only timers, topics and calls: who may
set the active faults (`ActiveFaultsGate`: the injector alone; a publisher not named yet is
waited for), when to count the commanders again (`recount_due`), the realtime deadline grid
(`next_deadline`), the DriverStatus fields, the diagnostics' values and levels, the run summary.
"""
from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ftc_core.diagnostic_levels import ERROR, OK, WARN
from ftc_core.drive import CommandWatchdog, SimulatedDrive, check_command
from ftc_core.model_protocol import Vector

CLOCK_MODES = ('realtime', 'lockstep')

APPLY = 'apply'          # lockstep: the answer to state k; call advance(tau) now
PENDING = 'pending'      # realtime: kept for the next tick
REPEAT = 'repeat'        # the same answer again: nothing to do
REJECTED = 'rejected'    # counted; the reason says why

ANSWERS_KEPT = 500       # steps (1 s at 500 Hz) whose first answer is kept to recognise a second
                         # one: a controller waiting for its estimate answers up to 0.5 s late
RECOUNT_NS = 100_000_000  # ns: on second answers, the commanders are counted at most this often
CONTEST_STEPS = 50       # steps without a second answer that end a contest (0.1 s at 500 Hz)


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
    def command_age(self) -> int:
        """Periods between the state the command answers and this period (0: in time)."""
        return self.step - self.command_step if self.command_step >= 0 else -1

    @property
    def held(self) -> bool:
        """No answer within the admission window came: an older command was held (a loop
        fault: the controller did not answer for more than max_command_age + 1 periods)."""
        return self.command_age > self.max_command_age

class RecentAnswers:
    """The first answer taken for each of the last ANSWERS_KEPT steps (step -> torque)."""

    def __init__(self) -> None:
        self._by_step: dict[int, Vector] = {}
        self._order: deque[int] = deque()

    def get(self, step: int) -> Vector | None:
        return self._by_step.get(step)

    def add(self, step: int, tau: Vector) -> None:
        if step not in self._by_step:
            self._order.append(step)
        self._by_step[step] = tau
        while self._order and self._order[0] <= step - ANSWERS_KEPT:
            self._by_step.pop(self._order.popleft(), None)


class DriveLoop:
    """The driver's periods: admission of commands, hold, watchdog, brakes, counters.

    drive: a reset ftc_core.drive.SimulatedDrive; mode: 'realtime' or 'lockstep';
    watchdog_cycles: realtime periods without a new command before the brakes engage;
    lockstep_timeout_ns: lockstep wall time waiting for a command before they engage;
    max_command_age: realtime, the oldest state (in periods before k) whose answer is applied;
    final_step: the step at which the run is finished (None: never).
    """

    def __init__(self, drive: SimulatedDrive, mode: str, watchdog_cycles: int = 25,
                 lockstep_timeout_ns: int = 1_000_000_000, max_command_age: int = 2,
                 final_step: int | None = None) -> None:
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
        self.held: Vector = np.zeros(n)   # the command applied (held) over the next period
        self.applied_step = -1           # the state the held command answers
        # realtime: (tau, step answered) for the next tick
        self.pending: tuple[Vector, int] | None = None
        self.started = False             # a valid command answered step 0
        self.finished = False            # the run reached final_step; no more periods
        self.late = self.missed = self.rejected = 0
        self.braked_streak = 0           # braked periods since the brakes last engaged
        self.last_rejection = ''
        self.answers = RecentAnswers()   # the answer accepted for each recent step
        self.commanders = 1              # publishers on the command topic (the node's count)
        self.commanders_checked_ns: int | None = None   # when the node last counted them
        self._limit_reported = np.zeros(n, dtype=bool)   # end stops reported (newly_at_limit)
        self.contests = 0                # contests begun (a second commander answered)
        # the step of the latest second answer, contested
        self.contested_since_step: int | None = None
        self._contest_seen = RecentAnswers()   # contested: the first answer seen per step
        # lockstep: the wait for state k's answer began then
        self.waiting_since_ns: int | None = None
        # lockstep, braked: holding state k for a controller that answers again, since then
        self.holding_since_ns: int | None = None

    @property
    def step(self) -> int:
        return self.drive.step_index

    @property
    def brakes(self) -> bool:
        return self.drive.brakes

    # -- admission -------------------------------------------------------------------------------

    def offer(self, tau: ArrayLike, step: int | None,
              now_ns: int = 0) -> tuple[str, str | None]:
        """Admit a command answering state `step` (None: stamp off the grid); returns
        (APPLY | PENDING | REPEAT | REJECTED, reason or None)."""
        if self.finished:
            return REJECTED, 'the run is finished'
        tau = np.asarray(tau, dtype=float)
        current = self.step
        reason = check_command(tau, self.n)
        if step is None:
            return self.reject(reason if reason is not None
                               else 'stamp is not on the control grid')
        if reason is None and step > current:
            reason = f'stamp from the future: step {step}, the current step is {current}'
        if reason is None:
            contested = self.contested
            answered = self._answer_to(step)
            if answered is None and contested:
                answered = self._contest_seen.get(step)
            if answered is not None:
                if np.array_equal(answered, tau):
                    return REPEAT, None
                reason = (f'a second, different answer to step {step}: the first answer to a '
                          'step is applied (one commander)')
                if self.commanders > 1:
                    self._contest()
            elif contested:
                self._contest_seen.add(step, tau)
                reason = self.contest_reason()
        if reason is None and step < self.applied_step:
            reason = (f'stale stamp: answers step {step}, the command applied answers step '
                      f'{self.applied_step}')
        elif reason is None and step < current - self.max_command_age:
            reason = (f'stale stamp: answers step {step}, the current step is {current}'
                      + (f' (at most {self.max_command_age} periods old)'
                         if self.max_command_age else ''))
        if reason is not None and reason.startswith('stale') and self.mode == 'lockstep':
            if self.brakes and self.holding_since_ns is None:
                self.holding_since_ns = now_ns     # a controller answers again: hold for it
            elif not self.brakes and self.commanders > 1:
                # unbraked, every state before k was answered: by another commander, which
                # runs the loop ahead of this one (older than ANSWERS_KEPT steps)
                self._contest()
        if reason is not None:
            return self.reject(reason)
        if self.mode == 'lockstep':
            self._accept(tau, step)
            return APPLY, None
        if self.pending is not None and step < self.pending[1]:
            return self.reject(f'stale stamp: answers step {step}, an answer to step '
                               f'{self.pending[1]} is waiting')
        self.pending = (tau, step)
        self._accept(tau, step)
        return PENDING, None

    def reject(self, reason: str) -> tuple[str, str]:
        """Count a command rejected for `reason` (also one the node could not read);
        returns (REJECTED, reason)."""
        self.rejected += 1
        self.last_rejection = reason
        return REJECTED, reason

    def _answer_to(self, step: int) -> Vector | None:
        """The command already accepted for `step`, or None."""
        if self.pending is not None and self.pending[1] == step:
            return self.pending[0]
        return self.answers.get(step)

    def _accept(self, tau: Vector, step: int) -> None:
        self.answers.add(step, tau)

    # -- a contested command topic ------------------------------------------------------------------

    @property
    def contested(self) -> bool:
        """Two commanders answer the same steps: no command is applied (see the module)."""
        if self.contested_since_step is None:
            return False
        if self.commanders <= 1 or self.step > self.contested_since_step + CONTEST_STEPS:
            self.contested_since_step = None
            self._contest_seen = RecentAnswers()
            return False
        return True

    def _contest(self) -> None:
        if not self.contested:
            self.contests += 1
        self.contested_since_step = self.step
        self.pending = None                 # it may be the other commander's

    def count_commanders(self, count: int, now_ns: int) -> None:
        """The node counted `count` publishers on the command topic at `now_ns`."""
        self.commanders, self.commanders_checked_ns = count, now_ns

    def recount_due(self, reason: str | None, now_ns: int) -> bool:
        """After a rejection for `reason`: should the node count the commanders now? On a
        second, different answer while it knows of one only (the second may be new), at most
        every RECOUNT_NS (a flood of second answers must not flood the ROS graph queries)."""
        return (reason is not None and reason.startswith('a second') and self.commanders <= 1
                and (self.commanders_checked_ns is None
                     or now_ns - self.commanders_checked_ns > RECOUNT_NS))

    def contest_reason(self) -> str:
        return (f'contested: {self.commanders} publishers answer the same steps on the command '
                'topic; no command is applied until one remains')

    # -- periods ---------------------------------------------------------------------------------

    def tick(self) -> Period:
        """Realtime: the deadline of period k; lockstep: a braked period (the timeout passed).
        Integrate [t_k, t_{k+1}) with the newest command; returns the Period."""
        pending, self.pending = self.pending, None
        if pending is not None:
            self.held, self.applied_step = pending
            self.started = True
        got = pending is not None
        brakes = self.watchdog.cycle(got) if self.mode == 'realtime' else True
        # contested, the command held may be the other commander's: brake at once
        return self._integrate(brakes or self.contested)

    def advance(self, tau: Vector, now_ns: int = 0) -> Period:
        """Lockstep: apply the command answering state k (offer gave APPLY) and integrate."""
        self.held, self.applied_step = np.asarray(tau, dtype=float), self.step
        self.started = True
        self.holding_since_ns = None
        period = self._integrate(False)
        self.waiting_since_ns = now_ns
        return period

    def _integrate(self, brakes: bool) -> Period:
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

    def drive_status(self, failed: str | None = None, armed: bool = True) -> tuple[bytes, str]:
        """(OK | WARN | ERROR, message) of the drive: the plant (failed: why it stopped), the
        brakes, the end stops, saturation and the run's phase; the loop's own health is
        LoopHealth's."""
        drive, names = self.drive, self.drive.plant.dynamics.joint_names
        if failed:
            return ERROR, f'plant stopped: {failed}'
        if self.contested:
            return ERROR, self.contest_reason()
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

    def status_values(self, done: Period | None = None, latency: float = float('nan'),
                      period: float = 0.0) -> dict[str, Any]:
        """The fields of ftc_interfaces/DriverStatus (but its stamp and clock mode) after the
        Period `done` (None: the start), with its command latency and wall period [s]."""
        drive = self.drive
        return dict(step=self.step, period=float(period), command_latency=float(latency),
                    command_late=done is not None and done.late,
                    command_age=-1 if done is None else done.command_age,
                    command_held=done is not None and done.held, late_cycles=self.late,
                    missed_cycles=self.missed, rejected_commands=self.rejected,
                    saturation_count=drive.saturation_count.tolist(),
                    position_limit_hit=drive.position_limit_hit.tolist(),
                    brakes_engaged=bool(drive.brakes), started=self.started,
                    finished=self.finished)

    def newly_at_limit(self) -> list[str]:
        """The joints that reached an end stop for the first time since the last call (each is
        reported once per run)."""
        hit = self.drive.position_limit_hit
        newly = hit & ~self._limit_reported
        self._limit_reported = self._limit_reported | hit
        return [self.drive.plant.dynamics.joint_names[j] for j in np.flatnonzero(newly)]

    def loop_status(self, health: tuple[bytes, str], failed: str | None = None,
                    rogue: str = '') -> tuple[bytes, str]:
        """(level, message) of the loop diagnostic: LoopHealth's `health` (level, message),
        overruled by a failed plant or a contest (ERROR) and raised to WARN by `rogue`, the
        unexpected publishers of the driver's inputs (unexpected_publishers)."""
        level, message = health
        if failed:
            return ERROR, 'stopped: the plant diverged'
        if self.contested:
            return ERROR, f'{self.contest_reason()}; {rogue}'
        if rogue:
            return max(level, WARN), f'{message}; {rogue}'
        return level, message

    def drive_values(self, overruns: int = 0, faults_refused: int = 0) -> dict[str, Any]:
        """The key values of the drive diagnostic: counters (with the node's realtime overruns
        and refused active-faults messages), brakes, faults, and per joint the saturated periods
        and whether an end stop was hit."""
        drive = self.drive
        values = dict(step=self.step, clock_mode=self.mode, late_cycles=self.late,
                      missed_cycles=self.missed, rejected_commands=self.rejected,
                      last_rejection=self.last_rejection or '-', overruns=overruns,
                      brakes_engaged=bool(drive.brakes), active_faults=len(drive.faults.specs),
                      active_faults_refused=faults_refused)
        for j, name in enumerate(drive.plant.dynamics.joint_names):
            values[f'saturation_count.{name}'] = int(drive.saturation_count[j])
            values[f'position_limit_hit.{name}'] = bool(drive.position_limit_hit[j])
        return values

    def summary(self, timing: Mapping[str, float], overruns: int = 0,
                failed: str | None = None) -> str:
        """One line of run statistics, with `timing` the LoopTiming.summary() of the run."""
        s = timing
        text = (f'run summary ({self.mode}): {self.step} steps, late {self.late}, missed '
                f'{self.missed}, rejected {self.rejected}; periods closed in time '
                f'{100.0 * s["in_time_share"]:.2f} %; command latency p50/p99/max '
                f'{s["latency_p50"] * 1e3:.3f}/{s["latency_p99"] * 1e3:.3f}/'
                f'{s["latency_max"] * 1e3:.3f} ms')
        if failed:
            text += f'; plant stopped: {failed}'
        if self.mode == 'realtime':
            text += (f'; period p50/p99/max {s["period_p50"] * 1e3:.3f}/'
                     f'{s["period_p99"] * 1e3:.3f}/{s["period_max"] * 1e3:.3f} ms, jitter p99 '
                     f'{s["jitter_p99"] * 1e6:.0f} us, overruns {overruns}')
        return text

    def watchdog_wait_ns(self, now_ns: int) -> int | None:
        """Lockstep: ns until a braked period is due (0: now), None while there is no watchdog
        (not started, or finished). Due: no answer to state k within the timeout; braked, every
        period; braked and holding state k for a controller that answers again, when the
        hold times out."""
        if not self.started or self.finished:
            return None
        if self.holding_since_ns is not None:
            return max(0, self.holding_since_ns + self.lockstep_timeout_ns - now_ns)
        if self.brakes:
            return 0
        if self.waiting_since_ns is None:
            return None
        return max(0, self.waiting_since_ns + self.lockstep_timeout_ns - now_ns)

    def watchdog_due(self, now_ns: int) -> bool:
        """Lockstep: True when a braked period must be taken now (watchdog_wait_ns is 0); a
        hold that timed out ends."""
        if self.watchdog_wait_ns(now_ns) != 0:
            return False
        self.holding_since_ns = None
        return True


class LoopHealth:
    """The loop's own diagnosis over the last `window` periods (a loop fault is not an actuator
    fault): the share of late and of braked periods, and the command latency.

    Levels: ERROR while the brakes are engaged or more than `error_share` of the window was late;
    WARN when any period of the window was braked or more than `warn_share` was late; else OK.
    """

    def __init__(self, window: int, warn_share: float = 0.01, error_share: float = 0.10) -> None:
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

    def record(self, period: Period, latency: float = float('nan')) -> None:
        """Count one Period with its command latency [s] (NaN if none arrived in time)."""
        i = self._i
        self.late_in_window += period.late - self._late[i]
        self.braked_in_window += period.braked - self._braked[i]
        self._late[i], self._braked[i] = period.late, period.braked
        self._latency[i] = latency
        self._i = (i + 1) % self.window
        self.periods += 1
        self.brakes = period.braked

    def values(self) -> dict[str, Any]:
        """Key figures of the window, for diagnostics."""
        n = min(self.periods, self.window)
        lat = self._latency[np.isfinite(self._latency)] if n else self._latency[:0]
        return dict(window_periods=n,
                    late_share=self.late_in_window / n if n else 0.0,
                    braked_share=self.braked_in_window / n if n else 0.0,
                    latency_p99=float(np.percentile(lat, 99)) if lat.size else float('nan'))

    def level(self) -> tuple[bytes, str]:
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


INJECTOR = 'ftc_fault_injector'   # the one node whose active faults the driver takes


def foreign_fault_publishers(fault_publishers: Iterable[str],
                             injector: str = INJECTOR) -> list[str]:
    """The publishers of the active faults (node names, with namespace) other than the injector.
    While there is one, the driver takes no active-faults message: it cannot tell whose it is."""
    return [x for x in fault_publishers if x.rsplit('/', 1)[-1] != injector]


UNNAMED = '_NODE_NAME_UNKNOWN_'   # the ROS graph's node name of an endpoint not yet matched to
                                 # its node (the node's own announcement comes after it)
TAKE, WAIT, REFUSE = 'take', 'wait', 'refuse'


def active_faults_verdict(fault_publishers: Sequence[str],
                          injector: str = INJECTOR) -> tuple[str, list[str]]:
    """(TAKE | WAIT | REFUSE, the other publishers) for an active-faults message: taken while
    the injector alone publishes them, refused while a named other node does, and decided later
    while a publisher is not yet named (the injector itself, just discovered, is one)."""
    foreign = foreign_fault_publishers(fault_publishers, injector)
    named = [x for x in foreign if x.rsplit('/', 1)[-1] != UNNAMED]
    if named:
        return REFUSE, named
    return (WAIT, foreign) if foreign else (TAKE, [])


FAULTS_RETRY_NS = 20_000_000      # ns between looks at an active-faults publisher not yet named
FAULTS_WAIT_NS = 2_000_000_000    # ns such a publisher is waited for before a refusal


class ActiveFaultsGate:
    """Which active-faults message the driver takes (rclpy gives no publisher identity per
    message, so the rule is on who publishes: `active_faults_verdict`).

    `decide(publishers, now_ns, message)` keeps the newest message until it is decided: taken
    while the injector alone publishes, refused while another named node does; while a publisher
    is not named yet, the caller looks again every FAULTS_RETRY_NS, and after FAULTS_WAIT_NS of
    waiting the message is refused. After a refusal the driver keeps its faults until the
    injector is alone again (`resubscribe`), then takes the injector's latest (latched) list.
    """

    def __init__(self, injector: str = INJECTOR) -> None:
        self.injector = injector
        self.message = None      # the newest message, not decided yet
        self.waiting_since_ns = None
        self.refused = 0         # messages refused
        self.stale = False       # one was refused: take the injector's again once it is alone

    def decide(self, publishers: Sequence[str], now_ns: int,
               message: Any = None) -> tuple[str | None, Any, list[str]]:
        """(TAKE | WAIT | REFUSE | None, the message decided or None, the other publishers) for
        the newest message (`message` replaces the one kept); None: nothing to decide."""
        if message is not None:
            self.message = message
        if self.message is None:
            return None, None, []
        verdict, others = active_faults_verdict(publishers, self.injector)
        if verdict == WAIT:
            if self.waiting_since_ns is None:
                self.waiting_since_ns = now_ns
            if now_ns - self.waiting_since_ns < FAULTS_WAIT_NS:
                return WAIT, None, others
            verdict = REFUSE        # never named in time
        decided, self.message, self.waiting_since_ns = self.message, None, None
        if verdict == REFUSE:
            self.refused += 1
            self.stale = True
        return verdict, decided, others

    def resubscribe(self, publishers: Sequence[str]) -> bool:
        """True once, when the injector publishes alone again after a refusal: the driver then
        subscribes anew to be given the injector's latest list."""
        if self.stale and not foreign_fault_publishers(publishers, self.injector):
            self.stale = False
            return True
        return False


def unexpected_publishers(commanders: Sequence[str], fault_publishers: Sequence[str],
                          injector: str = INJECTOR) -> str:
    """A description of who should not publish the driver's inputs, or '': more than one node
    on the torque command topic, or a node other than the injector on the active faults."""
    others = foreign_fault_publishers(fault_publishers, injector)
    parts = []
    if len(commanders) > 1:
        parts.append(f'{len(commanders)} commanders ({", ".join(commanders)})')
    if others:
        parts.append(f'active faults from {", ".join(others)}')
    return '; '.join(parts)


def next_deadline(deadline_ns: int, now_ns: int, dt_ns: int) -> tuple[int, int, int]:
    """Realtime: (the deadline after `deadline_ns`, periods skipped, ns behind it) at `now_ns`.
    A loop more than a whole period behind skips to the next grid point (an overrun) rather than
    run the lost periods back to back."""
    deadline_ns += dt_ns
    behind = now_ns - deadline_ns
    skipped = behind // dt_ns if behind > dt_ns else 0
    return deadline_ns + skipped * dt_ns, skipped, behind


def start_refusal(topics: Sequence[str], wanted: Sequence[int],
                  matched: Mapping[str, int]) -> str:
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
