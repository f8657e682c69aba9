#!/usr/bin/env python3
"""Measure the targets of the controller's reconfiguration (docs/core_models.md) offline.

    .venv/bin/python scripts/check_reconfiguration.py [--jobs N] [--only lock|paper|campaign]
                                                      [--literal]

1. lock: one joint locked in place (each joint, from 4 s and 7 s, the default campaign's
   setting: exp_single_fault for 14 s): the healthy joints' RMS tracking error after the lock
   with AFTC-SSMC and reconfiguration, against 0.01 rad and against 1.5x AFTC-SMC's on the
   same case (the paper's AFTC-SMC: reconfiguration off).
2. paper: every case of the paper (every scenario preset, variant and law), and
3. campaign: every bias and loss-of-effectiveness case of the default campaign and the
   fault-free twins of its settings, each run with reconfiguration on and judged by its
   faults' capacity (ftc_core.capacity: the fault-free twin's torque against the torque limit):
   - a fault-free run, or one whose faults are all within capacity: no joint may be excluded,
     and the records with reconfiguration on and off must be identical (every column). In
     the campaign part the off run is left out unless --literal: the controller's
     reconfiguration changes nothing until it excludes a joint (Controller._reconfigure
     returns at once without a newly failed class) and the observer does not depend on it, so
     a run with no joint excluded and no stuck or total_failure class is the run with it off;
   - a run with a fault beyond capacity that excludes a joint: run off as well; the healthy
     joints' RMS error after the onset (metrics.compute's e_rms_after_healthy) must be no
     larger on than off, and the on run must not diverge where the off run does not. One line
     per such run;
   - a run beyond capacity that excludes no joint is judged as a within-capacity one.

Prints one line per lock case and per reconfigured run beyond capacity, and a count per part;
exits 0 if every target holds, 1 if one does not (EXIT_RUN_FAILED), 2 for bad arguments, 130
when interrupted.
"""
import argparse
import dataclasses
import multiprocessing
import sys

import numpy as np

from ftc_core import metrics
from ftc_core.campaign import load_campaign
from ftc_core.capacity import beyond_capacity, capacity_ratio, fault_free_twin, needed_torque
from ftc_core.classification import CLASSES, FAILED_CLASSES
from ftc_core.scenario import load_scenario, scenario_names
from ftc_core.simulator import simulate
from ftc_ros_common.exit_codes import EXIT_INTERRUPTED, EXIT_OK, EXIT_RUN_FAILED

LOCK_BOUND = 0.01       # rad
LOCK_RATIO = 1.5        # x AFTC-SMC's
ONSETS = (4.0, 7.0)     # s


def _fmt(value):
    return '-' if value is None else f'{value:.5f}'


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


def _differences(on, off):
    """The array fields (and the divergence) in which two records differ."""
    differ = [f.name for f in dataclasses.fields(on)
              if isinstance(getattr(on, f.name), np.ndarray)
              and not np.array_equal(getattr(on, f.name), getattr(off, f.name), equal_nan=True)]
    if on.diverged != off.diverged or on.divergence_time != off.divergence_time:
        differ.append('divergence')
    return differ


def _judge(job):
    """The verdict on one scenario mapping run with reconfiguration on (module docstring):
    a dict of label, ratios (capacity ratio per joint), beyond, excluded (joint names), problems
    (what went wrong, [] if nothing) and, for a reconfigured run beyond capacity, the healthy
    joints' RMS after the onset on and off and when each diverged (None: it did not)."""
    label, raw, literal = job
    on = simulate(dict(raw, reconfiguration=True))
    ratios = capacity_ratio(on.faults, needed_torque(raw)) if on.faults else []
    beyond = any(beyond_capacity(ratios))
    excluded = [on.joint_names[j] for j in np.flatnonzero(on.excluded.any(axis=0))]
    out = dict(label=label, ratios=ratios, beyond=beyond, excluded=excluded, problems=[])
    if beyond and excluded:
        off = simulate(dict(raw, reconfiguration=False))
        rms_on, rms_off = (metrics.compute(rec)['e_rms_after_healthy'] for rec in (on, off))
        out.update(rms_on=rms_on, rms_off=rms_off, diverged_on=on.divergence_time,
                   diverged_off=off.divergence_time)
        if rms_on is not None and rms_off is not None and rms_on > rms_off:
            out['problems'].append('the healthy joints\' RMS error is larger with it on')
        if on.diverged and not off.diverged:
            out['problems'].append('diverged with it on only')
        return out
    if excluded:
        out['problems'].append(f'{", ".join(excluded)} excluded within capacity')
    if literal:
        differ = _differences(on, simulate(dict(raw, reconfiguration=False)))
        if differ:
            out['problems'].append(f'on and off differ in {", ".join(differ)}')
    elif np.isin(on.fault_class, [CLASSES.index(k) for k in FAILED_CLASSES]).any():
        out['problems'].append('a stuck or total_failure class')
    return out


def paper_jobs(literal):
    jobs = []
    for name in scenario_names():
        sc = load_scenario(name)
        for law, variant in sc.runs():
            raw = _raw(sc.resolve(variant).raw)      # the variant's overrides applied
            raw['controllers'] = [law]
            jobs.append((f'{name} {law} {variant or ""}'.strip(), raw, True))
    return jobs


def campaign_jobs(literal):
    """The default campaign's bias and loss cases, then the fault-free twins of its settings
    (always compared on and off)."""
    cases = [c for c in load_campaign('default').cases
             if c.inputs['fault_kind'] in ('bias', 'loss_of_effectiveness')]
    jobs = [(f'default {c.id} {c.inputs["fault_kind"]} {c.inputs["fault_joint"]} '
             f'{c.inputs["fault_magnitude"]:g} {c.inputs["fault_profile"]} '
             f'{c.inputs["controller"]} payload {c.inputs["payload_mass"]:g}', c.scenario,
             literal) for c in cases]
    twins = {}
    for c in cases:
        twins.setdefault((c.inputs['controller'], c.inputs['payload_mass']),
                         fault_free_twin(c.scenario))
    return jobs + [(f'default fault-free {law} payload {mass:g}', twin, True)
                   for (law, mass), twin in twins.items()]


def _ratios_text(ratios):
    return ', '.join(f'{r:.3g}' for r in ratios if r is not None) or '-'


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
        for part, make_jobs in (('paper', paper_jobs), ('campaign', campaign_jobs)):
            if args.only not in (None, part):
                continue
            jobs = make_jobs(args.literal)
            results = pool.map(_judge, jobs, chunksize=1)
            ok &= not any(r['problems'] for r in results)
            reconfigured = [r for r in results if r['beyond'] and r['excluded']]
            within = [r for r in results if r not in reconfigured]
            compared = sum(literal for _label, _raw, literal in jobs)
            print(f'{part}: {len(jobs)} runs with reconfiguration on ({compared} compared with '
                  f'it off); {len(within)} fault-free, within capacity or not reconfigured '
                  f'({sum(r["beyond"] for r in within)} of them beyond capacity), '
                  f'{sum(not r["problems"] for r in within)} with no joint excluded and '
                  f'{"identical records" if compared == len(jobs) else "no change"}, '
                  f'{sum(bool(r["problems"]) for r in within)} not')
            for r in within:
                if r['problems']:
                    print(f'  {r["label"]} (capacity ratio {_ratios_text(r["ratios"])}): '
                          f'{"; ".join(r["problems"])}  FAILS')
            print(f'  {len(reconfigured)} beyond capacity and reconfigured: the healthy joints\' '
                  'RMS |e| after the onset [rad], reconfiguration on vs off (on <= off)')
            for r in reconfigured:
                div = ''.join(f', diverged {flag} at {r[f"diverged_{flag}"]:.3f} s'
                              for flag in ('on', 'off') if r[f'diverged_{flag}'] is not None)
                print(f'  {r["label"]} (capacity ratio {_ratios_text(r["ratios"])}; '
                      f'{", ".join(r["excluded"])} excluded): on {_fmt(r["rms_on"])}  off '
                      f'{_fmt(r["rms_off"])}{div}  '
                      f'{"; ".join(r["problems"]) + "  FAILS" if r["problems"] else "ok"}')
    return EXIT_OK if ok else EXIT_RUN_FAILED


if __name__ == '__main__':
    try:
        sys.exit(main())
    except KeyboardInterrupt:
        sys.exit(EXIT_INTERRUPTED)
