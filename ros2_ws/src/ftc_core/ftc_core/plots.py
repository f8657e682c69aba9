"""Figures in the style of the paper (Figs. 2-8, 10-15): one panel per joint, time on x.

Used by scripts/reproduce_paper.py (offline runs) and scripts/analyze_bag.py (recorded runs), so
that both draw the same figures from the same code. No ROS here; matplotlib is imported (with the
Agg backend, no display) the first time a figure is drawn, so importing this module is cheap.

A curve is a `Curve(t, values, label, style)`: t (N,) [s], values (N, n) one column per joint,
and matplotlib line keywords. Every figure marks the fault onset (a dotted vertical line), names
its panels '(a) Joint 1', ..., has a title, axis units and a legend, and is written as a PNG.
"""
from typing import NamedTuple

import numpy as np

# display names and line styles of the control laws (ftc_core.control_laws.LAWS)
LAW_NAMES = {'pftc_smc': 'PFTC-SMC', 'aftc_smc': 'AFTC-SMC', 'aftc_ssmc': 'AFTC-SSMC'}
LAW_STYLE = {'pftc_smc': dict(color='tab:green', lw=1.0),
             'aftc_smc': dict(color='tab:blue', lw=1.0),
             'aftc_ssmc': dict(color='tab:red', lw=1.0)}
VARIANT_COLORS = ('tab:blue', 'tab:red', 'tab:green')


class Curve(NamedTuple):
    t: np.ndarray
    values: np.ndarray
    label: str
    style: dict


def _pyplot():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def law_name(law):
    """'aftc_ssmc' -> 'AFTC-SSMC' (a switch 'a->b' is named part by part; unknown names kept)."""
    return '->'.join(LAW_NAMES.get(part, part) for part in str(law).split('->')) if law else ''


def axes(title, joints=3):
    """A figure of `joints` panels stacked over a shared time axis."""
    plt = _pyplot()
    fig, panels = plt.subplots(joints, 1, figsize=(7.5, 7.0), sharex=True, squeeze=False)
    panels = panels[:, 0]
    fig.suptitle(title, fontsize=9, wrap=True)
    return fig, panels


def finish(fig, panels, ylabel, onset, path, legend_loc='upper left'):
    """Onset line, panel titles, labels, legend; writes `path` (PNG); returns its file name."""
    plt = _pyplot()
    for j, ax in enumerate(panels):
        if onset is not None:
            ax.axvline(onset, color='0.4', ls=':', lw=1.0, label='fault onset')
        ax.set_title(f'({"abcdefghij"[j % 10]}) Joint {j + 1}', fontsize=9, loc='left')
        ax.set_ylabel(ylabel, fontsize=8)
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
    panels[0].legend(fontsize=7, loc=legend_loc, ncol=3)
    panels[-1].set_xlabel('time [s]', fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path.name


def robust_limits(ax, values, pad=1.2):
    """y-limits that show the signal after the start-up transient (peaks may go off-scale)."""
    v = np.concatenate([np.ravel(x) for x in values])
    v = v[np.isfinite(v)]
    if v.size:
        lo, hi = np.percentile(v, [0.05, 99.95])
        span = max(hi - lo, 1e-9)
        ax.set_ylim(lo - (pad - 1) * span, hi + (pad - 1) * span)


def estimation_figure(path, title, estimates, truths=(), onset=None, thresholds=None,
                      settle=0.0):
    """Fault estimation (Figs. 2, 3, 5, 7, 10, 13): estimated torques (Curves, N m), the true
    fault torques (Curves, drawn after them) and optional thresholds (lower, upper) per joint.
    The y-limits follow the estimates from t >= settle, the truths and the thresholds."""
    joints = (estimates or truths)[0].values.shape[1]
    fig, panels = axes(title, joints)
    for j, ax in enumerate(panels):
        shown = []
        for c in estimates:
            ax.plot(c.t, c.values[:, j], label=c.label, **c.style)
            shown.append(c.values[c.t >= settle, j])
        for c in truths:
            ax.plot(c.t, c.values[:, j], label=c.label, **c.style)
            shown.append(c.values[:, j])
        if thresholds is not None:
            lo, hi = thresholds
            ax.axhline(hi[j], color='c', ls='--', lw=1.0, label='upper threshold')
            ax.axhline(lo[j], color='m', ls='--', lw=1.0, label='lower threshold')
            shown.append(np.array([lo[j], hi[j]]))
        robust_limits(ax, shown)
    return finish(fig, panels, 'torque [N m]', onset, path)


def lines_figure(path, title, curves, onset=None, ylabel='error [rad]', settle=0.0):
    """One curve per run on each joint's panel (tracking errors as Figs. 4, 6, 8, 11, 14,
    synchronisation errors as Figs. 12, 15, torques); y-limits from t >= settle."""
    fig, panels = axes(title, curves[0].values.shape[1])
    for j, ax in enumerate(panels):
        shown = []
        for c in curves:
            ax.plot(c.t, c.values[:, j], label=c.label, **c.style)
            shown.append(c.values[c.t >= settle, j])
        robust_limits(ax, shown)
    return finish(fig, panels, ylabel, onset, path)
