"""What the controller node reports on /diagnostics, without ROS: levels, texts and key/values.

`ControllerReport` is a snapshot of the controller node's state (law, preset, the last Command,
whether estimates are in use); its two statuses are

- `law_status` ("control law"): OK while waiting for the first joint state, for PFTC-SMC (no
  fault compensation by design, Eq. 48) and while the fault estimate is used (Eq. 25, 46-47);
  WARN while a compensating law runs without it (the core's fallback, controller.py) and why;
- `reconfiguration_status` ("reconfiguration"): OK while every joint is in the law (or
  reconfiguration is off), WARN with which joint, since when, why and its policy while one is
  out (controller.py, "Reconfiguration").

`key` is what a change of triggers diagnostics at once (law, preset, estimate availability and
use, reconfiguration reasons); the node compares it with that of the last report published.
The levels are diagnostic_levels'; the node builds the messages.
"""
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

from ftc_core.control_laws import compensates
from ftc_core.controller import POLICIES, Command
from ftc_core.diagnostic_levels import OK, WARN


class Status(NamedTuple):
    """One diagnostic status: level (diagnostic_levels), message, key/values."""
    level: bytes
    message: str
    values: dict[str, Any]


@dataclass(frozen=True)
class ControllerReport:
    """The controller node's state for its diagnostics.

    law, preset: the running selection; command: the last Command (None before the first joint
    state); estimate_available: whether estimates are in use (false while running without);
    why: why the estimate went missing (None: not known); fallback_steps: steps answered without
    an estimate so far; wait_for_estimate: lockstep; reconfiguration: whether the controller takes
    a failed joint out of the law; joint_names: in URDF order.
    """

    law: str
    preset: str
    command: Command | None
    estimate_available: bool
    why: str | None
    fallback_steps: int
    wait_for_estimate: bool
    reconfiguration: bool
    joint_names: Sequence[str]

    @property
    def key(self) -> tuple[Any, ...]:
        """What a change of is published at once."""
        cmd = self.command
        return (self.law, self.preset, self.estimate_available,
                None if cmd is None else cmd.estimate_used,
                None if cmd is None else cmd.reconfiguration_reason)

    def law_status(self) -> Status:
        """The control law's status (module docstring)."""
        cmd, law = self.command, self.law
        values = dict(law=law, preset=self.preset, step=-1 if cmd is None else cmd.step,
                      estimate_used=bool(cmd and cmd.estimate_used),
                      estimate_available=self.estimate_available,
                      fallback_steps=self.fallback_steps,
                      wait_for_estimate=self.wait_for_estimate)
        if cmd is None:
            return Status(OK, f'{law}: waiting for /joint_states', values)
        if not compensates(law):
            return Status(OK, f'{law}: no fault compensation (by design)', values)
        if self.estimate_available:
            return Status(OK, f'{law}: fault estimate used', values)
        return Status(WARN, f'{law} running without compensation: '
                      f'{self.why or "no fault estimate"}', values)

    def reconfiguration_status(self) -> Status:
        """WARN with which joint, when and why while a joint is out of the law, else OK."""
        cmd, names = self.command, self.joint_names
        out = [] if cmd is None else [j for j, r in enumerate(cmd.reconfiguration_reason) if r]
        values: dict[str, Any] = dict(reconfiguration=self.reconfiguration,
                                      excluded=','.join(names[j] for j in out))
        if cmd is None or not out:
            return Status(OK, 'all joints in the law' if self.reconfiguration else
                          'off: the law never excludes a joint', values)
        parts = []
        for j in out:
            since, reason = float(cmd.reconfiguration_time[j]), cmd.reconfiguration_reason[j]
            values[f'{names[j]}.time'] = since
            values[f'{names[j]}.reason'] = reason
            values[f'{names[j]}.policy'] = POLICIES[reason]
            parts.append(f'{names[j]} out of the law since t = {since:.3f} s ({reason}, '
                         f'{POLICIES[reason]} policy)')
        return Status(WARN, '; '.join(parts), values)
