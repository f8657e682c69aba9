"""Scenario files of the offline simulator: loading and validation.

A scenario is one YAML mapping (the presets live in ``ftc_core/scenarios/*.yaml``; the schema is
also in docs/scenarios.md). Units SI; times in s.

    name: sim2_single_fault          # required, a word ([A-Za-z0-9_-]+)
    description: free text           # required
    paper: "Sec. 5.2, Eq. 50, Figs. 3-4"   # required: where the paper shows it
    duration: 20.0                   # required, s, > 0
    dt: 0.0005                       # control / drive period [s], > 0 (default 0.002 = 500 Hz)
    trajectory: paper_simulation     # required, a key of ftc_core.trajectories.TRAJECTORY_PRESETS
    gains: paper_simulation          # required, a preset of ftc_core/presets/gains.yaml
    eso: {eps: 0.01}                 # optional overrides of the preset's ESO: alpha, eps, v
    controllers: [pftc_smc, aftc_smc, aftc_ssmc]   # required, the laws the scenario compares
    encoder: ideal                   # 'ideal' (true q, dq: the paper's MATLAB study), or
    # encoder: {velocity_cutoff_hz: 0.0}   # the robot's incremental encoders: lines and gear
                                     # ratios from load_robot().drive_train, x4 quadrature,
                                     # count-difference velocity with this low-pass (0 = none)
    model_error: {payload_mass: 1.0, payload_com: null, mass_scale: 1.1, friction_scale: 2.0}
                                     # plant vs nominal model (ftc_core.robot_model.ModelError);
                                     # default: none (exact model)
    actuator_limits: true            # false: ideal actuators, no torque saturation and no end
                                     # stops (the paper's Section 5 setting); default true
    faults: eq50                     # a name of ftc_core.faults.paper_faults, a list of fault
                                     # mappings (FaultSpec.from_dict), or none / [] (fault-free)
    initial_state: {q: [0, 0, 0], dq: [0, 0, 0]}   # default: the trajectory's q_d(0), at rest
    eso_initial_error: {x1: [0.01, 0.01, 0.01], x2: [0, 0, 0]}   # offsets [rad, rad/s] of the
                                     # ESO's start from its homing at (q_meas(0), 0); default none
    substeps: 1                      # RK4 steps of the plant per period, integer >= 1
    divergence_bound: 1.0            # rad: a run whose |e_i| exceeds it stops as diverged
    reconfiguration: true            # the controller acts on a classified stuck or failed joint
                                     # (ftc_core.controller); default true; the paper's presets
                                     # set false, so that they run the paper's law
    variants:                        # optional labelled overrides, run one by one
      - {label: 'eps = 0.1', eso: {eps: 0.1}}

A variant is a mapping with a unique ``label`` and any of the keys ``duration, dt, eso,
encoder, model_error, actuator_limits, faults, initial_state, eso_initial_error, substeps,
divergence_bound, reconfiguration``; mapping values (``eso``, ``model_error``, ``encoder``, ``initial_state``,
``eso_initial_error``) are merged key by key into the base
scenario's, the others replace it. Every error is a :class:`ScenarioError` (an
``ftc_core.validation.InputError``) that names the file and the key. Numbers are held to physical bounds (docs/scenarios.md): every fault to
``ftc_core.faults.check_fault_bounds`` at the scenario's dt, the duration to one day, the
encoder cut-off below the Nyquist rate, the initial state inside the URDF's limits.

There is no random element in the models (the encoder is deterministic, there is no noise), so
the file alone fixes every number of a run.
"""
from __future__ import annotations

import functools
import pathlib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from typing import Any, Union

import numpy as np

from ftc_core.control_laws import LAWS
from ftc_core.faults import (MAX_FAULT_TIME, PAPER_FAULT_PRESETS, FaultSpec, FaultSpecError,
                             check_fault_bounds, paper_faults)
from ftc_core.dynamics import RobotDynamics
from ftc_core.gains import GainError, GainPreset, load_preset, with_overrides
from ftc_core.robot_model import ModelError, load_robot
from ftc_core.run_config import DEFAULT_DT, EncoderSettings, RunConfig
from ftc_core.trajectories import TRAJECTORY_PRESETS, trajectory as make_trajectory
from ftc_core.validation import Checks, InputError, preset_names, read_yaml_input

__all__ = ['Scenario', 'ScenarioError', 'ScenarioFile', 'ScenarioSource', 'EncoderSettings',
           'Variant', 'load_scenario',
           'scenario_names', 'SCENARIO_DIR', 'DEFAULT_DT', 'DEFAULT_DIVERGENCE_BOUND']

SCENARIO_DIR = pathlib.Path(__file__).parent / 'scenarios'

ScenarioFile = Union[str, pathlib.PurePath, Mapping[str, Any]]
"""What load_scenario reads: a preset name, a path to a YAML file or a mapping."""
ScenarioSource = Union['Scenario', ScenarioFile]
"""A Scenario or what load_scenario reads."""
DEFAULT_DIVERGENCE_BOUND = 1.0  # rad; the trajectories move +-0.5 rad at most
MAX_DURATION = MAX_FAULT_TIME   # s: the longest run, one day of graph time

_REQUIRED = ('name', 'description', 'paper', 'duration', 'trajectory', 'gains', 'controllers')
_OPTIONAL = ('dt', 'eso', 'encoder', 'model_error', 'actuator_limits', 'faults', 'initial_state',
             'eso_initial_error', 'substeps', 'divergence_bound', 'reconfiguration', 'variants')
_VARIANT_KEYS = ('duration', 'dt', 'eso', 'encoder', 'model_error', 'actuator_limits', 'faults',
                 'initial_state', 'eso_initial_error', 'substeps', 'divergence_bound',
                 'reconfiguration')
_MERGED = ('eso', 'encoder', 'model_error', 'initial_state', 'eso_initial_error')
_ESO_KEYS = ('alpha', 'eps', 'v')
_ENCODER_KEYS = ('velocity_cutoff_hz',)
_MODEL_ERROR_KEYS = ('payload_mass', 'payload_com', 'mass_scale', 'friction_scale')


class ScenarioError(InputError):
    """A scenario that cannot be run; the message names the file and the key."""


@dataclass(frozen=True)
class Variant:
    label: str
    overrides: Mapping


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (one variant resolved, or the base when ``variant`` is None)."""

    source: str
    name: str
    description: str
    paper: str
    duration: float
    dt: float
    trajectory: str
    gains: str
    laws: tuple                    # the key `controllers`: the laws the scenario compares
    encoder: EncoderSettings
    model_error: ModelError
    faults: tuple                  # of FaultSpec
    faults_label: str              # preset name, 'custom' or 'none'
    initial_q: np.ndarray | None   # None = the trajectory's start
    initial_dq: np.ndarray | None  # None = at rest
    substeps: int
    divergence_bound: float
    eso_overrides: Mapping
    variants: tuple                # of Variant (empty for a resolved variant)
    actuator_limits: bool = True   # False: ideal actuators (no torque saturation, no end stops)
    eso_initial_error: np.ndarray | None = None   # (2, n) x1, x2 offsets of the ESO's start
    reconfiguration: bool = True   # the controller acts on a classified stuck or failed joint
    variant: str | None = None     # label of the resolved variant
    raw: Mapping = field(default_factory=dict, repr=False, compare=False)

    @property
    def steps(self) -> int:
        """Number of control steps, round(duration / dt)."""
        return int(round(self.duration / self.dt))

    @property
    def variant_labels(self) -> tuple[str, ...]:
        return tuple(v.label for v in self.variants)

    @property
    def fault_onset(self) -> float | None:
        return min((f.start for f in self.faults), default=None)

    def run_config(self) -> RunConfig:
        """The run of this scenario (ftc_core.run_config): the drive's settings, the start state
        (default: the trajectory's q_d(0), at rest) and the gains with the ESO overrides."""
        q0 = self.initial_q
        if q0 is None:
            q0 = make_trajectory(self.trajectory).evaluate(0.0)[0]
        return RunConfig(dt=self.dt, model_error=self.model_error, encoder=self.encoder,
                         actuator_limits=self.actuator_limits, plant_substeps=self.substeps,
                         initial_positions=tuple(q0),
                         initial_velocities=(None if self.initial_dq is None
                                             else tuple(self.initial_dq)),
                         gains=self.gains, eso_overrides=self.eso_overrides)

    def gain_preset(self) -> GainPreset:
        """The gain preset with this scenario's ESO overrides applied (validated)."""
        return _gain_preset(self.gains, self.eso_overrides, self.source)

    def resolve(self, variant: str | int | None = None) -> Scenario:
        """The scenario of variant `variant` (its label or 0-based index); None: the base."""
        if variant is None:
            return self
        if self.variant is not None:
            raise ScenarioError(f'{self.source}: variant {self.variant!r} is already resolved')
        if isinstance(variant, int) and not isinstance(variant, bool):
            if not 0 <= variant < len(self.variants):
                raise ScenarioError(f'{self.source}: variants: no variant #{variant}; there are '
                                    f'{len(self.variants)}')
            chosen = self.variants[variant]
        else:
            matches = [v for v in self.variants if v.label == variant]
            if not matches:
                raise ScenarioError(f'{self.source}: variants: no variant {variant!r}; labels: '
                                    f'{list(self.variant_labels) or "none"}')
            chosen = matches[0]
        merged = {k: v for k, v in self.raw.items() if k != 'variants'}
        for key, value in chosen.overrides.items():
            if key in _MERGED and isinstance(value, Mapping) and isinstance(merged.get(key), Mapping):
                merged[key] = {**merged[key], **value}
            else:
                merged[key] = value
        resolved = _parse(merged, self.source, where=f'variants[{chosen.label!r}].')
        return replace(resolved, variant=chosen.label)

    def runs(self) -> list[tuple[str, str | None]]:
        """Every (law, variant label or None) pair this scenario compares."""
        labels = self.variant_labels or (None,)
        return [(law, v) for v in labels for law in self.laws]


def scenario_names() -> list[str]:
    """The names of the preset scenario files in ftc_core/scenarios/."""
    return preset_names(SCENARIO_DIR)


def load_scenario(source: ScenarioFile) -> Scenario:
    """Load and validate a scenario: a preset name, a path to a YAML file or a mapping."""
    if isinstance(source, Mapping):
        return _parse(dict(source), '<mapping>')
    data, path = read_yaml_input(source, SCENARIO_DIR, 'scenario', ScenarioError)
    return _parse(data, str(path))


# -- parsing ---------------------------------------------------------------------------------
def _gain_preset(name: str, eso_overrides: Mapping[str, Any] | None,
                 source: str) -> GainPreset:
    try:
        preset = load_preset(name)
    except GainError as err:
        Checks(ScenarioError, source).fail('gains', str(err))
    try:
        return with_overrides(preset, eso=eso_overrides, where=f'{source}: ')
    except GainError as err:
        raise ScenarioError(str(err)) from None


def _parse(data: object, source: str, where: str = '') -> Scenario:
    ck = Checks(ScenarioError, source)
    if not isinstance(data, Mapping):
        raise ScenarioError(f'{source}: a scenario must be a YAML mapping, got '
                            f'{type(data).__name__}')
    unknown = sorted(map(str, set(data) - set(_REQUIRED) - set(_OPTIONAL)))
    if unknown:
        raise ScenarioError(f'{source}: unknown key(s) {", ".join(unknown)}; valid keys: '
                            f'{", ".join(_REQUIRED + _OPTIONAL)}')
    missing = [k for k in _REQUIRED if k not in data]
    if missing:
        raise ScenarioError(f'{source}: missing required key(s) {", ".join(missing)}')
    k = lambda key: where + key  # noqa: E731 - key as named in messages

    name = ck.word(ck.text(data['name'], 'name'), 'name')
    description = ck.text(data['description'], 'description')
    paper = ck.text(data['paper'], 'paper')
    duration = ck.number(data['duration'], k('duration'), 0.0, low_open=True)
    if duration > MAX_DURATION:
        ck.fail(k('duration'), f'{duration:g} s exceeds the maximum of {MAX_DURATION:g} s')
    dt = ck.number(data.get('dt', DEFAULT_DT), k('dt'), 0.0, low_open=True)
    if round(duration / dt) < 1:
        ck.fail(k('duration'), f'{duration} s is shorter than one period dt = {dt} s')

    trajectory = data['trajectory']
    if trajectory not in TRAJECTORY_PRESETS:
        ck.fail('trajectory', f'unknown trajectory preset {trajectory!r}; valid: '
                              f'{", ".join(TRAJECTORY_PRESETS)}')
    gains = ck.text(data['gains'], 'gains')
    eso_overrides = ck.mapping(data.get('eso') or {}, k('eso'), _ESO_KEYS)
    preset = _gain_preset(gains, eso_overrides, source)

    laws = data['controllers']
    if isinstance(laws, str):
        laws = [laws]
    if not isinstance(laws, list) or not laws:
        ck.fail('controllers', f'must be a non-empty list of laws from {", ".join(LAWS)}, '
                               f'got {laws!r}')
    for law in laws:
        if law not in LAWS:
            ck.fail('controllers', f'unknown controller {law!r}; valid: {", ".join(LAWS)}')
        if law not in preset.controllers:
            ck.fail('controllers', f'gain preset {gains!r} has no gains for {law}')
    if len(set(laws)) != len(laws):
        ck.fail('controllers', f'listed twice: {laws}')

    encoder = data.get('encoder', 'ideal')
    if encoder == 'ideal':
        encoder = EncoderSettings(ideal=True)
    else:
        enc = ck.mapping(encoder, k('encoder'), _ENCODER_KEYS)
        encoder = EncoderSettings(ideal=False, velocity_cutoff_hz=ck.number(
            enc.get('velocity_cutoff_hz', 0.0), k('encoder.velocity_cutoff_hz'), 0.0))
        if encoder.velocity_cutoff_hz >= 0.5 / dt:
            ck.fail(k('encoder.velocity_cutoff_hz'), f'{encoder.velocity_cutoff_hz:g} Hz '
                    f'is not below the Nyquist rate {0.5 / dt:g} Hz of the {dt:g} s loop')

    me = ck.mapping(data.get('model_error') or {}, k('model_error'), _MODEL_ERROR_KEYS)
    try:
        model_error = ModelError(**me)
    except ValueError as err:
        ck.fail(k('model_error'), str(err))

    actuator_limits = ck.flag(data.get('actuator_limits', True), k('actuator_limits'))

    faults, faults_label = _faults(data.get('faults'), ck, k('faults'), dt)

    initial_q = initial_dq = None
    if data.get('initial_state') is not None:
        init = ck.mapping(data['initial_state'], k('initial_state'), ('q', 'dq'))
        robot = _robot()
        if init.get('q') is not None:
            initial_q = ck.vector(init['q'], k('initial_state.q'), robot.n)
            _within(initial_q, robot.position_lower, robot.position_upper, ck,
                    k('initial_state.q'), 'rad', 'position limits')
        if init.get('dq') is not None:
            initial_dq = ck.vector(init['dq'], k('initial_state.dq'), robot.n)
            _within(initial_dq, -robot.velocity_limit, robot.velocity_limit, ck,
                    k('initial_state.dq'), 'rad/s', 'velocity limits')

    eso_initial_error = None
    if data.get('eso_initial_error') is not None:
        init = ck.mapping(data['eso_initial_error'], k('eso_initial_error'), ('x1', 'x2'))
        n = _robot().n
        eso_initial_error = np.array([
            np.zeros(n) if init.get(key) is None
            else ck.vector(init[key], k(f'eso_initial_error.{key}'), n)
            for key in ('x1', 'x2')])

    substeps = int(ck.number(data.get('substeps', 1), k('substeps'), 1, integer=True))
    bound = ck.number(data.get('divergence_bound', DEFAULT_DIVERGENCE_BOUND),
                      k('divergence_bound'), 0.0, low_open=True)

    reconfiguration = ck.flag(data.get('reconfiguration', True), k('reconfiguration'))

    variants: list[Variant] = []
    raw_variants = data.get('variants') or []
    if not isinstance(raw_variants, list):
        ck.fail('variants', f'must be a list of mappings, got {raw_variants!r}')
    for i, v in enumerate(raw_variants):
        v = ck.mapping(v, f'variants[{i}]', ('label',) + _VARIANT_KEYS)
        if 'label' not in v:
            ck.fail(f'variants[{i}]', 'needs a label')
        label = ck.text(v.pop('label'), f'variants[{i}].label')
        if label in (x.label for x in variants):
            ck.fail(f'variants[{i}].label', f'{label!r} is used twice')
        if not v:
            ck.fail(f'variants[{i}]', 'overrides nothing')
        variants.append(Variant(label, v))

    scenario = Scenario(source=source, name=name, description=description, paper=paper,
                        duration=duration, dt=dt, trajectory=trajectory, gains=gains,
                        laws=tuple(laws), encoder=encoder, model_error=model_error,
                        faults=tuple(faults), faults_label=faults_label, initial_q=initial_q,
                        initial_dq=initial_dq, substeps=substeps, divergence_bound=bound,
                        eso_overrides=eso_overrides, variants=tuple(variants),
                        actuator_limits=actuator_limits, eso_initial_error=eso_initial_error,
                        reconfiguration=reconfiguration, raw=dict(data))
    for v in variants:  # validate every variant now, so that a bad one fails at load time
        scenario.resolve(v.label)
    return scenario


@functools.lru_cache(maxsize=1)
def _robot() -> RobotDynamics:
    return load_robot()


def _within(values: np.ndarray, low: np.ndarray, high: np.ndarray, ck: Checks, key: str, unit: str,
            what: str) -> None:
    for i, (value, lo, hi) in enumerate(zip(values, low, high)):
        if not lo <= value <= hi:
            ck.fail(f'{key}[{i}]', f'{value:g} {unit} is outside the {what} '
                                   f'[{lo:g}, {hi:g}] {unit} of {_robot().joint_names[i]}')


def _faults(value: object, ck: Checks, key: str, dt: float) -> tuple[list[FaultSpec], str]:
    """The scenario's faults, each within the physical bounds of check_fault_bounds."""
    robot = _robot()
    joint_names = robot.joint_names
    if value is None or value == [] or value == 'none':
        return [], 'none'
    if isinstance(value, str):
        if value not in PAPER_FAULT_PRESETS:
            ck.fail(key, f'unknown fault preset {value!r}; valid: '
                         f'{", ".join(PAPER_FAULT_PRESETS)}, or a list of faults')
        specs, label = paper_faults(value), value
    elif not isinstance(value, list):
        ck.fail(key, f'must be a fault preset name or a list of fault mappings, got '
                     f'{value!r}')
    else:
        specs, label = [], 'custom'
        for i, d in enumerate(value):
            try:
                specs.append(FaultSpec.from_dict(d, joint_names))
            except FaultSpecError as err:
                ck.fail(f'{key}[{i}]', str(err))
    for i, spec in enumerate(specs):
        try:
            check_fault_bounds(spec, robot.torque_limit, dt, joint_names)
        except FaultSpecError as err:
            ck.fail(f'{key}[{i}]', str(err))
    return specs, label
