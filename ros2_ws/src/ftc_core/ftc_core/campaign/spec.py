"""A campaign file: parsing, validation and its cases (no ROS here).

A campaign is one YAML mapping (presets: ``ftc_core/campaigns/*.yaml``; also docs/campaigns.md);
every case it spans is one resolved scenario (one fault set, one law) on top of its base scenario
(docs/scenarios.md). Every error is a :class:`CampaignError` that names the file and the key.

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
"""
from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import pathlib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import yaml

from ftc_core import metrics
from ftc_core.campaign.columns import JOINTS, NO_FAULT
from ftc_core.campaign.sampling import MODEL_AXES, grid_draws, random_draws
from ftc_core.control_laws import LAWS
from ftc_core.faults import KINDS, PROFILED_KINDS, PROFILES, FaultSpec, FaultSpecError
from ftc_core.gains import GainError, load_preset
from ftc_core.scenario import Scenario, ScenarioError, load_scenario
from ftc_core.validation import Checks, InputError, preset_names, read_yaml_input

__all__ = ['Campaign', 'CampaignError', 'Case', 'CAMPAIGN_DIR', 'load_campaign',
           'campaign_names', 'case_id', 'case_scenario', 'export_case']

CAMPAIGN_DIR = pathlib.Path(__file__).parent.parent / 'campaigns'
AXES = ('kind', 'joint', 'magnitude', 'profile', 'onset', 'payload_mass', 'mass_scale',
        'friction_scale', 'gains', 'reconfiguration', 'controller')
_TOP_KEYS = ('name', 'description', 'base', 'variant', 'overrides', 'settle', 'mode', 'sample',
             'axes', 'fault', 'extra_faults', 'keep_base_faults')
_OVERRIDE_KEYS = ('duration', 'dt', 'eso', 'encoder', 'model_error', 'initial_state', 'substeps',
                  'divergence_bound')
_MERGED = ('eso', 'encoder', 'model_error', 'initial_state')
_PROFILE_DEFAULTS = {'constant': {}, 'sine': {'frequency': 0.5, 'phase': 0.0},
                     'ramp': {'rise_time': 1.0}, 'step': {'rise_time': 1.0}}


class CampaignError(InputError):
    """A campaign that cannot be run; the message names the file and the key."""


# -- the campaign file --------------------------------------------------------------------------
@dataclass(frozen=True)
class Case:
    """One case: its id, its position in the campaign and its resolved scenario."""

    id: str
    index: int
    inputs: dict[str, Any]   # the input columns
    scenario: dict[str, Any]   # the resolved scenario mapping (load_scenario accepts it)
    settle: float

    def payload(self) -> dict[str, Any]:
        """What a worker needs (plain, picklable): see `run_case`."""
        return {'id': self.id, 'inputs': dict(self.inputs), 'scenario': self.scenario,
                'settle': self.settle}


@dataclass
class Campaign:
    """A loaded campaign: its name, where it came from, its base scenario and its cases."""

    name: str
    description: str
    source: str
    base: str
    settle: float
    cases: list[Case] = field(default_factory=list)
    dropped_duplicates: int = 0
    raw: dict[str, Any] = field(default_factory=dict, repr=False)

    def case(self, case_id: str) -> Case:
        """The case of id `case_id` (or of a unique prefix of it)."""
        hits = [c for c in self.cases if c.id.startswith(case_id)] if case_id else []
        if len(hits) != 1:
            raise CampaignError(f'{self.source}: {"no" if not hits else "more than one"} case '
                                f'with id {case_id!r} ({len(self.cases)} cases)')
        return hits[0]


def campaign_names() -> list[str]:
    """The preset campaigns of ftc_core/campaigns/."""
    return preset_names(CAMPAIGN_DIR)


def _values(spec: Any, ck: Checks, key: str, mode: str,
            kind: type = float) -> tuple[str, Any]:
    """An axis: ('list', values) or ('range', (lo, hi, log)) for random draws."""
    if isinstance(spec, Mapping):
        unknown = sorted(set(map(str, spec)) - {'min', 'max', 'num', 'log'})
        if unknown or 'min' not in spec or 'max' not in spec or kind is not float:
            ck.fail(key, 'a range is {min: a, max: b, num: n, log: false} (numbers only)')
        lo, hi = ck.number(spec['min'], key + '.min'), ck.number(spec['max'], key + '.max')
        log = bool(spec.get('log', False))
        if hi < lo or (log and lo <= 0):
            ck.fail(key, f'needs min <= max{" and min > 0 for log" if log else ""}')
        if mode == 'random':
            return 'range', (lo, hi, log)
        num = spec.get('num')
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            ck.fail(key, f'a grid range needs num, an integer >= 1, got {num!r}')
        grid = np.geomspace(lo, hi, num) if log else np.linspace(lo, hi, num)
        return 'list', [float(x) for x in grid]
    if not isinstance(spec, list) or not spec:
        ck.fail(key, f'must be a non-empty list or a range mapping, got {spec!r}')
    if kind is float:
        return 'list', [ck.number(v, f'{key}[{i}]') for i, v in enumerate(spec)]
    return 'list', list(spec)


def _joint_name(value: Any, ck: Checks, key: str) -> str:
    if isinstance(value, str) and value in JOINTS:
        return value
    if isinstance(value, int) and not isinstance(value, bool) and 1 <= value <= len(JOINTS):
        return JOINTS[value - 1]
    ck.fail(key, f'unknown joint {value!r}; valid: 1..{len(JOINTS)} or {", ".join(JOINTS)}')


def _canonical(value: Any, key: str | None = None) -> Any:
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


def case_id(scenario: Mapping[str, Any], settle: float) -> str:
    """The stable id of a case: its resolved scenario (without its texts) and settle time."""
    core = {k: v for k, v in scenario.items() if k not in ('name', 'description', 'paper')}
    text = json.dumps({'scenario': _canonical(core), 'settle': float(settle)}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:12]


def load_campaign(source: str | pathlib.PurePath | Mapping[str, Any]) -> Campaign:
    """Load and validate a campaign: a preset name, a path to a YAML file or a mapping."""
    folder = pathlib.Path.cwd()
    data: object
    if isinstance(source, Mapping):
        data, where = dict(source), '<mapping>'
    else:
        data, path = read_yaml_input(source, CAMPAIGN_DIR, 'campaign', CampaignError)
        where, folder = str(path), path.resolve().parent
    if not isinstance(data, Mapping):
        raise CampaignError(f'{where}: a campaign must be a YAML mapping')
    return _parse(dict(data), where, folder)


def _base_scenario(data: Mapping[str, Any], ck: Checks,
                   folder: pathlib.Path) -> tuple[str, Scenario, dict[str, Any]]:
    base = data.get('base')
    if not isinstance(base, str) or not base.strip():
        ck.fail('base', f'must be a scenario preset name or file, got {base!r}')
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
        ck.fail('base', str(err))
    raw = {k: v for k, v in sc.raw.items() if k != 'variants'}
    overrides = data.get('overrides') or {}
    if not isinstance(overrides, Mapping):
        ck.fail('overrides', 'must be a mapping of scenario keys')
    unknown = sorted(set(map(str, overrides)) - set(_OVERRIDE_KEYS))
    if unknown:
        ck.fail('overrides', f'unknown key(s) {", ".join(unknown)}; valid: '
                             f'{", ".join(_OVERRIDE_KEYS)}')
    for key, value in overrides.items():
        if key in _MERGED and isinstance(value, Mapping) and isinstance(raw.get(key), Mapping):
            raw[key] = {**raw[key], **value}
        else:
            raw[key] = value
    try:
        sc = load_scenario(raw)
    except ScenarioError as err:
        ck.fail('overrides', str(err))
    return base, sc, raw


def _parse(data: dict[str, Any], source: str, folder: pathlib.Path) -> Campaign:
    ck = Checks(CampaignError, source)
    unknown = sorted(set(map(str, data)) - set(_TOP_KEYS))
    if unknown:
        raise CampaignError(f'{source}: unknown key(s) {", ".join(unknown)}; valid keys: '
                            f'{", ".join(_TOP_KEYS)}')
    for key in ('name', 'description', 'base'):
        if key not in data:
            raise CampaignError(f'{source}: missing required key {key!r}')
    name = ck.word(data['name'], 'name')
    description = str(data['description']).strip()
    base_name, base, base_raw = _base_scenario(data, ck, folder)
    settle = ck.number(data.get('settle', metrics.DEFAULT_SETTLE), 'settle')
    mode = data.get('mode', 'grid')
    if mode not in ('grid', 'random'):
        ck.fail('mode', f'must be grid or random, got {mode!r}')
    sample = data.get('sample') or {}
    if mode == 'random':
        if not isinstance(sample, Mapping) or set(sample) - {'count', 'seed'}:
            ck.fail('sample', 'must be {count: n, seed: s}')
        count, seed = sample.get('count'), sample.get('seed', 0)
        for key, v, low in (('count', count, 1), ('seed', seed, 0)):
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                ck.fail(f'sample.{key}', f'must be an integer >= {low}, got {v!r}')
    elif sample:
        ck.fail('sample', 'is for mode: random only')

    axes = data.get('axes') or {}
    if not isinstance(axes, Mapping):
        ck.fail('axes', 'must be a mapping')
    unknown = sorted(set(map(str, axes)) - set(AXES))
    if unknown:
        ck.fail('axes', f'unknown axis {", ".join(unknown)}; valid: {", ".join(AXES)}')
    ax = {}
    ax['kind'] = _values(axes.get('kind', ['bias']), ck, 'axes.kind', mode, str)[1]
    ck.choices(ax['kind'], KINDS + (NO_FAULT,), 'axes.kind')
    joints = _values(axes.get('joint', [2]), ck, 'axes.joint', mode, str)[1]
    ax['joint'] = [_joint_name(j, ck, f'axes.joint[{i}]') for i, j in enumerate(joints)]
    ck.choices(ax['joint'], JOINTS, 'axes.joint')
    magnitude = axes.get('magnitude', [60.0])
    profiled = [k for k in ax['kind'] if k in PROFILED_KINDS]
    if isinstance(magnitude, Mapping) and not set(magnitude) <= {'min', 'max', 'num', 'log'}:
        missing = [k for k in profiled if k not in magnitude]
        if missing or set(magnitude) - set(PROFILED_KINDS):
            ck.fail('axes.magnitude', f'per kind needs exactly the keys of the profiled '
                                      f'kinds of the campaign ({", ".join(profiled)})')
        ax['magnitude'] = {k: _values(magnitude[k], ck, f'axes.magnitude.{k}', mode)
                           for k in profiled}
    else:
        values = _values(magnitude, ck, 'axes.magnitude', mode)
        ax['magnitude'] = {k: values for k in profiled}
    ax['profile'] = _values(axes.get('profile', ['constant']), ck, 'axes.profile', mode,
                            str)[1]
    ck.choices(ax['profile'], PROFILES, 'axes.profile')
    onset0 = base.fault_onset if base.fault_onset is not None else 0.0
    ax['onset'] = _values(axes.get('onset', [onset0]), ck, 'axes.onset', mode)
    for key in MODEL_AXES:
        ax[key] = _values(axes.get(key, [getattr(base.model_error, key)]), ck, f'axes.{key}',
                          mode)
    ax['controller'] = _values(axes.get('controller', list(base.laws)), ck,
                               'axes.controller', mode, str)[1]
    ck.choices(ax['controller'], LAWS, 'axes.controller')
    ax['gains'] = _values(axes.get('gains', [base.gains]), ck, 'axes.gains', mode, str)[1]
    ax['reconfiguration'] = _values(axes.get('reconfiguration', [None]), ck,
                                    'axes.reconfiguration', mode, str)[1]
    if 'reconfiguration' in axes:
        bad = [v for v in ax['reconfiguration'] if not isinstance(v, bool)]
        if bad or len(set(ax['reconfiguration'])) != len(ax['reconfiguration']):
            ck.fail('axes.reconfiguration', f'must list true and/or false once each, got '
                                            f'{ax["reconfiguration"]}')
    for i, preset in enumerate(ax['gains']):
        try:
            got = load_preset(preset)
        except GainError as err:
            ck.fail(f'axes.gains[{i}]', str(err))
        absent = [law for law in ax['controller'] if law not in got.controllers]
        if absent:
            ck.fail(f'axes.gains[{i}]', f'preset {preset!r} has no gains for '
                                        f'{", ".join(absent)}')

    fault = data.get('fault') or {}
    allowed = ('duration', 'offset') + tuple(p for p in PROFILES if p != 'constant')
    if not isinstance(fault, Mapping) or set(map(str, fault)) - set(allowed):
        ck.fail('fault', f'must be a mapping with keys from {", ".join(allowed)}')
    fault_duration = fault.get('duration', math.inf)
    if isinstance(fault_duration, bool) or not isinstance(fault_duration, (int, float)) \
            or not fault_duration > 0:
        ck.fail('fault.duration', f'must be > 0 s (.inf = permanent), got {fault_duration!r}')
    offset = ck.number(fault.get('offset', 0.0), 'fault.offset')
    shape = {}
    for profile, defaults in _PROFILE_DEFAULTS.items():
        given = fault.get(profile) or {}
        if not isinstance(given, Mapping) or set(given) - set(defaults):
            ck.fail(f'fault.{profile}', f'keys from {", ".join(defaults) or "none"}')
        shape[profile] = {k: ck.number(given.get(k, v), f'fault.{profile}.{k}')
                          for k, v in defaults.items()}

    extra = data.get('extra_faults') or []
    if not isinstance(extra, list):
        ck.fail('extra_faults', 'must be a list of fault mappings')
    keep_base = ck.flag(data.get('keep_base_faults', False), 'keep_base_faults')
    base_faults = [s.to_dict(JOINTS) for s in base.faults] if keep_base else []

    settings = dict(ax=ax, fault_duration=float(fault_duration), offset=offset, shape=shape,
                    extra=extra, base_faults=base_faults, base_raw=base_raw, name=name,
                    base_name=base_name, settle=settle, ck=ck)
    if mode == 'grid':
        draws = grid_draws(ax)
    else:
        draws = random_draws(ax, sample['count'], sample.get('seed', 0))
    cases: list[Case] = []
    seen: set[str] = set()
    dropped = 0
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


def _make_case(draw: Mapping[str, Any], index: int, st: Mapping[str, Any]) -> Case:
    ck, kind = st['ck'], draw['kind']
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
            ck.fail(where, str(err))
    for i, extra in enumerate(st['extra']):
        if not isinstance(extra, Mapping):
            ck.fail(f'extra_faults[{i}]', 'must be a fault mapping')
        extra = dict(extra)
        if 'start' not in extra:
            extra['start'] = 0.0 if draw['onset'] is None else float(draw['onset'])
        try:
            faults.append(FaultSpec.from_dict(extra, JOINTS).to_dict(JOINTS))
        except FaultSpecError as err:
            ck.fail(f'extra_faults[{i}]', str(err))
    scenario = {k: v for k, v in st['base_raw'].items()}
    model_error = dict(scenario.get('model_error') or {})
    model_error.update({k: float(draw[k]) for k in MODEL_AXES})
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
        ck.fail(where, str(err))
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


def case_scenario(campaign: Campaign, case_id_: str) -> dict[str, Any]:
    """The resolved scenario mapping of one case (load_scenario and the graph accept it)."""
    return campaign.case(case_id_).scenario


def export_case(campaign: Campaign, case_id_: str, path: str | os.PathLike[str]) -> Case:
    """Write the resolved scenario of one case as a scenario YAML file; returns the case."""
    case = campaign.case(case_id_)
    text = (f'# Case {case.id} of campaign {campaign.name} ({campaign.source}), written by\n'
            '# scripts/campaign.py --export-case. Run it offline with\n'
            '# ftc_core.simulator.simulate or through the graph with scripts/run_scenario.py.\n')
    text += yaml.safe_dump(case.scenario, sort_keys=False)
    pathlib.Path(path).write_text(text, encoding='utf-8')
    return case


