"""The draws of a campaign: the fault and plant combinations of its cases (no ROS here).

An axis, as ``ftc_core.campaign.spec`` parses it, is ``('list', values)`` or, in random mode,
``('range', (lo, hi, log))``; a draw is a dict of kind, joint, magnitude, profile, onset and the
three model errors (``MODEL_AXES``), to which the spec adds gains, reconfiguration and
controller. Grid mode nests the axes in the order kind, joint, magnitude, profile, onset,
payload_mass, mass_scale, friction_scale (magnitude and profile only for the kinds that have
them); random mode draws them in that order from one seeded generator.
"""
from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Mapping
from typing import Any

import numpy as np

from ftc_core.campaign.columns import NO_FAULT
from ftc_core.faults import PROFILED_KINDS

__all__ = ['MODEL_AXES', 'grid_draws', 'random_draws']

MODEL_AXES = ('payload_mass', 'mass_scale', 'friction_scale')


def grid_draws(ax: Mapping[str, Any]) -> Iterator[dict[str, Any]]:
    """Every fault and plant combination (without gains and controller), in axis order."""
    for kind in ax['kind']:
        for joint in ([None] if kind == NO_FAULT else ax['joint']):
            profiled = kind in PROFILED_KINDS
            mags = ax['magnitude'][kind][1] if profiled else [None]
            profiles = ax['profile'] if profiled else [None]
            onsets = [None] if kind == NO_FAULT else ax['onset'][1]
            for mag, profile, onset in itertools.product(mags, profiles, onsets):
                for pm, ms, fs in itertools.product(*(ax[k][1] for k in MODEL_AXES)):
                    yield dict(kind=kind, joint=joint, magnitude=mag, profile=profile,
                               onset=onset, payload_mass=pm, mass_scale=ms, friction_scale=fs)


def _draw(rng: np.random.Generator, axis: tuple[str, Any]) -> Any:
    """One value of an axis: a list entry, or uniform (log-uniform) in a range."""
    kind, values = axis
    if kind == 'list':
        return values[int(rng.integers(len(values)))]
    lo, hi, log = values
    return float(math.exp(rng.uniform(math.log(lo), math.log(hi))) if log else rng.uniform(lo, hi))


def random_draws(ax: Mapping[str, Any], count: int, seed: int) -> Iterator[dict[str, Any]]:
    """`count` seeded draws (numpy.random.default_rng(seed)) of kind, joint, magnitude, profile,
    onset and the three model errors, in that order: the same seed and count give the same
    draws, a larger count extends them."""
    rng = np.random.default_rng(seed)
    for _ in range(count):
        kind = _draw(rng, ('list', ax['kind']))
        joint = _draw(rng, ('list', ax['joint']))
        profiled = kind in PROFILED_KINDS
        mag = _draw(rng, ax['magnitude'][kind]) if profiled else None
        profile = _draw(rng, ('list', ax['profile'])) if profiled else None
        onset = _draw(rng, ax['onset'])
        model = {k: _draw(rng, ax[k]) for k in MODEL_AXES}
        if kind == NO_FAULT:
            joint = onset = None
        yield dict(kind=kind, joint=joint, magnitude=mag, profile=profile, onset=onset, **model)
