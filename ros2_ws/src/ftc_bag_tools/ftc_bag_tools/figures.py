"""Paper-style figures of recorded runs (ftc_core.plots), overlaying the bags given."""
import pathlib

import numpy as np

from ftc_core.plots import (FORMATS, LAW_STYLE, VARIANT_COLORS, Curve, estimation_axes,
                            lines_axes, save)


def figures(runs, results):
    """The figures of the given bags, not yet written: [(file stem, matplotlib Figure)]."""
    labels = [r['label'] for r in results]
    laws = [run.record.law for run in runs]
    by_law = len(set(laws)) == len(laws) and all(law in LAW_STYLE for law in laws)
    styles = [dict(LAW_STYLE[law]) if by_law else dict(color=VARIANT_COLORS[i % 3], lw=1.0)
              for i, law in enumerate(laws)]
    if len(set(labels)) < len(labels):
        labels = [f'{lab} ({run.path.name})' for lab, run in zip(labels, runs)]
    onset = next((run.record.fault_onset for run in runs if run.record.fault_onset is not None),
                 None)
    settle = results[0]['settle']
    names = ', '.join(labels)
    made = []
    estimates, truths = [], []
    for run, label, style in zip(runs, labels, styles):
        rec = run.record
        if 'torque_estimate' not in run.unavailable:
            estimates.append(Curve(rec.t, rec.torque_estimate, f'estimate ({label})',
                                   dict(style, lw=0.9)))
        if 'true_fault_torque' not in run.unavailable:
            truths.append(Curve(rec.t, rec.true_fault_torque, f'true fault torque ({label})',
                                dict(color=style['color'], lw=0.8, ls='--')))
    if estimates or truths:
        made.append(('fault_estimation', estimation_axes(
            f'Fault estimation -M phi_hat with the detection thresholds (as Figs. 10, 13): {names}',
            estimates, truths, onset, runs[0].thresholds, settle=settle)))
    e_curves, sync_curves, tau_curves = [], [], []
    for run, label, style in zip(runs, labels, styles):
        rec = run.record
        e = rec.qd - rec.q
        e_curves.append(Curve(rec.t, e, label, style))
        sync_curves.append(Curve(rec.t, e - np.roll(e, -1, axis=1), label, style))
        if 'tau_cmd' not in run.unavailable:
            tau_curves.append(Curve(rec.t, rec.tau_cmd, label, style))
    made.append(('tracking_error', lines_axes(
        f'Tracking error e = q_d - q (as Figs. 11, 14): {names}', e_curves, onset,
        'error [rad]', settle)))
    made.append(('sync_error', lines_axes(
        f'Synchronisation error eps_i = e_i - e_(i+1) (as Figs. 12, 15): {names}', sync_curves,
        onset, 'sync. error [rad]', settle)))
    if tau_curves:
        made.append(('torque', lines_axes(f'Commanded torque tau: {names}', tau_curves, onset,
                                          'torque [N m]', settle)))
    return made


def make_plots(runs, results, outdir, fmt='png'):
    """The four figures of the given bags in `outdir`, as `fmt` (ftc_core.plots.FORMATS);
    returns the file names."""
    if fmt not in FORMATS:
        raise ValueError(f'figure format {fmt!r} is not one of {", ".join(FORMATS)}')
    outdir = pathlib.Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    return [save(fig, outdir / f'{stem}.{fmt}') for stem, fig in figures(runs, results)]
