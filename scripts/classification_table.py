#!/usr/bin/env python3
"""Measure the fault classification (docs/core_models.md sec. 6) over faults and joints, offline.

    .venv/bin/python scripts/classification_table.py [--jobs N] [--duration S] [--law LAW]

One run per case of the experiment setting (exp_single_fault: 500 Hz, encoders, the model
error), with one permanent fault from 4 s: bias 10 / 30 / 50 N m, loss of effectiveness
0.3 / 0.6 / 0.9 (constant profiles), lock in place and total failure, on each joint; AFTC-SSMC
with reconfiguration on; `--duration` s per run (default 8). Prints one row per case (detection,
the class at the end of the run, the delays from the onset of the first decision, of the first
step with the class naming the kind (classification.EXPECTED_CLASS) and of the reconfiguration,
and when the run diverged) and the count of cases whose class at the end names their kind, with
the largest delay to that class per kind. Exits 0 (it measures; it has no target), 2 for bad
arguments, 130 when interrupted.
"""
import argparse
import multiprocessing
import sys

import numpy as np

from ftc_core import metrics
from ftc_core.classification import CLASSES, EXPECTED_CLASS
from ftc_core.scenario import load_scenario
from ftc_core.simulator import simulate
from ftc_ros_common.exit_codes import EXIT_INTERRUPTED, EXIT_OK

ONSET = 4.0   # s
MAGNITUDES = {'bias': (10.0, 30.0, 50.0), 'loss_of_effectiveness': (0.3, 0.6, 0.9),
              'lock_in_place': (None,), 'total_failure': (None,)}


def cases():
    return [(kind, joint, magnitude) for kind, magnitudes in MAGNITUDES.items()
            for joint in (1, 2, 3) for magnitude in magnitudes]


def scenario(kind, joint, magnitude, duration, law):
    raw = {k: v for k, v in load_scenario('exp_single_fault').raw.items() if k != 'variants'}
    fault = {'kind': kind, 'joint': joint, 'start': ONSET}
    if magnitude is not None:
        fault.update(profile='constant', amplitude=magnitude)
    raw.update(duration=duration, faults=[fault], controllers=[law], reconfiguration=True)
    return raw


def run(job):
    (kind, joint, magnitude), duration, law = job
    rec = simulate(scenario(kind, joint, magnitude, duration, law))
    (fault,) = metrics.compute(rec)['faults']
    right = np.flatnonzero((rec.fault_class[:, joint - 1] == CLASSES.index(EXPECTED_CLASS[kind]))
                           & (rec.t >= ONSET))
    fault['right_delay'] = float(rec.t[right[0]] - ONSET) if right.size else None
    return (kind, joint, magnitude), fault, rec.divergence_time


def _s(x):
    return '-' if x is None else f'{x:.3f}'


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--jobs', type=int, default=None, help='worker processes (default: '
                        "the machine's cores)")
    parser.add_argument('--duration', type=float, default=8.0, help='s per run (default 8)')
    parser.add_argument('--law', default='aftc_ssmc', help='control law (default aftc_ssmc)')
    args = parser.parse_args(argv)
    if not args.duration > ONSET:
        parser.error(f'--duration must be > the onset, {ONSET:g} s')
    jobs = [(c, args.duration, args.law) for c in cases()]
    with multiprocessing.get_context('fork').Pool(args.jobs) as pool:
        results = pool.map(run, jobs, chunksize=1)
    print(f'exp_single_fault, {args.law}, reconfiguration on, fault from {ONSET:g} s, '
          f'{args.duration:g} s runs; delays from the onset [s]')
    print('| kind | joint | magnitude | detection | class | first decision | right class '
          '| reconfiguration | diverged at |')
    print('|---|---|---|---|---|---|---|---|---|')
    right, worst = {}, {}
    for (kind, joint, magnitude), f, diverged in results:
        ok = f['class_correct']
        right.setdefault(kind, [0, 0])
        right[kind][0] += ok
        right[kind][1] += 1
        if ok:
            worst[kind] = max(worst.get(kind, 0.0), f['right_delay'])
        print(f'| {kind} | {joint} | {"-" if magnitude is None else f"{magnitude:g}"} | '
              f'{_s(f["detection_delay"])} | {f["fault_class"]}{"" if ok else " (wrong)"} | '
              f'{_s(f["classification_delay"])} | {_s(f["right_delay"])} | '
              f'{_s(f["reconfiguration_delay"])} | '
              f'{_s(diverged)} |')
    total = sum(r for r, _ in right.values()), sum(n for _, n in right.values())
    print(f'classified as their kind: {total[0]} of {total[1]}; ' + '; '.join(
        f'{kind} {r}/{n} (largest delay to the right class {_s(worst.get(kind))} s)'
        for kind, (r, n) in right.items()))
    return EXIT_OK


if __name__ == '__main__':
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        sys.exit(EXIT_INTERRUPTED)
