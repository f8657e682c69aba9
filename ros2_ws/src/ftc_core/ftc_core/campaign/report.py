"""A campaign's Markdown summary (``summary.md``): per fault kind and controller, post-fault RMS
error quantiles, divergence and error counts, the AFTC-SSMC / AFTC-SMC ratio over matched cases,
the stability boundary, the faults beyond the actuators' capacity, the reconfiguration's effect
and the errors (docs/campaigns.md)."""
from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ftc_core.campaign.columns import INPUT_COLUMNS, JOINTS
from ftc_core.plots import law_name

if TYPE_CHECKING:  # pragma: no cover - typing only, the runner imports the package
    from ftc_core.campaign.runner import RunSummary
    from ftc_core.campaign.spec import Campaign

__all__ = ['summary_markdown', 'ratio_pairs']


def _quantiles(values: Sequence[float],
               qs: Sequence[float] = (0.1, 0.5, 0.9)) -> Sequence[float | None]:
    if not values:
        return [None] * (len(qs) + 1)
    return [float(np.quantile(values, q)) for q in qs] + [float(max(values))]


def _fmt(value: float | None, spec: str = '.3g') -> str:
    return '-' if value is None else format(value, spec)


def ratio_pairs(rows: Iterable[Mapping[str, Any]], num: str = 'aftc_ssmc',
                den: str = 'aftc_smc', key: str = 'e_rms_after_all',
                ) -> list[tuple[Mapping[str, Any], Mapping[str, Any]]]:
    """[(numerator row, denominator row)] of the cases matched on their inputs but the
    controller."""
    def inputs(r: Mapping[str, Any]) -> tuple[tuple[str, Any], ...]:
        skip = ('case_id', 'case_index', 'controller', 'scenario')
        return tuple((n, r[n]) for n, _ in INPUT_COLUMNS if n not in skip)
    by: dict[tuple[tuple[str, Any], ...], dict[str, Mapping[str, Any]]] = {}
    for r in rows:
        if r['controller'] in (num, den):
            by.setdefault(inputs(r), {})[r['controller']] = r
    return [(p[num], p[den]) for p in by.values() if num in p and den in p]


def summary_markdown(campaign: Campaign, rows: Sequence[Mapping[str, Any]],
                     run: RunSummary | None = None) -> str:
    """The markdown summary: per fault kind and controller, post-fault RMS error quantiles over
    the cases that did not diverge, divergence and error counts; the AFTC-SSMC / AFTC-SMC ratio;
    the smallest magnitude that diverged."""
    lines = [f'# Campaign `{campaign.name}`', '', campaign.description, '',
             f'Source: `{campaign.source}`; base scenario `{campaign.base}`; settle '
             f'{campaign.settle:g} s; {len(campaign.cases)} cases, {len(rows)} in the table '
             f'({sum(r["status"] == "ok" for r in rows)} ok, '
             f'{sum(r["status"] == "diverged" for r in rows)} diverged, '
             f'{sum(r["status"] == "error" for r in rows)} errors).']
    if run is not None:
        lines += ['', f'This run: {run.ran} cases in {run.wall_time:.1f} s of wall time, '
                      f'{run.skipped} already in the table'
                      + ('; **interrupted** (run again to resume).' if run.interrupted else '.')]
    if rows:
        cpu = sum(r['wall_time'] or 0.0 for r in rows)
        lines += [f'Simulation time over all rows: {cpu:.1f} s of worker wall time '
                  f'({cpu / len(rows):.2f} s per case).']
    lines += ['', '## Post-fault RMS tracking error per fault kind and controller', '',
              '`e_rms_after_all`: RMS of e over the three joints from the onset to the end '
              '[rad], over the cases that did not diverge; `faulted`: the faulted joint\'s '
              'median.', '',
              '| fault kind | controller | cases | diverged | errors | p10 | median | p90 | '
              'max | faulted joint median | first divergence [s after onset] |',
              '|---|---|---|---|---|---|---|---|---|---|---|']
    kinds = list(dict.fromkeys(r['fault_kind'] for r in rows))
    laws = list(dict.fromkeys(r['controller'] for r in rows))
    for kind in kinds:
        for law in laws:
            sel = [r for r in rows if r['fault_kind'] == kind and r['controller'] == law]
            if not sel:
                continue
            ok = [r for r in sel if r['status'] == 'ok']
            q = _quantiles([r['e_rms_after_all'] for r in ok if r['e_rms_after_all'] is not None])
            fj = [r['e_rms_after_faulted'] for r in ok if r['e_rms_after_faulted'] is not None]
            div = [r['divergence_time'] - (r['fault_onset'] or 0.0) for r in sel
                   if r['status'] == 'diverged']
            lines.append(f'| {kind} | {law_name(law)} | {len(sel)} | '
                         f'{sum(r["status"] == "diverged" for r in sel)} | '
                         f'{sum(r["status"] == "error" for r in sel)} | '
                         + ' | '.join(_fmt(v) for v in q)
                         + f' | {_fmt(float(np.median(fj)) if fj else None)} | '
                         f'{_fmt(min(div) if div else None)} |')
    pairs = ratio_pairs(rows)
    if pairs:
        lines += ['', '## AFTC-SSMC / AFTC-SMC', '',
                  'Matched cases (same inputs but the law), both not diverged: ratio of '
                  '`e_rms_after_all` and of the faulted joint\'s RMS.', '',
                  '| fault kind | pairs | median ratio (all joints) | SSMC better | median ratio '
                  '(faulted joint) | only SMC diverged | only SSMC diverged |',
                  '|---|---|---|---|---|---|---|']
        for kind in kinds:
            prs = [(a, b) for a, b in pairs if a['fault_kind'] == kind]
            both = [(a, b) for a, b in prs if a['status'] == b['status'] == 'ok'
                    and a['e_rms_after_all'] and b['e_rms_after_all']]
            ratios = [a['e_rms_after_all'] / b['e_rms_after_all'] for a, b in both]
            fr = [a['e_rms_after_faulted'] / b['e_rms_after_faulted'] for a, b in both
                  if a['e_rms_after_faulted'] and b['e_rms_after_faulted']]
            lines.append(
                f'| {kind} | {len(prs)} | {_fmt(float(np.median(ratios)) if ratios else None)} | '
                f'{sum(x < 1 for x in ratios)}/{len(ratios)} | '
                f'{_fmt(float(np.median(fr)) if fr else None)} | '
                f'{sum(b["status"] == "diverged" and a["status"] != "diverged" for a, b in prs)} | '
                f'{sum(a["status"] == "diverged" and b["status"] != "diverged" for a, b in prs)} |')
    mags = [r for r in rows if r['fault_magnitude'] is not None]
    if mags:
        joints = [j for j in JOINTS if any(r['fault_joint'] == j for r in mags)]
        lines += ['', '## Stability boundary', '',
                  'Per profiled fault kind, controller and faulted joint: the largest magnitude '
                  'at which no case diverged / the smallest at which some did (over the other '
                  'axes; `-`: none).', '',
                  '| fault kind | controller | ' + ' | '.join(joints) + ' |',
                  '|---|---|' + '---|' * len(joints)]
        for kind in kinds:
            for law in laws:
                sel = [r for r in mags if r['fault_kind'] == kind and r['controller'] == law]
                if not sel:
                    continue
                cells = []
                for joint in joints:
                    by: dict[float, list[Any]] = {}
                    for r in sel:
                        if r['fault_joint'] == joint:
                            by.setdefault(abs(r['fault_magnitude']), []).append(
                                r['status'] == 'diverged')
                    stable = [m for m, d in by.items() if not any(d)]
                    unstable = [m for m, d in by.items() if any(d)]
                    cells.append(f'{_fmt(max(stable) if stable else None, "g")} / '
                                 f'{_fmt(min(unstable) if unstable else None, "g")}')
                lines.append(f'| {kind} | {law_name(law)} | ' + ' | '.join(cells) + ' |')
    lines += _capacity_section(rows, kinds)
    lines += _reconfiguration_section(rows, kinds, laws)
    errors = [r for r in rows if r['status'] == 'error']
    if errors:
        lines += ['', '## Errors', '']
        for text in sorted({r['error'] for r in errors}):
            n = sum(r['error'] == text for r in errors)
            lines.append(f'- {n} case(s): {text}')
    return '\n'.join(lines) + '\n'


def _median(values: Iterable[float | None]) -> float | None:
    known = [v for v in values if v is not None]
    return float(np.median(known)) if known else None


def _capacity_section(rows: Sequence[Mapping[str, Any]], kinds: Sequence[str]) -> list[str]:
    """Markdown lines: per fault kind and joint, the cases beyond capacity (ftc_core.capacity)
    and the cases in which the controller took the joint out of its law; [] without any
    capacity ratio."""
    rated = [r for r in rows if r['capacity_ratio'] is not None]
    if not rated:
        return []
    lines = ['', '## Beyond capacity', '',
             '`beyond_capacity`: at some time after the onset no command within the torque limit '
             'gives the faulted joint the torque its fault-free twin received (`capacity_ratio` '
             '> 1, ftc_core.capacity, docs/core_models.md sec. 7); reconfigured: the joint was '
             'taken out of the law (`reconfiguration_delay` set).', '',
             '| fault kind | joint | cases | beyond capacity | magnitudes beyond | largest ratio | '
             'reconfigured (beyond / within) |', '|---|---|---|---|---|---|---|']
    for kind in kinds:
        for joint in JOINTS:
            sel = [r for r in rated if r['fault_kind'] == kind and r['fault_joint'] == joint]
            if not sel:
                continue
            beyond = [r for r in sel if r['beyond_capacity']]
            mags = sorted({abs(r['fault_magnitude']) for r in beyond
                           if r['fault_magnitude'] is not None})
            moved = [r['reconfiguration_delay'] is not None for r in sel]
            lines.append(
                f'| {kind} | {joint} | {len(sel)} | {len(beyond)} | '
                f'{", ".join(format(m, "g") for m in mags) or "-"} | '
                f'{_fmt(max(r["capacity_ratio"] for r in sel))} | '
                f'{sum(m for m, r in zip(moved, sel) if r["beyond_capacity"])} / '
                f'{sum(m for m, r in zip(moved, sel) if not r["beyond_capacity"])} |')
    return lines


def _reconfiguration_section(rows: Sequence[Mapping[str, Any]], kinds: Sequence[str],
                             laws: Sequence[str]) -> list[str]:
    """Markdown lines: per fault kind and law, the healthy joints' RMS error with
    reconfiguration off and on (cases that did not diverge), the classification and the time to
    reconfigure; [] unless the rows hold both values."""
    if {r['reconfiguration'] for r in rows} != {0, 1}:
        return []
    lines = ['', '## Reconfiguration', '',
             '`e_rms_after_healthy`: RMS of e over the joints no fault acts on, from the onset '
             '[rad], median over the cases that did not diverge; class: the campaign fault\'s '
             'joint classified as its kind (classification.EXPECTED_CLASS) at the end of the run; '
             'delays from the fault\'s own onset [s], medians.', '',
             '| fault kind | controller | cases (off / on) | diverged (off / on) | healthy RMS off '
             '| healthy RMS on | on / off | class correct (on) | classification delay | '
             'reconfiguration delay |', '|---|---|---|---|---|---|---|---|---|---|']
    for kind in kinds:
        for law in laws:
            sel = {flag: [r for r in rows if r['fault_kind'] == kind and r['controller'] == law
                          and r['reconfiguration'] == flag] for flag in (0, 1)}
            if not sel[0] or not sel[1]:
                continue
            med = {flag: _median([r['e_rms_after_healthy'] for r in sel[flag]
                                  if r['status'] == 'ok']) for flag in (0, 1)}
            ratio = med[1] / med[0] if med[0] and med[1] is not None else None
            on = sel[1]
            correct = [r['fault_class_correct'] for r in on if r['fault_class_correct'] is not None]
            lines.append(
                f'| {kind} | {law_name(law)} | {len(sel[0])} / {len(on)} | '
                f'{sum(r["status"] == "diverged" for r in sel[0])} / '
                f'{sum(r["status"] == "diverged" for r in on)} | {_fmt(med[0])} | '
                f'{_fmt(med[1])} | {_fmt(ratio)} | {sum(correct)}/{len(correct)} | '
                f'{_fmt(_median([r["classification_delay"] for r in on]))} | '
                f'{_fmt(_median([r["reconfiguration_delay"] for r in on]))} |')
    return lines
