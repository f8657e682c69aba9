"""Fault campaigns: many faults, many controllers, one table (no ROS here).

A campaign is one YAML mapping (presets: ``ftc_core/campaigns/*.yaml``; also docs/campaigns.md).
It spans a grid, or a seeded random sample, over the fault, the plant's model error, the
controller and the gain preset, on top of a base scenario (docs/scenarios.md). Every case is one
resolved scenario (one fault set, one law), run with ``ftc_core.simulator.simulate`` and scored
with ``ftc_core.metrics.compute``; the results go into one table, one row per case.

    name: default                    # required, a word ([A-Za-z0-9_-]+)
    description: free text           # required
    base: exp_single_fault           # required: a scenario preset name, or a scenario file
                                     # (a relative path is taken from the campaign file's folder)
    variant: null                    # optional: a variant label of the base
    overrides: {duration: 14.0}      # optional scenario keys replacing the base's: duration, dt,
                                     # eso, encoder, model_error, initial_state, substeps,
                                     # divergence_bound (mappings merged key by key)
    settle: 1.0                      # s, the metrics' start-up window (default metrics' 1 s)
    mode: grid                       # grid (default: every combination) or random
    sample: {count: 200, seed: 1}    # random mode only: number of draws and the RNG seed
    axes:                            # every axis is optional; absent = the default shown
      kind: [bias]                   # from bias, loss_of_effectiveness, lock_in_place,
                                     # total_failure, none (none = no campaign fault: a baseline)
      joint: [2]                     # joint numbers 1..3 or names joint_1..joint_3
      magnitude: [60.0]              # the profile's amplitude A: N m for bias, rho for
                                     # loss_of_effectiveness; or per kind:
                                     # {bias: [..], loss_of_effectiveness: [..]};
                                     # lock_in_place and total_failure have none
      profile: [constant]            # from constant, step, ramp, sine (bias and loss only)
      onset: [<the base's onset>]    # fault start [s]; default the base's first fault, else 0
      payload_mass: [<base>]         # plant vs nominal model (ftc_core.robot_model.ModelError):
      mass_scale: [<base>]           #   kg at the flange, link mass factor, friction factor;
      friction_scale: [<base>]       #   default the base scenario's model_error
      controller: [<base's laws>]    # from pftc_smc, aftc_smc, aftc_ssmc
      gains: [<base's preset>]       # gain presets of ftc_core/presets/gains.yaml
      reconfiguration: [<base's>]    # true / false: the controller acts on a classified
                                     # stuck or failed joint (the scenario key; absent: the
                                     # base's, and the cases keep the base's key as it is)
    fault:                           # fixed parameters of the campaign fault
      duration: .inf                 # s, the fault window (default permanent)
      offset: 0.0                    # the profile's B
      sine: {frequency: 0.5, phase: 0.0}   # Hz, rad (defaults shown)
      ramp: {rise_time: 1.0}         # s
      step: {rise_time: 1.0}         # s (B before start + T, B + A after)
    extra_faults: []                 # fault mappings (FaultSpec.from_dict) added to every case;
                                     # one without `start` starts at the case's onset
    keep_base_faults: false          # true: the base scenario's faults stay as well

An axis is a list of values, or a range ``{min: a, max: b, num: n}`` (grid: n values from a to b,
``log: true`` for a geometric spacing; random: drawn uniformly in [a, b], log-uniformly with
``log: true``; ``num`` is not needed there). In grid mode the cases are every combination,
nested in the order kind, joint, magnitude, profile, onset, payload_mass, mass_scale,
friction_scale, gains, reconfiguration, controller (magnitude and profile only for the kinds that
have them). In random mode each of the `count` draws picks kind, joint, magnitude, profile, onset
and the three model errors in that order from ``numpy.random.default_rng(seed)``, and every draw
is run with every gain preset, reconfiguration value and controller (so that the laws are
compared on the same faults); the same seed
and count give the same cases, a larger count extends them, and a draw equal to an earlier one is
dropped.

Encoder noise is not an axis: the encoder model is deterministic (ftc_core/encoder.py) and the
graph's driver has no noise parameter, so a noisy case could not be cross-checked there.

Case id: the first 12 hex digits of the SHA-256 of the case's resolved scenario (the mapping
``case_scenario`` returns, without name, description and paper) and the settle time, as
canonical JSON; the same inputs give the same id in any campaign, order or run.

The table (SQLite ``results.sqlite``, table ``cases``, and ``results.csv``, same columns): one
row per case, the columns of ``COLUMNS`` (input columns, outcome columns, the metrics of
``metrics.compute`` flattened as ``<key>_<joint>`` and three summaries over the joints). A run
skips the cases already in the table, writes each row as its case finishes, records a diverged
run as ``status = diverged`` with its ``divergence_time``, and an exception as ``status = error``
with its ``error``; it never stops for one case. See docs/campaigns.md for the columns.

Execution: local worker processes (multiprocessing, ``jobs``) or a Dask distributed cluster
(``scheduler``: its address, or a ``distributed.Client``); the workers run ``run_case`` on a
plain dict and return a plain dict, the calling process alone writes the table.
"""
from __future__ import annotations

import csv
import datetime
import hashlib
import itertools
import json
import math
import multiprocessing
import os
import pathlib
import signal
import socket
import sqlite3
import sys
import time
import traceback
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import yaml

from ftc_core import metrics
from ftc_core.control_laws import LAWS
from ftc_core.faults import KINDS, PROFILED_KINDS, PROFILES, FaultSpec, FaultSpecError
from ftc_core.gains import GainError, load_preset
from ftc_core.scenario import ScenarioError, load_scenario

__all__ = ['Campaign', 'CampaignError', 'Case', 'ResultTable', 'RunSummary', 'COLUMNS',
           'CAMPAIGN_DIR', 'load_campaign', 'campaign_names', 'case_scenario', 'run_case',
           'run_campaign', 'export_case', 'summary_markdown', 'make_figures',
           'reconfiguration_figure', 'read_csv',
           'OUTCOME_TIMING']

CAMPAIGN_DIR = pathlib.Path(__file__).parent / 'campaigns'
JOINTS = ('joint_1', 'joint_2', 'joint_3')
NO_FAULT = 'none'
AXES = ('kind', 'joint', 'magnitude', 'profile', 'onset', 'payload_mass', 'mass_scale',
        'friction_scale', 'gains', 'reconfiguration', 'controller')
_TOP_KEYS = ('name', 'description', 'base', 'variant', 'overrides', 'settle', 'mode', 'sample',
             'axes', 'fault', 'extra_faults', 'keep_base_faults')
_OVERRIDE_KEYS = ('duration', 'dt', 'eso', 'encoder', 'model_error', 'initial_state', 'substeps',
                  'divergence_bound')
_MERGED = ('eso', 'encoder', 'model_error', 'initial_state')
_PROFILE_DEFAULTS = {'constant': {}, 'sine': {'frequency': 0.5, 'phase': 0.0},
                     'ramp': {'rise_time': 1.0}, 'step': {'rise_time': 1.0}}
_MODEL_AXES = ('payload_mass', 'mass_scale', 'friction_scale')


class CampaignError(ValueError):
    """A campaign that cannot be run; the message names the file and the key."""


# -- the table's columns ------------------------------------------------------------------------
def _metric_columns():
    cols = []
    for key, _label, _unit in metrics.ROWS:
        kind = 'INTEGER' if key == 'false_alarm' else 'REAL'
        cols += [(f'{key}_{joint}', kind) for joint in JOINTS]
    return cols


INPUT_COLUMNS = (
    ('case_id', 'TEXT'), ('case_index', 'INTEGER'), ('campaign', 'TEXT'), ('base', 'TEXT'),
    ('controller', 'TEXT'), ('gains', 'TEXT'), ('fault_kind', 'TEXT'), ('fault_joint', 'TEXT'),
    ('fault_magnitude', 'REAL'), ('fault_profile', 'TEXT'), ('fault_onset', 'REAL'),
    ('fault_duration', 'REAL'), ('extra_faults', 'INTEGER'), ('payload_mass', 'REAL'),
    ('mass_scale', 'REAL'), ('friction_scale', 'REAL'), ('reconfiguration', 'INTEGER'),
    ('dt', 'REAL'), ('duration', 'REAL'),
    ('encoder', 'TEXT'), ('substeps', 'INTEGER'), ('divergence_bound', 'REAL'),
    ('settle', 'REAL'), ('scenario', 'TEXT'))
OUTCOME_COLUMNS = (
    ('status', 'TEXT'), ('diverged', 'INTEGER'), ('divergence_time', 'REAL'),
    ('divergence_reason', 'TEXT'), ('error', 'TEXT'), ('steps', 'INTEGER'),
    ('steps_planned', 'INTEGER'),
    *((f'saturation_count_{j}', 'INTEGER') for j in JOINTS),
    *((f'position_limit_hit_{j}', 'INTEGER') for j in JOINTS),
    ('isolated_joint', 'TEXT'), ('wall_time', 'REAL'), ('finished_at', 'TEXT'),
    ('worker', 'TEXT'))
SUMMARY_COLUMNS = (('e_rms_after_all', 'REAL'), ('e_max_after_all', 'REAL'),
                   ('e_rms_after_faulted', 'REAL'), ('e_rms_after_healthy', 'REAL'),
                   ('fault_detection_delay', 'REAL'), ('fault_isolated', 'INTEGER'),
                   ('fault_class', 'TEXT'), ('fault_class_correct', 'INTEGER'),
                   ('classification_delay', 'REAL'), ('reconfiguration_delay', 'REAL'))
METRIC_COLUMNS = tuple(_metric_columns())
COLUMNS = INPUT_COLUMNS + OUTCOME_COLUMNS + METRIC_COLUMNS + SUMMARY_COLUMNS
COLUMN_NAMES = tuple(name for name, _ in COLUMNS)
# columns that depend on when and where a case ran, not on its inputs
OUTCOME_TIMING = ('wall_time', 'finished_at', 'worker')


# -- the campaign file --------------------------------------------------------------------------
@dataclass(frozen=True)
class Case:
    """One case: its id, its position in the campaign and its resolved scenario."""

    id: str
    index: int
    inputs: dict          # the input columns
    scenario: dict        # the resolved scenario mapping (load_scenario accepts it)
    settle: float

    def payload(self):
        """What a worker needs (plain, picklable): see `run_case`."""
        return {'id': self.id, 'inputs': dict(self.inputs), 'scenario': self.scenario,
                'settle': self.settle}


@dataclass
class Campaign:
    name: str
    description: str
    source: str
    base: str
    settle: float
    cases: list = field(default_factory=list)
    dropped_duplicates: int = 0
    raw: dict = field(default_factory=dict, repr=False)

    def case(self, case_id):
        """The case of id `case_id` (or of a unique prefix of it)."""
        hits = [c for c in self.cases if c.id.startswith(case_id)] if case_id else []
        if len(hits) != 1:
            raise CampaignError(f'{self.source}: {"no" if not hits else "more than one"} case '
                                f'with id {case_id!r} ({len(self.cases)} cases)')
        return hits[0]


def campaign_names():
    """The preset campaigns of ftc_core/campaigns/."""
    return sorted(p.stem for p in CAMPAIGN_DIR.glob('*.yaml'))


def _fail(source, key, message):
    raise CampaignError(f'{source}: {key}: {message}')


def _number(value, source, key):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        _fail(source, key, f'must be a finite number, got {value!r}')
    return float(value)


def _values(spec, source, key, mode, kind=float):
    """An axis: ('list', values) or ('range', (lo, hi, log)) for random draws."""
    if isinstance(spec, Mapping):
        unknown = sorted(set(map(str, spec)) - {'min', 'max', 'num', 'log'})
        if unknown or 'min' not in spec or 'max' not in spec or kind is not float:
            _fail(source, key, 'a range is {min: a, max: b, num: n, log: false} (numbers only)')
        lo, hi = _number(spec['min'], source, key + '.min'), _number(spec['max'], source,
                                                                       key + '.max')
        log = bool(spec.get('log', False))
        if hi < lo or (log and lo <= 0):
            _fail(source, key, f'needs min <= max{" and min > 0 for log" if log else ""}')
        if mode == 'random':
            return 'range', (lo, hi, log)
        num = spec.get('num')
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            _fail(source, key, f'a grid range needs num, an integer >= 1, got {num!r}')
        grid = np.geomspace(lo, hi, num) if log else np.linspace(lo, hi, num)
        return 'list', [float(x) for x in grid]
    if not isinstance(spec, list) or not spec:
        _fail(source, key, f'must be a non-empty list or a range mapping, got {spec!r}')
    if kind is float:
        return 'list', [_number(v, source, f'{key}[{i}]') for i, v in enumerate(spec)]
    return 'list', list(spec)


def _check_choice(values, valid, source, key):
    for v in values:
        if v not in valid:
            _fail(source, key, f'unknown value {v!r}; valid: {", ".join(map(str, valid))}')
    if len(set(map(str, values))) != len(values):
        _fail(source, key, f'a value is listed twice: {values}')


def _joint_name(value, source, key):
    if isinstance(value, str) and value in JOINTS:
        return value
    if isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= len(JOINTS):
        return JOINTS[value - 1]
    _fail(source, key, f'unknown joint {value!r}; valid: 1..{len(JOINTS)} or '
                       f'{", ".join(JOINTS)}')


def _canonical(value, key=None):
    """JSON-able value with every number a float (so 50 and 50.0 give the same id)."""
    if isinstance(value, Mapping):
        return {str(k): _canonical(v, k) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_canonical(v, key) for v in value]
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, (int, float, np.integer, np.floating)):
        return int(value) if key == 'substeps' else float(value)
    return str(value)


def case_id(scenario, settle):
    """The stable id of a case: its resolved scenario (without its texts) and settle time."""
    core = {k: v for k, v in scenario.items() if k not in ('name', 'description', 'paper')}
    text = json.dumps({'scenario': _canonical(core), 'settle': float(settle)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def load_campaign(source):
    """Load and validate a campaign: a preset name, a path to a YAML file or a mapping."""
    folder = pathlib.Path.cwd()
    if isinstance(source, Mapping):
        data, where = dict(source), '<mapping>'
    else:
        path = pathlib.Path(source)
        if not path.suffix and not path.exists():
            path = CAMPAIGN_DIR / f'{source}.yaml'
            if not path.exists():
                raise CampaignError(f'no campaign {source!r}: neither a file nor a preset; '
                                    f'presets: {", ".join(campaign_names())}')
        try:
            data = yaml.safe_load(path.read_text(encoding='utf-8'))
        except OSError as err:
            raise CampaignError(f'{path}: cannot read: {err.strerror}') from None
        except yaml.YAMLError as err:
            raise CampaignError(f'{path}: not valid YAML: {err}') from None
        where, folder = str(path), path.resolve().parent
    if not isinstance(data, Mapping):
        raise CampaignError(f'{where}: a campaign must be a YAML mapping')
    return _parse(dict(data), where, folder)


def _base_scenario(data, source, folder):
    base = data.get('base')
    if not isinstance(base, str) or not base.strip():
        _fail(source, 'base', f'must be a scenario preset name or file, got {base!r}')
    path = pathlib.Path(base)
    if path.suffix or (folder / path).exists():
        resolved = path if path.is_absolute() else folder / path
        ref = str(resolved)
    else:
        ref = base
    try:
        sc = load_scenario(ref)
        if data.get('variant') is not None:
            sc = sc.resolve(data['variant'])
    except ScenarioError as err:
        _fail(source, 'base', str(err))
    raw = {k: v for k, v in sc.raw.items() if k != 'variants'}
    overrides = data.get('overrides') or {}
    if not isinstance(overrides, Mapping):
        _fail(source, 'overrides', 'must be a mapping of scenario keys')
    unknown = sorted(set(map(str, overrides)) - set(_OVERRIDE_KEYS))
    if unknown:
        _fail(source, 'overrides', f'unknown key(s) {", ".join(unknown)}; valid: '
                                   f'{", ".join(_OVERRIDE_KEYS)}')
    for key, value in overrides.items():
        if key in _MERGED and isinstance(value, Mapping) and isinstance(raw.get(key), Mapping):
            raw[key] = {**raw[key], **value}
        else:
            raw[key] = value
    try:
        sc = load_scenario(raw)
    except ScenarioError as err:
        _fail(source, 'overrides', str(err))
    return base, sc, raw


def _parse(data, source, folder):
    unknown = sorted(set(map(str, data)) - set(_TOP_KEYS))
    if unknown:
        raise CampaignError(f'{source}: unknown key(s) {", ".join(unknown)}; valid keys: '
                            f'{", ".join(_TOP_KEYS)}')
    for key in ('name', 'description', 'base'):
        if key not in data:
            raise CampaignError(f'{source}: missing required key {key!r}')
    name = data['name']
    if not isinstance(name, str) or not name or not all(c.isalnum() or c in '_-' for c in name):
        _fail(source, 'name', f'must be a word of letters, digits, _ and -, got {name!r}')
    description = str(data['description']).strip()
    base_name, base, base_raw = _base_scenario(data, source, folder)
    settle = _number(data.get('settle', metrics.DEFAULT_SETTLE), source, 'settle')
    mode = data.get('mode', 'grid')
    if mode not in ('grid', 'random'):
        _fail(source, 'mode', f'must be grid or random, got {mode!r}')
    sample = data.get('sample') or {}
    if mode == 'random':
        if not isinstance(sample, Mapping) or set(sample) - {'count', 'seed'}:
            _fail(source, 'sample', 'must be {count: n, seed: s}')
        count, seed = sample.get('count'), sample.get('seed', 0)
        for key, v, low in (('count', count, 1), ('seed', seed, 0)):
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                _fail(source, f'sample.{key}', f'must be an integer >= {low}, got {v!r}')
    elif sample:
        _fail(source, 'sample', 'is for mode: random only')

    axes = data.get('axes') or {}
    if not isinstance(axes, Mapping):
        _fail(source, 'axes', 'must be a mapping')
    unknown = sorted(set(map(str, axes)) - set(AXES))
    if unknown:
        _fail(source, 'axes', f'unknown axis {", ".join(unknown)}; valid: {", ".join(AXES)}')
    ax = {}
    ax['kind'] = _values(axes.get('kind', ['bias']), source, 'axes.kind', mode, str)[1]
    _check_choice(ax['kind'], KINDS + (NO_FAULT,), source, 'axes.kind')
    joints = _values(axes.get('joint', [2]), source, 'axes.joint', mode, str)[1]
    ax['joint'] = [_joint_name(j, source, f'axes.joint[{i}]') for i, j in enumerate(joints)]
    _check_choice(ax['joint'], JOINTS, source, 'axes.joint')
    magnitude = axes.get('magnitude', [60.0])
    profiled = [k for k in ax['kind'] if k in PROFILED_KINDS]
    if isinstance(magnitude, Mapping) and not set(magnitude) <= {'min', 'max', 'num', 'log'}:
        missing = [k for k in profiled if k not in magnitude]
        if missing or set(magnitude) - set(PROFILED_KINDS):
            _fail(source, 'axes.magnitude', f'per kind needs exactly the keys of the profiled '
                                            f'kinds of the campaign ({", ".join(profiled)})')
        ax['magnitude'] = {k: _values(magnitude[k], source, f'axes.magnitude.{k}', mode)
                           for k in profiled}
    else:
        values = _values(magnitude, source, 'axes.magnitude', mode)
        ax['magnitude'] = {k: values for k in profiled}
    ax['profile'] = _values(axes.get('profile', ['constant']), source, 'axes.profile', mode,
                            str)[1]
    _check_choice(ax['profile'], PROFILES, source, 'axes.profile')
    onset0 = base.fault_onset if base.fault_onset is not None else 0.0
    ax['onset'] = _values(axes.get('onset', [onset0]), source, 'axes.onset', mode)
    for key in _MODEL_AXES:
        ax[key] = _values(axes.get(key, [getattr(base.model_error, key)]), source, f'axes.{key}',
                          mode)
    ax['controller'] = _values(axes.get('controller', list(base.controllers)), source,
                               'axes.controller', mode, str)[1]
    _check_choice(ax['controller'], LAWS, source, 'axes.controller')
    ax['gains'] = _values(axes.get('gains', [base.gains]), source, 'axes.gains', mode, str)[1]
    ax['reconfiguration'] = _values(axes.get('reconfiguration', [None]), source,
                                    'axes.reconfiguration', mode, str)[1]
    if 'reconfiguration' in axes:
        bad = [v for v in ax['reconfiguration'] if not isinstance(v, bool)]
        if bad or len(set(ax['reconfiguration'])) != len(ax['reconfiguration']):
            _fail(source, 'axes.reconfiguration', f'must list true and/or false once each, got '
                                                  f'{ax["reconfiguration"]}')
    for i, preset in enumerate(ax['gains']):
        try:
            got = load_preset(preset)
        except GainError as err:
            _fail(source, f'axes.gains[{i}]', str(err))
        absent = [law for law in ax['controller'] if law not in got.controllers]
        if absent:
            _fail(source, f'axes.gains[{i}]', f'preset {preset!r} has no gains for '
                                              f'{", ".join(absent)}')

    fault = data.get('fault') or {}
    allowed = ('duration', 'offset') + tuple(p for p in PROFILES if p != 'constant')
    if not isinstance(fault, Mapping) or set(map(str, fault)) - set(allowed):
        _fail(source, 'fault', f'must be a mapping with keys from {", ".join(allowed)}')
    fault_duration = fault.get('duration', math.inf)
    if isinstance(fault_duration, bool) or not isinstance(fault_duration, (int, float)) \
            or not fault_duration > 0:
        _fail(source, 'fault.duration', f'must be > 0 s (.inf = permanent), got {fault_duration!r}')
    offset = _number(fault.get('offset', 0.0), source, 'fault.offset')
    shape = {}
    for profile, defaults in _PROFILE_DEFAULTS.items():
        given = fault.get(profile) or {}
        if not isinstance(given, Mapping) or set(given) - set(defaults):
            _fail(source, f'fault.{profile}', f'keys from {", ".join(defaults) or "none"}')
        shape[profile] = {k: _number(given.get(k, v), source, f'fault.{profile}.{k}')
                          for k, v in defaults.items()}

    extra = data.get('extra_faults') or []
    if not isinstance(extra, list):
        _fail(source, 'extra_faults', 'must be a list of fault mappings')
    keep_base = data.get('keep_base_faults', False)
    if not isinstance(keep_base, bool):
        _fail(source, 'keep_base_faults', f'must be true or false, got {keep_base!r}')
    base_faults = [s.to_dict(JOINTS) for s in base.faults] if keep_base else []

    settings = dict(ax=ax, fault_duration=float(fault_duration), offset=offset, shape=shape,
                    extra=extra, base_faults=base_faults, base_raw=base_raw, name=name,
                    base_name=base_name, settle=settle, source=source)
    if mode == 'grid':
        draws = _grid(ax)
    else:
        draws = _random(ax, sample['count'], sample.get('seed', 0))
    cases, seen, dropped = [], set(), 0
    for draw in draws:
        for gains, reconf, law in itertools.product(ax['gains'], ax['reconfiguration'],
                                                    ax['controller']):
            case = _make_case(dict(draw, gains=gains, reconfiguration=reconf, controller=law),
                              len(cases), settings)
            if case.id in seen:
                dropped += 1
                continue
            seen.add(case.id)
            cases.append(case)
    return Campaign(name=name, description=description, source=source, base=base_name,
                    settle=settle, cases=cases, dropped_duplicates=dropped, raw=data)


def _grid(ax):
    """Every fault and plant combination (without gains and controller), in axis order."""
    for kind in ax['kind']:
        for joint in ([None] if kind == NO_FAULT else ax['joint']):
            profiled = kind in PROFILED_KINDS
            mags = ax['magnitude'][kind][1] if profiled else [None]
            profiles = ax['profile'] if profiled else [None]
            onsets = [None] if kind == NO_FAULT else ax['onset'][1]
            for mag, profile, onset in itertools.product(mags, profiles, onsets):
                for pm, ms, fs in itertools.product(*(ax[k][1] for k in _MODEL_AXES)):
                    yield dict(kind=kind, joint=joint, magnitude=mag, profile=profile,
                               onset=onset, payload_mass=pm, mass_scale=ms, friction_scale=fs)


def _draw(rng, axis):
    kind, values = axis
    if kind == 'list':
        return values[int(rng.integers(len(values)))]
    lo, hi, log = values
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))) if log else rng.uniform(lo, hi))


def _random(ax, count, seed):
    rng = np.random.default_rng(seed)
    for _ in range(count):
        kind = _draw(rng, ('list', ax['kind']))
        joint = _draw(rng, ('list', ax['joint']))
        profiled = kind in PROFILED_KINDS
        mag = _draw(rng, ax['magnitude'][kind]) if profiled else None
        profile = _draw(rng, ('list', ax['profile'])) if profiled else None
        onset = _draw(rng, ax['onset'])
        model = {k: _draw(rng, ax[k]) for k in _MODEL_AXES}
        if kind == NO_FAULT:
            joint = onset = None
        yield dict(kind=kind, joint=joint, magnitude=mag, profile=profile, onset=onset, **model)


def _make_case(draw, index, st):
    source, kind = st['source'], draw['kind']
    faults = list(st['base_faults'])
    where = f'case #{index} ({kind}'
    where += f' on {draw["joint"]}' if draw['joint'] else ''
    where += f', magnitude {draw["magnitude"]:g})' if draw['magnitude'] is not None else ')'
    if kind != NO_FAULT:
        spec = dict(kind=kind, joint=draw['joint'], start=float(draw['onset']))
        if math.isfinite(st['fault_duration']):
            spec['duration'] = st['fault_duration']
        if kind in PROFILED_KINDS:
            spec.update(profile=draw['profile'], amplitude=float(draw['magnitude']),
                        offset=st['offset'], **st['shape'][draw['profile']])
        try:
            faults.append(FaultSpec.from_dict(spec, JOINTS).to_dict(JOINTS))
        except FaultSpecError as err:
            _fail(source, where, str(err))
    for i, extra in enumerate(st['extra']):
        if not isinstance(extra, Mapping):
            _fail(source, f'extra_faults[{i}]', 'must be a fault mapping')
        extra = dict(extra)
        if 'start' not in extra:
            extra['start'] = 0.0 if draw['onset'] is None else float(draw['onset'])
        try:
            faults.append(FaultSpec.from_dict(extra, JOINTS).to_dict(JOINTS))
        except FaultSpecError as err:
            _fail(source, f'extra_faults[{i}]', str(err))
    scenario = {k: v for k, v in st['base_raw'].items()}
    model_error = dict(scenario.get('model_error') or {})
    model_error.update({k: float(draw[k]) for k in _MODEL_AXES})
    scenario.update(faults=faults, model_error=model_error, gains=draw['gains'],
                    controllers=[draw['controller']])
    if draw['reconfiguration'] is not None:
        scenario['reconfiguration'] = draw['reconfiguration']
    cid = case_id(scenario, st['settle'])
    scenario['name'] = f'{st["name"]}-{cid}'
    scenario['description'] = (f'Case {cid} of campaign {st["name"]}: '
                               f'{draw["controller"]}, {where[where.index("(") + 1:-1]}.')
    scenario['paper'] = str(scenario.get('paper', '-'))
    scenario = _canonical(scenario)
    try:
        sc = load_scenario(scenario)
    except ScenarioError as err:
        _fail(source, where, str(err))
    first = faults[len(st['base_faults'])] if kind != NO_FAULT else None
    inputs = {
        'case_id': cid, 'case_index': index, 'campaign': st['name'], 'base': st['base_name'],
        'controller': draw['controller'], 'gains': draw['gains'], 'fault_kind': kind,
        'fault_joint': draw['joint'], 'fault_magnitude': draw['magnitude'],
        'fault_profile': draw['profile'], 'fault_onset': draw['onset'],
        'fault_duration': first.get('duration', math.inf) if first else None,
        'extra_faults': len(faults) - (1 if first else 0), 'payload_mass': draw['payload_mass'],
        'mass_scale': draw['mass_scale'], 'friction_scale': draw['friction_scale'],
        'reconfiguration': int(sc.reconfiguration), 'dt': sc.dt, 'duration': sc.duration,
        'encoder': sc.encoder.describe(),
        'substeps': sc.substeps, 'divergence_bound': sc.divergence_bound,
        'settle': st['settle'], 'scenario': json.dumps(scenario, sort_keys=True)}
    return Case(id=cid, index=index, inputs=inputs, scenario=scenario, settle=st['settle'])


def case_scenario(campaign, case_id_):
    """The resolved scenario mapping of one case (load_scenario and the graph accept it)."""
    return campaign.case(case_id_).scenario


def export_case(campaign, case_id_, path):
    """Write the resolved scenario of one case as a scenario YAML file; returns the case."""
    case = campaign.case(case_id_)
    text = (f'# Case {case.id} of campaign {campaign.name} ({campaign.source}), written by\n'
            '# scripts/campaign.py --export-case. Run it offline with\n'
            '# ftc_core.simulator.simulate or through the graph with scripts/run_scenario.py.\n')
    text += yaml.safe_dump(case.scenario, sort_keys=False)
    pathlib.Path(path).write_text(text, encoding='utf-8')
    return case


# -- one case (runs in a worker) ----------------------------------------------------------------
def _simulate(scenario):
    from ftc_core.simulator import simulate
    return simulate(scenario)


def run_case(payload):
    """Run one case (`Case.payload()`): returns its table row (a dict of COLUMN_NAMES). Never
    raises for the case itself: a diverged run and an exception are rows as well."""
    row = {name: None for name in COLUMN_NAMES}
    row.update(payload['inputs'])
    row['worker'] = f'{socket.gethostname()}:{os.getpid()}'
    start = time.perf_counter()
    try:
        rec = _simulate(payload['scenario'])
        m = metrics.compute(rec, settle=payload['settle'])
    except Exception as err:  # noqa: BLE001 - any failure of a case is a result
        row.update(status='error', diverged=0, error=_error_text(err))
    else:
        row.update(status='diverged' if rec.diverged else 'ok', diverged=int(rec.diverged),
                   divergence_time=rec.divergence_time,
                   divergence_reason=rec.divergence_reason or None, steps=int(rec.t.size),
                   steps_planned=rec.steps_planned, isolated_joint=m['isolated_joint'])
        for j, joint in enumerate(rec.joint_names):
            row[f'saturation_count_{joint}'] = rec.saturation_count[j]
            row[f'position_limit_hit_{joint}'] = int(rec.position_limit_hit[j])
            for key, value in m['joints'][joint].items():
                row[f'{key}_{joint}'] = int(value) if isinstance(value, bool) else value
        after = [m['joints'][j]['e_rms_after'] for j in rec.joint_names]
        peaks = [m['joints'][j]['e_max_after'] for j in rec.joint_names]
        if all(v is not None for v in after):
            row['e_rms_after_all'] = math.sqrt(sum(v * v for v in after) / len(after))
            row['e_max_after_all'] = max(peaks)
        joint = payload['inputs'].get('fault_joint')
        if joint:
            row['e_rms_after_faulted'] = m['joints'][joint]['e_rms_after']
        row['e_rms_after_healthy'] = m['e_rms_after_healthy']
        inputs = payload['inputs']
        mine = [f for f in m['faults'] if (f['kind'], f['joint'], f['onset']) ==
                (inputs.get('fault_kind'), joint, inputs.get('fault_onset'))]
        if mine:
            f = mine[0]
            row.update(fault_detection_delay=f['detection_delay'],
                       fault_isolated=_flag(f['isolated']), fault_class=f['fault_class'],
                       fault_class_correct=_flag(f['class_correct']),
                       classification_delay=f['classification_delay'],
                       reconfiguration_delay=f['reconfiguration_delay'])
    row['wall_time'] = time.perf_counter() - start
    row['finished_at'] = datetime.datetime.now(datetime.timezone.utc).isoformat(
        timespec='milliseconds')
    return row


def _flag(value):
    return None if value is None else int(value)


def _error_text(err):
    frames = traceback.extract_tb(err.__traceback__)
    where = f' (at {pathlib.Path(frames[-1].filename).name}:{frames[-1].lineno})' if frames else ''
    text = ' '.join(str(err).split())
    return f'{type(err).__name__}: {text}{where}'


# -- the table ----------------------------------------------------------------------------------
class ResultTable:
    """The SQLite table ``cases`` of DIR/results.sqlite and its CSV copy DIR/results.csv.

    Only the process that runs the campaign writes it; every row is committed as its case
    finishes (and appended to the CSV), so an interrupted run keeps what finished.
    """

    SQLITE = 'results.sqlite'
    CSV = 'results.csv'

    def __init__(self, out_dir, campaign_name=None):
        self.dir = pathlib.Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.db = sqlite3.connect(self.dir / self.SQLITE)
        self.db.execute('PRAGMA journal_mode=WAL')
        cols = ', '.join(f'"{n}" {t}' + (' PRIMARY KEY' if n == 'case_id' else '')
                         for n, t in COLUMNS)
        self.db.execute(f'CREATE TABLE IF NOT EXISTS cases ({cols})')
        self.db.execute('CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)')
        have = [r[1] for r in self.db.execute('PRAGMA table_info(cases)')]
        if have != list(COLUMN_NAMES):
            raise CampaignError(f'{self.dir / self.SQLITE}: the table has other columns than '
                                'this version writes; use another --out directory')
        if campaign_name is not None:
            got = self.db.execute("SELECT value FROM meta WHERE key = 'campaign'").fetchone()
            if got is not None and got[0] != campaign_name:
                raise CampaignError(f'{self.dir}: holds the results of campaign {got[0]!r}, not '
                                    f'{campaign_name!r}; use another --out directory')
            self.db.execute("INSERT OR REPLACE INTO meta VALUES ('campaign', ?)",
                            (campaign_name,))
        self.db.commit()
        self._csv = None

    def close(self):
        if self._csv is not None:
            self._csv.close()
            self._csv = None
        self.db.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def ids(self, statuses=None):
        """The case ids in the table (of the given statuses)."""
        if statuses is None:
            return {r[0] for r in self.db.execute('SELECT case_id FROM cases')}
        marks = ','.join('?' * len(statuses))
        return {r[0] for r in self.db.execute(
            f'SELECT case_id FROM cases WHERE status IN ({marks})', tuple(statuses))}

    def delete(self, ids):
        self.db.executemany('DELETE FROM cases WHERE case_id = ?', [(i,) for i in ids])
        self.db.commit()

    def insert(self, row):
        values = [_sql_value(row.get(name)) for name in COLUMN_NAMES]
        self.db.execute(f'INSERT OR REPLACE INTO cases VALUES ({",".join("?" * len(values))})',
                        values)
        self.db.commit()
        if self._csv is None:
            self._csv = open(self.dir / self.CSV, 'a', newline='', encoding='utf-8')
        csv.writer(self._csv).writerow(_csv_value(v) for v in values)
        self._csv.flush()

    def rows(self, ids=None):
        """Every row (dicts, in case order), or those of the ids given."""
        cur = self.db.execute('SELECT * FROM cases ORDER BY campaign, case_index, case_id')
        out = [dict(zip(COLUMN_NAMES, r)) for r in cur]
        return out if ids is None else [r for r in out if r['case_id'] in ids]

    def write_csv(self, ids=None):
        """(Re)write the CSV from the SQLite table, in case order; returns its path."""
        if self._csv is not None:
            self._csv.close()
            self._csv = None
        path = self.dir / self.CSV
        with open(path, 'w', newline='', encoding='utf-8') as fh:
            writer = csv.writer(fh)
            writer.writerow(COLUMN_NAMES)
            for row in self.rows(ids):
                writer.writerow(_csv_value(row[n]) for n in COLUMN_NAMES)
        return path


def _sql_value(value):
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, (np.integer,)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    return value


def _csv_value(value):
    if value is None:
        return ''
    if isinstance(value, float):
        return repr(value)
    return value


def read_csv(path):
    """The CSV table back as dicts with the SQLite types (None for an empty cell)."""
    types = dict(COLUMNS)
    out = []
    with open(path, newline='', encoding='utf-8') as fh:
        for rec in csv.DictReader(fh):
            row = {}
            for name in COLUMN_NAMES:
                text = rec[name]
                if text == '':
                    row[name] = None
                elif types[name] == 'INTEGER':
                    row[name] = int(text)
                elif types[name] == 'REAL':
                    row[name] = float(text)
                else:
                    row[name] = text
            out.append(row)
    return out


# -- running ------------------------------------------------------------------------------------
class Progress:
    """A progress bar with the time left, on a stream (a line per 5 % or 30 s off a tty)."""

    def __init__(self, total, stream=None, enabled=True):
        self.total, self.done, self.diverged, self.errors = total, 0, 0, 0
        self.stream = stream if stream is not None else sys.stderr
        self.enabled = enabled
        self.tty = enabled and hasattr(self.stream, 'isatty') and self.stream.isatty()
        self.start = time.monotonic()
        self._last_line = (-1, 0.0)

    def update(self, row):
        self.done += 1
        self.diverged += row['status'] == 'diverged'
        self.errors += row['status'] == 'error'
        self.show()

    def text(self):
        elapsed = time.monotonic() - self.start
        left = elapsed / self.done * (self.total - self.done) if self.done else None
        share = self.done / self.total if self.total else 1.0
        bar = '#' * int(30 * share)
        eta = '--:--' if left is None else _clock(left)
        return (f'[{bar:<30}] {self.done}/{self.total} cases, {self.diverged} diverged, '
                f'{self.errors} errors, {_clock(elapsed)} elapsed, {eta} left')

    def show(self):
        if not self.enabled:
            return
        if self.tty:
            self.stream.write('\r' + self.text())
            self.stream.flush()
            return
        step = int(20 * self.done / self.total) if self.total else 20
        now = time.monotonic()
        if step > self._last_line[0] or now - self._last_line[1] > 30 or self.done == self.total:
            self._last_line = (step, now)
            print(self.text(), file=self.stream, flush=True)

    def close(self):
        if self.enabled and self.tty:
            self.stream.write('\n')
            self.stream.flush()


def _clock(seconds):
    seconds = int(round(seconds))
    h, rest = divmod(seconds, 3600)
    return f'{h}:{rest // 60:02d}:{rest % 60:02d}' if h else f'{rest // 60}:{rest % 60:02d}'


@dataclass
class RunSummary:
    """What one call of `run_campaign` did."""

    total: int                # cases of the campaign
    skipped: int              # already in the table
    ran: int                  # finished in this call
    interrupted: bool
    wall_time: float          # s
    table: ResultTable | None = None
    rows: list = field(default_factory=list)   # the campaign's rows, in case order


def _ignore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _run_local(payloads, jobs, record):
    if jobs <= 1:
        for p in payloads:
            record(run_case(p))
        return
    ctx = multiprocessing.get_context('fork')
    pool = ctx.Pool(jobs, initializer=_ignore_sigint)
    try:
        for row in pool.imap_unordered(run_case, payloads, chunksize=1):
            record(row)
        pool.close()
    except BaseException:
        pool.terminate()
        raise
    finally:
        pool.join()


def _run_dask(payloads, scheduler, record):
    from distributed import Client, as_completed
    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    futures = []
    try:
        futures = client.map(run_case, payloads, pure=False)
        by_key = {f.key: p for f, p in zip(futures, payloads)}
        for future in as_completed(futures):
            try:
                row = future.result()
            except Exception as err:  # noqa: BLE001 - e.g. a worker that died on this case
                payload = by_key[future.key]
                row = {name: None for name in COLUMN_NAMES}
                row.update(payload['inputs'], status='error', diverged=0,
                           error=f'on the cluster: {_error_text(err)}',
                           finished_at=datetime.datetime.now(datetime.timezone.utc).isoformat(
                               timespec='milliseconds'))
            record(row)
            future.release()
    except BaseException:
        client.cancel(futures)
        raise
    finally:
        if client is not scheduler:
            client.close()


def run_campaign(campaign, out_dir, jobs=None, scheduler=None, progress=True, limit=None,
                 retry_errors=False, stream=None):
    """Run the cases of `campaign` (a Campaign or what load_campaign takes) that are not yet in
    the table of `out_dir`; returns a RunSummary (``interrupted`` after a KeyboardInterrupt,
    which is caught: the rows that finished are kept and a new call resumes).

    jobs: local worker processes (default: the machine's cores; 1 = in this process).
    scheduler: a Dask scheduler address or a distributed.Client (then `jobs` is not used).
    limit: run at most this many new cases (a partial run; the next call resumes).
    retry_errors: run again the cases recorded as errors.
    """
    if not isinstance(campaign, Campaign):
        campaign = load_campaign(campaign)
    start = time.monotonic()
    table = ResultTable(out_dir, campaign.name)
    if retry_errors:
        errors = table.ids(['error']) & {c.id for c in campaign.cases}
        table.delete(errors)
    table.write_csv()                       # the CSV starts equal to the table
    done = table.ids()
    todo = [c for c in campaign.cases if c.id not in done]
    if limit is not None:
        todo = todo[:max(0, int(limit))]
    bar = Progress(len(todo), stream=stream, enabled=progress)
    ran = 0

    def record(row):
        nonlocal ran
        table.insert(row)
        ran += 1
        bar.update(row)

    interrupted = False
    payloads = [c.payload() for c in todo]
    try:
        if not payloads:
            pass
        elif scheduler is not None:
            _run_dask(payloads, scheduler, record)
        else:
            _run_local(payloads, jobs or os.cpu_count() or 1, record)
    except KeyboardInterrupt:
        interrupted = True
    finally:
        bar.close()
    ids = {c.id for c in campaign.cases}
    table.write_csv()
    rows = table.rows(ids)
    return RunSummary(total=len(campaign.cases), skipped=len(ids & done), ran=ran,
                      interrupted=interrupted, wall_time=time.monotonic() - start, table=table,
                      rows=rows)


# -- summary and figures ------------------------------------------------------------------------
def _quantiles(values, qs=(0.1, 0.5, 0.9)):
    if not values:
        return [None] * (len(qs) + 1)
    return [float(np.quantile(values, q)) for q in qs] + [float(max(values))]


def _fmt(value, spec='.3g'):
    return '-' if value is None else format(value, spec)


def _law_label(law):
    from ftc_core.plots import law_name
    return law_name(law)


def _ratio_pairs(rows, num='aftc_ssmc', den='aftc_smc', key='e_rms_after_all'):
    """{inputs without controller: (numerator row, denominator row)} of matched cases."""
    def inputs(r):
        skip = ('case_id', 'case_index', 'controller', 'scenario')
        return tuple((n, r[n]) for n, _ in INPUT_COLUMNS if n not in skip)
    by = {}
    for r in rows:
        if r['controller'] in (num, den):
            by.setdefault(inputs(r), {})[r['controller']] = r
    return [(p[num], p[den]) for p in by.values() if num in p and den in p]


def summary_markdown(campaign, rows, run=None):
    """The markdown summary: per fault kind and controller, post-fault RMS error quantiles over
    the cases that did not diverge, divergence and error counts; the AFTC-SSMC / AFTC-SMC ratio;
    the smallest magnitude that diverged."""
    lines = [f'# Campaign `{campaign.name}`', '', campaign.description, '',
             f'Source: `{campaign.source}`; base scenario `{campaign.base}`; settle '
             f'{campaign.settle:g} s; {len(campaign.cases)} cases, {len(rows)} in the table '
             f'({sum(r["status"] == "ok" for r in rows)} ok, '
             f'{sum(r["status"] == "diverged" for r in rows)} diverged, '
             f'{sum(r["status"] == "error" for r in rows)} errors).']
    if run is not None:
        lines += ['', f'This run: {run.ran} cases in {run.wall_time:.1f} s of wall time, '
                      f'{run.skipped} already in the table'
                      + ('; **interrupted** (run again to resume).' if run.interrupted else '.')]
    if rows:
        cpu = sum(r['wall_time'] or 0.0 for r in rows)
        lines += [f'Simulation time over all rows: {cpu:.1f} s of worker wall time '
                  f'({cpu / len(rows):.2f} s per case).']
    lines += ['', '## Post-fault RMS tracking error per fault kind and controller', '',
              '`e_rms_after_all`: RMS of e over the three joints from the onset to the end '
              '[rad], over the cases that did not diverge; `faulted`: the faulted joint\'s '
              'median.', '',
              '| fault kind | controller | cases | diverged | errors | p10 | median | p90 | '
              'max | faulted joint median | first divergence [s after onset] |',
              '|---|---|---|---|---|---|---|---|---|---|---|']
    kinds = list(dict.fromkeys(r['fault_kind'] for r in rows))
    laws = list(dict.fromkeys(r['controller'] for r in rows))
    for kind in kinds:
        for law in laws:
            sel = [r for r in rows if r['fault_kind'] == kind and r['controller'] == law]
            if not sel:
                continue
            ok = [r for r in sel if r['status'] == 'ok']
            q = _quantiles([r['e_rms_after_all'] for r in ok if r['e_rms_after_all'] is not None])
            fj = [r['e_rms_after_faulted'] for r in ok if r['e_rms_after_faulted'] is not None]
            div = [r['divergence_time'] - (r['fault_onset'] or 0.0) for r in sel
                   if r['status'] == 'diverged']
            lines.append(f'| {kind} | {_law_label(law)} | {len(sel)} | '
                         f'{sum(r["status"] == "diverged" for r in sel)} | '
                         f'{sum(r["status"] == "error" for r in sel)} | '
                         + ' | '.join(_fmt(v) for v in q)
                         + f' | {_fmt(float(np.median(fj)) if fj else None)} | '
                         f'{_fmt(min(div) if div else None)} |')
    pairs = _ratio_pairs(rows)
    if pairs:
        lines += ['', '## AFTC-SSMC / AFTC-SMC', '',
                  'Matched cases (same inputs but the law), both not diverged: ratio of '
                  '`e_rms_after_all` and of the faulted joint\'s RMS.', '',
                  '| fault kind | pairs | median ratio (all joints) | SSMC better | median ratio '
                  '(faulted joint) | only SMC diverged | only SSMC diverged |',
                  '|---|---|---|---|---|---|---|']
        for kind in kinds:
            sel = [(a, b) for a, b in pairs if a['fault_kind'] == kind]
            both = [(a, b) for a, b in sel if a['status'] == b['status'] == 'ok'
                    and a['e_rms_after_all'] and b['e_rms_after_all']]
            ratios = [a['e_rms_after_all'] / b['e_rms_after_all'] for a, b in both]
            fr = [a['e_rms_after_faulted'] / b['e_rms_after_faulted'] for a, b in both
                  if a['e_rms_after_faulted'] and b['e_rms_after_faulted']]
            lines.append(
                f'| {kind} | {len(sel)} | {_fmt(float(np.median(ratios)) if ratios else None)} | '
                f'{sum(x < 1 for x in ratios)}/{len(ratios)} | '
                f'{_fmt(float(np.median(fr)) if fr else None)} | '
                f'{sum(b["status"] == "diverged" and a["status"] != "diverged" for a, b in sel)} | '
                f'{sum(a["status"] == "diverged" and b["status"] != "diverged" for a, b in sel)} |')
    mags = [r for r in rows if r['fault_magnitude'] is not None]
    if mags:
        joints = [j for j in JOINTS if any(r['fault_joint'] == j for r in mags)]
        lines += ['', '## Stability boundary', '',
                  'Per profiled fault kind, controller and faulted joint: the largest magnitude '
                  'at which no case diverged / the smallest at which some did (over the other '
                  'axes; `-`: none).', '',
                  '| fault kind | controller | ' + ' | '.join(joints) + ' |',
                  '|---|---|' + '---|' * len(joints)]
        for kind in kinds:
            for law in laws:
                sel = [r for r in mags if r['fault_kind'] == kind and r['controller'] == law]
                if not sel:
                    continue
                cells = []
                for joint in joints:
                    by = {}
                    for r in sel:
                        if r['fault_joint'] == joint:
                            by.setdefault(abs(r['fault_magnitude']), []).append(
                                r['status'] == 'diverged')
                    stable = [m for m, d in by.items() if not any(d)]
                    unstable = [m for m, d in by.items() if any(d)]
                    cells.append(f'{_fmt(max(stable) if stable else None, "g")} / '
                                 f'{_fmt(min(unstable) if unstable else None, "g")}')
                lines.append(f'| {kind} | {_law_label(law)} | ' + ' | '.join(cells) + ' |')
    lines += _reconfiguration_section(rows, kinds, laws)
    errors = [r for r in rows if r['status'] == 'error']
    if errors:
        lines += ['', '## Errors', '']
        for text in sorted({r['error'] for r in errors}):
            n = sum(r['error'] == text for r in errors)
            lines.append(f'- {n} case(s): {text}')
    return '\n'.join(lines) + '\n'


def _median(values):
    values = [v for v in values if v is not None]
    return float(np.median(values)) if values else None


def _reconfiguration_section(rows, kinds, laws):
    """Markdown lines: per fault kind and law, the healthy joints' RMS error with
    reconfiguration off and on (cases that did not diverge), the classification and the time to
    reconfigure; [] unless the rows hold both values."""
    if {r['reconfiguration'] for r in rows} != {0, 1}:
        return []
    lines = ['', '## Reconfiguration', '',
             '`e_rms_after_healthy`: RMS of e over the joints no fault acts on, from the onset '
             '[rad], median over the cases that did not diverge; class: the campaign fault\'s '
             'joint classified as its kind (classification.EXPECTED_CLASS) at the end of the run; '
             'delays from the fault\'s own onset [s], medians.', '',
             '| fault kind | controller | cases (off / on) | diverged (off / on) | healthy RMS off '
             '| healthy RMS on | on / off | class correct (on) | classification delay | '
             'reconfiguration delay |', '|---|---|---|---|---|---|---|---|---|---|']
    for kind in kinds:
        for law in laws:
            sel = {flag: [r for r in rows if r['fault_kind'] == kind and r['controller'] == law
                          and r['reconfiguration'] == flag] for flag in (0, 1)}
            if not sel[0] or not sel[1]:
                continue
            med = {flag: _median([r['e_rms_after_healthy'] for r in sel[flag]
                                  if r['status'] == 'ok']) for flag in (0, 1)}
            ratio = med[1] / med[0] if med[0] and med[1] is not None else None
            on = sel[1]
            correct = [r['fault_class_correct'] for r in on if r['fault_class_correct'] is not None]
            lines.append(
                f'| {kind} | {_law_label(law)} | {len(sel[0])} / {len(on)} | '
                f'{sum(r["status"] == "diverged" for r in sel[0])} / '
                f'{sum(r["status"] == "diverged" for r in on)} | {_fmt(med[0])} | '
                f'{_fmt(med[1])} | {_fmt(ratio)} | {sum(correct)}/{len(correct)} | '
                f'{_fmt(_median([r["classification_delay"] for r in on]))} | '
                f'{_fmt(_median([r["reconfiguration_delay"] for r in on]))} |')
    return lines


def reconfiguration_figure(rows, path):
    """A PNG at `path`: per fault kind, the healthy joints' RMS error after the onset of every
    case (x: faulted joint and onset), one bar per law with reconfiguration off and on ('x':
    diverged); returns False (and writes nothing) unless the rows hold both values."""
    if {r['reconfiguration'] for r in rows} != {0, 1}:
        return False
    from ftc_core.plots import LAW_STYLE, _pyplot
    plt = _pyplot()
    kinds = [k for k in dict.fromkeys(r['fault_kind'] for r in rows) if k != NO_FAULT]
    laws = [law for law in LAWS if any(r['controller'] == law for r in rows)]
    series = [(law, flag) for law in laws for flag in (0, 1)]
    fig, axes = plt.subplots(len(kinds), 1, figsize=(8.0, 2.8 * len(kinds)), squeeze=False,
                             layout='constrained')
    width = 0.8 / len(series)
    for ax, kind in zip(axes[:, 0], kinds):
        sel = [r for r in rows if r['fault_kind'] == kind]
        groups = sorted({(r['fault_joint'], r['fault_onset']) for r in sel})
        for s_i, (law, flag) in enumerate(series):
            color = LAW_STYLE.get(law, {}).get('color')
            for g_i, group in enumerate(groups):
                cell = [r for r in sel if (r['fault_joint'], r['fault_onset']) == group
                        and r['controller'] == law and r['reconfiguration'] == flag]
                x = g_i - 0.4 + width * (s_i + 0.5)
                ok = [r['e_rms_after_healthy'] for r in cell
                      if r['status'] == 'ok' and r['e_rms_after_healthy']]
                if ok:
                    ax.bar(x, float(np.median(ok)), width, color=color,
                           alpha=1.0 if flag else 0.35, hatch=None if flag else '//',
                           edgecolor='k', linewidth=0.4,
                           label=f'{_law_label(law)}, reconfiguration {"on" if flag else "off"}'
                           if g_i == 0 else None)
                elif cell:
                    ax.plot(x, 1e-4, 'kx')
        ax.set_yscale('log')
        ax.set_xticks(range(len(groups)), [f'{j}\nfrom {o:g} s' for j, o in groups], fontsize=7)
        ax.set_ylabel('healthy joints\nRMS |e| [rad]', fontsize=8)
        ax.set_title(f'{kind}: healthy joints\' RMS tracking error after the onset '
                     '(x: diverged)', fontsize=9)
        ax.grid(alpha=0.3, axis='y')
    axes[0, 0].legend(fontsize=7, ncol=2)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


_MARKERS = (dict(marker='o', ms=9, mfc='none'), dict(marker='s', ms=6, mfc='none'),
            dict(marker='^', ms=4))


def make_figures(rows, out_dir, key='e_rms_after_all'):
    """PNG figures of the campaign's rows in out_dir; returns their file names.

    Per fault kind: `<kind>_rms.png` (one heat map per controller, joint x magnitude, median of
    `key` over the other axes, 'x' where every case diverged), `<kind>_ratio.png` (median
    AFTC-SSMC / AFTC-SMC ratio of `key` over matched cases) and `<kind>_stability.png`
    (fraction of cases diverged over magnitude, one curve per controller, one panel per joint);
    with reconfiguration on and off in the rows, `reconfiguration.png` (reconfiguration_figure).
    """
    from ftc_core.plots import LAW_STYLE, _pyplot
    plt = _pyplot()
    from matplotlib.colors import LogNorm
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    made = []
    kinds = [k for k in dict.fromkeys(r['fault_kind'] for r in rows) if k != NO_FAULT]
    laws = [law for law in LAWS if any(r['controller'] == law for r in rows)]
    for kind in kinds:
        sel = [r for r in rows if r['fault_kind'] == kind]
        joints = [j for j in JOINTS if any(r['fault_joint'] == j for r in sel)]
        mags = sorted({r['fault_magnitude'] for r in sel if r['fault_magnitude'] is not None})
        if len(mags) > 12:                       # random campaigns: bin the magnitudes
            edges = np.quantile(mags, np.linspace(0, 1, 9))
            def column(m, edges=edges):          # noqa: E306
                return int(min(np.searchsorted(edges, m, side='right') - 1, len(edges) - 2))
            labels = [f'{edges[i]:.3g}-{edges[i + 1]:.3g}' for i in range(len(edges) - 1)]
        else:
            def column(m, mags=mags):            # noqa: E306
                return 0 if m is None else mags.index(m)
            labels = [f'{m:g}' for m in mags] or ['-']
        ncol = len(labels)
        magnitude_label = 'magnitude' + {'bias': ' [N m]', 'loss_of_effectiveness': ' [rho]'}.get(
            kind, ' (none)')

        def cells(subset):
            grid = [[[] for _ in range(ncol)] for _ in joints]
            for r in subset:
                grid[joints.index(r['fault_joint'])][column(r['fault_magnitude'])].append(r)
            return grid

        # 1) post-fault RMS error heat maps
        fig, axes = plt.subplots(1, len(laws), figsize=(3.2 * len(laws) + 1.2, 2.2 + 0.5 *
                                                        len(joints)), squeeze=False,
                                 sharey=True, layout='constrained')
        values = [r[key] for r in sel if r['status'] == 'ok' and r[key]]
        norm = LogNorm(min(values), max(values)) if values and min(values) < max(values) else None
        image = None
        for ax, law in zip(axes[0], laws):
            grid = cells([r for r in sel if r['controller'] == law])
            data = np.full((len(joints), ncol), np.nan)
            for i, row in enumerate(grid):
                for j, cell in enumerate(row):
                    ok = [r[key] for r in cell if r['status'] == 'ok' and r[key]]
                    if ok:
                        data[i, j] = float(np.median(ok))
                    if cell and all(r['status'] == 'diverged' for r in cell):
                        ax.text(j, i, 'x', ha='center', va='center', color='k', fontsize=12)
                    elif any(r['status'] == 'diverged' for r in cell):
                        n = sum(r['status'] == 'diverged' for r in cell)
                        ax.text(j, i, f'{n}/{len(cell)}', ha='center', va='center', fontsize=7)
            image = ax.imshow(data, aspect='auto', cmap='viridis', norm=norm)
            ax.set_title(_law_label(law), fontsize=9)
            ax.set_xticks(range(ncol), labels, fontsize=7, rotation=45 if ncol > 6 else 0)
            ax.set_yticks(range(len(joints)), joints, fontsize=7)
            ax.set_xlabel(magnitude_label, fontsize=8)
        if image is not None and norm is not None:
            fig.colorbar(image, ax=list(axes[0]), label=f'median {key} [rad]')
        fig.suptitle(f'{kind}: post-fault RMS tracking error (x: all diverged, n/m: some)',
                     fontsize=9)
        name = f'{kind}_rms.png'
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        made.append(name)

        # 2) AFTC-SSMC / AFTC-SMC ratio
        pairs = [(a, b) for a, b in _ratio_pairs(sel, key=key)]
        if pairs:
            data = np.full((len(joints), ncol), np.nan)
            lists = [[[] for _ in range(ncol)] for _ in joints]
            lost = np.zeros((len(joints), ncol), dtype=int)
            for a, b in pairs:
                i, j = joints.index(a['fault_joint']), column(a['fault_magnitude'])
                if a['status'] == b['status'] == 'ok' and a[key] and b[key]:
                    lists[i][j].append(a[key] / b[key])
                elif 'diverged' in (a['status'], b['status']):
                    lost[i, j] += 1
            for i, row in enumerate(lists):
                for j, cell in enumerate(row):
                    if cell:
                        data[i, j] = float(np.median(cell))
            fig, ax = plt.subplots(figsize=(4.5 + 0.35 * ncol, 2.2 + 0.5 * len(joints)),
                                   layout='constrained')
            finite = data[np.isfinite(data)]
            span = max(abs(np.log10(finite)).max(), 0.05) if finite.size else 1.0
            image = ax.imshow(data, aspect='auto', cmap='RdBu_r',
                              norm=LogNorm(10 ** -span, 10 ** span))
            for i in range(len(joints)):
                for j in range(ncol):
                    text = f'{data[i, j]:.2f}' if np.isfinite(data[i, j]) else ''
                    if lost[i, j]:
                        text += f'\n({lost[i, j]} div.)' if text else f'{lost[i, j]} div.'
                    dark = np.isfinite(data[i, j]) and abs(np.log10(data[i, j])) > span / 2
                    ax.text(j, i, text, ha='center', va='center', fontsize=7,
                            color='w' if dark else 'k')
            ax.set_xticks(range(ncol), labels, fontsize=7, rotation=45 if ncol > 6 else 0)
            ax.set_yticks(range(len(joints)), joints, fontsize=7)
            ax.set_xlabel(magnitude_label, fontsize=8)
            fig.colorbar(image, ax=ax, label='AFTC-SSMC / AFTC-SMC')
            ax.set_title(f'{kind}: AFTC-SSMC / AFTC-SMC, median ratio of {key}\n'
                         '(< 1: AFTC-SSMC better; div.: pairs with a diverged case)', fontsize=8)
            name = f'{kind}_ratio.png'
            fig.savefig(out / name, dpi=100)
            plt.close(fig)
            made.append(name)

        # 3) stability boundary: share of diverged cases over magnitude
        fig, axes = plt.subplots(1, len(joints), figsize=(max(5.0, 3.0 * len(joints) + 0.5),
                                                          3.0),
                                 squeeze=False, sharey=True, layout='constrained')
        for ax, joint in zip(axes[0], joints):
            for law in laws:
                grid = cells([r for r in sel if r['controller'] == law and
                              r['fault_joint'] == joint])[joints.index(joint)]
                share = [sum(r['status'] == 'diverged' for r in c) / len(c) if c else np.nan
                         for c in grid]
                style = dict(LAW_STYLE.get(law, {}))   # markers of decreasing size: the
                style.update(_MARKERS[laws.index(law) % len(_MARKERS)])   # curves often overlap
                ax.plot(range(ncol), share, label=_law_label(law), **style)
            ax.set_title(joint, fontsize=9)
            ax.set_xticks(range(ncol), labels, fontsize=7, rotation=45 if ncol > 6 else 0)
            ax.set_ylim(-0.05, 1.05)
            ax.grid(alpha=0.3)
            ax.set_xlabel(magnitude_label, fontsize=8)
        axes[0][0].set_ylabel('share diverged', fontsize=8)
        axes[0][0].legend(fontsize=7)
        fig.suptitle(f'{kind}: where each controller stops being stable', fontsize=9)
        name = f'{kind}_stability.png'
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        made.append(name)
    if reconfiguration_figure(rows, out / 'reconfiguration.png'):
        made.append('reconfiguration.png')
    return made
