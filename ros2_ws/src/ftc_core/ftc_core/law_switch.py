"""A requested switch of the controller's law and gain preset, without ROS: what changed, what
to answer.

The controller node takes a switch as the parameters `controller` (the law) and `preset`, set
together (its service ~/set_controller) or alone (set_parameters). `LawSwitch.requested` resolves
such a set against the running selection: which of the two changed, or none. The node loads the
preset if it changed and validates the pair with `Controller.configure` (controller.py); this
module writes the answers: `NO_CHANGE`, the text of an accepted switch (`accepted`) and of a
refusal (`refusal`, also the start-up error of a law or preset the core refuses).
"""
from collections.abc import Iterable
from dataclasses import dataclass
from typing import NamedTuple

from ftc_core.control_laws import LAWS

LAW_PARAMETER = 'controller'      # the node parameter that names the law
PRESET_PARAMETER = 'preset'       # the node parameter that names the gain preset
NO_CHANGE = 'no change'           # the parameter callback's reason when neither changed
ALREADY_RUNNING = 'no change: already running it'   # the service's answer then


class Selection(NamedTuple):
    """A law (one of control_laws.LAWS) and the name of the gain preset it runs with."""
    law: str
    preset: str


def refusal(selection: Selection, dt: float, reason: object) -> str:
    """Why `selection` is refused at sample time dt [s]: names the parameter at fault (the law if
    it is not a known one, else the preset, whose gains failed) and the core's `reason`."""
    param, value = ((LAW_PARAMETER, selection.law) if selection.law not in LAWS
                    else (PRESET_PARAMETER, selection.preset))
    return (f'parameter {param} = {value!r} refused ({selection.law} of preset '
            f'{selection.preset} at dt = {dt} s): {reason}')


@dataclass(frozen=True)
class LawSwitch:
    """A switch from the running selection `before` to the requested one `after`."""

    before: Selection
    after: Selection

    @classmethod
    def requested(cls, before: Selection,
                  parameters: Iterable[tuple[str, object]]) -> 'LawSwitch':
        """The switch that (name, value) parameters ask for; other parameters are not ours."""
        law, preset = before
        for name, value in parameters:
            if name == LAW_PARAMETER:
                law = str(value)
            elif name == PRESET_PARAMETER:
                preset = str(value)
        return cls(before, Selection(law, preset))

    @property
    def changed(self) -> bool:
        """Whether the law or the preset differs from the running one."""
        return self.after != self.before

    @property
    def preset_changed(self) -> bool:
        """Whether the preset must be loaded (else the running one's gains are kept)."""
        return self.after.preset != self.before.preset

    def refusal(self, dt: float, reason: object) -> str:
        """The answer to a refused switch (module `refusal`)."""
        return refusal(self.after, dt, reason)

    def accepted(self, after_step: int | None, switch_time_constant: float) -> str:
        """The answer to an accepted switch, which takes effect from the command after step
        `after_step` (None: before the first) and is bumpless over `switch_time_constant` s."""
        (law0, preset0), (law, preset) = self.before, self.after
        return (f'switched from {law0} ({preset0}) to {law} ({preset}) after step {after_step}, '
                f'bumpless over {switch_time_constant} s')
