#!/usr/bin/env python3
"""Measure the two targets of the controller's reconfiguration (docs/core_models.md) offline.

    .venv/bin/python scripts/check_reconfiguration.py [--jobs N] [--only lock|paper|campaign]

1. lock: one joint locked in place (each joint, from 4 s and 7 s, the default campaign's
   setting: exp_single_fault for 14 s): the healthy joints' RMS tracking error after the lock
   with AFTC-SSMC and reconfiguration, against 0.01 rad and against 1.5x AFTC-SMC's on the
   same case (the paper's AFTC-SMC: reconfiguration off).
2. paper: every case of the paper (every scenario preset, variant and law) run with
   reconfiguration on and off: every column of the two records must be identical.
3. campaign: every bias and loss-of-effectiveness case of the default campaign, run with
   reconfiguration on: no joint may be excluded, and no step classified stuck or total_failure.
   That is the same test: the controller's reconfiguration changes nothing until it excludes a
   joint (Controller._reconfigure returns at once without a newly failed class), and the
   observer does not depend on it; --literal runs these cases off as well and compares the
   records, as for the paper's (twice the time).

Prints one line per lock case and a count per part; exits 0 if every target holds, 1 if one
does not (EXIT_RUN_FAILED), 2 for bad arguments, 130 when interrupted.
"""
import argparse
import dataclasses
import multiprocessing
import sys

import numpy as np

from ftc_core.campaign import load_campaign
from ftc_core.classification import CLASSES, FAILED_CLASSES
from ftc_core.scenario import load_scenario, scenario_names
from ftc_core.simulator import simulate
from ftc_ros_common.exit_codes import EXIT_INTERRUPTED, EXIT_OK, EXIT_RUN_FAILED

LOCK_BOUND = 0.01       # rad
LOCK_RATIO = 1.5        # x AFTC-SMC's
ONSETS = (4.0, 7.0)     # s


def _raw(scenario):
    return {k: v for k, v in scenario.items() if k != 'variants'}


def _lock_case(joint, onset, law, reconfiguration):
    raw = _raw(load_scenario('exp_single_fault').raw)
    raw.update(duration=14.0, controllers=[law], reconfiguration=reconfiguration,
               faults=[{'kind': 'lock_in_place', 'joint': joint, 'start': onset}])
    return raw


def _healthy_rms(job):
    joint, onset, law, reconfiguration = job
    rec = simulate(_lock_case(joint, onset, law, reconfiguration))
    e = (rec.qd - rec.q)[rec.t >= onset]
    healthy = [j for j in range(3) if j != joint - 1]
    return job, float(np.sqrt(np.mean(e[:, healthy] ** 2))), rec.diverged


def _acted(job):
    """(label, what went wrong, excluded) of one scenario mapping run with reconfiguration on."""
    label, raw = job
    on = simulate(dict(raw, reconfiguration=True))
    failed = np.isin(on.fault_class, [CLASSES.index(k) for k in FAILED_CLASSES])
    return label, ['a stuck or total_failure class'] if failed.any() else [], \
        bool(on.excluded.any())


def _same(job):
    """(label, differing fields, excluded) of one scenario mapping run with reconfiguration on
    and off."""
    label, raw = job
    on = simulate(dict(raw, reconfiguration=True))
    off = simulate(dict(raw, reconfiguration=False))
    differ = [f.name for f in dataclasses.fields(on)
              if isinstance(getattr(on, f.name), np.ndarray)
              and not np.array_equal(getattr(on, f.name), getattr(off, f.name), equal_nan=True)]
    if on.diverged != off.diverged or on.divergence_time != off.divergence_time:
        differ.append('divergence')
    return label, differ, bool(on.excluded.any())


def paper_jobs():
    jobs = []
    for name in scenario_names():
        sc = load_scenario(name)
        for law, variant in sc.runs():
            raw = _raw(sc.resolve(variant).raw)      # the variant's overrides applied
            raw['controllers'] = [law]
            jobs.append((f'{name} {law} {variant or ""}'.strip(), raw))
    return jobs


def campaign_jobs():
    campaign = load_campaign('default')
    return [(f'default {c.id} {c.inputs["fault_kind"]} {c.inputs["fault_joint"]} '
             f'{c.inputs["fault_magnitude"]:g} {c.inputs["fault_profile"]} '
             f'{c.inputs["controller"]} payload {c.inputs["payload_mass"]:g}', c.scenario)
            for c in campaign.cases
            if c.inputs['fault_kind'] in ('bias', 'loss_of_effectiveness')]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--jobs', type=int, default=None, help='worker processes (default: '
                        'the machine\'s cores)')
    parser.add_argument('--only', choices=('lock', 'paper', 'campaign'), help='one part only')
    parser.add_argument('--literal', action='store_true', help='campaign part: run each case '
                        'off as well and compare the records')
    args = parser.parse_args(argv)
    ok = True
    with multiprocessing.get_context('fork').Pool(args.jobs) as pool:
        if args.only in (None, 'lock'):
            jobs = [(j, o, law, r) for j in (1, 2, 3) for o in ONSETS
                    for law, r in (('aftc_smc', False), ('aftc_ssmc', True))]
            got = {job[:4]: (rms, div) for job, rms, div in pool.map(_healthy_rms, jobs)}
            print('lock_in_place: healthy joints\' RMS |e| after the lock [rad], AFTC-SSMC with '
                  f'reconfiguration vs AFTC-SMC (bound {LOCK_BOUND} rad, ratio <= {LOCK_RATIO})')
            for j in (1, 2, 3):
                for o in ONSETS:
                    ssmc, d1 = got[(j, o, 'aftc_ssmc', True)]
                    smc, d2 = got[(j, o, 'aftc_smc', False)]
                    good = not (d1 or d2) and ssmc < LOCK_BOUND and ssmc <= LOCK_RATIO * smc
                    ok &= good
                    print(f'  joint_{j} from {o:g} s: AFTC-SSMC {ssmc:.5f}  AFTC-SMC {smc:.5f}  '
                          f'ratio {ssmc / smc:.2f}  {"ok" if good else "FAILS"}')
        for part, jobs, literal in (('paper', paper_jobs, True),
                                    ('campaign', campaign_jobs, args.literal)):
            if args.only not in (None, part):
                continue
            jobs = jobs()
            results = pool.map(_same if literal else _acted, jobs, chunksize=1)
            bad = [(label, differ, ex) for label, differ, ex in results if differ or ex]
            ok &= not bad
            print(f'{part}: {len(jobs)} runs with reconfiguration on'
                  + (f' and off, {len(jobs) - len(bad)} identical, {len(bad)} not' if literal else
                     f', {len(jobs) - len(bad)} with no joint excluded and no stuck or '
                     f'total_failure class, {len(bad)} not'))
            for label, differ, ex in bad:
                print(f'  {label}: differs in {", ".join(differ) or "-"}; '
                      f'{"a joint was excluded" if ex else "no joint excluded"}')
    return EXIT_OK if ok else EXIT_RUN_FAILED


if __name__ == '__main__':
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        sys.exit(EXIT_INTERRUPTED)
