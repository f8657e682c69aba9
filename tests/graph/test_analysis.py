"""Analysis of recorded runs (ftc_bag_tools.bag_reader, ftc_bag_tools.analysis,
scripts/analyze_bag.py) on bags written with the project's own writer from an offline
simulation (tests/graph/bag_factory.py), so that every number has a known answer."""
import csv
import dataclasses
import importlib.util
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ftc_bag_tools.analysis import analyze, compare
from ftc_bag.layout import BagError
from ftc_bag.recovery import recover
from ftc_bag.writing import BagWriter
from ftc_bag_tools.bag_reader import read_bag
from ftc_core import metrics
from ftc_core.run_record import JOINT_FIELDS, RunRecord
from ftc_core.scenario import load_scenario
from ftc_core.simulator import simulate
from ftc_ros_common.exit_codes import EXIT_OK, EXIT_RUN_FAILED, EXIT_USAGE

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bag_factory import ALL_TOPICS, write_bag  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / 'scripts' / 'analyze_bag.py'
DURATION, ONSET, SETTLE = 1.2, 0.6, 0.3
LATE = (100, 101, 250)


def scenario():
    base = load_scenario('exp_single_fault')
    faults = tuple(dataclasses.replace(f, start=ONSET) for f in base.faults)
    return dataclasses.replace(base, duration=DURATION, faults=faults, faults_label='custom')


@pytest.fixture(scope='module')
def sims():
    sc = scenario()
    return sc, {law: simulate(sc, law) for law in ('aftc_ssmc', 'aftc_smc')}


def truncated(rec):
    """The rows a reader gets from a bag of `rec`: all but the final state's (not integrated)."""
    n = rec.t.size - 1
    return RunRecord(t=rec.t[:n], joint_names=rec.joint_names, dt=rec.dt,
                     law=rec.law, fault_onset=rec.fault_onset,
                     detected=rec.detected[:n], fault_class=rec.fault_class[:n],
                     excluded=rec.excluded[:n], faults=rec.faults,
                     **{name: getattr(rec, name)[:n] for name in JOINT_FIELDS})


@pytest.fixture(scope='module')
def bags(sims, tmp_path_factory):
    sc, recs = sims
    root = tmp_path_factory.mktemp('bags')
    out = {}
    for law, rec in recs.items():
        out[law] = root / law
        write_bag(rec, out[law], faults=sc.faults, late_steps=LATE)
    return out


def run_cli(*args):
    """The script as a process (exit code, stdout, stderr as a user sees them)."""
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True,
                          text=True, timeout=60)


def _script():
    spec = importlib.util.spec_from_file_location('analyze_bag', SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def cli(capsys, *args):
    """The script's main() in this process (fast): (exit code, stdout, stderr)."""
    code = _script().main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def raw_messages(bag, topic):
    """{step: message}, first copy of each step, decoded by rosbags alone."""
    from rosbags.highlevel import AnyReader
    out = {}
    with AnyReader([Path(bag)]) as reader:
        cons = [c for c in reader.connections if c.topic == topic]
        for con, _t, raw in reader.messages(connections=cons):
            msg = reader.deserialize(raw, con.msgtype)
            step = round((msg.header.stamp.sec * 1e9 + msg.header.stamp.nanosec) / 2e6)
            out.setdefault(step, msg)
    return out


# ---------------------------------------------------------------------------------------------

def test_bag_reads_back_the_simulated_run_step_by_step(sims, bags):
    _sc, recs = sims
    run = read_bag(bags['aftc_ssmc'])
    want = truncated(recs['aftc_ssmc'])
    rec = run.record
    assert rec.joint_names == want.joint_names and rec.dt == want.dt
    np.testing.assert_array_equal(rec.t, want.t)
    for name in JOINT_FIELDS:
        if name == 'true_fault_torque':    # (sat - applied) rebuilt from two efforts
            np.testing.assert_allclose(rec.true_fault_torque, want.true_fault_torque,
                                       rtol=0, atol=1e-12)
        else:
            np.testing.assert_array_equal(getattr(rec, name), getattr(want, name), err_msg=name)
    np.testing.assert_array_equal(rec.detected, want.detected)
    np.testing.assert_array_equal(rec.fault_class, want.fault_class)   # the classification
    np.testing.assert_array_equal(rec.excluded, want.excluded)         # and reconfiguration
    assert rec.faults == want.faults and len(rec.faults) == 2
    assert np.any(rec.true_fault_torque[rec.t >= ONSET, 1] != 0)
    assert rec.fault_onset == ONSET and rec.law == 'aftc_ssmc'
    assert (run.late_cycles, run.missed_cycles) == (len(LATE), len(LATE))
    # step 0 twice more on the aligned topics the driver and nodes resend: the two joint
    # states, the estimate and the command
    assert run.dropped_duplicates == 2 * 4
    assert run.notes == [] and run.unavailable == set()
    np.testing.assert_array_equal(run.thresholds[1], [3.0, 13.0, 9.0])


def test_a_controller_state_every_10th_step_and_at_changes_reads_as_every_step(sims, tmp_path):
    """The controller's default state_period: the steps between two ControllerStates take
    q_d, dq_d from the trajectory the states name and the exclusions from the state before
    them (sent at every change)."""
    sc, recs = sims
    rec = recs['aftc_ssmc']
    excluded = np.zeros_like(rec.t, dtype=bool)[:, None] & np.zeros(3, dtype=bool)
    excluded[333:, 1] = True                    # a change between two periodic states
    rec = dataclasses.replace(rec, excluded=excluded)
    bag = tmp_path / 'decimated'
    write_bag(rec, bag, faults=sc.faults, late_steps=LATE, state_every=10,
              trajectory=sc.trajectory)
    sent = sorted(raw_messages(bag, '/ftc/controller_state'))
    assert sent == sorted([*range(0, rec.t.size, 10), 333])
    run = read_bag(bag)
    want = truncated(rec)
    np.testing.assert_array_equal(run.record.t, want.t)
    for name in ('qd', 'dqd'):
        np.testing.assert_allclose(getattr(run.record, name), getattr(want, name), rtol=0,
                                   atol=1e-12, err_msg=name)
    np.testing.assert_array_equal(run.record.excluded, want.excluded)
    assert run.notes == [] and run.unavailable == set()
    # without a trajectory named the steps between have no desired state, and the reader says so
    bare = tmp_path / 'decimated_bare'
    write_bag(rec, bare, faults=sc.faults, late_steps=LATE, state_every=10)
    run = read_bag(bare)
    # (the final state is not a row)
    np.testing.assert_array_equal(np.round(run.record.t / rec.dt),
                                  [k for k in sent if k < rec.t.size - 1])
    assert any('without a trajectory preset named' in n for n in run.notes), \
        run.notes


def test_metrics_equal_the_core_on_the_simulation_and_the_raw_messages(sims, bags):
    _sc, recs = sims
    result = analyze(read_bag(bags['aftc_ssmc']), settle=SETTLE)
    core = metrics.compute(truncated(recs['aftc_ssmc']), settle=SETTLE)
    assert result['isolated_joint'] == core['isolated_joint'] == 'joint_2'
    assert result['fault_onset'] == ONSET and result['steps'] == core['steps']
    assert result['late_cycles'] == len(LATE) and result['absent'] == []
    for joint, values in core['joints'].items():
        for key, value in values.items():
            got = result['joints'][joint][key]
            if value is None or isinstance(value, bool):
                assert got == value, (joint, key)
            else:
                assert got == pytest.approx(value, rel=1e-12, abs=1e-15), (joint, key)
    # by hand from the messages: RMS of qd - q after the onset, peak |tau_cmd|
    true = raw_messages(bags['aftc_ssmc'], '/sim/true_joint_states')
    desired = raw_messages(bags['aftc_ssmc'], '/ftc/controller_state')
    command = raw_messages(bags['aftc_ssmc'], '/joint_torque_command')
    rows = [k for k in sorted(desired) if k + 1 in true]          # the integrated steps
    after = [k for k in rows if k * 0.002 >= ONSET]
    e = np.array([desired[k].desired_position - true[k].position for k in after])
    rms = np.sqrt(np.mean(e ** 2, axis=0))
    kept = [k for k in rows if k * 0.002 >= SETTLE]
    peak = np.max(np.abs([command[k].effort for k in kept]), axis=0)
    for j, joint in enumerate(('joint_1', 'joint_2', 'joint_3')):
        assert result['joints'][joint]['e_rms_after'] == pytest.approx(rms[j], rel=1e-12)
        assert result['joints'][joint]['tau_peak'] == pytest.approx(peak[j], rel=1e-15)
    assert result['joints']['joint_2']['detection_delay'] > 0


def test_comparison_is_later_over_first(bags):
    results = [analyze(read_bag(bags[law]), SETTLE) for law in ('aftc_smc', 'aftc_ssmc')]
    (entry,) = compare(results)
    assert entry['label'] == 'AFTC-SSMC / AFTC-SMC'
    first, later = results[0]['joints']['joint_2'], results[1]['joints']['joint_2']
    assert entry['joints']['joint_2']['e_rms_after'] == pytest.approx(
        later['e_rms_after'] / first['e_rms_after'])
    assert 'false_alarm' not in entry['joints']['joint_2']


def test_a_missing_topic_makes_its_metrics_absent_with_a_note(sims, tmp_path, capsys):
    sc, recs = sims
    rec = recs['aftc_ssmc']
    bag = tmp_path / 'no_estimate'
    write_bag(rec, bag, faults=sc.faults,
              topics=[t for t in ALL_TOPICS if t not in ('/ftc/fault_estimate',
                                                         '/joint_torque_command')])
    run = read_bag(bag)
    result = analyze(run, SETTLE)
    notes = '\n'.join(result['notes'])
    assert 'no /ftc/fault_estimate: no fault estimation or detection metrics' in notes
    assert 'no /joint_torque_command: no torque metrics' in notes
    for values in result['joints'].values():
        for key in ('est_err_rms', 'est_err_max', 'est_err_rel', 'detection_delay',
                    'false_alarm', 'tau_rms', 'tau_peak'):
            assert values[key] is None, key
    assert result['isolated_joint'] is None
    assert {'est_err_rms', 'detection_delay', 'tau_peak'} <= set(result['absent'])
    core = metrics.compute(truncated(rec), settle=SETTLE)
    assert result['joints']['joint_2']['e_rms_after'] == pytest.approx(
        core['joints']['joint_2']['e_rms_after'], rel=1e-12)
    assert result['joints']['joint_2']['fault_torque_rms'] == pytest.approx(
        core['joints']['joint_2']['fault_torque_rms'], rel=1e-12)
    # and the text report says it
    code, out, err = cli(capsys, bag, '--settle', SETTLE)
    assert code == 0, err
    assert 'note: no /ftc/fault_estimate' in out and 'absent metrics:' in out


def test_a_bag_without_desired_states_is_an_error(sims, tmp_path):
    bag = tmp_path / 'no_desired'
    write_bag(sims[1]['aftc_ssmc'], bag,
              topics=[t for t in ALL_TOPICS if t != '/ftc/controller_state'])
    with pytest.raises(BagError, match='/ftc/controller_state'):
        read_bag(bag)


def test_the_desired_states_of_an_older_bag_come_from_their_own_topic(sims, tmp_path):
    """A bag of the graph before ControllerState carried q_d, dq_d: /desired_joint_states."""
    rec = sims[1]['aftc_ssmc']
    bag = tmp_path / 'older'
    write_bag(rec, bag, topics=[t for t in ALL_TOPICS if t != '/ftc/controller_state']
              + ['/desired_joint_states'])
    run = read_bag(bag)
    rows = run.record.t.size
    assert rows == rec.t.size - 1
    np.testing.assert_array_equal(run.record.qd, rec.qd[:rows])
    np.testing.assert_array_equal(run.record.dqd, rec.dqd[:rows])


def _cut(src, dst, fraction=0.5):
    shutil.copytree(src, dst)
    (mcap,) = dst.glob('*.mcap')
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(len(data) * fraction)])


@pytest.mark.parametrize('case', ['truncated', 'not_a_bag', 'missing', 'garbage'])
def test_unreadable_paths_give_bag_error_and_exit_code_2_with_one_line(bags, tmp_path, case,
                                                                     capsys):
    path = tmp_path / case
    if case == 'truncated':
        _cut(bags['aftc_ssmc'], path)
    elif case == 'not_a_bag':
        path.mkdir()
        (path / 'notes.txt').write_text('hello')
    elif case == 'garbage':
        shutil.copytree(bags['aftc_ssmc'], path)
        (mcap,) = path.glob('*.mcap')
        mcap.write_bytes(b'not an mcap file at all' * 100)
    with pytest.raises(BagError):
        read_bag(path)
    if case == 'truncated':     # once as a process: exit status and no traceback
        proc = run_cli(bags['aftc_ssmc'], path)
        code, out, err = proc.returncode, proc.stdout, proc.stderr
    else:
        code, out, err = cli(capsys, bags['aftc_ssmc'], path)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('analyze_bag: ') and str(path) in lines[0]
    assert out == ''


def test_a_bag_of_a_killed_recorder_reads_after_ftc_bag_recover(sims, tmp_path):
    sc, recs = sims
    live = tmp_path / 'live'
    writer = write_bag(recs['aftc_ssmc'], live, faults=sc.faults, close=False)
    killed = tmp_path / 'killed'
    shutil.copytree(live, killed)          # what a SIGKILL leaves: no summary, no footer
    writer.close()
    with pytest.raises(BagError):
        read_bag(killed)
    report = recover(killed)
    assert not report.complete and report.messages > 0
    got, want = read_bag(killed).record, read_bag(live).record
    np.testing.assert_array_equal(got.q, want.q)
    np.testing.assert_array_equal(got.torque_estimate, want.torque_estimate)
    assert got.fault_onset == ONSET


def test_cli_json_csv_and_plots(bags, tmp_path, capsys):
    out_csv = tmp_path / 'm.csv'
    figs = tmp_path / 'figs'
    code, out, err = cli(capsys, bags['aftc_smc'], bags['aftc_ssmc'], '--json', '--csv',
                         out_csv, '--plot', figs, '--settle', SETTLE)
    assert code == EXIT_RUN_FAILED, err     # the bags have missed (braked) periods
    doc = json.loads(out)
    assert [b['label'] for b in doc['bags']] == ['AFTC-SMC', 'AFTC-SSMC']
    for b in doc['bags']:
        assert b['fault_onset'] == ONSET and b['settle'] == SETTLE
        assert b['late_cycles'] == len(LATE) and b['missed_cycles'] == len(LATE)
        assert b['verdict']['failed'] and f'{len(LATE)} missed' in b['verdict']['line']
        assert f"analyze_bag: {b['bag']}: verdict: RUN FAILED" in err
        assert set(b['joints']) == {'joint_1', 'joint_2', 'joint_3'}
        assert set(b['joints']['joint_2']) == {k for k, _, _ in metrics.ROWS}
    assert doc['comparison'][0]['label'] == 'AFTC-SSMC / AFTC-SMC'
    assert 'analysed 2 bag(s)' in err and 's of wall time' in err
    rows = list(csv.DictReader(out_csv.open()))
    row = next(r for r in rows if r['label'] == 'AFTC-SSMC' and r['joint'] == 'joint_2'
               and r['metric'] == 'e_rms_after')
    assert float(row['value']) == doc['bags'][1]['joints']['joint_2']['e_rms_after']
    assert row['unit'] == 'rad'
    assert any(r['unit'] == 'ratio' for r in rows)
    names = {'fault_estimation.png', 'tracking_error.png', 'sync_error.png', 'torque.png'}
    assert set(doc['figures']) == names
    for name in names:
        data = (figs / name).read_bytes()
        assert data.startswith(b'\x89PNG') and len(data) > 10_000


# ---------------------------------------------------------------------------------------------
# Verdicts, errors in words, figures (what a new user reads and sees)

def _one_stderr_line(proc):
    assert 'Traceback' not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    return lines[0]


def test_verdict_ok_ended_early_and_degraded(sims, tmp_path):
    sc, recs = sims
    rec = recs['aftc_ssmc']
    planned = {'duration': float(rec.t[-1])}
    ok, early, degraded = tmp_path / 'ok', tmp_path / 'early', tmp_path / 'degraded'
    write_bag(rec, ok, faults=sc.faults, metadata=planned)
    write_bag(rec, early, faults=sc.faults, metadata={'duration': 40.0}, finished=False)
    late = tuple(range(200, 200 + int(0.02 * rec.t.size)))      # 2 % of the periods
    write_bag(rec, degraded, faults=sc.faults, metadata=planned, late_steps=late)

    proc = run_cli(ok)
    assert proc.returncode == EXIT_OK and proc.stderr == '', proc.stderr
    assert f'verdict: ok ({rec.t.size - 1} periods, 0 late, 0 missed' in proc.stdout

    proc = run_cli(early)
    assert proc.returncode == EXIT_RUN_FAILED
    line = [l for l in proc.stderr.splitlines() if 'verdict' in l]
    assert line == [f'analyze_bag: {early}: verdict: RUN FAILED: ended early, at '
                    f'{(rec.t.size - 1) * rec.dt:g} s of a planned 40 s ({rec.t.size - 1} '
                    'periods, 0 late, 0 missed (braked))'], proc.stderr
    assert 'verdict: RUN FAILED: ended early' in proc.stdout and 'Traceback' not in proc.stderr

    proc = run_cli(degraded)
    assert proc.returncode == EXIT_RUN_FAILED and 'Traceback' not in proc.stderr
    assert f'{len(late)} missed period(s): the brakes were engaged' in proc.stdout
    assert 'periods (limit 1 %)' in proc.stdout


def test_repeated_copies_are_explained_where_they_are_printed(bags):
    proc = run_cli(bags['aftc_ssmc'])
    assert 'resent copies dropped' not in proc.stdout
    assert ('note: 8 repeated copies of a step ignored (the driver resends the state it waits '
            'on') in proc.stdout


@pytest.mark.parametrize('case', ['magic_only', 'cut_in_summary'])
def test_a_damaged_mcap_file_is_one_line_naming_the_file_and_what_is_wrong(bags, tmp_path, case):
    path = tmp_path / case
    shutil.copytree(bags['aftc_ssmc'], path)
    (mcap,) = path.glob('*.mcap')
    data = mcap.read_bytes()
    # magic only: rosbags fails on `ord()` of the empty read; a cut in the summary section
    # (the footer kept): a truncated record
    mcap.write_bytes(data[:8] if case == 'magic_only' else data[:-200] + data[-37:])
    proc = run_cli(path)
    assert proc.returncode == EXIT_USAGE and proc.stdout == ''
    line = _one_stderr_line(proc)
    assert line.startswith(f'analyze_bag: {mcap}: cannot read the bag: ')
    assert 'truncated or its index is damaged' in line and 'ord()' not in line


def test_figures_keep_both_laws_visible_and_the_bands_in_range(bags, tmp_path):
    from ftc_bag_tools.figures import figures
    runs = [read_bag(bags[law]) for law in ('aftc_smc', 'aftc_ssmc')]
    results = [analyze(run, SETTLE) for run in runs]
    made = dict(figures(runs, results))
    lower, upper = runs[0].thresholds
    for name in ('fault_estimation', 'torque'):
        fig = made[name]
        for j, ax in enumerate(fig.axes):
            lines = {line.get_label(): line for line in ax.get_lines()}
            if name == 'fault_estimation':
                first, second = lines['estimate (AFTC-SMC)'], lines['estimate (AFTC-SSMC)']
                lo, hi = ax.get_ylim()
                assert lo < lower[j] and upper[j] < hi, (j, ax.get_ylim(), lower[j], upper[j])
            else:
                first, second = lines['AFTC-SMC'], lines['AFTC-SSMC']
            assert len(first.get_ydata()) == len(second.get_ydata()) == runs[0].record.t.size
            # the one drawn first is wider, so it shows around the one on top of it
            assert first.get_linewidth() > 1.5 * second.get_linewidth()
            assert first.get_color() != second.get_color()
            assert ax.get_legend() is None            # one legend, below the panels
        (legend,) = fig.legends
        fig.canvas.draw()
        bottom = min(ax.get_position().y0 for ax in fig.axes)
        assert legend.get_window_extent().transformed(fig.transFigure.inverted()).y1 <= bottom
    # a start-up peak above the range is said on its panel
    tau = made['torque']
    clipped = [t.get_text() for ax in tau.axes for t in ax.texts]
    peaks = np.max(np.abs(runs[0].record.tau_cmd), axis=0)
    beyond = 0
    for ax, peak in zip(tau.axes, peaks):
        lo, hi = ax.get_ylim()
        if peak > max(abs(lo), abs(hi)):
            beyond += 1
            assert any(t.get_text().startswith('off-scale: ') and t.get_text().endswith(
                '(clipped)') for t in ax.texts), clipped
        else:
            assert not ax.texts, clipped
    assert beyond, 'no start-up peak off-scale in these runs: the check checked nothing'


def test_figure_formats_and_resolution(bags, tmp_path):
    import struct
    proc = run_cli(bags['aftc_ssmc'], '--plot', tmp_path / 'svg', '--format', 'svg')
    assert proc.returncode == EXIT_RUN_FAILED and 'Traceback' not in proc.stderr
    svg = tmp_path / 'svg' / 'fault_estimation.svg'
    assert svg.read_text().lstrip().startswith('<?xml') and '<svg' in svg.read_text()
    proc = run_cli(bags['aftc_ssmc'], '--plot', tmp_path / 'png', '--format', 'pdf')
    assert (tmp_path / 'png' / 'torque.pdf').read_bytes().startswith(b'%PDF')
    proc = run_cli(bags['aftc_ssmc'], '--plot', tmp_path / 'png')
    width, height = struct.unpack('>II', (tmp_path / 'png' / 'torque.png').read_bytes()[16:24])
    assert width >= 1500 and height >= 1500
    proc = run_cli(bags['aftc_ssmc'], '--format', 'tiff')
    assert proc.returncode == EXIT_USAGE and "invalid choice: 'tiff'" in _one_stderr_line(proc)


# ---------------------------------------------------------------------------------------------
# A real recorded graph run (lockstep): the bag gives the offline simulator's record

GRAPH_DURATION = 1.0
GRAPH_TOPICS = ('/sim/true_joint_states', '/joint_states', '/joint_torque_command',
                '/ftc/fault_estimate', '/ftc/active_faults', '/ftc/controller_state',
                '/sim/driver_status')


def test_a_recorded_lockstep_graph_run_reads_as_the_offline_simulation(start_graph, tmp_path):
    from fara_bringup.graph import GRAPH_NODES
    from fara_bringup.scenario_params import graph_parameters
    base = load_scenario('exp_single_fault')
    sc = dataclasses.replace(base, duration=GRAPH_DURATION, faults_label='custom',
                             faults=tuple(dataclasses.replace(f, start=0.5) for f in base.faults))
    params = graph_parameters(sc, 'aftc_ssmc', workdir=tmp_path)
    params['driver']['duration'] = GRAPH_DURATION
    bag = tmp_path / 'graph_bag'
    params['recorder'] = {'output': str(bag), 'metadata': json.dumps({'controller': 'aftc_ssmc'})}
    graph = start_graph(clock_mode='lockstep', nodes=GRAPH_NODES + ('recorder',), params=params,
                        autostart=False)
    graph.wait_ready(timeout=60)
    graph.wait_recording(GRAPH_TOPICS)     # recorded, every publisher matched
    graph.begin()
    graph.wait_for_status(lambda s: s.finished, timeout=60, what='the end of the 1 s run')
    graph.flush_recording()                # the answers to the final state are in the bag
    assert graph.processes['recorder'].stop() == 0
    run = read_bag(bag)
    sim = simulate(sc, 'aftc_ssmc')
    rec = run.record
    # Rows 0..N-1 (the final state N is not a row); the controller publishes the desired state
    # of step 0 once, when it first answers the held state 0, which can be before the recorder
    # joined (a repeated state is answered with the cached torque only): then row 0 is missing.
    # (wait_recording now also waits until each per-step topic has reached the recorder once,
    # i.e. its writer matched the recorder: before, the rows once began at step 3 and the first
    # estimates of another run were missing.)
    # What is asserted is the equality of every recorded step with the simulator.
    steps = np.round(rec.t / sc.dt).astype(int)
    assert steps[-1] == sim.t.size - 1 and steps[0] <= 10, run.notes
    np.testing.assert_array_equal(steps, np.arange(steps[0], sim.t.size))
    for name in ('q', 'qd', 'tau_cmd', 'tau_applied', 'torque_estimate', 'true_fault_torque'):
        np.testing.assert_allclose(getattr(rec, name), getattr(sim, name)[steps], rtol=0,
                                   atol=1e-9, err_msg=name)
    assert rec.fault_onset == 0.5 and rec.law == 'aftc_ssmc'
    np.testing.assert_array_equal(rec.fault_class, sim.fault_class[steps])
    assert rec.faults == sim.faults
    assert run.late_cycles == 0 and run.missed_cycles == 0
    result = analyze(run, SETTLE)
    core = metrics.compute(sim, settle=SETTLE)
    assert result['joints']['joint_2']['e_rms_after'] == pytest.approx(
        core['joints']['joint_2']['e_rms_after'], rel=1e-6)


def test_braked_periods_keep_the_estimation_metrics_defined(sims, tmp_path):
    """A realtime bag with braked periods (effort NaN): the estimation metrics leave them out (as
    the core's metrics do on the same record) and a note says so."""
    sc, recs = sims
    sim = recs['aftc_ssmc']
    rec = dataclasses.replace(sim, true_fault_torque=sim.true_fault_torque.copy())
    braked = np.arange(400, 420)                      # after the onset (step 300)
    rec.true_fault_torque[braked - 1] = np.nan        # the effort of state k is NaN
    bag = tmp_path / 'degraded'
    write_bag(rec, bag, faults=sc.faults, metadata={'trajectory': sc.trajectory,
                                                     'controller': 'aftc_ssmc', 'dt': rec.dt})
    full = analyze(read_bag(bag), SETTLE)
    notes = '\n'.join(full['notes'])
    assert f'{braked.size} braked period(s)' in notes, notes
    j2 = full['joints']['joint_2']
    assert j2['est_err_rms'] is not None and np.isfinite(j2['est_err_rms'])
    core = metrics.compute(truncated(rec), settle=SETTLE)
    assert j2['est_err_rms'] == pytest.approx(core['joints']['joint_2']['est_err_rms'], rel=1e-12)
    assert 'est_err_rms' not in full['absent']


def test_a_bag_recorded_under_a_namespace_analyses_as_one_at_the_root(sims, bags, tmp_path):
    """The same run written under /arm1 (/arm1/joint_states, ...: a graph launched with
    --namespace /arm1) reads into the same record and the same analysis as at the root; a bag
    holding two graphs' topics (two namespaces) is refused, naming them."""
    sc, recs = sims
    bag = tmp_path / 'arm1'
    write_bag(recs['aftc_ssmc'], bag, faults=sc.faults, late_steps=LATE, namespace='/arm1')
    at_root, under = read_bag(bags['aftc_ssmc']), read_bag(bag)
    for name in JOINT_FIELDS:
        np.testing.assert_array_equal(getattr(under.record, name), getattr(at_root.record, name),
                                      err_msg=name)
    assert under.record.faults == at_root.record.faults
    assert (under.late_cycles, under.notes) == (at_root.late_cycles, at_root.notes)
    strip = ('bag', 'label', 'read_time')     # the path and the time taken differ, nothing else
    assert {k: v for k, v in analyze(under).items() if k not in strip} == \
        {k: v for k, v in analyze(at_root).items() if k not in strip}

    two = tmp_path / 'two'
    writer = BagWriter(two)
    writer.open()
    for ns in ('/arm1', '/arm2'):
        writer.add_topic(f'{ns}/joint_states', 'sensor_msgs/msg/JointState', [])
    writer.close()
    with pytest.raises(BagError, match=r'several namespaces \(/arm1, /arm2\)'):
        read_bag(two)
