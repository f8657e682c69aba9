"""Metrics of recorded runs (`ftc_core.metrics.compute` of each bag's RunRecord) and comparisons.

`analyze(run, settle)` -> a JSON-able dict: the metrics of compute (per joint: RMS and max
tracking error before and after the fault onset, max synchronisation error, fault-estimation
error against the true fault, detection delay, torque RMS and peak; the isolated joint), plus
what the bag says beyond the record (late and missed cycles of the driver, steps, notes, and the
run's verdict, `ftc_core.run_verdict` on the last recorded /sim/driver_status: did the run last
its planned duration, the metadata's `duration`, with a healthy loop; None without a status). A
metric whose inputs the bag lacks is None ("absent"), and the bag's notes say why in one line:

    tracking, synchronisation    q (true, else encoder) and qd: always there (else BagError)
    estimation error             torque_estimate (/ftc/fault_estimate) and true_fault_torque
                                 (/sim/true_joint_states and /joint_states)
    detection, isolated joint    detected (/ftc/fault_estimate)
    torque                       tau_cmd (/joint_torque_command)
    before / after the onset     fault onset (/ftc/active_faults); without it all is "before"

`compare(results)` -> the second and later bags as ratios to the first, per joint and metric
(e.g. "AFTC-SSMC / AFTC-SMC": below 1 means the later bag has the smaller value).
`format_report`, `csv_rows` give the same numbers as text tables and CSV rows.
"""
import math

from ftc_core import metrics
from ftc_core.plots import law_name
from ftc_core.run_verdict import run_verdict

from ftc_bag_tools.bag_reader import BagRun

# per-joint metric -> the RunRecord columns it is computed from
INPUTS = {
    'e_rms_before': ('q', 'qd'), 'e_max_before': ('q', 'qd'),
    'e_rms_after': ('q', 'qd'), 'e_max_after': ('q', 'qd'),
    'sync_max_before': ('q', 'qd'), 'sync_max_after': ('q', 'qd'),
    'est_err_rms': ('torque_estimate', 'true_fault_torque'),
    'est_err_max': ('torque_estimate', 'true_fault_torque'),
    'fault_torque_rms': ('true_fault_torque',),
    'est_err_rel': ('torque_estimate', 'true_fault_torque'),
    'detection_delay': ('detected',),
    'false_alarm': ('detected',),
    'tau_rms': ('tau_cmd',), 'tau_peak': ('tau_cmd',),
}
UNITS = {key: unit for key, _, unit in metrics.ROWS}
LABELS = {key: label for key, label, _ in metrics.ROWS}


def _absent(value):
    return value is None or (isinstance(value, float) and not math.isfinite(value))


def analyze(run: BagRun, settle=metrics.DEFAULT_SETTLE):
    """Metrics of one bag (see the module docstring)."""
    rec = run.record
    result = metrics.compute(rec, settle=settle)
    absent = set()      # blanked for want of data (not a None of compute: never detected...)
    for values in result['joints'].values():
        for key, inputs in INPUTS.items():
            if (values[key] is not None and _absent(values[key])) \
                    or any(c in run.unavailable for c in inputs):
                values[key] = None
                absent.add(key)
    if 'detected' in run.unavailable:
        result['isolated_joint'] = None
    absent = [key for key, _, _ in metrics.ROWS if key in absent]
    verdict = None
    if run.last_step is not None:
        planned = run.metadata.get('duration')
        v = run_verdict(run.last_step, run.late_cycles, run.missed_cycles, run.finished,
                        planned if isinstance(planned, (int, float)) else None, rec.dt)
        verdict = {'failed': v.failed, 'reasons': list(v.reasons), 'line': v.line()}
    result.update({
        'bag': str(run.path),
        'label': law_name(rec.law) or run.path.name,
        'first_step': run.first_step,
        'start_time': float(rec.t[0]),
        'end_time': float(rec.t[-1]),
        'late_cycles': run.late_cycles,
        'missed_cycles': run.missed_cycles,
        'dropped_duplicates': run.dropped_duplicates,
        'verdict': verdict,
        'absent': absent,
        'notes': list(run.notes),
        'topics': dict(run.topics),
        'metadata': dict(run.metadata),
        'read_time': run.read_time,
    })
    return result


def _labels(results):
    """Display labels, with the bag's name added where two bags share one."""
    labels = [r['label'] for r in results]
    return [f'{lab} ({r["bag"].rstrip("/").split("/")[-1]})' if labels.count(lab) > 1 else lab
            for lab, r in zip(labels, results)]


def compare(results):
    """Each later bag against the first: {'label', 'bag', 'reference', 'joints': {joint:
    {metric: ratio}}, 'late_cycles': (later, first)}; a ratio is None when either value is
    absent or the first is 0, and boolean metrics are not compared."""
    if len(results) < 2:
        return []
    labels = _labels(results)
    ref = results[0]
    out = []
    for label, res in zip(labels[1:], results[1:]):
        joints = {}
        for joint, values in res['joints'].items():
            base = ref['joints'].get(joint)
            if base is None:
                continue
            joints[joint] = {}
            for key, value in values.items():
                if key == 'false_alarm':
                    continue
                b = base.get(key)
                joints[joint][key] = (value / b if isinstance(value, float)
                                      and isinstance(b, float) and b != 0.0 else None)
        out.append({'label': f'{label} / {labels[0]}', 'bag': res['bag'],
                    'reference': ref['bag'], 'joints': joints})
    return out


def _table(rows):
    widths = [max(len(row[c]) for row in rows) for c in range(len(rows[0]))]
    lines = ['  '.join(cell.ljust(w) if c < 2 else cell.rjust(w)
                       for c, (cell, w) in enumerate(zip(row, widths))).rstrip() for row in rows]
    lines.insert(1, '-' * len(lines[0]))
    return lines


def format_bag(result):
    """One bag: where it comes from, the metrics table of ftc_core.metrics, the verdict line
    (with the driver's late and missed periods) and the notes."""
    lines = [f"== {result['bag']}: {result['label']}, {result['steps']} steps "
             f"(t = {result['start_time']:g} .. {result['end_time']:g} s, dt = "
             f"{result['dt'] * 1e3:g} ms)",
             metrics.format_table(result)]
    verdict = result['verdict']
    lines.append(verdict['line'] if verdict else
                 'verdict: unknown (no /sim/driver_status in the bag)')
    if result['dropped_duplicates']:
        lines.append(f"note: {result['dropped_duplicates']} repeated copies of a step ignored "
                     '(the driver resends the state it waits on and the nodes answer each copy; '
                     'the first copy of each step is used)')
    lines += [f'note: {note}' for note in result['notes']]
    if result['absent']:
        lines.append('absent metrics: ' + ', '.join(result['absent']))
    return '\n'.join(lines)


def format_comparison(entry):
    names = list(entry['joints'])
    rows = [['metric (ratio)', 'unit', *names]]
    keys = [key for key, _, _ in metrics.ROWS if key != 'false_alarm']
    cell = metrics.format_value
    rows += [[LABELS[key], '-', *(cell(entry['joints'][n].get(key)) for n in names)]
             for key in keys]
    return '\n'.join([f"== comparison {entry['label']} (< 1: smaller in the later bag)"]
                     + _table(rows))


def format_report(results, comparison):
    parts = [format_bag(r) for r in results] + [format_comparison(c) for c in comparison]
    return '\n\n'.join(parts)


CSV_HEADER = ('bag', 'label', 'joint', 'metric', 'unit', 'value')


def csv_rows(results, comparison):
    """Rows of (bag, label, joint, metric, unit, value): every per-joint metric of every bag,
    the run values (joint ''), then the comparison ratios (unit 'ratio'); absent = ''."""
    def text(value):
        if value is None:
            return ''
        if isinstance(value, bool):
            return 'true' if value else 'false'
        return repr(value) if isinstance(value, float) else str(value)

    rows = []
    for r in results:
        for key, unit in (('steps', '-'), ('fault_onset', 's'), ('settle', 's'),
                          ('isolated_joint', '-'), ('late_cycles', '-'),
                          ('missed_cycles', '-')):
            rows.append((r['bag'], r['label'], '', key, unit, text(r[key])))
        for joint, values in r['joints'].items():
            rows += [(r['bag'], r['label'], joint, key, UNITS[key], text(value))
                     for key, value in values.items()]
    for c in comparison:
        for joint, values in c['joints'].items():
            rows += [(c['bag'], c['label'], joint, key, 'ratio', text(value))
                     for key, value in values.items()]
    return rows
