#!/usr/bin/env python3
"""Calibrate the detection bands of presets/gains.yaml on held-apart fault-free runs.

For each setting (the simulation presets and the experiment presets), ftc_core.calibration.split
draws with a fixed seed perturbed copies of its scenario (the experiment: other plant model
errors; the simulation: other start offsets, exact model) and keeps the first ones, without
faults, for the calibration; the scenario itself and the remaining copies are never used here, so
that scripts/reproduce_paper.py can test the false-alarm claim on runs the calibration never saw.
Each calibration copy runs with every law the setting compares; per joint the maximum |torque
estimate| over the whole run (the detector runs and latches from step 0, so the start-up transient
counts) over all of them gives the band +-(1.5 x max), rounded up to 0.5 N m, at least 0.5 N m
(ftc_core.calibration.band).

    .venv/bin/python scripts/calibrate_thresholds.py [--jobs N]            # print the numbers
    .venv/bin/python scripts/calibrate_thresholds.py --write [--jobs N]    # and update gains.yaml
"""
import argparse
import multiprocessing
import re
import sys
import time

import numpy as np

from ftc_core import calibration
from ftc_core.gains import PRESETS_FILE, load_preset
from ftc_core.metrics import DEFAULT_SETTLE
from ftc_core.scenario import load_scenario
from ftc_core.simulator import simulate
from ftc_ros_common.exit_codes import EXIT_OK, EXIT_RUN_FAILED

# gain preset -> the scenario whose setting (dt, sensing, model error, duration) it calibrates
SETTINGS = {'paper_simulation': 'sim2_single_fault', 'paper_experiment': 'exp_single_fault'}


def run_one(job):
    """(whole-run max, after-settle max) |torque estimate| per joint of one fault-free run."""
    mapping, law = job
    rec = simulate(mapping, law)
    if rec.diverged:
        return job, None, rec.divergence_reason
    kept = rec.t >= DEFAULT_SETTLE
    return job, (np.max(np.abs(rec.torque_estimate), axis=0),
                 np.max(np.abs(rec.torque_estimate[kept]), axis=0)), ''


def calibrate(jobs=1):
    """{preset: (split, {(run name, law): (whole, settled)}, bands)}; SystemExit if a run
    diverges."""
    work, splits = [], {}
    for preset, scenario in SETTINGS.items():
        splits[preset] = calibration.split(scenario)
        work += [(m, law) for m in splits[preset].calibration
                 for law in load_scenario(m).laws]
    if jobs > 1:
        with multiprocessing.get_context('fork').Pool(jobs) as pool:
            results = pool.map(run_one, work, chunksize=1)
    else:
        results = [run_one(job) for job in work]
    maxima = {}
    for (mapping, law), values, reason in results:
        if values is None:
            raise SystemExit(f'calibrate_thresholds: {mapping["name"]} {law}: fault-free run '
                             f'diverged: {reason}')
        maxima[(mapping['name'], law)] = values
    out = {}
    for preset, sp in splits.items():
        mine = {key: v for key, v in maxima.items() if key[0].startswith(sp.scenario + '-')}
        overall = np.max(np.vstack([whole for whole, _ in mine.values()]), axis=0)
        out[preset] = (sp, mine, [calibration.band(float(x)) for x in overall])
    return out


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
            sys.exit(f'calibrate_thresholds: could not find the detection line of {preset} in '
                     f'{PRESETS_FILE}')
        text = new
    PRESETS_FILE.write_text(text)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--write', action='store_true', help='update presets/gains.yaml')
    parser.add_argument('--jobs', type=int, default=1, help='worker processes (default 1)')
    args = parser.parse_args(argv)
    start = time.perf_counter()
    try:
        result = calibrate(args.jobs)
    except SystemExit as err:
        print(err, file=sys.stderr)
        return EXIT_RUN_FAILED
    for preset, (sp, maxima, bands) in result.items():
        old = load_preset(preset).detection.upper
        print(f'{preset}: {len(sp.calibration)} held-apart fault-free copies of {sp.scenario} '
              f'(seed {sp.seed}; {sp.drawn})')
        for (name, law), (whole, settled) in maxima.items():
            print(f'  {name:28s} {law:10s} max |torque estimate| [N m], whole run: '
                  + ' / '.join(f'{x:.4f}' for x in whole) + f'; after {DEFAULT_SETTLE:g} s: '
                  + ' / '.join(f'{x:.4f}' for x in settled))
        print(f'  band +-{calibration.FACTOR} x max, rounded up to {calibration.STEP} N m: '
              + ' / '.join(f'{b:.1f}' for b in bands) + '  (now: '
              + ' / '.join(f'{b:.1f}' for b in old) + ')')
    if args.write:
        write({preset: bands for preset, (_, _, bands) in result.items()})
        print(f'wrote {PRESETS_FILE}')
    print(f'took {time.perf_counter() - start:.1f} s')
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
