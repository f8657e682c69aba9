"""When the controller answers the state of step k: the lockstep wait for the estimate of k-1.

The controller answers state k with the fault estimate of step k-1 (docs/architecture.md, step
order, 2), chosen by `ftc_core.step_gate.EstimateBuffer`. In lockstep that estimate may still be
to come (`choose` returns WAIT): the state waits, and is answered when the estimate of k-1 (or a
newer one) arrives, or without compensation once the wait is `timeout` s old. In realtime the
buffer never says WAIT and every state is answered at once.

`EstimateWait` holds that rule without ROS: every time is a monotonic integer of ns passed in by
the node, and each call returns the `Answer` to give now (or None); the node turns it into
Controller.command and publications and keeps the steady timer that calls `check`.
"""
from typing import Any, NamedTuple

from ftc_core.step_gate import WAIT, EstimateBuffer


class Answer(NamedTuple):
    """Answer the state of step k (the node's payload `state`) with `estimate` (the buffer's
    payload; None: uncompensated), `why` it is missing when the wait timed out, else None."""
    k: int
    state: Any
    estimate: Any
    why: str | None = None


class EstimateWait:
    """Which state waits for its estimate, since when, and when it is answered.

    `initial` is the estimate of step 0 (the observer's state at reset); `timeout` in s (> 0).
    """

    def __init__(self, estimates: EstimateBuffer, timeout: float, initial: Any) -> None:
        if not timeout > 0:
            raise ValueError(f'timeout must be > 0 s, got {timeout}')
        self.estimates, self.timeout, self.initial = estimates, timeout, initial
        self.pending: tuple[int, Any] | None = None   # (k, state) waiting for the estimate of k-1
        self.since_ns: int | None = None  # when the wait began (a newer state keeps it)

    def waits_on(self, k: int) -> bool:
        """Whether state k is the one waiting (the driver resends it: ignore the copy)."""
        return self.pending is not None and self.pending[0] == k

    def drop(self) -> None:
        """A newer (or new-run) state replaces the one waiting; the wait's start is kept."""
        self.pending = None

    def state(self, k: int, state: Any, now_ns: int) -> Answer | None:
        """State k (admitted by the step gate) at now_ns: the answer to give now, or None if it
        waits for the estimate of k-1. It replaces a state waiting, but not the wait's start:
        a timeout restarted by each state never ended while a braked driver stepped every dt
        (seen after the observer was killed)."""
        self.pending = None
        if k == 0:
            return self._answer(Answer(k, state, self.initial))
        estimate = self.estimates.choose(k)
        if estimate is not WAIT:
            return self._answer(Answer(k, state, estimate))
        self.pending = (k, state)
        if self.since_ns is None:
            self.since_ns = now_ns
        return None

    def estimate(self, step: int, payload: Any) -> Answer | None:
        """The estimate of `step` arrived: keep it; the answer to the state waiting if this is
        the estimate of its step k-1 or a newer one, else None (also for a resend)."""
        if not self.estimates.add(step, payload):
            return None                     # republished for a resent state
        if self.pending is not None and step >= self.pending[0] - 1:
            return self._answer_pending(timed_out=False)
        return None

    def check(self, now_ns: int) -> Answer | None:
        """At now_ns: the answer to the state waiting if the wait is `timeout` old, else None."""
        if (self.pending is not None and self.since_ns is not None
                and now_ns - self.since_ns >= self.timeout * 1e9):
            return self._answer_pending(timed_out=True)
        return None

    def _answer_pending(self, timed_out: bool) -> Answer:
        assert self.pending is not None
        k, state = self.pending
        self.pending = None
        estimate = self.estimates.choose(k)
        if estimate is WAIT:                # timed out
            estimate = None
        return self._answer(Answer(
            k, state, estimate,
            f'no fault estimate of step {k - 1} within {self.timeout} s' if timed_out else None))

    def _answer(self, answer: Answer) -> Answer:
        self.since_ns = None                # answered: the next wait starts anew
        return answer
