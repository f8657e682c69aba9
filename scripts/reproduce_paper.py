#!/usr/bin/env python3
"""Reproduce every result of Le & Kang (Secs. 5 and 6) with the offline simulator.

    .venv/bin/python scripts/reproduce_paper.py [--jobs N] [--out DIR]    # under runs/
    .venv/bin/python scripts/reproduce_paper.py --docs [--jobs N]         # rewrite docs/

Runs every scenario preset of ftc_core/scenarios/ with every controller and variant it lists,
PFTC-SMC in both experiments (Remark 2), the held-apart test runs of the detection bands
(ftc_core.calibration.split: runs the calibration never saw) and the sensitivity runs (one
parameter of a preset changed at a time). Writes the figures in the style of the paper's
Figs. 2-8 and 10-15, every number and every claim with its rule, values and verdict to
reproduction.json and the claims and sensitivity tables to reproduction_tables.md, all in
DIR/figures (default runs/reproduction/figures, so that a run leaves the checkout clean).
--docs writes the figures and reproduction.json to docs/figures instead and the tables between
the markers of docs/reproduction.md. Prints a summary, the claims table and how long it took.
"""
import argparse
import json
import math
import multiprocessing
import os
import pathlib
import platform
import sys
import time

import numpy as np

from ftc_core import calibration, metrics
from ftc_core.plots import LAW_NAMES, LAW_STYLE, VARIANT_COLORS
from ftc_core.robot_model import load_robot
from ftc_core.scenario import load_scenario
from ftc_core.simulator import batch_key, simulate_many
from ftc_ros_common.exit_codes import EXIT_OK, EXIT_USAGE

SCENARIOS = ('sim1_eps_sweep', 'sim2_single_fault', 'sim3_loe_sweep', 'sim4_multiple_faults',
             'exp_single_fault', 'exp_multiple_faults')
EXPERIMENTS = ('exp_single_fault', 'exp_multiple_faults')
PLOT_DT = 0.002          # s, the plotted resolution (the runs' own dt is kept for the numbers)
SETTLE = metrics.DEFAULT_SETTLE
TRANSIENT = 1.0          # s after the onset: the onset transient; "after settle" starts there
SLIGHTLY = 1.5           # "slightly worse": an RMS ratio in (1, SLIGHTLY]
MAX_LAG = 0.2            # s, the longest lag searched for the lag-compensated estimation error
C3 = 'C3 rho2 = 0.9'
C3_OURS = 'C3 rho2 = 0.9 our limits'
ROOT = pathlib.Path(__file__).resolve().parents[1]
# Section 5 claims: the scenarios whose runs they use ("our arm" column; the rest: experiment)
CLAIM_RUNS = {'1': ('sim2_single_fault',), '2': ('sim2_single_fault', 'sim4_multiple_faults'),
              '3a': ('sim2_single_fault',), '3b': ('sim4_multiple_faults',),
              '4': ('sim3_loe_sweep',), '4b': ('sim3_loe_sweep',), '5': ('sim1_eps_sweep',),
              '6': ('sim2_single_fault',)}
BEGIN, END = '<!-- reproduce_paper:begin -->', '<!-- reproduce_paper:end -->'


# -- the runs ---------------------------------------------------------------------------------
def _resolved(name, variant=None):
    """The scenario mapping of a preset (one variant resolved, no variants left)."""
    return {k: v for k, v in load_scenario(name).resolve(variant).raw.items() if k != 'variants'}


def _changed(base, label, **changes):
    """`base` with one parameter changed (mappings merged key by key), named after it."""
    out = dict(base)
    for key, value in changes.items():
        out[key] = {**(base.get(key) or {}), **value} if isinstance(value, dict) else value
    out['description'] = f'{base["name"]} with {label} (sensitivity, scripts/reproduce_paper.py)'
    return out


def sensitivity_cases():
    """{claim: (what, [(parameter change label, scenario mapping), ...])}: one parameter of the
    paper's preset changed at a time (the presets themselves are not changed)."""
    c3, sim2, exp = (_resolved('sim3_loe_sweep', C3), _resolved('sim2_single_fault'),
                     _resolved('exp_single_fault'))
    return {
        '4': ('sim. 3 C3, AFTC-SSMC', [
            ('eps 0.01 -> 0.005', _changed(c3, 'eps 0.005', eso={'eps': 0.005})),
            ('eps 0.01 -> 0.001', _changed(c3, 'eps 0.001', eso={'eps': 0.001})),
            ('dt 0.5 ms -> 0.25 ms', _changed(c3, 'dt 0.25 ms', dt=0.00025))]),
        '6': ('sim. 2, AFTC-SSMC', [
            ('eps 0.01 -> 0.005', _changed(sim2, 'eps 0.005', eso={'eps': 0.005})),
            ('eps 0.01 -> 0.002', _changed(sim2, 'eps 0.002', eso={'eps': 0.002})),
            ('eps 0.01 -> 0.001', _changed(sim2, 'eps 0.001', eso={'eps': 0.001})),
            ('dt 0.5 ms -> 0.25 ms', _changed(sim2, 'dt 0.25 ms', dt=0.00025))]),
        '7, 8': ('exp. single, AFTC-SSMC', [
            ('v 0.05 -> 0.2', _changed(exp, 'v 0.2', eso={'v': 0.2})),
            ('v 0.05 -> 1 (no filter)', _changed(exp, 'v 1', eso={'v': 1.0})),
            ('eps 0.01 -> 0.005', _changed(exp, 'eps 0.005', eso={'eps': 0.005})),
            ('model error -> none', _changed(exp, 'no model error', model_error=None)),
            ('dt 2 ms -> 1 ms', _changed(exp, 'dt 1 ms', dt=0.001))]),
    }


def work_list():
    """Every run: (key, source, law, variant); results are keyed by (key, law, variant)."""
    work = []
    for name in SCENARIOS:
        work += [(name, name, law, variant) for law, variant in load_scenario(name).runs()]
    for name in EXPERIMENTS:   # Remark 2: PFTC-SMC in both experiments
        base = _resolved(name)
        work.append((name, {**base, 'controllers': list(base['controllers']) + ['pftc_smc']},
                     'pftc_smc', None))
        for mapping in calibration.split(name).test:
            work += [(mapping['name'], mapping, law, None) for law in mapping['controllers']]
    for claim, (_what, cases) in sensitivity_cases().items():
        work += [(f'sensitivity {claim}: {label}', mapping, 'aftc_ssmc', None)
                 for label, mapping in cases]
    return work


def _eso_figures(rec):
    """Simulation 1: peaking and convergence of the ESO (the fault is on joint 2).

    startup_peak: max |torque estimate| over t < 1 s (no fault yet: all of it is peaking) [N m];
    coupling_peak: max |phi_hat| on the unfaulted joints 1 and 3 within 1 s of the onset
    [rad/s^2]; convergence_time: first time after the onset with |error| <= 6 N m (10 % of the
    60 N m step of f_2 at 5 s) on joint 2 [s]; rms_after: RMS joint-2 error from onset + 1 s
    [N m].
    """
    err = rec.torque_estimate[:, 1] - rec.true_fault_torque[:, 1]
    t, onset = rec.t, rec.fault_onset
    window = (t >= onset) & (t < onset + 1.0)
    inside = np.flatnonzero(window & (np.abs(err) <= 6.0))
    return {'startup_peak': float(np.max(np.abs(rec.torque_estimate[t < SETTLE]))),
            'coupling_peak': float(np.max(np.abs(rec.phi_hat[window][:, [0, 2]]))),
            'convergence_time': float(t[inside[0]] - onset) if inside.size else None,
            'rms_after': float(np.sqrt(np.mean(err[t >= onset + 1.0] ** 2)))}


def _estimation(rec):
    """Claim 6's metric per faulted joint, over t >= onset + TRANSIENT (after the onset step):
    RMS and max of the error of the torque estimate [N m] and of phi_hat_filtered against
    phi = -M^-1 zeta [rad/s^2], relative to the RMS / max fault, and the error of the estimate
    shifted back by the lag (0..MAX_LAG s) that minimises its RMS (what is left without the lag)."""
    t, onset = rec.t, rec.fault_onset
    after = t >= onset + TRANSIENT
    if rec.diverged or not after.any():
        return {}
    model = load_robot()
    out = {}
    for j, name in enumerate(rec.joint_names):
        true = rec.true_fault_torque[:, j]
        if not np.any(true[after]):
            continue
        est = rec.torque_estimate[:, j]
        err = est[after] - true[after]
        idx = np.flatnonzero(after)
        lags = range(0, int(round(MAX_LAG / rec.dt)) + 1)
        lag_rms = [float(np.sqrt(np.mean((est[np.minimum(idx + k, t.size - 1)] - true[idx]) ** 2)))
                   for k in lags]
        best = int(np.argmin(lag_rms))
        rows = np.flatnonzero(after)[::max(1, int(round(PLOT_DT / rec.dt)))]
        phi_true = np.array([-np.linalg.solve(model.mass_matrix(rec.q[i]), rec.true_fault_torque[i])
                             for i in rows])[:, j]
        phi_err = rec.phi_hat_filtered[rows, j] - phi_true
        fault_rms = float(np.sqrt(np.mean(true[after] ** 2)))
        fault_max = float(np.max(np.abs(true[after])))
        out[name] = {
            'err_rms': float(np.sqrt(np.mean(err ** 2))), 'err_max': float(np.max(np.abs(err))),
            'fault_rms': fault_rms, 'fault_max': fault_max,
            'rel_rms': float(np.sqrt(np.mean(err ** 2))) / fault_rms,
            'rel_max': float(np.max(np.abs(err))) / fault_max,
            'phi_err_rms': float(np.sqrt(np.mean(phi_err ** 2))),
            'phi_err_max': float(np.max(np.abs(phi_err))),
            'phi_rms': float(np.sqrt(np.mean(phi_true ** 2))),
            'lag': best * rec.dt, 'lag_rel_rms': lag_rms[best] / fault_rms}
    return out


def _sync(rec):
    """Per joint: max |eps_i| in the onset transient [onset, onset + TRANSIENT) and max and RMS
    after it (t >= onset + TRANSIENT) [rad]; eps_i = e_i - e_(i+1) (Eq. 19)."""
    e = rec.qd - rec.q
    eps = e - np.roll(e, -1, axis=1)
    t, onset = rec.t, rec.fault_onset
    if onset is None:
        return {}
    transient, after = (t >= onset) & (t < onset + TRANSIENT), t >= onset + TRANSIENT
    if not (transient.any() and after.any()):
        return {}
    return {name: {'transient_max': float(np.max(np.abs(eps[transient, j]))),
                   'after_max': float(np.max(np.abs(eps[after, j]))),
                   'after_rms': float(np.sqrt(np.mean(eps[after, j] ** 2)))}
            for j, name in enumerate(rec.joint_names)}


def _limits_reached(rec):
    """Whether the run ever commands more than our arm's torque limits or leaves its position
    limits: if not, the same run on our arm's actuators (actuator_limits true) is identical."""
    robot = load_robot()
    with np.errstate(invalid='ignore'):
        return bool(np.any(np.abs(rec.tau_cmd) > robot.torque_limit)
                    or np.any(rec.q < robot.position_lower) or np.any(rec.q > robot.position_upper))


def summarize(job, rec):
    """What the report keeps of run `job`'s record: its numbers and its plotted curves."""
    key, _source, law, variant = job
    info = {'key': key, 'scenario': rec.scenario, 'law': law, 'variant': variant, 'dt': rec.dt,
            'steps': int(rec.t.size), 'wall_time': rec.wall_time, 'diverged': rec.diverged,
            'divergence_time': rec.divergence_time, 'divergence_reason': rec.divergence_reason,
            'saturation_count': rec.saturation_count,
            'position_limit_hit': rec.position_limit_hit, 'limits_reached': _limits_reached(rec),
            'metrics': metrics.compute(rec),
            'estimation': _estimation(rec), 'sync': _sync(rec)}
    if key == 'sim1_eps_sweep':
        info['eso'] = _eso_figures(rec)
    stride = max(1, int(round(PLOT_DT / rec.dt)))
    e = rec.qd - rec.q
    plot = None
    if key in SCENARIOS:
        plot = {'t': rec.t[::stride], 'e': e[::stride],
                'sync': (e - np.roll(e, -1, axis=1))[::stride],
                'est': rec.torque_estimate[::stride], 'true': rec.true_fault_torque[::stride]}
    return job, info, plot


def run_share(jobs):
    """One worker's share of the runs, computed together by the batched simulator (the runs
    of one sample time, duration and plant in one batch)."""
    records = simulate_many([j[1] for j in jobs], [j[2] for j in jobs], [j[3] for j in jobs])
    for rec in records:
        if isinstance(rec, Exception):
            raise rec
    return [summarize(job, rec) for job, rec in zip(jobs, records)]


def shares(work, jobs):
    """`work` split over `jobs` workers: whole batches (runs of one batch_key), the costliest
    first, each to the worker with the fewest steps so far."""
    groups = {}
    for job in work:
        sc = load_scenario(job[1]).resolve(job[3])
        groups.setdefault((batch_key(sc.raw), sc.steps), []).append(job)
    parts = [[] for _ in range(jobs)]
    load = [0] * jobs
    for (_key, steps), members in sorted(groups.items(), key=lambda g: -g[0][1] * len(g[1])):
        i = load.index(min(load))
        parts[i] += members
        load[i] += steps * len(members)
    return [p for p in parts if p]


def run_all(jobs):
    work = work_list()
    parts = shares(work, jobs)
    if len(parts) > 1:
        with multiprocessing.get_context('fork').Pool(len(parts)) as pool:
            results = [r for part in pool.map(run_share, parts, chunksize=1) for r in part]
    else:
        results = [r for part in parts for r in run_share(part)]
    done = {(key, law, variant): (info, plot) for (key, _s, law, variant), info, plot in results}
    return {(key, law, variant): done[(key, law, variant)] for key, _s, law, variant in work}


# -- figures (drawn by ftc_core.plots, shared with scripts/analyze_bag.py) ---------------------
def fig_estimation(results, name, law, variants, title, path, thresholds=None):
    from ftc_core.plots import Curve, estimation_figure
    estimates, truths, onset = [], [], None
    for i, variant in enumerate(variants):
        info, p = results[(name, law, variant)]
        onset = info['metrics']['fault_onset']
        label = f'estimate{"" if variant is None else f" ({variant})"}'
        estimates.append(Curve(p['t'], p['est'], label,
                               dict(lw=0.9, color=VARIANT_COLORS[i % 3])))
    # the true fault torque of the first variant (they differ only for Simulation 3)
    for i, variant in enumerate(variants if name == 'sim3_loe_sweep' else variants[:1]):
        _info, p = results[(name, law, variant)]
        truths.append(Curve(p['t'], p['true'],
                            'true fault torque' + ('' if variant is None else f' ({variant})'),
                            dict(lw=0.8, ls='--', color='k' if i == 0 else '0.5')))
    return estimation_figure(path, title, estimates, truths, onset, thresholds,
                             settle=SETTLE if len(variants) == 1 else 0.0)


def fig_lines(results, name, runs, key, title, path, ylabel='error [rad]'):
    """runs: list of (law, variant, label, style)."""
    from ftc_core.plots import Curve, lines_figure
    curves, onset = [], None
    for law, variant, label, style in runs:
        info, p = results[(name, law, variant)]
        onset = info['metrics']['fault_onset']
        curves.append(Curve(p['t'], p[key], label + (' (diverged)' if info['diverged'] else ''),
                            style))
    return lines_figure(path, title, curves, onset, ylabel, settle=SETTLE)


def make_figures(results, figdir):
    from ftc_core.gains import load_preset
    figdir.mkdir(parents=True, exist_ok=True)
    exp_det = load_preset('paper_experiment').detection
    thr = (exp_det.lower, exp_det.upper)
    made = {}
    sim1 = load_scenario('sim1_eps_sweep').variant_labels
    made['fig02'] = fig_estimation(results, 'sim1_eps_sweep', 'aftc_ssmc', sim1[:3],
                                   'Fig. 2 - Simulation 1: fault estimation (-M phi_hat), joint-2 '
                                   'fault (Eq. 45), AFTC-SSMC, eps = 0.1 / 0.01 / 0.001',
                                   figdir / 'fig02_sim1_eps_estimation.png')
    made['fig02b'] = fig_estimation(results, 'sim1_eps_sweep', 'aftc_ssmc', sim1[3:],
                                    'Simulation 1 with the ESO started 1 mrad off (initial '
                                    'observer error): fault estimation per eps',
                                    figdir / 'fig02b_sim1_eps_estimation_x1_off.png')
    three = [(law, None, LAW_NAMES[law], LAW_STYLE[law]) for law in LAW_NAMES]
    two = [(law, None, LAW_NAMES[law], LAW_STYLE[law]) for law in ('aftc_smc', 'aftc_ssmc')]
    made['fig03'] = fig_estimation(results, 'sim2_single_fault', 'aftc_ssmc', [None],
                                   'Fig. 3 - Simulation 2: fault estimation, single fault at '
                                   'joint 2 (Eq. 50), AFTC-SSMC', figdir / 'fig03_sim2_estimation.png')
    made['fig04'] = fig_lines(results, 'sim2_single_fault', three, 'e',
                              'Fig. 4 - Simulation 2: tracking error e = q_d - q, single fault at '
                              'joint 2', figdir / 'fig04_sim2_tracking.png')
    sim3 = [v for v in load_scenario('sim3_loe_sweep').variant_labels if v != C3_OURS]
    made['fig05'] = fig_estimation(results, 'sim3_loe_sweep', 'aftc_ssmc', sim3,
                                   'Fig. 5 - Simulation 3: estimated fault, rho_2 = 0.1 / 0.5 / 0.9 '
                                   '(Eq. 51), AFTC-SSMC', figdir / 'fig05_sim3_estimation.png')
    made['fig06'] = fig_lines(results, 'sim3_loe_sweep',
                              [('aftc_ssmc', v, v, dict(color=VARIANT_COLORS[i], lw=1.0))
                               for i, v in enumerate(sim3)], 'e',
                              'Fig. 6 - Simulation 3: tracking error, AFTC-SSMC, rho_2 = 0.1 / 0.5 '
                              '/ 0.9', figdir / 'fig06_sim3_tracking.png')
    made['fig06b'] = fig_lines(results, 'sim3_loe_sweep',
                               [(law, C3, LAW_NAMES[law], LAW_STYLE[law]) for law in LAW_NAMES],
                               'e', 'Simulation 3, case C3 (rho_2 = 0.9), ideal actuators: '
                               'tracking error of the three laws (Remark 1)',
                               figdir / 'fig06b_sim3_c3_all_laws.png')
    made['fig06c'] = fig_lines(results, 'sim3_loe_sweep',
                               [(law, C3_OURS, LAW_NAMES[law], LAW_STYLE[law])
                                for law in LAW_NAMES],
                               'e', 'Ours: case C3 on our arm\'s actuators (torque limits, end '
                               'stops): tracking error of the three laws',
                               figdir / 'fig06c_sim3_c3_our_limits.png')
    made['fig07'] = fig_estimation(results, 'sim4_multiple_faults', 'aftc_ssmc', [None],
                                   'Fig. 7 - Simulation 4: fault estimation, multiple faults '
                                   '(Eq. 52), AFTC-SSMC', figdir / 'fig07_sim4_estimation.png')
    made['fig08'] = fig_lines(results, 'sim4_multiple_faults', three, 'e',
                              'Fig. 8 - Simulation 4: tracking error, multiple faults',
                              figdir / 'fig08_sim4_tracking.png')
    for case, fig_est, fig_e, fig_s, eq in (('exp_single_fault', 10, 11, 12, 55),
                                            ('exp_multiple_faults', 13, 14, 15, 56)):
        what = 'single fault at joint 2' if case == 'exp_single_fault' else 'multiple faults'
        made[f'fig{fig_est}'] = fig_estimation(
            results, case, 'aftc_ssmc', [None],
            f'Fig. {fig_est} - Experiment model: fault estimation with thresholds, {what} '
            f'(Eq. {eq}), AFTC-SSMC', figdir / f'fig{fig_est}_{case}_estimation.png', thr)
        made[f'fig{fig_e}'] = fig_lines(results, case, two, 'e',
                                        f'Fig. {fig_e} - Experiment model: tracking error, {what}',
                                        figdir / f'fig{fig_e}_{case}_tracking.png')
        made[f'fig{fig_s}'] = fig_lines(results, case, two, 'sync',
                                        f'Fig. {fig_s} - Experiment model: synchronisation error '
                                        f'eps_i = e_i - e_(i+1), {what}',
                                        figdir / f'fig{fig_s}_{case}_sync.png',
                                        ylabel='sync. error [rad]')
    return {k: str(pathlib.Path(v).name) for k, v in made.items()}


# -- claims -----------------------------------------------------------------------------------
def fmt(x):
    return '-' if x is None else 'inf' if x == math.inf else f'{x:.2g}'


def _verdict(full, part):
    return 'reproduced' if full else 'partly' if part else 'not reproduced'


class Claims:
    """The claims table: per claim the paper's statement, our number in the paper's setting, our
    number on our arm where it differs, the rule, the values it uses and the verdict."""

    def __init__(self, results):
        self.r = results
        self.rows = []

    def info(self, key, law, variant=None):
        return self.r[(key, law, variant)][0]

    def m(self, key, law, joint, field, variant=None):
        return self.info(key, law, variant)['metrics']['joints'][f'joint_{joint}'][field]

    def add(self, cid, claim, paper, ours, rule, verdict, values, ours_arm=None):
        if ours_arm is None:
            ours_arm = self.arm(cid)
        self.rows.append({'id': cid, 'claim': claim, 'paper': paper, 'ours': ours,
                          'ours_our_arm': ours_arm, 'rule': rule, 'verdict': verdict,
                          'values': values})

    def arm(self, cid):
        """'Our arm' for a claim judged on Section 5 runs with ideal actuators: the same numbers
        if none of its scenarios' runs reaches a torque or position limit of our arm."""
        keys = CLAIM_RUNS.get(cid)
        if keys is None:
            return '- (the experiment model is our arm)'
        reached = sorted({f'{k} {law}' + (f' ({v})' if v else '')
                          for (k, law, v), (i, _p) in self.r.items()
                          if k in keys and v not in (C3, C3_OURS) and i['limits_reached']})
        return ('same: no run reaches a torque or position limit' if not reached else
                'not run: our arm\'s limits would act in ' + ', '.join(reached))

    def c3(self, law, variant):
        """(diverged, max |e| after onset over the joints, text) of case C3."""
        info = self.info('sim3_loe_sweep', law, variant)
        if info['diverged']:
            return True, math.inf, (f'{LAW_NAMES[law]} diverged at '
                                    f'{info["divergence_time"]:.2f} s')
        top = max(self.m('sim3_loe_sweep', law, j, 'e_max_after', variant) for j in (1, 2, 3))
        return False, top, f'{LAW_NAMES[law]} max |e| {fmt(top)} rad'


def build_claims(results):
    c = Claims(results)
    m = c.m
    joints = (1, 2, 3)

    # 1. PFTC-SMC loses performance after the fault (sim. 2)
    after = {law: max(m('sim2_single_fault', law, j, 'e_rms_after') for j in joints)
             for law in LAW_NAMES}
    before = max(m('sim2_single_fault', 'pftc_smc', j, 'e_rms_before') for j in joints)
    ok = after['pftc_smc'] > 3 * max(after['aftc_smc'], after['aftc_ssmc']) and \
        after['pftc_smc'] > 10 * before
    c.add('1', 'PFTC-SMC cannot guarantee the performance after the fault (sim. 2)',
          'Sec. 5.2, Fig. 4',
          f'largest RMS e over the joints: PFTC-SMC {fmt(before)} rad before, '
          f'{fmt(after["pftc_smc"])} after (AFTC-SMC {fmt(after["aftc_smc"])}, AFTC-SSMC {fmt(after["aftc_ssmc"])})',
          'reproduced if PFTC-SMC after > 3x both AFTCs and > 10x its own before (largest RMS '
          'over the joints)', _verdict(ok, False),
          {'rms_after': after, 'pftc_rms_before': before})

    # 2. AFTC errors of order 1e-3 rad (sims 2, 4)
    vals = {f'{sc} {law} joint_{j}': m(sc, law, j, 'e_max_after')
            for sc in ('sim2_single_fault', 'sim4_multiple_faults')
            for law in ('aftc_smc', 'aftc_ssmc') for j in joints}
    top = max(vals.values())
    c.add('2', 'AFTC-SMC and AFTC-SSMC errors of the order of 1e-3 rad (sims. 2, 4)',
          'Sec. 5.2: "all on the order of 1e-3"',
          f'largest max |e| after onset, both AFTCs, every joint, sims. 2 and 4: {fmt(top)} rad',
          'reproduced if in [3e-4, 5e-3] rad; partly up to 1e-2', _verdict(
              3e-4 <= top <= 5e-3, top <= 1e-2), {'e_max_after': vals})

    # 3. AFTC-SSMC more accurate than AFTC-SMC after the fault, every joint
    for cid, sc, faulted, where, paper in (
            ('3a', 'sim2_single_fault', (2,), 'sim. 2', 'Sec. 5.2, Fig. 4'),
            ('3b', 'sim4_multiple_faults', (1, 2, 3), 'sim. 4, multiple faults',
             'Sec. 5.4, Fig. 8: "smaller position-tracking errors"'),
            ('3c', 'exp_single_fault', (2,), 'exp. single', 'Sec. 6.3.1, Fig. 11b'),
            ('3d', 'exp_multiple_faults', (1, 2, 3), 'exp. multiple', 'Sec. 6.3.2, Fig. 14')):
        per = {}
        for j in joints:
            ra, rs = (m(sc, law, j, 'e_rms_after') for law in ('aftc_smc', 'aftc_ssmc'))
            ma, ms = (m(sc, law, j, 'e_max_after') for law in ('aftc_smc', 'aftc_ssmc'))
            per[f'joint_{j}'] = {'rms_ratio': rs / ra, 'max_ratio': ms / ma,
                                 'better': rs < ra and ms < ma}
        all_better = all(v['better'] for v in per.values())
        faulted_better = all(per[f'joint_{j}']['better'] for j in faulted)
        c.add(cid, f'AFTC-SSMC more accurate than AFTC-SMC after the fault ({where})', paper,
              'SSMC / SMC after onset, RMS and max: ' + '; '.join(
                  f'j{j} {v["rms_ratio"]:.2f} / {v["max_ratio"]:.2f}'
                  for j, v in zip(joints, per.values())),
              'reproduced if RMS and max smaller on every joint; partly if on every faulted '
              f'joint ({", ".join(map(str, faulted))}) only', _verdict(all_better, faulted_better),
              {'joints': per, 'faulted': list(faulted)})

    # 4. errors below 1e-3 rad with rho_2 = 0.9 (sim. 3, C3), AFTC-SSMC
    _d, top, text = c.c3('aftc_ssmc', C3)
    _d, top_arm, text_arm = c.c3('aftc_ssmc', C3_OURS)
    c.add('4', 'AFTC-SSMC errors below 1e-3 rad with rho_2 = 0.9 (sim. 3, C3)',
          'Sec. 5.3, Fig. 6', text + ' (largest over the joints)',
          'reproduced if < 1e-3 rad, partly if < 3e-3 rad', _verdict(top < 1e-3, top < 3e-3),
          {'e_max_after': top, 'our_arm_e_max_after': top_arm},
          text_arm + f'; saturated periods on joint 2: '
          f'{c.info("sim3_loe_sweep", "aftc_ssmc", C3_OURS)["saturation_count"][1]}')

    # 4b. Remark 1: PFTC-SMC and AFTC-SMC lose C3, AFTC-SSMC keeps it stable
    def remark1(variant):
        runs = {law: c.c3(law, variant) for law in LAW_NAMES}
        lost = sum(runs[law][0] for law in ('pftc_smc', 'aftc_smc'))
        kept = not runs['aftc_ssmc'][0]
        ratio = {law: runs[law][1] / runs['aftc_ssmc'][1] for law in ('pftc_smc', 'aftc_smc')}
        return runs, lost, kept, ratio
    runs, lost, kept, ratio = remark1(C3)
    runs_arm, lost_arm, kept_arm, _ = remark1(C3_OURS)
    c.add('4b', 'PFTC-SMC and AFTC-SMC cannot keep case C3 stable, AFTC-SSMC can',
          'Remark 1', '; '.join(v[2] for v in runs.values()) + ' (PFTC-SMC / AFTC-SMC: '
          + ' / '.join(f'{x:.2g}x' for x in ratio.values()) + ' the AFTC-SSMC error)',
          'unstable = diverged (|e| > 1 rad); reproduced if PFTC-SMC and AFTC-SMC diverge and '
          'AFTC-SSMC does not, partly if one of them does', _verdict(lost == 2 and kept,
                                                                    lost == 1 and kept),
          {'diverged': {law: v[0] for law, v in runs.items()},
           'e_max_after': {law: v[1] for law, v in runs.items()},
           'our_arm_diverged': {law: v[0] for law, v in runs_arm.items()}},
          '; '.join(v[2] for v in runs_arm.values()) + ': '
          + _verdict(lost_arm == 2 and kept_arm, lost_arm == 1 and kept_arm))

    # 5. eps trade-off (sim. 1): convergence from the true start, peaking from the offset start
    labels = load_scenario('sim1_eps_sweep').variant_labels
    eso = {v: c.info('sim1_eps_sweep', 'aftc_ssmc', v)['eso'] for v in labels}
    conv = [math.inf if eso[v]['convergence_time'] is None else eso[v]['convergence_time']
            for v in labels[:3]]
    peak_true = [eso[v]['startup_peak'] for v in labels[:3]]
    peak_off = [eso[v]['startup_peak'] for v in labels[3:]]
    faster = conv[0] > conv[1] > conv[2]
    rising = peak_off[2] > peak_off[1] > peak_off[0]
    large = peak_off[2] > 6.0
    c.add('5', 'Smaller eps: faster convergence but higher peaking (sim. 1)', 'Sec. 5.1, Fig. 2b',
          'eps 0.1 / 0.01 / 0.001: time to 10 % error after the onset ' +
          ' / '.join(f'{x:.3g}' for x in conv) + ' s; start-up peak of the estimate with the ESO '
          'at the true state ' + ' / '.join(fmt(x) for x in peak_true) + ' N m, with the ESO '
          'started 1 mrad off ' + ' / '.join(fmt(x) for x in peak_off) + ' N m',
          'reproduced if the convergence is faster and the peak (ESO started 1 mrad off) higher '
          'with every smaller eps and the largest peak > 6 N m (10 % of the fault step); partly '
          'if the convergence only', _verdict(faster and rising and large, faster),
          {'convergence_time': conv, 'startup_peak_true_start': peak_true,
           'startup_peak_x1_off': peak_off})

    # 6. estimation error about 1/100 of the fault (sim. 2, joint 2)
    est = c.info('sim2_single_fault', 'aftc_ssmc')['estimation']['joint_2']
    sweep = {label: c.info(f'sensitivity 6: {label}', 'aftc_ssmc')['estimation']['joint_2']
             for label, _ in sensitivity_cases()['6'][1]}
    c.add('6', 'Estimation error about 1/100 of the fault (sim. 2, joint 2)', 'Sec. 5.2, Fig. 3',
          f'over t >= onset + {TRANSIENT:g} s: error RMS {fmt(est["err_rms"])} N m / max '
          f'{fmt(est["err_max"])} N m against fault RMS {fmt(est["fault_rms"])} / max '
          f'{fmt(est["fault_max"])} N m: RMS ratio {est["rel_rms"]:.3f}, max ratio '
          f'{est["rel_max"]:.3f}; in phi: RMS {fmt(est["phi_err_rms"])} / max '
          f'{fmt(est["phi_err_max"])} rad/s^2 (phi RMS {fmt(est["phi_rms"])}); shifted back by '
          f'the best lag {1000 * est["lag"]:.1f} ms: RMS ratio {est["lag_rel_rms"]:.4f}; eps sweep '
          'RMS ratio: ' + ', '.join(f'{k.split("-> ")[-1]}: {v["rel_rms"]:.3f}'
                                    for k, v in sweep.items() if k.startswith('eps')),
          f'metric: RMS error / RMS fault torque over t >= onset + {TRANSIENT:g} s; reproduced '
          'if <= 0.02, partly if <= 0.05', _verdict(est['rel_rms'] <= 0.02,
                                                   est['rel_rms'] <= 0.05),
          {'estimation': est, 'eps_sweep': sweep})

    # 7. experiment: joint-2 error about 0.005 rad after the fault, AFTC-SSMC
    e2 = m('exp_single_fault', 'aftc_ssmc', 2, 'e_max_after')
    r2 = m('exp_single_fault', 'aftc_ssmc', 2, 'e_rms_after')
    c.add('7', 'Joint-2 error about 0.005 rad after the fault, AFTC-SSMC (exp. single)',
          'Sec. 6.3.1, Fig. 11b', f'max |e_2| after onset {fmt(e2)} rad (RMS {fmt(r2)})',
          'reproduced if max within +-50 % of 0.005 rad, partly up to 0.01',
          _verdict(0.0025 <= e2 <= 0.0075, e2 <= 0.01), {'e_max_after': e2, 'e_rms_after': r2})

    # 8. synchronisation errors below ~0.0025 rad (exp. single, AFTC-SSMC)
    sy = c.info('exp_single_fault', 'aftc_ssmc')['sync']
    trans = max(v['transient_max'] for v in sy.values())
    after_max = max(v['after_max'] for v in sy.values())
    after_rms = max(v['after_rms'] for v in sy.values())
    c.add('8', 'Synchronisation errors below ~0.0025 rad (exp. single, AFTC-SSMC)',
          'Sec. 6.3.1, Fig. 12', f'largest over the joints: max |eps| in the onset transient '
          f'(first {TRANSIENT:g} s) {fmt(trans)} rad; after it max {fmt(after_max)}, RMS '
          f'{fmt(after_rms)} rad',
          'reproduced if max |eps| <= 0.0025 rad over the whole time after the onset; partly if '
          'only after the onset transient', _verdict(max(trans, after_max) <= 0.0025,
                                                     after_max <= 0.0025),
          {'sync': sy})

    # 9. joints 1 and 3 slightly worse with AFTC-SSMC after the fault (exp. single)
    ratio = {f'joint_{j}': m('exp_single_fault', 'aftc_ssmc', j, 'e_rms_after')
             / m('exp_single_fault', 'aftc_smc', j, 'e_rms_after') for j in (1, 3)}
    slightly = all(1.0 < x <= SLIGHTLY for x in ratio.values())
    c.add('9', 'Joints 1 and 3 slightly worse with AFTC-SSMC than AFTC-SMC after the fault '
          '(exp. single)', 'Sec. 6.3.1, Fig. 11a,c',
          f'RMS e SSMC / SMC after onset: joint 1 {ratio["joint_1"]:.2f}x, joint 3 '
          f'{ratio["joint_3"]:.2f}x',
          f'"slightly worse" = RMS ratio in (1, {SLIGHTLY:g}]; reproduced if on both joints, '
          'partly if worse (ratio > 1) on both but more than slightly',
          _verdict(slightly, all(x > 1.0 for x in ratio.values())), {'rms_ratio': ratio})

    # 10. detection: inside the bands before the fault, outside after, on unseen runs
    for cid, sc, faulted in (('10a', 'exp_single_fault', ('joint_2',)),
                             ('10b', 'exp_multiple_faults', ('joint_1', 'joint_2', 'joint_3'))):
        d = detection_summary(results, sc, faulted)
        ok = d['false_alarm_runs'] == 0 and all(v['missed'] == 0 for v in d['delays'].values())
        c.add(cid, f'Estimate inside the thresholds before the fault, outside after ({sc})',
              'Sec. 6.3, Figs. 10, 13',
              f'{d["runs"]} runs the calibration never saw ({sc} and {d["test_runs"]} '
              f'held-apart model errors, AFTC-SMC and AFTC-SSMC): false alarms in '
              f'{d["false_alarm_runs"]}; detection delay ' + '; '.join(
                  f'{n}: ' + (f'{fmt(v["min"])}-{fmt(v["max"])} s (median {fmt(v["median"])})'
                              if v['min'] is not None else 'never') +
                  (f', missed in {v["missed"]}' if v['missed'] else '')
                  for n, v in d['delays'].items()),
              'reproduced if no false alarm in any run and every faulted joint detected in every '
              'run; partly if no false alarm', _verdict(ok, d['false_alarm_runs'] == 0), d)

    # 11. Remark 2: PFTC-SMC fails in the experiment
    texts, failed = [], {}
    for sc in EXPERIMENTS:
        info = c.info(sc, 'pftc_smc')
        p = max(m(sc, 'pftc_smc', j, 'e_max_after') or math.inf for j in joints)
        a = max(m(sc, 'aftc_smc', j, 'e_max_after') for j in joints)
        failed[sc] = bool(info['diverged'] or p > 5 * a)
        texts.append(f'{sc}: ' + (f'diverged at {info["divergence_time"]:.2f} s'
                                  if info['diverged'] else f'max |e| {fmt(p)} rad '
                                  f'(AFTC-SMC {fmt(a)})'))
    c.add('11', 'PFTC-SMC failed with multiple faults in the experiment', 'Remark 2',
          '; '.join(texts), 'failed = diverged or max |e| after onset > 5x AFTC-SMC\'s; '
          'reproduced if it fails with multiple faults', _verdict(
              failed['exp_multiple_faults'], False), {'failed': failed})
    return c.rows


def detection_summary(results, sc, faulted):
    """False alarms and detection delays over the judged scenario and its held-apart test runs
    (ftc_core.calibration.split: none of them was used to calibrate the bands)."""
    keys = [sc] + [mp['name'] for mp in calibration.split(sc).test]
    runs = [results[(k, law, None)][0] for k in keys for law in ('aftc_smc', 'aftc_ssmc')]
    delays = {n: [] for n in faulted}
    false_runs = 0
    for info in runs:
        joints = info['metrics']['joints']
        false_runs += any(v['false_alarm'] for v in joints.values())
        for n in faulted:
            delays[n].append(joints[n]['detection_delay'])
    out = {}
    for n, ds in delays.items():
        hit = [d for d in ds if d is not None]
        out[n] = {'min': min(hit) if hit else None,
                  'median': float(np.median(hit)) if hit else None,
                  'max': max(hit) if hit else None, 'missed': len(ds) - len(hit)}
    return {'runs': len(runs), 'test_runs': len(keys) - 1, 'false_alarm_runs': false_runs,
            'delays': out}


def sensitivity(results):
    """Rows of the sensitivity table: claim, quantity, goal, the preset's value, and per single
    parameter change the value and whether it meets the goal."""
    def exp_values(info):
        j = info['metrics']['joints']
        return (j['joint_2']['e_max_after'], max(v['after_max'] for v in info['sync'].values()),
                max(max(v['transient_max'], v['after_max']) for v in info['sync'].values()))

    def c3(info):
        if info['diverged']:
            return math.inf
        return max(v['e_max_after'] for v in info['metrics']['joints'].values())

    cases = sensitivity_cases()
    rows = []
    base_c3 = c3(results[('sim3_loe_sweep', 'aftc_ssmc', C3)][0])
    rows.append({'claim': '4', 'quantity': 'max |e| after onset, every joint [rad]',
                 'goal': '< 1e-3', 'preset': base_c3, 'changes': [
                     (label, c3(results[(f'sensitivity 4: {label}', 'aftc_ssmc', None)][0]))
                     for label, _ in cases['4'][1]], 'meets': lambda x: x < 1e-3})
    base6 = results[('sim2_single_fault', 'aftc_ssmc', None)][0]['estimation']['joint_2']['rel_rms']
    rows.append({'claim': '6', 'quantity': 'RMS estimation error / RMS fault, joint 2 [-]',
                 'goal': '<= 0.01', 'preset': base6, 'changes': [
                     (label, results[(f'sensitivity 6: {label}', 'aftc_ssmc', None)][0]
                      ['estimation']['joint_2']['rel_rms']) for label, _ in cases['6'][1]],
                 'meets': lambda x: x <= 0.01})
    base_exp = exp_values(results[('exp_single_fault', 'aftc_ssmc', None)][0])
    changed = [(label, exp_values(results[(f'sensitivity 7, 8: {label}', 'aftc_ssmc', None)][0]))
               for label, _ in cases['7, 8'][1]]
    rows.append({'claim': '7', 'quantity': 'max |e_2| after onset [rad]', 'goal': '0.005 +- 50 %',
                 'preset': base_exp[0], 'changes': [(lb, v[0]) for lb, v in changed],
                 'meets': lambda x: 0.0025 <= x <= 0.0075})
    rows.append({'claim': '8', 'quantity': 'max |eps| after the onset transient [rad]',
                 'goal': '<= 0.0025', 'preset': base_exp[1],
                 'changes': [(lb, v[1]) for lb, v in changed], 'meets': lambda x: x <= 0.0025})
    rows.append({'claim': '8', 'quantity': 'max |eps| after onset, transient included [rad]',
                 'goal': '<= 0.0025', 'preset': base_exp[2],
                 'changes': [(lb, v[2]) for lb, v in changed], 'meets': lambda x: x <= 0.0025})
    for row in rows:
        meets = row.pop('meets')
        row['preset_meets'] = meets(row['preset'])
        row['changes'] = [{'change': lb, 'value': v, 'meets': meets(v)} for lb, v in row['changes']]
    return rows


# -- output -----------------------------------------------------------------------------------
def _cell(text):
    return str(text).replace('|', '\\|')


def tables_markdown(claims, sens, calibrated):
    """The claims table with its rules, and the sensitivity table, as markdown."""
    lines = ['### Claims', '',
             f'Windows: "after onset" is t >= the onset (metrics.py, after the {SETTLE:g} s '
             f'settle); the "onset transient" is its first {TRANSIENT:g} s and "after settle" what '
             f'follows. Accuracy claims are judged on every joint. "Paper\'s setting": Section 5 '
             'with ideal actuators and sensing and the exact model, Section 6 with the experiment '
             'model (docs/reproduction.md, Settings). "Our arm": the same run with our arm\'s '
             'torque limits and end stops where that changes the number. Every value the rule '
             'uses is under `claims[i].values` in `reproduction.json`.', '',
             '| # | claim (paper) | ours, paper\'s setting | ours, our arm | rule | verdict |',
             '|---|---|---|---|---|---|']
    for row in claims:
        lines.append(f'| {row["id"]} | {_cell(row["claim"])} ({_cell(row["paper"])}) | '
                     f'{_cell(row["ours"])} | {_cell(row["ours_our_arm"])} | '
                     f'{_cell(row["rule"])} | **{row["verdict"]}** |')
    lines += ['', '### Sensitivity', '',
              'One parameter of the paper\'s preset changed at a time (the presets are unchanged); '
              '"yes" where the change meets the claim\'s goal.', '',
              '| claim | quantity | goal | preset | change: value (meets goal) |',
              '|---|---|---|---|---|']
    for row in sens:
        changes = '; '.join(f'{c["change"]}: {fmt(c["value"])}{" (yes)" if c["meets"] else ""}'
                            for c in row['changes'])
        lines.append(f'| {row["claim"]} | {_cell(row["quantity"])} | {row["goal"]} | '
                     f'{fmt(row["preset"])}{" (yes)" if row["preset_meets"] else ""} | '
                     f'{_cell(changes)} |')
    lines += ['', f'Detection bands used (presets/gains.yaml): {calibrated}.']
    return '\n'.join(lines) + '\n'


def summary_table(results):
    lines = [f'{"run":40s} {"variant":26s} {"law":10s} {"x RT":>6s} '
             f'{"max|e| before":>22s} {"max|e| after":>22s}  status']
    for (key, law, variant), (info, _) in results.items():
        j = info['metrics']['joints']
        col = lambda k: '/'.join('-' if j[n][k] is None else f'{j[n][k]:.1e}' for n in j)  # noqa
        rt = info['steps'] * info['dt'] / info['wall_time']
        status = f'DIVERGED at {info["divergence_time"]:.2f} s' if info['diverged'] else 'ok'
        lines.append(f'{key[:40]:40s} {str(variant or "-"):26s} {law:10s} {rt:6.1f} '
                     f'{col("e_max_before"):>22s} {col("e_max_after"):>22s}  {status}')
    return '\n'.join(lines)


def replace_section(path, text):
    """Replace the text between BEGIN and END in `path` (a docs page)."""
    old = path.read_text()
    if BEGIN not in old or END not in old:
        raise ValueError(f'{path} has no {BEGIN} ... {END} section to replace')
    head, rest = old.split(BEGIN, 1)
    path.write_text(head + BEGIN + '\n\n' + text + '\n' + END + rest.split(END, 1)[1])


def default_out(docs):
    """The output directory: docs/ (the tracked files) with --docs, else runs/reproduction."""
    return ROOT / 'docs' if docs else ROOT / 'runs' / 'reproduction'


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--jobs', type=int, default=1, help='worker processes (default 1)')
    parser.add_argument('--out', default=None,
                        help='output directory (default runs/reproduction); figures and numbers '
                             'go to OUT/figures')
    parser.add_argument('--docs', action='store_true',
                        help='write docs/figures and the tables of docs/reproduction.md (the '
                             'tracked files) instead')
    args = parser.parse_args(argv)
    if args.docs and args.out is not None:
        print('reproduce_paper: --docs and --out exclude each other', file=sys.stderr)
        return EXIT_USAGE
    if args.jobs < 1:
        print(f'reproduce_paper: --jobs must be >= 1, got {args.jobs}', file=sys.stderr)
        return EXIT_USAGE
    out = pathlib.Path(args.out) if args.out else default_out(args.docs)
    start = time.perf_counter()
    results = run_all(args.jobs)
    sim_time = time.perf_counter() - start
    figdir = out / 'figures'
    made = make_figures(results, figdir)
    claims = build_claims(results)
    sens = sensitivity(results)
    from ftc_core.gains import load_preset
    bands = {p: load_preset(p).detection.upper for p in ('paper_simulation', 'paper_experiment')}
    calibrated = ', '.join(f'{p} +-' + ' / '.join(f'{b:g}' for b in v) + ' N m'
                           for p, v in bands.items())
    tables = tables_markdown(claims, sens, calibrated)
    total = time.perf_counter() - start
    data = {'machine': f'{platform.processor() or platform.machine()}, {os.cpu_count()} cores, '
                       f'Python {platform.python_version()}',
            'jobs': args.jobs, 'simulation_wall_time': sim_time, 'total_wall_time': total,
            'windows': {'settle': SETTLE, 'transient': TRANSIENT, 'slightly': SLIGHTLY},
            'detection_bands': bands, 'figures': made,
            'runs': [info for info, _ in results.values()],
            'claims': claims, 'sensitivity': sens}
    (figdir / 'reproduction.json').write_text(json.dumps(data, indent=1, default=float))
    if args.docs:
        replace_section(ROOT / 'docs' / 'reproduction.md', tables)
    else:
        (figdir / 'reproduction_tables.md').write_text(tables)
    print(summary_table(results))
    print()
    width = max(len(r['claim']) for r in claims)
    for row in claims:
        print(f'{row["id"]:4s} {row["claim"]:{width}s}  {row["verdict"]:15s}  {row["ours"]}')
    print(f'\n{len(results)} runs, figures and numbers in {figdir}'
          + (', tables in docs/reproduction.md' if args.docs else '')
          + f'; simulation {sim_time:.1f} s, total {total:.1f} s of wall time (jobs = {args.jobs})')
    return EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
