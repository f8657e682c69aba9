"""Which joint state a node acts on: the step gate of the controller and the observer, without ROS.

A node turns a state's stamp into its step k and asks `StepGate.admit(k, now_ns)` what to do with
it. The gate keeps the step the node last acted on (its reference) and decides:

- NEXT: k follows the reference (k = last + 1, or a gap of lost states up to `window` steps in
  realtime): act on it (`gap` says how many states were skipped);
- REPEAT: k is the reference again (the driver resends the state it waits on): answer from cache;
- STALE: k is older than the reference: drop it;
- NEW_RUN: k = 0 after a run whose states stopped at least `new_run_silence` ago (a restarted
  driver begins at step 0): reset, then act on it;
- JUMP: k is more than `window` steps ahead of the reference: a loop fault (a forged or corrupt
  stamp), never a new reference; drop it;
- REANCHOR: `stale_limit` states in a row were older than the reference, none older than the one
  before (the driver stepping on, or resending the state it waits on): the reference itself was
  not the driver's (a forged stamp inside the window, or a
  driver that restarted without stepping through 0); act on k as the new reference after a gap.

So one forged message can cost at most `stale_limit` states (or one `new_run_silence`) and can
never freeze the loop or reset it while the real driver runs. The first state a node sees is its
reference, whatever its step (a node that joins a running graph).
"""
from typing import Any

NEXT, REPEAT, STALE, NEW_RUN, JUMP, REANCHOR = (
    'next', 'repeat', 'stale', 'new_run', 'jump', 'reanchor')

DEFAULT_WINDOW = 500              # steps: 1 s at 500 Hz, far beyond any real gap of lost states
DEFAULT_STALE_LIMIT = 10          # older states in a row that show the reference was wrong
DEFAULT_NEW_RUN_SILENCE = 200_000_000   # ns (0.2 s) without states of the run before a step 0


class StepGate:
    """The step protocol of a node that answers (or follows) the driver's states."""

    def __init__(self, window: int = DEFAULT_WINDOW, stale_limit: int = DEFAULT_STALE_LIMIT,
                 new_run_silence_ns: int = DEFAULT_NEW_RUN_SILENCE) -> None:
        if window < 1 or stale_limit < 1 or new_run_silence_ns < 0:
            raise ValueError(f'need window >= 1, stale_limit >= 1, new_run_silence_ns >= 0; got '
                             f'{window}, {stale_limit}, {new_run_silence_ns}')
        self.window, self.stale_limit = int(window), int(stale_limit)
        self.new_run_silence_ns = int(new_run_silence_ns)
        self.reset()

    def reset(self) -> None:
        self.last: int | None = None     # the reference: the step last acted on
        self.last_ns: int | None = None  # when a state of the reference's run last arrived
        self.gap = 0                 # states skipped before the last NEXT or REANCHOR
        self._stale: list[int] = []  # steps of the consecutive older states
        self.jumps = self.stale = self.reanchored = 0   # counters since reset

    def admit(self, k: int, now_ns: int) -> str:
        """What to do with the state of step k arriving at now_ns (monotonic ns)."""
        last = self.last
        self.gap = 0
        if last is None:
            return self._take(k, now_ns, NEXT)
        if k == last:
            self.last_ns = now_ns
            self._stale.clear()
            return REPEAT
        if last < k <= last + self.window:
            self.gap = k - last - 1
            return self._take(k, now_ns, NEXT)
        if k > last:
            self.jumps += 1
            return JUMP
        assert self.last_ns is not None          # set with last, by _take
        if k == 0 and now_ns - self.last_ns >= self.new_run_silence_ns:
            return self._take(k, now_ns, NEW_RUN)
        stale = self._stale
        if stale and k < stale[-1]:
            stale.clear()            # not the driver stepping on (or waiting): just stale
        stale.append(k)
        self.stale += 1
        if len(stale) >= self.stale_limit:
            self.reanchored += 1
            self.gap = 1             # the states between are lost to this node
            return self._take(k, now_ns, REANCHOR)
        return STALE

    def describe(self, verdict: str, k: int) -> str | None:
        """One line for a state of step k the node does not simply act on (STALE, JUMP,
        REANCHOR), else None."""
        if verdict == STALE:
            return f'stale joint state of step {k} after step {self.last}; ignored'
        if verdict == JUMP:
            return (f'far-future joint state of step {k} after step {self.last}; ignored (a loop '
                    'fault: not a step of this run)')
        if verdict == REANCHOR:
            return (f'loop fault: {self.stale_limit} states older than the reference came in a '
                    f"row; the reference was not the driver's; following step {k} again")
        return None

    def _take(self, k: int, now_ns: int, verdict: str) -> str:
        self.last, self.last_ns = k, now_ns
        self._stale.clear()
        return verdict


WAIT = 'wait'                      # EstimateBuffer.choose: the estimate of k-1 is still to come
ESTIMATES_KEPT = 16                # newest fault estimates an EstimateBuffer keeps, by step


class EstimateBuffer:
    """Which fault estimate the controller uses at step k (docs/architecture.md: that of k-1).

    wait: lockstep, the estimate of step k-1 is waited for (`choose` returns WAIT) unless the
    observer is known to be gone (`available` False: waiting every step would slow the run to
    one step per timeout); without it (realtime), and when the estimate of k-1 will not come
    (a newer one is here), the newest estimate of a step before k is used if it is at most
    `max_age` steps old. `choose` returns the estimate's payload, or None (run uncompensated).
    """

    def __init__(self, wait: bool, max_age: int, kept: int = ESTIMATES_KEPT) -> None:
        if int(max_age) != max_age or max_age < 1:
            raise ValueError(f'max_age must be an integer >= 1 steps, got {max_age}')
        self.wait, self.max_age, self.kept = bool(wait), int(max_age), int(kept)
        self.fallback_steps = 0     # steps commanded without an estimate, over its whole life
        self.why: str | None = None  # why the estimate went missing the last time it did
        self.reset()

    def reset(self) -> None:
        self._steps: list[int] = []
        self._payloads: list[Any] = []
        self.available = True       # False while the controller runs without an estimate

    @property
    def newest(self) -> int | None:
        """Step of the newest estimate kept, or None."""
        return self._steps[-1] if self._steps else None

    def note(self, k: int, used: bool, why: str | None = None) -> bool:
        """Record whether the command of step k had an estimate: counts the steps without one
        and, when that changes (`available`), keeps the reason it went missing (`why`: the
        timed-out wait's, else why_none(k)). Returns True on a change (lost or back)."""
        if not used:
            self.fallback_steps += 1
        if used == self.available:
            return False
        self.available = used
        if not used:
            self.why = why if why is not None else self.why_none(k)
        return True

    def why_none(self, k: int) -> str:
        """Why there is no estimate for state k (`choose` gave None): none came yet, or the
        newest is more than `max_age` steps (the controller's max_estimate_age) older."""
        newest = self.newest
        if newest is None:
            return 'no fault estimate yet'
        return (f'newest fault estimate is of step {newest}, {k - newest} steps before state {k} '
                f'(max_estimate_age {self.max_age})')

    def add(self, step: int, payload: Any) -> bool:
        """Keep the estimate of `step`; returns False for a copy of the newest (a resend).
        An older step than the newest means the observer started over: the rest is dropped."""
        if self._steps:
            if step == self._steps[-1]:
                return False
            if step < self._steps[-1]:
                self._steps.clear()
                self._payloads.clear()
        self._steps.append(step)
        self._payloads.append(payload)
        if len(self._steps) > self.kept:
            del self._steps[0], self._payloads[0]
        return True

    def choose(self, k: int) -> Any:
        """The payload to use at step k >= 1, None (uncompensated), or WAIT."""
        best = None
        for step, payload in zip(reversed(self._steps), reversed(self._payloads)):
            if step <= k - 1:
                best = (step, payload)
                break
        if self.wait:
            if best is not None and best[0] == k - 1:
                return best[1]
            if self.newest is None or self.newest < k - 1:
                return WAIT if self.available else None
            # newest >= k: the estimate of k-1 will not come (skipped); take the newest before
        if best is not None and k - best[0] <= self.max_age:
            return best[1]
        return None
