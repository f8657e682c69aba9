"""A scenario file (ftc_core.scenario) as the parameters of the graph's nodes.

The same scenario runs in the offline simulator and in the graph: the driver gets the plant's
model error, the actuator limits (on or off), the encoder settings, the start pose, the period and
the plant sub-steps (the scenario's ftc_core.run_config.RunConfig as the driver's parameters);
the observer and the controller get the gain preset with the scenario's ESO overrides (each
merges them as the simulator does, ftc_core.gains.with_overrides) and the period, the controller
also the law, the trajectory and the scenario's `reconfiguration`; the injector gets the period
(the bound of its faults' frequencies) and the fault schedule (a preset name, or a YAML file
written to `workdir` for a scenario's own list of faults).
"""
import os
from pathlib import Path
from typing import Any

import yaml

from ftc_core.law_switch import LAW_PARAMETER, PRESET_PARAMETER
from ftc_core.robot_model import joint_names
from ftc_core.run_config import driver_parameters
from ftc_core.scenario import Scenario


def graph_parameters(scenario: Scenario, law: str, preset: str | None = None,
                     workdir: str | os.PathLike[str] | None = None) -> dict[str, dict[str, Any]]:
    """{node key: {parameter: value}} for `scenario` (a resolved variant) run with `law`.

    The observer node has no initial-error setting: a scenario with `eso_initial_error` (an
    offline study of the ESO's peaking) is refused with a ValueError."""
    if scenario.eso_initial_error is not None:
        raise ValueError(f'scenario {scenario.name}: eso_initial_error is an offline setting '
                         '(ftc_core.simulator); the observer node has none')
    gains = preset or scenario.gains
    driver = driver_parameters(scenario.run_config())
    overrides = {f'eso.{key}': [float(x) for x in value] if isinstance(value, (list, tuple))
                 else float(value) for key, value in scenario.eso_overrides.items()}
    observer = {'dt': scenario.dt, 'preset': gains, 'actuator_limits': scenario.actuator_limits,
                **overrides}
    return {'driver': driver, 'observer': observer,
            'controller': {'dt': scenario.dt, PRESET_PARAMETER: gains, LAW_PARAMETER: law,
                           **overrides,
                           'trajectory': scenario.trajectory,
                           'reconfiguration': scenario.reconfiguration},
            'injector': {'dt': scenario.dt, 'schedule': _schedule(scenario, workdir)}}


def _schedule(scenario, workdir):
    if scenario.faults_label == 'none':
        return ''
    if scenario.faults_label != 'custom':
        return scenario.faults_label
    if workdir is None:
        raise ValueError(f'scenario {scenario.name} has its own faults: a workdir is needed to '
                         'write them for the injector')
    names = joint_names()
    path = Path(workdir) / f'{scenario.name}_faults.yaml'
    path.write_text(yaml.safe_dump([spec.to_dict(names) for spec in scenario.faults]))
    return str(path)
