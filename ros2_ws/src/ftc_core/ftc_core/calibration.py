"""Detection bands (Figs. 10, 13) calibrated on held-apart runs, and the runs that test them.

The band of a joint is +-(FACTOR x the largest fault-free |torque estimate|), rounded up to STEP
N m, at least STEP. The detector runs and latches from step 0 (in the graph too), so the maximum
is taken over the whole run, start-up transient included.

Calibrating on the scenario that is then judged would make "inside the thresholds before the
fault" hold by construction. `split(scenario)` therefore draws, with a fixed seed, perturbed copies
of a setting's scenario and splits them in two disjoint sets:

- calibration: `n_calibration` copies with the faults removed; the bands come from these only;
- test: `n_test` further copies that keep the faults: false alarms are counted before the onset
  and the detection delay after it, on runs the calibration never saw (the judged scenario itself
  is a further unseen run).

What is drawn depends on the setting:

- a scenario with a model error (the experiment setting, Sec. 6): every copy draws its own plant
  model error uniformly within +-PAYLOAD_SPREAD kg, +-MASS_SPREAD and +-FRICTION_SPREAD (relative)
  of the scenario's, a different but equally plausible unmodelled payload, link masses and
  friction;
- an exact model (the simulation setting, Sec. 5): the model stays exact, as in the paper, and
  every copy starts off the trajectory by an offset drawn in +-START_SPREAD rad per joint (the
  start-up transient is what the fault-free estimate of an exact model shows).

Every draw is a plain scenario mapping (`load_scenario` accepts it), named after the scenario and
its index, so the same seed gives the same runs on every machine.
"""
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ftc_core.scenario import ScenarioFile, load_scenario
from ftc_core.trajectories import trajectory as make_trajectory

__all__ = ['FACTOR', 'STEP', 'SEED', 'band', 'split', 'Split']

FACTOR = 1.5
STEP = 0.5            # N m
SEED = 14
PAYLOAD_SPREAD = 0.5  # kg
MASS_SPREAD = 0.05    # relative, on mass_scale
FRICTION_SPREAD = 0.25  # relative, on friction_scale
START_SPREAD = 0.01   # rad


def band(maximum: float) -> float:
    """Half-width [N m] of the band for a fault-free maximum |torque estimate| [N m]."""
    if not (math.isfinite(maximum) and maximum >= 0.0):
        raise ValueError(f'maximum |torque estimate| must be finite and >= 0 N m, got {maximum}')
    return max(STEP, math.ceil(FACTOR * maximum / STEP) * STEP)


@dataclass(frozen=True)
class Split:
    """Disjoint held-apart scenario mappings of one setting: `calibration` (fault-free) and
    `test` (with the scenario's faults); `drawn` says per copy what was drawn."""

    scenario: str
    seed: int
    calibration: tuple
    test: tuple
    drawn: str


def split(scenario: ScenarioFile, n_calibration: int = 6, n_test: int = 6,
          seed: int = SEED) -> Split:
    """The held-apart calibration and test runs of `scenario` (a preset name, path or mapping)."""
    for name, value in (('n_calibration', n_calibration), ('n_test', n_test)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f'{name} must be an integer >= 1, got {value!r}')
    sc = load_scenario(scenario)
    base = {k: v for k, v in sc.raw.items() if k != 'variants'}
    rng = np.random.default_rng(seed)
    copies: list[dict[str, Any]] = []
    if sc.model_error.is_nominal:
        drawn = f'start offset in +-{START_SPREAD:g} rad per joint, exact model'
        q0 = (make_trajectory(sc.trajectory).evaluate(0.0)[0] if sc.initial_q is None
              else sc.initial_q)
        for _ in range(n_calibration + n_test):
            offset = rng.uniform(-START_SPREAD, START_SPREAD, q0.size)
            copies.append({'initial_state': {'q': [float(x) for x in q0 + offset]}})
    else:
        me = sc.model_error
        drawn = (f'model error: payload {me.payload_mass:g} +- {PAYLOAD_SPREAD:g} kg, mass_scale '
                 f'{me.mass_scale:g} x (1 +- {MASS_SPREAD:g}), friction_scale '
                 f'{me.friction_scale:g} x (1 +- {FRICTION_SPREAD:g})')
        for _ in range(n_calibration + n_test):
            payload, mass, friction = rng.uniform(-1.0, 1.0, 3)
            error: dict[str, Any] = {
                'payload_mass': float(max(0.0, me.payload_mass + PAYLOAD_SPREAD * payload)),
                'mass_scale': float(me.mass_scale * (1.0 + MASS_SPREAD * mass)),
                'friction_scale': float(me.friction_scale * (1.0 + FRICTION_SPREAD * friction))}
            if me.payload_com is not None:
                error['payload_com'] = [float(x) for x in me.payload_com]
            copies.append({'model_error': error})
    cal: list[dict[str, Any]] = []
    test: list[dict[str, Any]] = []
    for i, change in enumerate(copies):
        calibrating = i < n_calibration
        mapping = {**base, **change,
                   'name': f'{sc.name}-{"cal" if calibrating else "test"}{i}',
                   'description': f'held-apart {"calibration" if calibrating else "test"} run {i} '
                                  f'of {sc.name} (seed {seed}): {drawn}'}
        if calibrating:
            mapping['faults'] = None
        load_scenario(mapping)          # every draw is a valid scenario
        (cal if calibrating else test).append(mapping)
    return Split(sc.name, seed, tuple(cal), tuple(test), drawn)
