"""ftc_core.run_config: the one factory of a run's drive and loop, for the offline simulator and
the driver node, its checks (each names the parameter and the condition), the driver's
parameters both ways, and the gain overrides' one merge (ftc_core.gains.with_overrides)."""
import dataclasses
import math

import numpy as np
import pytest

from ftc_core.drive_loop import DriveLoop
from ftc_core.gains import GainError, load_preset, with_overrides
from ftc_core.robot_model import ModelError, joint_names, load_robot
from ftc_core.run_config import (DRIVER_PARAMETERS, EncoderSettings, LoopSettings, RunConfig,
                                 RunConfigError, build_drive, build_loop, driver_parameters)
from ftc_core.scenario import load_scenario
from ftc_core.simulator import build_components


def defaults():
    return driver_parameters(RunConfig(), LoopSettings())


def test_joint_names_are_read_without_the_model_and_match_it(tmp_path):
    assert joint_names() == load_robot().joint_names == ('joint_1', 'joint_2', 'joint_3')
    broken = tmp_path / 'broken.urdf'
    broken.write_text('<robot name="r"><link name="a"/><joint name="j" type="revolute">'
                      '<parent link="a"/></joint></robot>')
    with pytest.raises(ValueError, match="joint 'j' needs a <parent> and a <child>"):
        joint_names(broken)


def test_the_driver_parameters_round_trip_through_the_run_config():
    params = defaults()
    assert {name for name, _ in DRIVER_PARAMETERS} - set(params) == {'model_error.payload_com'}
    params.update({'model_error.payload_com': [0.0, 0.0, 0.1], 'model_error.payload_mass': 2.0,
                   'encoder.ideal': True, 'initial_positions': [0.1, -0.2, 0.3], 'dt': 0.001,
                   'clock_mode': 'lockstep', 'duration': 3.0})
    config, loop = RunConfig.from_parameters(params), LoopSettings.from_parameters(params)
    assert config.model_error == ModelError(payload_mass=2.0, payload_com=(0.0, 0.0, 0.1))
    assert config.encoder == EncoderSettings(ideal=True)
    assert config.initial_positions == (0.1, -0.2, 0.3)
    assert driver_parameters(config, loop) == params
    assert loop.final_step(config.dt) == 3000 and LoopSettings().final_step(0.002) is None
    assert loop.every('clock_period', 0.002) == 25 and LoopSettings(clock_period=0.0).every(
        'clock_period', 0.002) == 1


@pytest.mark.parametrize('name, value, needle', [
    ('dt', -0.002, 'dt: must be finite and > 0 s, got -0.002'),
    ('plant_substeps', 0, 'plant_substeps: must be >= 1, got 0'),
    ('encoder.velocity_cutoff_hz', math.inf,
     'encoder.velocity_cutoff_hz: must be finite and >= 0 Hz'),
    ('model_error.mass_scale', 0.0, 'model_error.mass_scale must be > 0'),
    ('clock_mode', 'bogus', "clock_mode: must be one of realtime, lockstep, got 'bogus'"),
    ('watchdog_cycles', 0, 'watchdog_cycles: must be >= 1 period, got 0'),
    ('max_command_age', -1, 'max_command_age: must be >= 0 periods, got -1'),
    ('lockstep_watchdog_timeout', math.nan, 'lockstep_watchdog_timeout: must be finite and > 0 s'),
    ('resend_period', 0.0, 'resend_period: must be finite and > 0 s, got 0.0'),
    ('duration', -1.0, 'duration: must be finite and >= 0 s, got -1.0'),
    ('clock_period', -0.01, 'clock_period: must be finite and >= 0 s, got -0.01'),
    ('status_period', -1.0, 'status_period: must be finite and >= 0 s, got -1.0'),
])
def test_a_bad_parameter_is_refused_naming_it_and_the_condition(name, value, needle):
    params = dict(defaults(), **{name: value})
    with pytest.raises(RunConfigError) as err:
        RunConfig.from_parameters(params)
        LoopSettings.from_parameters(params)
    assert needle in str(err.value)


@pytest.mark.parametrize('q0, needle', [
    ([0.0, 0.0], 'initial_positions: need 3 finite values [rad], got [0.0, 0.0]'),
    ([0.0, math.nan, 0.0], 'initial_positions: need 3 finite values'),
    ([0.0, 9.0, 0.0], 'initial_positions: joint_2 = 9 rad is outside its limits'),
])
def test_a_start_pose_the_arm_cannot_take_is_refused_by_the_factory(q0, needle):
    with pytest.raises(RunConfigError) as err:
        build_drive(RunConfig(initial_positions=q0))
    assert needle in str(err.value)


def test_the_factory_builds_the_drive_and_loop_of_the_config():
    config = RunConfig(dt=0.001, plant_substeps=2, initial_positions=(0.1, 0.2, -0.1),
                       model_error=ModelError(friction_scale=2.0), actuator_limits=False,
                       encoder=EncoderSettings(ideal=False, velocity_cutoff_hz=50.0))
    drive = build_drive(config)
    assert drive.dt == 0.001 and drive.step_index == 0
    np.testing.assert_array_equal(drive.plant.q, [0.1, 0.2, -0.1])
    assert drive.plant.dynamics.model_error.friction_scale == 2.0
    assert not drive.faults.specs and drive.plant.substeps == 2 and not drive.actuator_limits
    assert not drive.encoder.ideal
    np.testing.assert_allclose(drive.encoder.a, np.exp(-2.0 * np.pi * 50.0 * 0.001))
    loop = build_loop(drive, LoopSettings(clock_mode='lockstep', duration=1.0))
    assert isinstance(loop, DriveLoop) and loop.mode == 'lockstep' and loop.final_step == 1000


def test_the_simulator_builds_its_drive_through_the_factory():
    scenario = load_scenario('exp_single_fault')
    comp = build_components(scenario, 'aftc_ssmc')
    config = scenario.run_config()
    drive = build_drive(config)
    assert config.initial_positions == tuple(comp.drive.plant.q)
    for name in ('q', 'dq'):
        np.testing.assert_array_equal(getattr(drive.plant, name), getattr(comp.drive.plant, name))
    np.testing.assert_array_equal(drive.sample().q_meas, comp.drive.sample().q_meas)
    assert comp.drive.plant.dynamics.model_error == scenario.model_error
    assert comp.controller.preset == config.gain_preset() == scenario.gain_preset()


def test_gain_overrides_have_one_merge_for_scenarios_and_nodes():
    preset = load_preset('paper_experiment')
    assert with_overrides(preset) is preset
    merged = with_overrides(preset, eso={'eps': 0.05}, detection={'persistence': 7})
    assert merged.eso.eps == (0.05,) * 3 and merged.eso.alpha == preset.eso.alpha
    assert merged.detection.persistence == 7 and merged.detection.lower == preset.detection.lower
    assert merged.controllers == preset.controllers
    with pytest.raises(GainError, match=r'^eso\.alpha = .*not Hurwitz'):
        with_overrides(preset, eso={'alpha': [1.0, 1.0, 2.0]})
    with pytest.raises(GainError, match=r'^file.yaml: eso\.eps'):
        with_overrides(preset, eso={'eps': 2.0}, where='file.yaml: ')
    raw = dict(load_scenario('exp_single_fault').raw, eso={'eps': 0.05})
    scenario = load_scenario(raw)
    assert scenario.gain_preset() == dataclasses.replace(merged, detection=preset.detection)
