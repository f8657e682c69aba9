"""When a monitoring message of a step is sent: the rule the driver's /clock and
/sim/driver_status and the controller's /ftc/controller_state share.

Every message to another process costs it a wake-up (docs/performance.md), so the topics that
only monitor the run go at a lower rate than the loop, as Gazebo's /clock and ros2_control's
state publishers do: every `period` of graph time in whole control periods, at once when what
the message reports changed since the last one sent (its key: the driver's counters and flags,
the controller's law, estimate use and exclusions), and when the caller forces one (the last
step, a resent state).

The driver's /diagnostics follows a rule of its own (`WorstSince`): once a second of graph
time with the worst status offered since the last array, and at once when the statuses get
worse than the ones last published, so a fault is seen within a period and a short one is not
lost between two arrays.
"""
from collections.abc import Hashable

from ftc_core.diagnostic_levels import OK


def period_steps(period: float, dt: float) -> int:
    """A publication period [s] in whole control periods of dt, at least one (0 = every step)."""
    return max(1, round(period / dt))


class Publication:
    """Whether the message of step k is due; see the module docstring."""

    def __init__(self, every: int):
        if every < 1:
            raise ValueError(f'a publication period of {every} steps: need >= 1')
        self.every = every
        self._sent: Hashable = None      # the key of the last message due

    def due(self, k: int, key: Hashable = None, force: bool = False) -> bool:
        """True (and `key` remembered) when step k's message is to be sent."""
        if force or k % self.every == 0 or key != self._sent:
            self._sent = key
            return True
        return False


class WorstSince:
    """The worst (level, message) offered since the last publication, and whether a status
    that got worse is to be published at once (module docstring). Levels are
    diagnostic_levels' bytes, which order as the levels do."""

    def __init__(self) -> None:
        self.window: tuple[bytes, str] = (OK, '')   # the worst offered since the last one sent
        self.published: bytes | None = None         # the worst level last published

    def offer(self, level: bytes, message: str, *others: bytes) -> bool:
        """Offer the status of a step (`others`: the levels of the statuses sent with it);
        True if it is to be published now: nothing published yet, or worse than the last."""
        if level > self.window[0] or not self.window[1]:
            self.window = (level, message)
        return self.published is None or max((level, *others)) > self.published

    def sent(self, level: bytes) -> None:
        """The array was published with `level` as its worst: a new window starts."""
        self.published, self.window = level, (OK, '')
