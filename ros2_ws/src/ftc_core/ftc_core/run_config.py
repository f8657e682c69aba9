"""What one run of the arm needs, and the one factory of its drive (docs/architecture.md).

`RunConfig` is the configuration of a run: the period, the plant's model error (Eq. 2: payload,
masses, the friction of Eq. 44), the encoders, the actuator limits, the plant's integration
sub-steps, the start state, and the gain preset with its ESO and detection overrides. The gear
ratios, encoder lines and limits come from the robot description (ftc_core.robot_model). The
offline simulator and the nodes build from it, through the same checks:

    Scenario.run_config()            a scenario's run (ftc_core.scenario)
    RunConfig.from_parameters(p)     the driver node's parameters (a flat {name: value})
    driver_parameters(config)        the inverse, for the launcher (fara_bringup.scenario_params)
    build_drive(config, faults)      the SimulatedDrive (plant, encoders, end stops), reset
    config.gain_preset(n)            the preset with the overrides (ftc_core.gains.with_overrides)

`LoopSettings` is the rest of the driver's configuration: the clock mode and the step protocol's
limits (ftc_core.drive_loop.DriveLoop, built by `build_loop`) and its publication periods.

Every check raises `RunConfigError`, whose message names the parameter and the condition (the
driver node turns it into its configuration error, exit code 2).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np

from ftc_core.drive import SimulatedDrive
from ftc_core.dynamics import RobotDynamics
from ftc_core.drive_loop import CLOCK_MODES, DriveLoop
from ftc_core.encoder import Encoder
from ftc_core.faults import FaultSet
from ftc_core.gains import PRESETS_FILE, GainPreset, load_preset, with_overrides
from ftc_core.publication import period_steps
from ftc_core.robot_model import ModelError, load_robot

__all__ = ['RunConfig', 'RunConfigError', 'EncoderSettings', 'LoopSettings', 'build_drive',
           'build_loop', 'driver_parameters', 'DRIVER_PARAMETERS', 'DEFAULT_DT']

DEFAULT_DT = 0.002   # s: 500 Hz


class RunConfigError(ValueError):
    """A run that cannot be built; the message names the parameter and the condition."""


@dataclass(frozen=True)
class EncoderSettings:
    """``ideal`` passes the true state through; otherwise the robot's incremental encoders with a
    velocity low-pass of ``velocity_cutoff_hz`` (0 = unfiltered)."""

    ideal: bool = True
    velocity_cutoff_hz: float = 0.0

    def describe(self) -> str:
        if self.ideal:
            return 'ideal'
        cut = 'unfiltered' if self.velocity_cutoff_hz == 0 else f'{self.velocity_cutoff_hz:g} Hz'
        return f'2048-line x4 incremental, velocity {cut}'


def _finite(name: str, value: object, low: float, low_open: bool, unit: str) -> None:
    ok = (not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
          and (value > low if low_open else value >= low))
    if not ok:
        raise RunConfigError(f'{name}: must be finite and {">" if low_open else ">="} {low:g}'
                             f'{unit}, got {value}')


def _at_least(name: str, value: object, low: int, unit: str = '') -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise RunConfigError(f'{name}: must be >= {low}{unit}, got {value}')


@dataclass(frozen=True)
class RunConfig:
    """What a run needs (the module docstring); the field names are the driver's parameters."""

    dt: float = DEFAULT_DT                                   # s, > 0
    model_error: ModelError = field(default_factory=ModelError)
    encoder: EncoderSettings = EncoderSettings(ideal=False)
    actuator_limits: bool = True       # False: ideal actuators, no saturation, no end stops
    plant_substeps: int = 1            # RK4 steps per period, >= 1
    initial_positions: tuple[float, ...] = (0.0, 0.0, 0.0)   # rad, inside the position limits
    initial_velocities: tuple[float, ...] | None = None      # rad/s; None: at rest
    gains: str = 'paper_experiment'    # a preset of the presets file
    presets_file: str = str(PRESETS_FILE)
    eso_overrides: Mapping = field(default_factory=dict)         # alpha, eps, v
    detection_overrides: Mapping = field(default_factory=dict)   # lower, upper, persistence

    def __post_init__(self) -> None:
        _finite('dt', self.dt, 0.0, True, ' s')
        _at_least('plant_substeps', self.plant_substeps, 1)
        _finite('encoder.velocity_cutoff_hz', self.encoder.velocity_cutoff_hz, 0.0, False, ' Hz')
        object.__setattr__(self, 'initial_positions',
                           tuple(float(x) for x in self.initial_positions))
        if self.initial_velocities is not None:
            object.__setattr__(self, 'initial_velocities',
                               tuple(float(x) for x in self.initial_velocities))

    @classmethod
    def from_parameters(cls, params: Mapping) -> RunConfig:
        """The run of the driver node's parameters ({name: value}, names of DRIVER_PARAMETERS;
        model_error.payload_com None = unset)."""
        com = params.get('model_error.payload_com')
        try:
            error = ModelError(payload_mass=params['model_error.payload_mass'],
                               payload_com=None if com is None else tuple(com),
                               mass_scale=params['model_error.mass_scale'],
                               friction_scale=params['model_error.friction_scale'])
        except ValueError as err:
            raise RunConfigError(str(err).replace('ModelError.', 'model_error.')) from None
        encoder = EncoderSettings(ideal=params['encoder.ideal'],
                                  velocity_cutoff_hz=params['encoder.velocity_cutoff_hz'])
        return cls(dt=params['dt'], model_error=error, encoder=encoder,
                   actuator_limits=params['actuator_limits'],
                   plant_substeps=params['plant_substeps'],
                   initial_positions=tuple(params['initial_positions']))

    def gain_preset(self, n: int = 3) -> GainPreset:
        """The gain preset with this run's ESO and detection overrides (validated; GainError)."""
        return with_overrides(load_preset(self.gains, n, path=self.presets_file),
                              eso=self.eso_overrides, detection=self.detection_overrides)


def start_state(config: RunConfig, plant: RobotDynamics) -> tuple[np.ndarray, np.ndarray | None]:
    """(q0, dq0) of `config` for the arm `plant`: q0 checked finite and inside the position
    limits; dq0 None for a start at rest."""
    names, n = plant.joint_names, plant.n
    q0 = np.array(config.initial_positions)
    if q0.shape != (n,) or not np.all(np.isfinite(q0)):
        raise RunConfigError(f'initial_positions: need {n} finite values [rad], got '
                             f'{q0.tolist()}')
    outside = (q0 < plant.position_lower) | (q0 > plant.position_upper)
    if outside.any():
        j = int(np.argmax(outside))
        low, high = plant.position_lower[j], plant.position_upper[j]
        raise RunConfigError(f'initial_positions: {names[j]} = {q0[j]:g} rad is outside its '
                             f'limits [{low:g}, {high:g}] rad')
    dq0 = None if config.initial_velocities is None else np.array(config.initial_velocities)
    return q0, dq0


def build_drive(config: RunConfig, faults: FaultSet | None = None) -> SimulatedDrive:
    """The drive of `config` (plant with its model error, encoders, end stops, torque limits),
    reset at the start state (`start_state`); `faults` default: none."""
    plant = load_robot(config.model_error)
    q0, dq0 = start_state(config, plant)
    train = plant.drive_train
    encoder = Encoder(train.encoder_lines, train.gear_ratio, config.dt,
                      cutoff_hz=config.encoder.velocity_cutoff_hz, ideal=config.encoder.ideal)
    drive = SimulatedDrive(plant, FaultSet(plant.joint_names) if faults is None else faults,
                           encoder, config.dt, config.plant_substeps, config.actuator_limits)
    drive.reset(q0, dq0)
    return drive


@dataclass(frozen=True)
class LoopSettings:
    """The driver's clock mode, step-protocol limits and publication periods (DRIVER_PARAMETERS
    says what each means)."""

    clock_mode: str = 'realtime'
    watchdog_cycles: int = 25               # periods, >= 1
    max_command_age: int = 2                # periods, >= 0
    lockstep_watchdog_timeout: float = 1.0  # s, > 0
    resend_period: float = 0.1              # s, > 0
    autostart: bool = True
    duration: float = 0.0                   # s, >= 0; 0 = until stopped
    clock_period: float = 0.05              # s, >= 0; 0 = every period
    status_period: float = 0.1              # s, >= 0; 0 = every period

    def __post_init__(self) -> None:
        if self.clock_mode not in CLOCK_MODES:
            raise RunConfigError(f'clock_mode: must be one of {", ".join(CLOCK_MODES)}, got '
                                 f'{self.clock_mode!r}')
        _at_least('watchdog_cycles', self.watchdog_cycles, 1, ' period')
        _finite('lockstep_watchdog_timeout', self.lockstep_watchdog_timeout, 0.0, True, ' s')
        _finite('resend_period', self.resend_period, 0.0, True, ' s')
        _finite('duration', self.duration, 0.0, False, ' s')
        _finite('clock_period', self.clock_period, 0.0, False, ' s')
        _finite('status_period', self.status_period, 0.0, False, ' s')
        _at_least('max_command_age', self.max_command_age, 0, ' periods')

    @classmethod
    def from_parameters(cls, params: Mapping) -> LoopSettings:
        """The settings of the driver node's parameters ({name: value})."""
        return cls(**{f.name: params[f.name] for f in fields(cls)})

    @property
    def lockstep_timeout_ns(self) -> int:
        """The lockstep watchdog's timeout [ns], measured on the monotonic clock (not counted in
        timer ticks, which a busy executor delivers late)."""
        return round(self.lockstep_watchdog_timeout * 1e9)

    def every(self, name: str, dt: float) -> int:
        """A publication period (clock_period, status_period) in whole control periods >= 1."""
        return period_steps(getattr(self, name), dt)

    def final_step(self, dt: float) -> int | None:
        """The step at which the run is finished (None: never)."""
        return round(self.duration / dt) if self.duration > 0.0 else None


def build_loop(drive: SimulatedDrive, settings: LoopSettings) -> DriveLoop:
    """The step protocol (ftc_core.drive_loop.DriveLoop) of `drive` with `settings`."""
    return DriveLoop(drive, settings.clock_mode, watchdog_cycles=settings.watchdog_cycles,
                     lockstep_timeout_ns=settings.lockstep_timeout_ns,
                     max_command_age=settings.max_command_age,
                     final_step=settings.final_step(drive.dt))


# The driver node's parameters: (name, description with unit); the defaults are those of
# RunConfig and LoopSettings (`driver_parameters`). model_error.payload_com has none (unset).
DRIVER_PARAMETERS = (
    ('clock_mode', "realtime (absolute-deadline loop at dt on the wall clock) or lockstep "
     "(advance when the command answering the current state arrives)"),
    ('dt', 'control period [s], a whole number of nanoseconds (0.002 = 500 Hz)'),
    ('plant_substeps', 'RK4 integration steps per control period [-], >= 1'),
    ('initial_positions', 'start pose [rad] in URDF joint order, inside the position limits; '
     'the arm starts at rest and the encoders are homed there'),
    ('model_error.payload_mass', 'plant model error: payload point mass on link_3 [kg], >= 0'),
    ('model_error.payload_com', 'plant model error: payload position (x, y, z) in the link_3 '
     'frame [m]; unset = the tool-flange origin'),
    ('model_error.mass_scale', 'plant model error: factor on every link mass and inertia [-], '
     '> 0'),
    ('model_error.friction_scale', 'plant model error: factor on the Coulomb and viscous '
     'friction of Eq. 44 [-], >= 0'),
    ('actuator_limits', 'true: saturate the command to the torque limits and stop the joints '
     'at the position limits; false: ideal actuators, neither (the paper\'s Section 5 setting) '
     '[bool]'),
    ('encoder.ideal', 'true: report the true q and dq instead of the encoder reading [bool]'),
    ('encoder.velocity_cutoff_hz', 'cut-off of the low-pass on the count-difference velocity '
     '[Hz], 0 = unfiltered'),
    ('watchdog_cycles', 'realtime: control periods without a valid command before the brakes '
     'engage [periods], >= 1 (25 = 50 ms at 500 Hz)'),
    ('max_command_age', 'realtime: a command answering a state up to this many periods before '
     'the current one is still applied (late) instead of holding an older one [periods], >= 0; '
     '0 = only an answer to the current state'),
    ('lockstep_watchdog_timeout', 'lockstep: wall time waiting for the command of the current '
     'step before the brakes engage, and braked, holding a step for a controller that answers '
     'again [s], > 0; long enough that a loaded machine does not trip it, since a braked step '
     'breaks the bit-identity of lockstep runs'),
    ('resend_period', 'wall time between republications of a state the driver waits on [s], '
     '> 0'),
    ('autostart', 'start the run with the first valid command answering step 0 [bool]; false: '
     'hold step 0 until the ~/start service is called (a launcher that must have its recorder '
     'subscribed first)'),
    ('duration', 'graph time after which the driver stops stepping and reports the run '
     'finished [s], >= 0; 0 = until the node is stopped'),
    ('clock_period', 'graph time between /clock messages [s], >= 0, rounded to whole periods; '
     '0 = every period (each /clock costs every use_sim_time node a wake-up)'),
    ('status_period', 'graph time between /sim/driver_status messages [s], >= 0, rounded to '
     'whole periods; 0 = every period; a change of a counter or flag is published at once'),
)


def driver_parameters(config: RunConfig, loop: LoopSettings | None = None) -> dict:
    """The driver node's parameters ({name: value}) of `config` and, if given, `loop`: the
    inverse of RunConfig.from_parameters and LoopSettings.from_parameters."""
    error = config.model_error
    params = {'dt': float(config.dt), 'initial_positions': list(config.initial_positions),
              'plant_substeps': config.plant_substeps,
              'model_error.payload_mass': float(error.payload_mass),
              'model_error.mass_scale': float(error.mass_scale),
              'model_error.friction_scale': float(error.friction_scale),
              'actuator_limits': config.actuator_limits,
              'encoder.ideal': config.encoder.ideal,
              'encoder.velocity_cutoff_hz': float(config.encoder.velocity_cutoff_hz)}
    if error.payload_com is not None:
        params['model_error.payload_com'] = [float(x) for x in error.payload_com]
    if loop is not None:
        params.update({f.name: getattr(loop, f.name) for f in fields(loop)})
    return params
