#!/usr/bin/env python3
"""Reproduce every result of Le & Kang (Secs. 5 and 6) with the offline simulator.

    .venv/bin/python scripts/reproduce_paper.py [--jobs N] [--out docs]

Runs every scenario preset of ftc_core/scenarios/ with every controller and variant it lists,
writes the figures docs/figures/*.png in the style of the paper's Figs. 2-8 and 10-15, the
numbers docs/figures/reproduction.json, and prints a summary table with the paper's claims
beside ours and how long it took. docs/reproduction.md quotes these numbers.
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

from ftc_core import metrics
from ftc_core.plots import LAW_NAMES, LAW_STYLE, VARIANT_COLORS
from ftc_core.scenario import load_scenario
from ftc_core.simulator import simulate

SCENARIOS = ('sim1_eps_sweep', 'sim2_single_fault', 'sim3_loe_sweep', 'sim4_multiple_faults',
             'exp_single_fault', 'exp_multiple_faults')
PLOT_DT = 0.002          # s, the plotted resolution (the runs' own dt is kept for the numbers)
SETTLE = metrics.DEFAULT_SETTLE
ROOT = pathlib.Path(__file__).resolve().parents[1]


# -- running ----------------------------------------------------------------------------------
def _eso_figures(rec):
    """Simulation 1: peaking and convergence of the ESO (the fault is on joint 2).

    startup_peak: max |torque estimate| over t < 1 s (no fault yet: all of it is peaking);
    coupling_peak: max |phi_hat| on the unfaulted joints 1 and 3 within 1 s of the onset
    [rad/s^2] (the joint-2 fault seen through M^-1 before the estimate settles);
    overshoot: max (|estimate| - |true fault torque|) on joint 2 within 1 s of the onset [N m];
    convergence_time: first time after the onset with |error| <= 6 N m (10 % of the 60 N m step
    of f_2 at 5 s) on joint 2 [s]; rms_after: RMS joint-2 error from onset + 1 s [N m].
    """
    err = rec.torque_estimate[:, 1] - rec.true_fault_torque[:, 1]
    t, onset = rec.t, rec.fault_onset
    window = (t >= onset) & (t < onset + 1.0)
    inside = np.flatnonzero(window & (np.abs(err) <= 6.0))
    return {'startup_peak': float(np.max(np.abs(rec.torque_estimate[t < SETTLE]))),
            'coupling_peak': float(np.max(np.abs(rec.phi_hat[window][:, [0, 2]]))),
            'overshoot': float(np.max(np.abs(rec.torque_estimate[window, 1])
                                      - np.abs(rec.true_fault_torque[window, 1]))),
            'convergence_time': float(t[inside[0]] - onset) if inside.size else None,
            'rms_after': float(np.sqrt(np.mean(err[t >= onset + 1.0] ** 2)))}


def run_one(job):
    name, law, variant = job
    sc = load_scenario(name)
    rec = simulate(sc, law, variant)
    m = metrics.compute(rec)
    info = {'scenario': name, 'law': law, 'variant': variant, 'dt': rec.dt,
            'steps': int(rec.t.size), 'wall_time': rec.wall_time, 'diverged': rec.diverged,
            'divergence_time': rec.divergence_time, 'divergence_reason': rec.divergence_reason,
            'saturation_count': rec.saturation_count, 'metrics': m}
    if name == 'sim1_eps_sweep':
        info['eso'] = _eso_figures(rec)
    stride = max(1, int(round(PLOT_DT / rec.dt)))
    e = rec.qd - rec.q
    plot = {'t': rec.t[::stride], 'e': e[::stride], 'sync': (e - np.roll(e, -1, axis=1))[::stride],
            'est': rec.torque_estimate[::stride], 'true': rec.true_fault_torque[::stride]}
    return job, info, plot


def run_all(jobs):
    work = []
    for name in SCENARIOS:
        sc = load_scenario(name)
        work += [(name, law, variant) for law, variant in sc.runs()]
    if jobs > 1:
        with multiprocessing.get_context('fork').Pool(jobs) as pool:
            results = pool.map(run_one, work, chunksize=1)
    else:
        results = [run_one(job) for job in work]
    return {job: (info, plot) for job, info, plot in results}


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
    made['fig02'] = fig_estimation(results, 'sim1_eps_sweep', 'aftc_ssmc', sim1,
                                   'Fig. 2 - Simulation 1: fault estimation (-M phi_hat), joint-2 '
                                   'fault (Eq. 45), AFTC-SSMC, eps = 0.1 / 0.01 / 0.001',
                                   figdir / 'fig02_sim1_eps_estimation.png')
    three = [(law, None, LAW_NAMES[law], LAW_STYLE[law]) for law in LAW_NAMES]
    two = [(law, None, LAW_NAMES[law], LAW_STYLE[law]) for law in ('aftc_smc', 'aftc_ssmc')]
    made['fig03'] = fig_estimation(results, 'sim2_single_fault', 'aftc_ssmc', [None],
                                   'Fig. 3 - Simulation 2: fault estimation, single fault at '
                                   'joint 2 (Eq. 50), AFTC-SSMC', figdir / 'fig03_sim2_estimation.png')
    made['fig04'] = fig_lines(results, 'sim2_single_fault', three, 'e',
                              'Fig. 4 - Simulation 2: tracking error e = q_d - q, single fault at '
                              'joint 2', figdir / 'fig04_sim2_tracking.png')
    sim3 = load_scenario('sim3_loe_sweep').variant_labels
    made['fig05'] = fig_estimation(results, 'sim3_loe_sweep', 'aftc_ssmc', sim3,
                                   'Fig. 5 - Simulation 3: estimated fault, rho_2 = 0.1 / 0.5 / 0.9 '
                                   '(Eq. 51), AFTC-SSMC', figdir / 'fig05_sim3_estimation.png')
    made['fig06'] = fig_lines(results, 'sim3_loe_sweep',
                              [('aftc_ssmc', v, v, dict(color=VARIANT_COLORS[i], lw=1.0))
                               for i, v in enumerate(sim3)], 'e',
                              'Fig. 6 - Simulation 3: tracking error, AFTC-SSMC, rho_2 = 0.1 / 0.5 '
                              '/ 0.9', figdir / 'fig06_sim3_tracking.png')
    made['fig06b'] = fig_lines(results, 'sim3_loe_sweep',
                               [(law, sim3[-1], LAW_NAMES[law], LAW_STYLE[law]) for law in LAW_NAMES],
                               'e', 'Simulation 3, case C3 (rho_2 = 0.9): tracking error of the '
                               'three laws (Remark 1)', figdir / 'fig06b_sim3_c3_all_laws.png')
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
    return made


# -- claims -----------------------------------------------------------------------------------
def _j(results, name, law, variant=None):
    return results[(name, law, variant)][0]['metrics']['joints']


def _get(results, name, law, joint, key, variant=None):
    return _j(results, name, law, variant)[f'joint_{joint}'][key]


def claims(results):
    """(claim, paper, ours, verdict, note) rows; the verdict rules are written next to each."""
    rows = []
    g = lambda *a, **k: _get(results, *a, **k)  # noqa: E731
    fmt = lambda x: '-' if x is None else f'{x:.2g}'  # noqa: E731

    # 1. PFTC-SMC loses performance after the fault (Sec. 5.2, Fig. 4)
    p, a, s = (g('sim2_single_fault', law, 2, 'e_rms_after') for law in LAW_NAMES)
    pb = g('sim2_single_fault', 'pftc_smc', 2, 'e_rms_before')
    ok = p > 3 * max(a, s) and p > 10 * pb
    rows.append(('PFTC-SMC cannot keep the performance after the fault (sim. 2, joint 2)',
                 'Fig. 4: PFTC error grows after 5 s',
                 f'RMS e_2: before {fmt(pb)}, after {fmt(p)} rad (AFTC-SMC {fmt(a)}, '
                 f'AFTC-SSMC {fmt(s)})', 'reproduced' if ok else 'not reproduced',
                 'rule: PFTC after > 3x both AFTCs and > 10x its own before'))

    # 2. AFTC errors of order 1e-3 rad in simulation (Sec. 5.2 and 5.4)
    vals = [g(sc, law, j, 'e_max_after') for sc in ('sim2_single_fault', 'sim4_multiple_faults')
            for law in ('aftc_smc', 'aftc_ssmc') for j in (1, 2, 3)]
    top = max(vals)
    verdict = 'reproduced' if 3e-4 <= top <= 5e-3 else 'partly' if top <= 1e-2 else 'not reproduced'
    rows.append(('AFTC-SMC and AFTC-SSMC errors of the order of 1e-3 rad (sim. 2, 4)',
                 'Sec. 5.2: "all on the order of 1e-3"',
                 f'largest max |e| after onset over both AFTCs, sims 2 and 4: {fmt(top)} rad',
                 verdict, 'rule: largest max |e| in [3e-4, 5e-3] rad'))

    # 3. AFTC-SSMC more accurate than AFTC-SMC on the faulted joint after the fault
    for sc, joint, where in (('sim2_single_fault', 2, 'sim. 2'),
                             ('sim4_multiple_faults', 2, 'sim. 4'),
                             ('exp_single_fault', 2, 'exp. single'),
                             ('exp_multiple_faults', 2, 'exp. multiple')):
        ra, rs = (g(sc, law, joint, 'e_rms_after') for law in ('aftc_smc', 'aftc_ssmc'))
        ma, ms = (g(sc, law, joint, 'e_max_after') for law in ('aftc_smc', 'aftc_ssmc'))
        verdict = ('reproduced' if rs < ra and ms < ma else 'partly' if rs < ra or ms < ma
                   else 'not reproduced')
        rows.append((f'AFTC-SSMC more accurate than AFTC-SMC on joint {joint} after the fault '
                     f'({where})', 'Figs. 4, 8, 11b, 14', f'RMS {fmt(rs)} vs {fmt(ra)}, max '
                     f'{fmt(ms)} vs {fmt(ma)} rad (SSMC vs SMC)', verdict,
                     'rule: both RMS and max smaller = reproduced, one = partly'))

    # 3b. Simulation 4: all joints
    better = [g('sim4_multiple_faults', 'aftc_ssmc', j, 'e_rms_after')
              < g('sim4_multiple_faults', 'aftc_smc', j, 'e_rms_after') for j in (1, 2, 3)]
    rows.append(('AFTC-SSMC smaller errors than the conventional laws with multiple faults '
                 '(sim. 4, every joint)', 'Sec. 5.4, Fig. 8',
                 'RMS after onset smaller than AFTC-SMC on joints ' +
                 (', '.join(str(j + 1) for j in range(3) if better[j]) or 'none'),
                 'reproduced' if all(better) else 'partly' if any(better) else 'not reproduced',
                 'rule: all three joints = reproduced'))

    # 4. errors below 1e-3 rad with rho2 = 0.9 (AFTC-SSMC)
    c3 = load_scenario('sim3_loe_sweep').variant_labels[-1]
    top = max(g('sim3_loe_sweep', 'aftc_ssmc', j, 'e_max_after', variant=c3) for j in (1, 2, 3))
    rows.append(('AFTC-SSMC errors below 1e-3 rad with rho_2 = 0.9 (sim. 3, C3)',
                 'Sec. 5.3, Fig. 6', f'max |e| after onset {fmt(top)} rad',
                 'reproduced' if top < 1e-3 else 'partly' if top < 3e-3 else 'not reproduced',
                 'rule: < 1e-3 reproduced, < 3e-3 partly'))
    # 4b. Remark 1: PFTC/AFTC-SMC lose C3
    texts, lost = [], 0
    for law in ('pftc_smc', 'aftc_smc'):
        info = results[('sim3_loe_sweep', law, c3)][0]
        e2 = g('sim3_loe_sweep', law, 2, 'e_max_after', variant=c3)
        texts.append(f'{LAW_NAMES[law]}: ' + (f'diverged at {info["divergence_time"]:.2f} s'
                                              if info['diverged'] else f'max |e_2| {fmt(e2)} rad'))
        lost += info['diverged'] or (e2 is not None and e2 > 1e-2)
    rows.append(('PFTC-SMC and AFTC-SMC cannot keep case C3 stable (Remark 1)', 'Remark 1',
                 '; '.join(texts), 'reproduced' if lost == 2 else 'partly' if lost else
                 'not reproduced', 'rule: diverged or max |e_2| > 1e-2 rad counts as lost'))

    # 5. eps trade-off (Simulation 1)
    labels = load_scenario('sim1_eps_sweep').variant_labels
    eso = [results[('sim1_eps_sweep', 'aftc_ssmc', v)][0]['eso'] for v in labels]
    conv = [math.inf if e['convergence_time'] is None else e['convergence_time'] for e in eso]
    starts = [e['startup_peak'] for e in eso]
    coupling = [e['coupling_peak'] for e in eso]
    faster = conv[0] > conv[1] > conv[2]
    rising = starts[2] > starts[1] > starts[0] or coupling[2] > coupling[1] > coupling[0]
    large = max(starts) > 6.0   # a peaking as large as 10 % of the fault step
    rows.append(('Smaller eps: faster convergence but higher peaking (sim. 1)', 'Fig. 2b',
                 'eps 0.1/0.01/0.001: time to 10 % error after onset '
                 + ' / '.join('never' if math.isinf(c) else f'{c:.4f}' for c in conv) + ' s; RMS '
                 'error from onset+1 s ' + ' / '.join(fmt(e['rms_after']) for e in eso) + ' N m; '
                 'start-up peak ' + ' / '.join(fmt(x) for x in starts) + ' N m; overshoot at '
                 'onset ' + ' / '.join(fmt(e['overshoot']) for e in eso) + ' N m; peak phi_hat '
                 'joints 1, 3 ' + ' / '.join(fmt(x) for x in coupling) + ' rad/s^2',
                 'reproduced' if faster and rising and large else 'partly' if faster
                 else 'not reproduced', 'rule: convergence faster and a peak rising with '
                 'smaller eps and the start-up peak > 6 N m = reproduced; else convergence = partly (the '
                 'onset "overshoot" is the lag of the estimate, not peaking)'))

    # 6. estimation error about 1/100 of the fault (Simulation 2)
    rel = g('sim2_single_fault', 'aftc_ssmc', 2, 'est_err_rel')
    rows.append(('Estimation error about 1/100 of the fault (sim. 2, joint 2)', 'Sec. 5.2, Fig. 3',
                 f'RMS est. error / RMS fault torque = {fmt(rel)}',
                 'reproduced' if rel <= 0.02 else 'partly' if rel <= 0.05 else 'not reproduced',
                 'rule: <= 0.02 reproduced, <= 0.05 partly'))

    # 7. experiment: joint-2 error near 0.005 rad with AFTC-SSMC after the fault
    e2 = g('exp_single_fault', 'aftc_ssmc', 2, 'e_max_after')
    rows.append(('Joint-2 error about 0.005 rad after the fault, AFTC-SSMC (exp. single)',
                 'Sec. 6.3.1, Fig. 11b', f'max |e_2| after onset {fmt(e2)} rad',
                 'reproduced' if 0.0025 <= e2 <= 0.0075 else 'partly' if e2 <= 0.01
                 else 'not reproduced', 'rule: within +-50 % of 0.005, partly up to 0.01'))

    # 8. synchronisation errors below 0.0025 rad (exp. single, AFTC-SSMC)
    top = max(g('exp_single_fault', 'aftc_ssmc', j, 'sync_max_after') for j in (1, 2, 3))
    rows.append(('Synchronisation errors below ~0.0025 rad (exp. single, AFTC-SSMC)',
                 'Sec. 6.3.1, Fig. 12', f'max |eps| after onset {fmt(top)} rad',
                 'reproduced' if top <= 0.0025 else 'partly' if top <= 0.005 else 'not reproduced',
                 'rule: <= 0.0025 reproduced, <= 0.005 partly'))

    # 9. joints 1 and 3 slightly worse with SSMC after the fault (exp. single)
    worse = [g('exp_single_fault', 'aftc_ssmc', j, 'e_rms_after')
             > g('exp_single_fault', 'aftc_smc', j, 'e_rms_after') for j in (1, 3)]
    ratio = [g('exp_single_fault', 'aftc_ssmc', j, 'e_rms_after')
             / g('exp_single_fault', 'aftc_smc', j, 'e_rms_after') for j in (1, 3)]
    rows.append(('Joints 1 and 3 slightly worse with AFTC-SSMC than AFTC-SMC after the fault '
                 '(exp. single)', 'Sec. 6.3.1, Fig. 11a,c',
                 f'RMS e SSMC/SMC after onset: joint 1 {ratio[0]:.2f}x, joint 3 {ratio[1]:.2f}x',
                 'reproduced' if all(worse) else 'partly' if any(worse) else 'not reproduced',
                 'rule: ratio > 1 on both joints'))

    # 10. experiment: estimate not near 0 before the fault but inside the thresholds; detection
    for sc in ('exp_single_fault', 'exp_multiple_faults'):
        j = _j(results, sc, 'aftc_ssmc')
        false = [n for n, v in j.items() if v['false_alarm']]
        delays = {n: v['detection_delay'] for n, v in j.items() if v['detection_delay'] is not None}
        faulted = {'exp_single_fault': ['joint_2'],
                   'exp_multiple_faults': ['joint_1', 'joint_2', 'joint_3']}[sc]
        ok = not false and all(n in delays for n in faulted)
        rows.append((f'Estimate inside the thresholds before the fault, outside after ({sc})',
                     'Figs. 10, 13', f'false alarms: {", ".join(false) or "none"}; detection '
                     'delay ' + ', '.join(f'{n} {d:.3f} s' for n, d in delays.items()),
                     'reproduced' if ok else 'partly',
                     'rule: no false alarm and every faulted joint detected'))
    return rows


# -- output -----------------------------------------------------------------------------------
def summary_table(results):
    lines = [f'{"scenario":22s} {"variant":14s} {"law":10s} {"x RT":>6s} '
             f'{"max|e| before":>22s} {"max|e| after":>22s} {"est.err.rel j2":>14s}  status']
    for (name, law, variant), (info, _) in results.items():
        j = info['metrics']['joints']
        col = lambda key: '/'.join('-' if j[n][key] is None else f'{j[n][key]:.1e}' for n in j)  # noqa
        rt = info['steps'] * info['dt'] / info['wall_time']
        rel = j['joint_2']['est_err_rel']
        status = f'DIVERGED at {info["divergence_time"]:.2f} s' if info['diverged'] else 'ok'
        lines.append(f'{name:22s} {str(variant or "-"):14s} {law:10s} {rt:6.1f} '
                     f'{col("e_max_before"):>22s} {col("e_max_after"):>22s} '
                     f'{"-" if rel is None else f"{rel:.3f}":>14s}  {status}')
    return '\n'.join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--jobs', type=int, default=1, help='worker processes (default 1)')
    parser.add_argument('--out', default=str(ROOT / 'docs'), help='docs directory')
    args = parser.parse_args(argv)
    start = time.perf_counter()
    results = run_all(args.jobs)
    sim_time = time.perf_counter() - start
    figdir = pathlib.Path(args.out) / 'figures'
    made = make_figures(results, figdir)
    rows = claims(results)
    total = time.perf_counter() - start
    out = {'machine': f'{platform.processor() or platform.machine()}, {os.cpu_count()} cores, '
                      f'Python {platform.python_version()}',
           'jobs': args.jobs, 'simulation_wall_time': sim_time, 'total_wall_time': total,
           'figures': made,
           'runs': [info for info, _ in results.values()],
           'claims': [dict(zip(('claim', 'paper', 'ours', 'verdict', 'rule'), r)) for r in rows]}
    (figdir / 'reproduction.json').write_text(json.dumps(out, indent=1, default=float))
    print(summary_table(results))
    print()
    width = max(len(r[0]) for r in rows)
    for claim, _paper, ours, verdict, _rule in rows:
        print(f'{claim:{width}s}  {verdict:15s}  {ours}')
    print(f'\n{len(results)} runs, figures in {figdir}; simulation {sim_time:.1f} s, total '
          f'{total:.1f} s of wall time (jobs = {args.jobs})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
