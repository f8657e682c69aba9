#!/usr/bin/env python3
"""How much a last-bit change of the dynamics moves a campaign: sampled cases of the default
preset's reference table (docs/campaigns.md, "default: the reference tables") run twice with
today's core, one by one, with Pinocchio's ABA in the WORLD convention (the default: what
pin.abaInParallel computes) and in LOCAL (pin.aba's default, about 3e-13 away).

    .venv/bin/python scripts/bench/bench_reference_sensitivity.py [--cases 24] [--growth]

Prints how many sampled cases' LOCAL rows meet the encoder rule against their WORLD rows
(ftc_core.campaign.reference), how many keep their verdict and divergence step, and the largest
relative difference of the bounded cases' REAL columns; with --growth, the max |q difference| per second of one 14 s
exp_single_fault run (AFTC-SSMC), with the 2048-line encoders and with ideal ones. Not part of
the tests.
"""
import argparse
import math
import pathlib
import statistics

import numpy as np
import pinocchio as pin

from ftc_core.campaign import run_case
from ftc_core.campaign.columns import COLUMNS, OUTCOME_TIMING
from ftc_core.campaign.reference import differences, payload, read_reference
from ftc_core.dynamics import RobotDynamics
from ftc_core.scenario import load_scenario
from ftc_core.simulator import simulate

REFERENCE = (pathlib.Path(__file__).resolve().parents[2] / 'tests' / 'core' / 'data'
             / 'campaign_default_reference.csv.gz')
REAL = [name for name, kind in COLUMNS
        if kind == 'REAL' and name != 'divergence_time' and name not in OUTCOME_TIMING]


def _largest_relative(want, got):
    rel = [abs(got[n] - want[n]) / abs(want[n]) for n in REAL
           if isinstance(want.get(n), float) and isinstance(got.get(n), float)
           and math.isfinite(want[n]) and want[n] != 0]
    return max(rel, default=0.0)


def _growth(ideal):
    raw = {k: v for k, v in load_scenario('exp_single_fault').raw.items() if k != 'variants'}
    raw.update(duration=14.0, controllers=['aftc_ssmc'])
    if ideal:
        raw['encoder'] = 'ideal'
    runs = []
    for convention in (pin.Convention.LOCAL, pin.Convention.WORLD):
        RobotDynamics.aba_convention = convention
        runs.append(simulate(raw))
    RobotDynamics.aba_convention = pin.Convention.WORLD
    d = np.abs(runs[0].q - runs[1].q).max(axis=1)
    steps = round(1.0 / runs[0].dt)
    return ' '.join(f'{d[i:i + steps].max():.0e}' for i in range(0, d.size, steps))


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--cases', type=int, default=24, help='sampled reference cases')
    parser.add_argument('--growth', action='store_true', help='also the q difference per second')
    args = parser.parse_args(argv)
    reference = read_reference(REFERENCE)
    rows = sorted(reference.values(), key=lambda r: r['case_index'])
    sample = rows[::max(1, len(rows) // args.cases)][:args.cases]
    runs = {}
    try:
        for convention in (pin.Convention.WORLD, pin.Convention.LOCAL):
            RobotDynamics.aba_convention = convention
            runs[convention] = [run_case(payload(r)) for r in sample]
    finally:
        RobotDynamics.aba_convention = pin.Convention.WORLD
    pairs = list(zip(runs[pin.Convention.WORLD], runs[pin.Convention.LOCAL]))
    agree = sum(not differences(w, g) for w, g in pairs)
    same = sum(w['status'] == g['status'] and (w['status'] != 'diverged'
                                              or w['divergence_time'] == g['divergence_time'])
               for w, g in pairs)
    rel = [_largest_relative(w, g) for w, g in pairs if w['status'] == g['status'] == 'ok']
    print(f'ABA in LOCAL against WORLD, {len(sample)} sampled cases: {agree} meet the encoder '
          f'rule, {same} keep their verdict and divergence step; bounded cases\' largest '
          f'relative column difference: median {statistics.median(rel):.1e}, '
          f'max {max(rel):.1e}' if rel else '')
    if args.growth:
        for ideal in (False, True):
            label = 'ideal encoders' if ideal else '2048-line encoders'
            print(f'max |q LOCAL - q WORLD| per second, exp_single_fault 14 s, {label}: '
                  f'{_growth(ideal)}')


if __name__ == '__main__':
    main()
