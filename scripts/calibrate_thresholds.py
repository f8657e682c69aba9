#!/usr/bin/env python3
"""Calibrate the detection bands of presets/gains.yaml from fault-free runs.

For each setting (the simulation presets and the experiment presets), run its scenario with the
faults removed, once per law the setting compares, and take per joint the maximum |torque
estimate| over the whole run. The detector runs and latches from step 0 (in the graph too), so
the start-up transient counts; the maximum after the 1 s settle (metrics.DEFAULT_SETTLE) is
printed beside it. The band is +-(1.5 x the whole-run maximum), rounded up to the next 0.5 N m
(at least 0.5 N m).

    .venv/bin/python scripts/calibrate_thresholds.py            # print the numbers
    .venv/bin/python scripts/calibrate_thresholds.py --write    # and update presets/gains.yaml
"""
import argparse
import math
import re
import sys
import time

import numpy as np

from ftc_core.gains import PRESETS_FILE
from ftc_core.metrics import DEFAULT_SETTLE
from ftc_core.scenario import load_scenario
from ftc_core.simulator import simulate

FACTOR = 1.5
STEP = 0.5  # N m
# gain preset -> the scenario whose setting (dt, sensing, model error, duration) it calibrates
SETTINGS = {'paper_simulation': 'sim2_single_fault', 'paper_experiment': 'exp_single_fault'}


def fault_free_maxima(scenario_name):
    base = load_scenario(scenario_name)
    sc = load_scenario({**base.raw, 'faults': None, 'variants': None})
    maxima = {}
    for law in sc.controllers:
        rec = simulate(sc, law)
        if rec.diverged:
            raise SystemExit(f'{scenario_name} {law}: fault-free run diverged: '
                             f'{rec.divergence_reason}')
        kept = rec.t >= DEFAULT_SETTLE
        maxima[law] = (np.max(np.abs(rec.torque_estimate), axis=0),
                       np.max(np.abs(rec.torque_estimate[kept]), axis=0))
    return sc, maxima


def band(maximum):
    return max(STEP, math.ceil(FACTOR * maximum / STEP) * STEP)


def write(bands):
    text = PRESETS_FILE.read_text()
    for preset, values in bands.items():
        lower = ', '.join(f'{-v:.1f}' for v in values)
        upper = ', '.join(f'{v:.1f}' for v in values)
        # the detection line inside this preset's block
        pattern = re.compile(rf'(^{preset}:\n(?:[ ].*\n)*?  detection: )\{{[^}}]*\}}', re.M)
        new, count = pattern.subn(
            lambda m: m.group(1) + f'{{lower: [{lower}], upper: [{upper}], persistence: 5}}', text)
        if count != 1:
            raise SystemExit(f'could not find the detection line of {preset} in {PRESETS_FILE}')
        text = new
    PRESETS_FILE.write_text(text)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--write', action='store_true', help='update presets/gains.yaml')
    args = parser.parse_args(argv)
    start = time.perf_counter()
    bands = {}
    for preset, scenario in SETTINGS.items():
        sc, maxima = fault_free_maxima(scenario)
        overall = np.max(np.vstack([m[0] for m in maxima.values()]), axis=0)
        bands[preset] = [band(x) for x in overall]
        print(f'{preset} (scenario {scenario} without faults, {sc.duration:g} s, dt = {sc.dt:g} s, '
              f'encoder {sc.encoder.describe()}, model error {sc.model_error})')
        for law, (whole, settled) in maxima.items():
            print(f'  {law:10s} max |torque estimate| [N m], whole run: '
                  + ' / '.join(f'{x:.4f}' for x in whole) + f'; after {DEFAULT_SETTLE:g} s: '
                  + ' / '.join(f'{x:.4f}' for x in settled))
        print(f'  band +-{FACTOR} x max, rounded up to {STEP} N m: '
              + ' / '.join(f'{b:.1f}' for b in bands[preset]))
    if args.write:
        write(bands)
        print(f'wrote {PRESETS_FILE}')
    print(f'took {time.perf_counter() - start:.1f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
