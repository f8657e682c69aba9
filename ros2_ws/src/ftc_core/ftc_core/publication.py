"""When a monitoring message of a step is sent: the rule the driver's /clock and
/sim/driver_status and the controller's /ftc/controller_state share.

Every message to another process costs it a wake-up (docs/performance.md), so the topics that
only monitor the run go at a lower rate than the loop, as Gazebo's /clock and ros2_control's
state publishers do: every `period` of graph time in whole control periods, at once when what
the message reports changed since the last one sent (its key: the driver's counters and flags,
the controller's law, estimate use and exclusions), and when the caller forces one (the last
step, a resent state).
"""
from collections.abc import Hashable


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
