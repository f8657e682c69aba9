"""The verdict on a run of the graph: did it last its planned duration with a healthy loop?

From the driver's counters of its last /sim/driver_status (ftc_interfaces/DriverStatus: `step`,
`late_cycles`, `missed_cycles`, `finished`), live (the runners) or recorded (the analysis of a
bag). A run FAILS when

- it ended early: a planned duration was set (> 0) and the driver never reported the run
  `finished` (it stops stepping exactly at the planned duration and says so); or
- the loop degraded beyond the threshold: any missed period (the watchdog had engaged the brakes:
  the arm was held instead of controlled), or more than LATE_SHARE_LIMIT (1 %) of the periods
  late (the command of the period before was held, zero-order hold).

In lockstep every late period is also missed (the driver waits for the command; it brakes only
when none came for `lockstep_watchdog_timeout`), so a lockstep run fails on any late period.
Runners exit EXIT_RUN_FAILED (ftc_ros_common.exit_codes) for a failed verdict; README, "Exit
codes".
"""
from dataclasses import dataclass
from typing import Any

LATE_SHARE_LIMIT = 0.01     # share of the periods that may be late in a run that passes


@dataclass(frozen=True)
class Verdict:
    """`failed` (bool), `reasons` (one phrase each) and the counters it was made from."""

    failed: bool
    reasons: tuple
    steps: int
    late_cycles: int
    missed_cycles: int
    finished: bool

    def line(self) -> str:
        """One line for the user, e.g. 'verdict: ok (20000 periods, 0 late, 0 missed)'."""
        counts = (f'{self.steps} periods, {self.late_cycles} late, '
                  f'{self.missed_cycles} missed (braked)')
        if not self.failed:
            return f'verdict: ok ({counts})'
        return f'verdict: RUN FAILED: {"; ".join(self.reasons)} ({counts})'


def run_verdict(steps: int, late_cycles: int, missed_cycles: int, finished: bool,
                planned_duration: float, dt: float) -> Verdict:
    """The Verdict of a run whose driver reached step `steps` with these counters.

    planned_duration [s]: the driver's `duration` (0 or None: open-ended, never "early");
    dt [s]: the control period, to say where an early run stopped.
    """
    steps, late, missed = int(steps), int(late_cycles), int(missed_cycles)
    reasons = []
    if planned_duration and not finished:
        reasons.append(f'ended early, at {steps * dt:g} s of a planned {planned_duration:g} s')
    if missed:
        reasons.append(f'{missed} missed period(s): the brakes were engaged')
    if late > LATE_SHARE_LIMIT * max(steps, 1):
        reasons.append(f'{late} late period(s), {100.0 * late / max(steps, 1):.2g} % of the '
                       f'periods (limit {100 * LATE_SHARE_LIMIT:g} %)')
    return Verdict(bool(reasons), tuple(reasons), steps, late, missed, bool(finished))


def status_verdict(status: Any, planned_duration: float, dt: float) -> Verdict:
    """The Verdict from a DriverStatus message (or anything with its fields)."""
    return run_verdict(status.step, status.late_cycles, status.missed_cycles, status.finished,
                       planned_duration, dt)
