"""Figures in the style of the paper (Figs. 2-8, 10-15): one panel per joint, time on x.

Used by scripts/reproduce_paper.py (offline runs) and scripts/analyze_bag.py (recorded runs), so
that both draw the same figures from the same code. No ROS here; matplotlib is imported (with the
Agg backend, no display) the first time a figure is drawn, so importing this module is cheap.

A curve is a `Curve(t, values, label, style)`: t (N,) [s], values (N, n) one column per joint,
and matplotlib line keywords. Every figure marks the fault onset (a dotted vertical line), names
its panels '(a) Joint 1', ..., has a title, axis units and one legend below the panels (outside
them, so that it hides no curve and no band), and is written as PNG (DPI dots per inch: 1500 x
1500 px), SVG or PDF, by the file's suffix (FORMATS).

Readability rules, the same in every figure:
- Overlaid runs: the curves are drawn in order, each earlier one wider than the next
  (`overlay_styles`), so a run whose curve lies under another's still shows as a band around it.
- The y-range follows the signals after the start-up transient (robust percentiles) and always
  includes the detection bands; a panel whose curves leave that range says so in its corner
  ('off-scale: ... clipped'), with the extreme value and its time.
"""
from __future__ import annotations

import pathlib
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any, NamedTuple

import numpy as np

if TYPE_CHECKING:  # pragma: no cover - typing only: matplotlib is imported on first use
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

# display names and line styles of the control laws (ftc_core.control_laws.LAWS)
LAW_NAMES = {'pftc_smc': 'PFTC-SMC', 'aftc_smc': 'AFTC-SMC', 'aftc_ssmc': 'AFTC-SSMC'}
LAW_STYLE = {'pftc_smc': dict(color='tab:green', lw=1.0),
             'aftc_smc': dict(color='tab:blue', lw=1.0),
             'aftc_ssmc': dict(color='tab:red', lw=1.0)}
VARIANT_COLORS = ('tab:blue', 'tab:red', 'tab:green')
FORMATS = ('png', 'svg', 'pdf')
DPI = 200                   # of PNG figures (7.5 x 7.5 in: 1500 x 1500 px)
SIZE = (7.5, 7.5)           # in
OVERLAY_WIDENING = 1.5      # the first of n overlaid curves is (1 + this) times as wide as the last


class Curve(NamedTuple):
    t: np.ndarray
    values: np.ndarray
    label: str
    style: dict[str, Any]


def _pyplot() -> Any:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def law_name(law: str | None) -> str:
    """'aftc_ssmc' -> 'AFTC-SSMC' (a switch 'a->b' is named part by part; unknown names kept)."""
    return '->'.join(LAW_NAMES.get(part, part) for part in str(law).split('->')) if law else ''


def axes(title: str, joints: int = 3) -> tuple[Figure, np.ndarray]:
    """A figure of `joints` panels stacked over a shared time axis."""
    plt = _pyplot()
    fig, panels = plt.subplots(joints, 1, figsize=SIZE, sharex=True, squeeze=False)
    panels = panels[:, 0]
    fig.suptitle(title, fontsize=9, wrap=True)
    return fig, panels


def overlay_styles(curves: Sequence[Curve]) -> list[dict[str, Any]]:
    """The styles of `curves` drawn over one another: curve i of n is widened by
    OVERLAY_WIDENING * (n - 1 - i) / (n - 1) of its width and drawn below the later ones."""
    n = len(curves)
    styles = []
    for i, c in enumerate(curves):
        style = dict(c.style)
        if n > 1:
            style['lw'] = style.get('lw', 1.0) * (1 + OVERLAY_WIDENING * (n - 1 - i) / (n - 1))
            style.setdefault('zorder', 2 + i / n)
        styles.append(style)
    return styles


def decorate(fig: Figure, panels: np.ndarray, ylabel: str, onset: float | None) -> None:
    """Onset line, panel titles, labels, and one legend below the panels."""
    for j, ax in enumerate(panels):
        if onset is not None:
            ax.axvline(onset, color='0.4', ls=':', lw=1.0, label='fault onset')
        ax.set_title(f'({"abcdefghij"[j % 10]}) Joint {j + 1}', fontsize=9, loc='left')
        ax.set_ylabel(ylabel, fontsize=8)
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
    panels[-1].set_xlabel('time [s]', fontsize=8)
    handles, labels = [], []
    for ax in panels:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            if label not in labels:
                handles.append(handle)
                labels.append(label)
    rows = -(-len(labels) // 3)
    fig.legend(handles, labels, loc='lower center', ncol=3, fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, 0.012 + 0.024 * rows, 1, 1))


def save(fig: Figure, path: pathlib.Path) -> str:
    """Write `fig` to `path` in the format of its suffix (FORMATS); returns its file name."""
    fmt = path.suffix.lstrip('.')
    if fmt not in FORMATS:
        raise ValueError(f'{path}: figure format {fmt!r} is not one of {", ".join(FORMATS)}')
    fig.savefig(path, dpi=DPI)
    _pyplot().close(fig)
    return path.name


def limits(ax: Axes, shown: Iterable[np.ndarray], drawn: Iterable[tuple[np.ndarray, np.ndarray]],
           bands: Iterable[float] = (), unit: str = '', pad: float = 1.2) -> None:
    """y-limits that show the signals `shown` after the start-up transient (robust percentiles,
    so a peak may go off-scale) and always every value of `bands`; if a curve of `drawn`
    ((t, values) pairs) leaves the range, the panel says so with its extreme value and time."""
    v = np.concatenate([np.ravel(x) for x in shown] + [np.zeros(0)])
    v = v[np.isfinite(v)]
    b = np.asarray([x for x in bands if np.isfinite(x)], dtype=float)
    if not v.size and not b.size:
        return
    lo, hi = np.percentile(v, [0.05, 99.95]) if v.size else (b.min(), b.max())
    if b.size:
        lo, hi = min(lo, b.min()), max(hi, b.max())
    span = max(hi - lo, 1e-9)
    lo, hi = lo - (pad - 1) * span, hi + (pad - 1) * span
    ax.set_ylim(lo, hi)
    worst = None
    for t, y in drawn:
        y = np.where(np.isfinite(y), y, 0.0)
        out = np.maximum(y - hi, lo - y)
        if out.size and out.max() > 0:
            i = int(np.argmax(out))
            if worst is None or out[i] > worst[0]:
                worst = (out[i], y[i], t[i])
    if worst is not None:
        _, value, at = worst
        ax.text(0.995, 0.97, f'off-scale: {value:.3g}{unit} at t = {at:.3g} s (clipped)',
                transform=ax.transAxes, ha='right', va='top', fontsize=7, color='0.25',
                bbox=dict(facecolor='white', edgecolor='0.7', alpha=0.85, pad=1.5))


def estimation_axes(title: str, estimates: Sequence[Curve], truths: Sequence[Curve] = (),
                    onset: float | None = None,
                    thresholds: tuple[Sequence[float], Sequence[float]] | None = None,
                    settle: float = 0.0) -> Figure:
    """The figure of `estimation_figure`, not yet written (a matplotlib Figure)."""
    joints = (estimates or truths)[0].values.shape[1]
    fig, panels = axes(title, joints)
    styles = overlay_styles(estimates)
    for j, ax in enumerate(panels):
        shown: list[np.ndarray] = []
        drawn: list[tuple[np.ndarray, np.ndarray]] = []
        bands: tuple[float, ...] = ()
        for c, style in zip(estimates, styles):
            ax.plot(c.t, c.values[:, j], label=c.label, **style)
            shown.append(c.values[c.t >= settle, j])
            drawn.append((c.t, c.values[:, j]))
        for c in truths:
            ax.plot(c.t, c.values[:, j], label=c.label, **c.style)
            shown.append(c.values[:, j])
            drawn.append((c.t, c.values[:, j]))
        if thresholds is not None:
            lo, hi = thresholds
            ax.axhline(hi[j], color='c', ls='--', lw=1.0, label='upper threshold')
            ax.axhline(lo[j], color='m', ls='--', lw=1.0, label='lower threshold')
            bands = (lo[j], hi[j])
        limits(ax, shown, drawn, bands, ' N m')
    decorate(fig, panels, 'torque [N m]', onset)
    return fig


def estimation_figure(path: pathlib.Path, title: str, estimates: Sequence[Curve],
                      truths: Sequence[Curve] = (), onset: float | None = None,
                      thresholds: tuple[Sequence[float], Sequence[float]] | None = None,
                      settle: float = 0.0) -> str:
    """Fault estimation (Figs. 2, 3, 5, 7, 10, 13): estimated torques (Curves, N m), the true
    fault torques (Curves, drawn after them) and optional thresholds (lower, upper) per joint.
    The y-limits follow the estimates from t >= settle and the truths, and include the
    thresholds. Writes `path`; returns its file name."""
    return save(estimation_axes(title, estimates, truths, onset, thresholds, settle), path)


def lines_axes(title: str, curves: Sequence[Curve], onset: float | None = None,
               ylabel: str = 'error [rad]', settle: float = 0.0) -> Figure:
    """The figure of `lines_figure`, not yet written (a matplotlib Figure)."""
    unit = f' {ylabel[ylabel.find("[") + 1:ylabel.find("]")]}' if '[' in ylabel else ''
    fig, panels = axes(title, curves[0].values.shape[1])
    styles = overlay_styles(curves)
    for j, ax in enumerate(panels):
        shown, drawn = [], []
        for c, style in zip(curves, styles):
            ax.plot(c.t, c.values[:, j], label=c.label, **style)
            shown.append(c.values[c.t >= settle, j])
            drawn.append((c.t, c.values[:, j]))
        limits(ax, shown, drawn, unit=unit)
    decorate(fig, panels, ylabel, onset)
    return fig


def lines_figure(path: pathlib.Path, title: str, curves: Sequence[Curve], onset: float | None = None,
                 ylabel: str = 'error [rad]', settle: float = 0.0) -> str:
    """One curve per run on each joint's panel (tracking errors as Figs. 4, 6, 8, 11, 14,
    synchronisation errors as Figs. 12, 15, torques); y-limits from t >= settle. Writes
    `path`; returns its file name."""
    return save(lines_axes(title, curves, onset, ylabel, settle), path)
