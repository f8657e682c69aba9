"""A campaign's figures (PNG): per fault kind, post-fault RMS error heat maps, the AFTC-SSMC /
AFTC-SMC ratio and the stability boundary; the reconfiguration's effect (docs/campaigns.md)."""
from __future__ import annotations

import os
import pathlib
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from ftc_core.campaign.columns import JOINTS, NO_FAULT
from ftc_core.campaign.report import ratio_pairs
from ftc_core.control_laws import LAWS
from ftc_core.plots import LAW_STYLE, _pyplot, law_name

__all__ = ['make_figures', 'reconfiguration_figure']


def reconfiguration_figure(rows: Sequence[Mapping[str, Any]], path: pathlib.Path) -> bool:
    """A PNG at `path`: per fault kind, the healthy joints' RMS error after the onset of every
    case (x: faulted joint and onset), one bar per law with reconfiguration off and on ('x':
    diverged); returns False (and writes nothing) unless the rows hold both values."""
    if {r['reconfiguration'] for r in rows} != {0, 1}:
        return False
    plt = _pyplot()
    kinds = [k for k in dict.fromkeys(r['fault_kind'] for r in rows) if k != NO_FAULT]
    laws = [law for law in LAWS if any(r['controller'] == law for r in rows)]
    series = [(law, flag) for law in laws for flag in (0, 1)]
    fig, axes = plt.subplots(len(kinds), 1, figsize=(8.0, 2.8 * len(kinds)), squeeze=False,
                             layout='constrained')
    width = 0.8 / len(series)
    for ax, kind in zip(axes[:, 0], kinds):
        sel = [r for r in rows if r['fault_kind'] == kind]
        groups = sorted({(r['fault_joint'], r['fault_onset']) for r in sel})
        for s_i, (law, flag) in enumerate(series):
            color = LAW_STYLE.get(law, {}).get('color')
            for g_i, group in enumerate(groups):
                cell = [r for r in sel if (r['fault_joint'], r['fault_onset']) == group
                        and r['controller'] == law and r['reconfiguration'] == flag]
                x = g_i - 0.4 + width * (s_i + 0.5)
                ok = [r['e_rms_after_healthy'] for r in cell
                      if r['status'] == 'ok' and r['e_rms_after_healthy']]
                if ok:
                    ax.bar(x, float(np.median(ok)), width, color=color,
                           alpha=1.0 if flag else 0.35, hatch=None if flag else '//',
                           edgecolor='k', linewidth=0.4,
                           label=f'{law_name(law)}, reconfiguration {"on" if flag else "off"}'
                           if g_i == 0 else None)
                elif cell:
                    ax.plot(x, 1e-4, 'kx')
        ax.set_yscale('log')
        ax.set_xticks(range(len(groups)), [f'{j}\nfrom {o:g} s' for j, o in groups], fontsize=7)
        ax.set_ylabel('healthy joints\nRMS |e| [rad]', fontsize=8)
        ax.set_title(f'{kind}: healthy joints\' RMS tracking error after the onset '
                     '(x: diverged)', fontsize=9)
        ax.grid(alpha=0.3, axis='y')
    axes[0, 0].legend(fontsize=7, ncol=2)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


_MARKERS = (dict(marker='o', ms=9, mfc='none'), dict(marker='s', ms=6, mfc='none'),
            dict(marker='^', ms=4))


def make_figures(rows: Sequence[Mapping[str, Any]], out_dir: str | os.PathLike[str],
                 key: str = 'e_rms_after_all') -> list[str]:
    """PNG figures of the campaign's rows in out_dir; returns their file names.

    Per fault kind: `<kind>_rms.png` (one heat map per controller, joint x magnitude, median of
    `key` over the other axes, 'x' where every case diverged), `<kind>_ratio.png` (median
    AFTC-SSMC / AFTC-SMC ratio of `key` over matched cases) and `<kind>_stability.png`
    (fraction of cases diverged over magnitude, one curve per controller, one panel per joint);
    with reconfiguration on and off in the rows, `reconfiguration.png` (reconfiguration_figure).
    """
    plt = _pyplot()
    from matplotlib.colors import LogNorm
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    made = []
    kinds = [k for k in dict.fromkeys(r['fault_kind'] for r in rows) if k != NO_FAULT]
    laws = [law for law in LAWS if any(r['controller'] == law for r in rows)]
    for kind in kinds:
        sel = [r for r in rows if r['fault_kind'] == kind]
        joints = [j for j in JOINTS if any(r['fault_joint'] == j for r in sel)]
        mags = sorted({r['fault_magnitude'] for r in sel if r['fault_magnitude'] is not None})
        if len(mags) > 12:                       # random campaigns: bin the magnitudes
            edges = np.quantile(mags, np.linspace(0, 1, 9))
            def column(m: Any, bins: Any = edges) -> int:   # noqa: E306
                return int(min(np.searchsorted(bins, m, side='right') - 1, len(bins) - 2))
            labels = [f'{edges[i]:.3g}-{edges[i + 1]:.3g}' for i in range(len(edges) - 1)]
        else:
            def column(m: Any, bins: Any = mags) -> int:    # noqa: E306
                return 0 if m is None else bins.index(m)
            labels = [f'{m:g}' for m in mags] or ['-']
        ncol = len(labels)
        magnitude_label = 'magnitude' + {'bias': ' [N m]', 'loss_of_effectiveness': ' [rho]'}.get(
            kind, ' (none)')

        def cells(subset: Iterable[Mapping[str, Any]]) -> list[list[list[Any]]]:
            grid: list[list[list[Any]]] = [[[] for _ in range(ncol)] for _ in joints]
            for r in subset:
                grid[joints.index(r['fault_joint'])][column(r['fault_magnitude'])].append(r)
            return grid

        # 1) post-fault RMS error heat maps
        fig, axes = plt.subplots(1, len(laws), figsize=(3.2 * len(laws) + 1.2, 2.2 + 0.5 *
                                                        len(joints)), squeeze=False,
                                 sharey=True, layout='constrained')
        values = [r[key] for r in sel if r['status'] == 'ok' and r[key]]
        norm = LogNorm(min(values), max(values)) if values and min(values) < max(values) else None
        image = None
        for ax, law in zip(axes[0], laws):
            grid = cells([r for r in sel if r['controller'] == law])
            data = np.full((len(joints), ncol), np.nan)
            for i, row in enumerate(grid):
                for j, cell in enumerate(row):
                    ok = [r[key] for r in cell if r['status'] == 'ok' and r[key]]
                    if ok:
                        data[i, j] = float(np.median(ok))
                    if cell and all(r['status'] == 'diverged' for r in cell):
                        ax.text(j, i, 'x', ha='center', va='center', color='k', fontsize=12)
                    elif any(r['status'] == 'diverged' for r in cell):
                        n = sum(r['status'] == 'diverged' for r in cell)
                        ax.text(j, i, f'{n}/{len(cell)}', ha='center', va='center', fontsize=7)
            image = ax.imshow(data, aspect='auto', cmap='viridis', norm=norm)
            ax.set_title(law_name(law), fontsize=9)
            ax.set_xticks(range(ncol), labels, fontsize=7, rotation=45 if ncol > 6 else 0)
            ax.set_yticks(range(len(joints)), joints, fontsize=7)
            ax.set_xlabel(magnitude_label, fontsize=8)
        if image is not None and norm is not None:
            fig.colorbar(image, ax=list(axes[0]), label=f'median {key} [rad]')
        fig.suptitle(f'{kind}: post-fault RMS tracking error (x: all diverged, n/m: some)',
                     fontsize=9)
        name = f'{kind}_rms.png'
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        made.append(name)

        # 2) AFTC-SSMC / AFTC-SMC ratio
        pairs = [(a, b) for a, b in ratio_pairs(sel, key=key)]
        if pairs:
            data = np.full((len(joints), ncol), np.nan)
            lists: list[list[list[float]]] = [[[] for _ in range(ncol)] for _ in joints]
            lost = np.zeros((len(joints), ncol), dtype=int)
            for a, b in pairs:
                i, j = joints.index(a['fault_joint']), column(a['fault_magnitude'])
                if a['status'] == b['status'] == 'ok' and a[key] and b[key]:
                    lists[i][j].append(a[key] / b[key])
                elif 'diverged' in (a['status'], b['status']):
                    lost[i, j] += 1
            for i, row in enumerate(lists):
                for j, cell in enumerate(row):
                    if cell:
                        data[i, j] = float(np.median(cell))
            fig, ax = plt.subplots(figsize=(4.5 + 0.35 * ncol, 2.2 + 0.5 * len(joints)),
                                   layout='constrained')
            finite = data[np.isfinite(data)]
            span = max(abs(np.log10(finite)).max(), 0.05) if finite.size else 1.0
            image = ax.imshow(data, aspect='auto', cmap='RdBu_r',
                              norm=LogNorm(10 ** -span, 10 ** span))
            for i in range(len(joints)):
                for j in range(ncol):
                    text = f'{data[i, j]:.2f}' if np.isfinite(data[i, j]) else ''
                    if lost[i, j]:
                        text += f'\n({lost[i, j]} div.)' if text else f'{lost[i, j]} div.'
                    dark = np.isfinite(data[i, j]) and abs(np.log10(data[i, j])) > span / 2
                    ax.text(j, i, text, ha='center', va='center', fontsize=7,
                            color='w' if dark else 'k')
            ax.set_xticks(range(ncol), labels, fontsize=7, rotation=45 if ncol > 6 else 0)
            ax.set_yticks(range(len(joints)), joints, fontsize=7)
            ax.set_xlabel(magnitude_label, fontsize=8)
            fig.colorbar(image, ax=ax, label='AFTC-SSMC / AFTC-SMC')
            ax.set_title(f'{kind}: AFTC-SSMC / AFTC-SMC, median ratio of {key}\n'
                         '(< 1: AFTC-SSMC better; div.: pairs with a diverged case)', fontsize=8)
            name = f'{kind}_ratio.png'
            fig.savefig(out / name, dpi=100)
            plt.close(fig)
            made.append(name)

        # 3) stability boundary: share of diverged cases over magnitude
        fig, axes = plt.subplots(1, len(joints), figsize=(max(5.0, 3.0 * len(joints) + 0.5),
                                                          3.0),
                                 squeeze=False, sharey=True, layout='constrained')
        for ax, joint in zip(axes[0], joints):
            for law in laws:
                by_mag = cells([r for r in sel if r['controller'] == law and
                                r['fault_joint'] == joint])[joints.index(joint)]
                share = [sum(r['status'] == 'diverged' for r in c) / len(c) if c else np.nan
                         for c in by_mag]
                style = dict(LAW_STYLE.get(law, {}))   # markers of decreasing size: the
                style.update(_MARKERS[laws.index(law) % len(_MARKERS)])   # curves often overlap
                ax.plot(range(ncol), share, label=law_name(law), **style)
            ax.set_title(joint, fontsize=9)
            ax.set_xticks(range(ncol), labels, fontsize=7, rotation=45 if ncol > 6 else 0)
            ax.set_ylim(-0.05, 1.05)
            ax.grid(alpha=0.3)
            ax.set_xlabel(magnitude_label, fontsize=8)
        axes[0][0].set_ylabel('share diverged', fontsize=8)
        axes[0][0].legend(fontsize=7)
        fig.suptitle(f'{kind}: where each controller stops being stable', fontsize=9)
        name = f'{kind}_stability.png'
        fig.savefig(out / name, dpi=100)
        plt.close(fig)
        made.append(name)
    if reconfiguration_figure(rows, out / 'reconfiguration.png'):
        made.append('reconfiguration.png')
    return made
