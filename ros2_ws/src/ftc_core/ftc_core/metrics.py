"""Tracking, synchronisation, estimation, detection and torque metrics of a `RunRecord`.

Windows (t = record.t, t_f = record.fault_onset, t_s = settle):
  kept    t >= t_s                 (skips the start-up transient: initial error, ESO peaking)
  before  kept and t < t_f         (the whole kept run when there is no fault)
  after   kept and t >= t_f        (None without a fault)
Per joint i, with e = q_d - q and the synchronisation error eps_i = e_i - e_{i+1} (Eq. 19,
cyclic: eps_n = e_n - e_1):
  e_rms_*, e_max_*        RMS and max |e_i| over the window                     [rad]
  sync_max_*              max |eps_i| over the window                           [rad]
  est_err_rms, est_err_max RMS and max |torque_estimate_i - true_fault_torque_i|, after  [N m]
  fault_torque_rms        RMS of true_fault_torque_i, after                     [N m]
                          (both over the driven periods: a braked one has no fault torque)
  est_err_rel             est_err_rms / fault_torque_rms (None if that is 0)    [-]
  detection_delay         first t >= t_f with detected_i, minus t_f (None if never)  [s]
  false_alarm             detected_i somewhere in the kept window before t_f    (bool)
  tau_rms, tau_peak       RMS and max |tau_cmd_i| over the kept window          [N m]
isolated_joint is the joint detected first after t_f (ties: lower index), or None.

Per injected fault (record.faults; the list `faults`, in the record's order), each from its own
onset t_o and on its own joint j:
  kind, joint, onset       the fault                                             (str, str, s)
  detection_delay          the first t >= t_o with detected_j, minus t_o; None if never, or if
                           j was detected just before t_o (an earlier fault on j: the flags
                           latch, so this fault's own detection cannot be seen)  [s]
  isolated                 of the flags that rose at or after t_o, j's rose first (ties: lower
                           index); None if j's did not rise at or after t_o      (bool)
  expected_class           the class that names the kind (classification.EXPECTED_CLASS)
  fault_class              j's class at the fault's last sample: the end of the record, or
                           of the fault's window if it ends before (a lock that ends is then
                           released: docs/core_models.md sec. 6) (None without fault_class)
  class_correct            fault_class == expected_class                          (bool)
  classification_delay     first t >= t_o with a class other than none on j, minus t_o   [s]
  reconfiguration_delay    first t >= t_o with j excluded from the law, minus t_o
                           (None if never, or without the `excluded` column)      [s]
Healthy and faulty joints apart (faulty: a joint some injected fault acts on), over the window
after t_f: e_rms_after_healthy and e_rms_after_faulty, the RMS of e over those joints and samples
[rad] (None when there are no such joints); reconfigured_joints, the joints excluded at the end.
RMS is over samples (uniform dt). Every value is a plain float, bool, str or None.
"""
from collections.abc import Mapping
from typing import Any

import numpy as np

from ftc_core.classification import CLASSES, EXPECTED_CLASS, NONE
from ftc_core.faults import FaultSpec
from ftc_core.run_record import RunRecord

DEFAULT_SETTLE = 1.0  # s; longer than the ESO peaking of the paper's gains and before any onset

# (key, label, unit) of the per-joint rows of `format_table`, in order
_ROWS = (
    ('e_rms_before', 'RMS |e| before onset', 'rad'),
    ('e_max_before', 'max |e| before onset', 'rad'),
    ('e_rms_after', 'RMS |e| after onset', 'rad'),
    ('e_max_after', 'max |e| after onset', 'rad'),
    ('sync_max_before', 'max |eps| before onset', 'rad'),
    ('sync_max_after', 'max |eps| after onset', 'rad'),
    ('est_err_rms', 'RMS estimation error', 'N m'),
    ('est_err_max', 'max estimation error', 'N m'),
    ('fault_torque_rms', 'RMS true fault torque', 'N m'),
    ('est_err_rel', 'relative estimation error', '-'),
    ('detection_delay', 'detection delay', 's'),
    ('false_alarm', 'false alarm before onset', '-'),
    ('tau_rms', 'RMS tau_cmd', 'N m'),
    ('tau_peak', 'peak |tau_cmd|', 'N m'),
)
# public: (key, label, unit) of every per-joint metric of `compute`, in table order
ROWS = _ROWS


def _column_stats(x: np.ndarray, mask: np.ndarray | None) -> tuple[list[Any], list[Any]]:
    """Per-column (RMS, max |x|) of the rows in `mask`, as lists; Nones when `mask` is empty."""
    if mask is None or not mask.any():
        return [None] * x.shape[1], [None] * x.shape[1]
    rows = x[mask]
    return (np.sqrt(np.mean(rows ** 2, axis=0)).tolist(), np.max(np.abs(rows), axis=0).tolist())


def compute(record: RunRecord, settle: float = DEFAULT_SETTLE) -> dict[str, Any]:
    """Metrics of `record` as a JSON-able dict: run data plus {'joints': {name: {key: value}}}."""
    t, onset = record.t, record.fault_onset
    kept = t >= settle
    before = kept if onset is None else kept & (t < onset)
    after = None if onset is None else kept & (t >= onset)
    e = record.qd - record.q
    sync_error = e - np.roll(e, -1, axis=1)     # eps_i of Eq. 19
    values = {}
    values['e_rms_before'], values['e_max_before'] = _column_stats(e, before)
    values['e_rms_after'], values['e_max_after'] = _column_stats(e, after)
    values['sync_max_before'] = _column_stats(sync_error, before)[1]
    values['sync_max_after'] = _column_stats(sync_error, after)[1]
    # A braked period has no true fault torque (no commanded torque acted: NaN, ftc_core.drive):
    # the estimation metrics are taken over the periods the actuators drove.
    driven = None if after is None else after & np.isfinite(record.true_fault_torque).all(axis=1)
    values['est_err_rms'], values['est_err_max'] = _column_stats(
        record.torque_estimate - record.true_fault_torque, driven)
    values['fault_torque_rms'] = _column_stats(record.true_fault_torque, driven)[0]
    values['est_err_rel'] = [err / ref if err is not None and ref else None
                             for err, ref in zip(values['est_err_rms'],
                                                 values['fault_torque_rms'])]
    # a step the controller did not answer (realtime: it took a newer state) has no command
    values['tau_rms'], values['tau_peak'] = _column_stats(
        record.tau_cmd, kept & np.isfinite(record.tau_cmd).all(axis=1))
    values['false_alarm'] = np.any(record.detected & before[:, None], axis=0).tolist()
    delays: list[float | None] = []
    for j in range(len(record.joint_names)):
        hits: list[int] | np.ndarray = ([] if onset is None else
                                        np.flatnonzero(record.detected[:, j] & (t >= onset)))
        delays.append(float(t[hits[0]] - onset) if len(hits) else None)
    values['detection_delay'] = delays
    detected = [(d, j) for j, d in enumerate(delays) if d is not None]
    names = record.joint_names
    faulty = sorted({f.joint for f in record.faults})
    healthy = [j for j in range(len(names)) if j not in faulty]

    def rms_over(joints: list[int]) -> float | None:
        if after is None or not after.any() or not joints:
            return None
        return float(np.sqrt(np.mean(e[after][:, joints] ** 2)))
    excluded_end = ([] if record.excluded is None or not t.size
                    else np.flatnonzero(record.excluded[-1]).tolist())
    return {
        'controller': record.law,
        'dt': record.dt,
        'steps': int(t.size),
        'settle': float(settle),
        'fault_onset': onset,
        'isolated_joint': record.joint_names[min(detected)[1]] if detected else None,
        'joints': {name: {key: values[key][j] for key, _, _ in _ROWS}
                   for j, name in enumerate(record.joint_names)},
        'faults': [_fault_metrics(record, spec) for spec in record.faults],
        'e_rms_after_healthy': rms_over(healthy),
        'e_rms_after_faulty': rms_over(faulty),
        'reconfigured_joints': [names[j] for j in excluded_end],
    }


def _first_at_or_after(t: np.ndarray, flags: np.ndarray, onset: float) -> float | None:
    """t of the first True of `flags` at t >= onset, minus onset; None if none."""
    hits = np.flatnonzero(flags & (t >= onset))
    return float(t[hits[0]] - onset) if hits.size else None


def _fault_metrics(record: RunRecord, spec: FaultSpec) -> dict[str, Any]:
    """The per-fault metrics of the module docstring for one injected FaultSpec."""
    t, j, onset = record.t, spec.joint, spec.start
    det = record.detected
    # when each joint's flag rose at or after the onset (None if it was set just before it)
    k0 = int(np.searchsorted(t, onset))
    rose: list[float | None] = []
    for i in range(det.shape[1]):
        hits = np.flatnonzero(det[k0:, i])
        already = k0 > 0 and det[k0 - 1, i]
        rose.append(None if already or not hits.size else float(t[k0 + hits[0]]))
    rises = [(r, i) for i, r in enumerate(rose) if r is not None]
    rose_j = rose[j]
    delay = None if rose_j is None else float(rose_j - onset)
    expected = EXPECTED_CLASS[spec.kind]
    out = {'kind': spec.kind, 'joint': record.joint_names[j], 'onset': float(onset),
           'detection_delay': delay,
           'isolated': None if rose[j] is None else min(rises)[1] == j,
           'expected_class': expected, 'fault_class': None, 'class_correct': None,
           'classification_delay': None, 'reconfiguration_delay': None}
    if record.fault_class is not None and t.size:
        last = max(0, int(np.searchsorted(t, spec.end)) - 1)     # the fault's last sample
        final = CLASSES[int(record.fault_class[last, j])]
        out.update(fault_class=final, class_correct=final == expected,
                   classification_delay=_first_at_or_after(
                       t, record.fault_class[:, j] != CLASSES.index(NONE), onset))
    if record.excluded is not None:
        out['reconfiguration_delay'] = _first_at_or_after(t, record.excluded[:, j], onset)
    return out


def format_value(value: object) -> str:
    """A metric value as table text: '-' when absent, yes/no, else 4 significant digits."""
    if value is None:
        return '-'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    return f'{value:.4g}'


def format_table(metrics: Mapping[str, Any]) -> str:
    """The metrics of `compute` as a plain-text table, one column per joint."""
    names = list(metrics['joints'])
    onset = metrics['fault_onset']
    header = (f"controller: {metrics['controller'] or '-'}   "
              f"fault onset: {'none' if onset is None else f'{onset:g} s'}   "
              f"settle: {metrics['settle']:g} s   "
              f"isolated joint: {metrics['isolated_joint'] or '-'}")
    rows = [['metric', 'unit', *names]]
    rows += [[label, unit, *(format_value(metrics['joints'][name][key]) for name in names)]
             for key, label, unit in _ROWS]
    widths = [max(len(row[c]) for row in rows) for c in range(len(rows[0]))]
    lines = ['  '.join(cell.ljust(w) if c < 2 else cell.rjust(w)
                       for c, (cell, w) in enumerate(zip(row, widths))).rstrip()
             for row in rows]
    lines.insert(1, '-' * len(lines[0]))
    for f in metrics.get('faults', []):
        lines.append(
            f"{f['kind']} on {f['joint']} from {f['onset']:g} s: detection delay "
            f"{format_value(f['detection_delay'])} s, isolated {format_value(f['isolated'])}, "
            f"class {f['fault_class'] or '-'} (expected {f['expected_class']}, after "
            f"{format_value(f['classification_delay'])} s), reconfigured after "
            f"{format_value(f['reconfiguration_delay'])} s")
    if metrics.get('faults'):
        lines.append(f"RMS |e| after onset: healthy joints "
                     f"{format_value(metrics['e_rms_after_healthy'])} rad, faulty joints "
                     f"{format_value(metrics['e_rms_after_faulty'])} rad")
    return '\n'.join([header] + lines)
