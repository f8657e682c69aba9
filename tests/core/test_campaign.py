"""Fault campaigns (the package ftc_core.campaign, scripts/campaign.py): cases and ids, the table, local and
Dask execution giving the same table, resume after an interruption, diverged and failed cases."""
import importlib.util
import math
import sqlite3
from pathlib import Path

import pytest

from ftc_core import metrics
from ftc_core.campaign import (COLUMN_NAMES, COLUMNS, OUTCOME_TIMING, CampaignError,
                               ResultTable, load_campaign, read_csv, run_campaign,
                               summary_markdown)
from ftc_core.campaign import runner
from ftc_core.capacity import capacity_ratio, needed_torque
from ftc_core.scenario import load_scenario
from ftc_core.simulator import simulate

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / 'scripts' / 'campaign.py'


def tiny(**changes):
    """8 cases of 1.5 s at 500 Hz: bias 30 N m / loss 0.5 on joint 2 from 0.75 s, payload 0 or
    1 kg, AFTC-SMC and AFTC-SSMC."""
    d = {'name': 'tiny', 'description': 'a tiny campaign for the tests',
         'base': 'exp_single_fault', 'overrides': {'duration': 1.5}, 'settle': 0.5,
         'axes': {'kind': ['bias', 'loss_of_effectiveness'], 'joint': [2],
                  'magnitude': {'bias': [30.0], 'loss_of_effectiveness': [0.5]},
                  'onset': [0.75], 'payload_mass': [0.0, 1.0],
                  'controller': ['aftc_smc', 'aftc_ssmc']}}
    d.update(changes)
    return d


def comparable(rows):
    """The rows without the columns that say when and where a case ran."""
    return [{k: v for k, v in r.items() if k not in OUTCOME_TIMING} for r in rows]


def sqlite_rows(out):
    db = sqlite3.connect(Path(out) / 'results.sqlite')
    try:
        cur = db.execute('SELECT * FROM cases ORDER BY case_index')
        return [dict(zip([c[0] for c in cur.description], r)) for r in cur]
    finally:
        db.close()


@pytest.fixture(scope='module')
def local_run(tmp_path_factory):
    out = tmp_path_factory.mktemp('local')
    run = run_campaign(tiny(), out, jobs=2, progress=False)
    run.table.close()
    return out, run


# -- cases and ids -------------------------------------------------------------------------------
def test_grid_cases_ids_and_resolved_scenarios():
    camp = load_campaign(tiny())
    assert len(camp.cases) == 8
    assert [c.index for c in camp.cases] == list(range(8))
    assert len({c.id for c in camp.cases}) == 8
    # stable: same inputs, same id, whatever the number format or the campaign's name
    again = load_campaign(tiny(name='other', axes=dict(
        tiny()['axes'], magnitude={'bias': [30], 'loss_of_effectiveness': [0.5]})))
    assert [c.id for c in again.cases] == [c.id for c in camp.cases]
    changed = load_campaign(tiny(settle=0.4))
    assert not {c.id for c in changed.cases} & {c.id for c in camp.cases}
    first = camp.cases[0]
    assert first.inputs['fault_kind'] == 'bias' and first.inputs['controller'] == 'aftc_smc'
    assert first.inputs['fault_joint'] == 'joint_2' and first.inputs['payload_mass'] == 0.0
    sc = load_scenario(first.scenario)
    assert sc.laws == ('aftc_smc',) and sc.duration == 1.5 and sc.dt == 0.002
    assert sc.model_error.payload_mass == 0.0 and sc.model_error.friction_scale == 2.0
    (fault,) = sc.faults
    assert (fault.kind, fault.joint, fault.start, fault.amplitude) == ('bias', 1, 0.75, 30.0)


def test_random_mode_is_seeded_extends_and_crosses_the_controllers():
    def random(count, seed=3):
        return load_campaign(tiny(mode='random', sample={'count': count, 'seed': seed}, axes={
            'kind': ['bias', 'loss_of_effectiveness', 'lock_in_place'], 'joint': [1, 2, 3],
            'magnitude': {'bias': {'min': 10.0, 'max': 100.0, 'log': True},
                          'loss_of_effectiveness': {'min': 0.1, 'max': 0.9}},
            'onset': {'min': 0.5, 'max': 1.0}, 'controller': ['aftc_smc', 'aftc_ssmc']}))
    a, b, more = random(6), random(6), random(9)
    assert [c.id for c in a.cases] == [c.id for c in b.cases]
    assert [c.id for c in more.cases][:len(a.cases)] == [c.id for c in a.cases]
    assert len(a.cases) == 12 and len(a.cases) + a.dropped_duplicates == 12
    assert [c.inputs['controller'] for c in a.cases[:2]] == ['aftc_smc', 'aftc_ssmc']
    assert {c.id for c in random(6, seed=4).cases} != {c.id for c in a.cases}
    for c in a.cases:
        if c.inputs['fault_kind'] == 'bias':
            assert 10.0 <= c.inputs['fault_magnitude'] <= 100.0
        assert 0.5 <= c.inputs['fault_onset'] <= 1.0


@pytest.mark.parametrize('changes, message', [
    ({'axes': {'kind': ['leak']}}, "axes.kind: unknown value 'leak'"),
    ({'axes': {'joint': [4]}}, 'axes.joint[0]: unknown joint 4'),
    ({'axes': {'kind': ['loss_of_effectiveness'], 'magnitude': [1.5]}},
     'loss_of_effectiveness must stay in [-1, 1]'),
    ({'axes': {'gains': ['nope']}}, 'axes.gains[0]'),
    ({'axes': {'magnitude': {'min': 1.0, 'max': 2.0}}}, 'a grid range needs num'),
    ({'overrides': {'faults': 'eq50'}}, 'overrides: unknown key(s) faults'),
    ({'colour': 'red'}, 'unknown key(s) colour'),
    ({'base': 'no_such_scenario'}, "base: no scenario 'no_such_scenario'"),
])
def test_a_bad_campaign_is_refused_naming_the_key(changes, message):
    with pytest.raises(CampaignError, match=None) as err:
        load_campaign(tiny(**changes))
    assert message in str(err.value)


def test_presets_load_and_paper_sim3_is_simulation_3():
    default = load_campaign('default')
    assert 2000 <= len(default.cases) <= 3000      # a map of thousands of cases
    sim3 = load_campaign('paper_sim3')
    assert len(sim3.cases) == 15
    case = next(c for c in sim3.cases if c.inputs['fault_magnitude'] == 0.9
                and c.inputs['controller'] == 'aftc_ssmc')
    got = load_scenario(case.scenario)
    want = load_scenario('sim3_loe_sweep').resolve('C3 rho2 = 0.9 our limits')
    assert sorted(got.faults, key=repr) == sorted(want.faults, key=repr)
    assert got.actuator_limits       # the campaign locates the boundary of our arm's actuators
    for key in ('dt', 'duration', 'trajectory', 'gains', 'encoder', 'model_error', 'substeps',
                'actuator_limits'):
        assert getattr(got, key) == getattr(want, key), key


# -- the table -----------------------------------------------------------------------------------
def test_tiny_campaign_end_to_end_on_two_local_workers(local_run):
    out, run = local_run
    assert (run.total, run.ran, run.skipped, run.interrupted) == (8, 8, 0, False)
    rows = sqlite_rows(out)
    assert len(rows) == 8 and all(r['status'] == 'ok' for r in rows)
    assert comparable(read_csv(out / 'results.csv')) == comparable(rows)
    assert len({r['worker'] for r in rows}) == 2          # both processes worked
    # every metric of the core is in the row, per joint
    camp = load_campaign(tiny())
    rec = simulate(camp.cases[3].scenario)
    m = metrics.compute(rec, settle=0.5)
    row = rows[3]
    for joint, values in m['joints'].items():
        for key, value in values.items():
            assert row[f'{key}_{joint}'] == (int(value) if isinstance(value, bool) else value)
    assert row['e_rms_after_all'] == pytest.approx(math.sqrt(sum(
        v['e_rms_after'] ** 2 for v in m['joints'].values()) / 3), rel=1e-15)
    # the fault's capacity ratio against the case's fault-free twin (ftc_core.capacity)
    ratio = capacity_ratio(rec.faults, needed_torque(camp.cases[3].scenario))[1]
    assert row['capacity_ratio'] == ratio and 0 < ratio < 1 and row['beyond_capacity'] == 0
    # a second run finds everything done
    again = run_campaign(tiny(), out, jobs=2, progress=False)
    again.table.close()
    assert (again.ran, again.skipped) == (0, 8)


def test_the_table_schema(local_run):
    out, _run = local_run
    db = sqlite3.connect(out / 'results.sqlite')
    info = [(r[1], r[2], r[5]) for r in db.execute('PRAGMA table_info(cases)')]
    db.close()
    assert [(n, t) for n, t, _pk in info] == list(COLUMNS)
    assert [n for n, _t, pk in info if pk] == ['case_id']
    names = set(COLUMN_NAMES)
    for key, _label, _unit in metrics.ROWS:
        assert {f'{key}_joint_{j}' for j in (1, 2, 3)} <= names
    for name in ('case_id', 'controller', 'gains', 'fault_kind', 'fault_joint', 'fault_magnitude',
                 'fault_profile', 'fault_onset', 'payload_mass', 'mass_scale', 'friction_scale',
                 'status', 'diverged', 'divergence_time', 'error', 'scenario'):
        assert name in names
    py = {'TEXT': str, 'REAL': float, 'INTEGER': int}
    for row in sqlite_rows(out):
        for name, kind in COLUMNS:
            assert row[name] is None or type(row[name]) is py[kind], (name, row[name])
    row = sqlite_rows(out)[0]
    assert row['diverged'] == 0 and row['error'] is None and row['divergence_time'] is None
    assert row['fault_duration'] == math.inf and row['false_alarm_joint_2'] in (0, 1)
    with open(out / 'results.csv', encoding='utf-8') as fh:
        assert fh.readline().rstrip('\r\n').split(',') == list(COLUMN_NAMES)


def test_a_dask_local_cluster_gives_the_same_table(local_run, tmp_path):
    distributed = pytest.importorskip('distributed')
    out, _run = local_run
    with distributed.LocalCluster(processes=False, n_workers=2, threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        run = run_campaign(tiny(), tmp_path, scheduler=cluster.scheduler_address,
                           progress=False)
        run.table.close()
    assert run.ran == 8
    assert comparable(sqlite_rows(tmp_path)) == comparable(sqlite_rows(out))


def test_an_interrupted_campaign_resumes_where_it_stopped(local_run, tmp_path, monkeypatch):
    out, _run = local_run
    batches = []
    real = runner._simulate

    def interrupted_in_the_second_batch(scenarios):
        if len(batches) == 1:
            raise KeyboardInterrupt
        batches.append([sc['name'] for sc in scenarios])
        return real(scenarios)

    monkeypatch.setattr(runner, '_simulate', interrupted_in_the_second_batch)
    first = run_campaign(tiny(), tmp_path, jobs=1, progress=False, batch_size=3)
    first.table.close()
    kept = len(batches[0])
    assert first.interrupted and first.ran == kept and 1 <= kept <= 3
    before = {r['case_id']: r for r in sqlite_rows(tmp_path)}
    assert len(before) == kept            # the interrupted batch left none of its rows
    assert len(read_csv(tmp_path / 'results.csv')) == kept

    calls = []
    monkeypatch.setattr(runner, '_simulate',
                        lambda scs: calls.extend(sc['name'] for sc in scs) or real(scs))
    second = run_campaign(tiny(), tmp_path, jobs=1, progress=False)
    second.table.close()
    assert (second.ran, second.skipped, second.interrupted) == (8 - kept, kept, False)
    assert len(calls) == 8 - kept and not {n.split('-')[-1] for n in calls} & set(before)
    after = sqlite_rows(tmp_path)
    for r in after:                        # the finished cases were not rerun
        if r['case_id'] in before:
            assert r['finished_at'] == before[r['case_id']]['finished_at']
    assert comparable(after) == comparable(sqlite_rows(out))
    assert comparable(read_csv(tmp_path / 'results.csv')) == comparable(after)


def test_diverged_and_failed_cases_are_rows(tmp_path):
    camp = tiny(axes={'kind': ['bias'], 'joint': [2], 'magnitude': [400.0], 'onset': [0.5],
                      'controller': ['aftc_smc'], 'gains': ['paper_experiment',
                                                            'paper_simulation']})
    run = run_campaign(camp, tmp_path, jobs=1, progress=False)
    run.table.close()
    diverged, failed = run.rows
    assert diverged['gains'] == 'paper_experiment'
    assert diverged['status'] == 'diverged' and diverged['diverged'] == 1
    assert 0.5 < diverged['divergence_time'] < 1.5
    assert 'rad' in diverged['divergence_reason'] and diverged['error'] is None
    assert diverged['steps'] == round(diverged['divergence_time'] / 0.002) + 1
    assert failed['gains'] == 'paper_simulation' and failed['status'] == 'error'
    assert failed['error'].startswith('GainError') and failed['e_rms_after_joint_2'] is None
    # 400 N m against joint 2's 229.2 N m limit: beyond capacity whatever the motion needs
    assert diverged['capacity_ratio'] > 1 and diverged['beyond_capacity'] == 1
    assert failed['capacity_ratio'] is None and failed['beyond_capacity'] is None
    summary = summary_markdown(load_campaign(camp), run.rows, run)
    assert '| bias | AFTC-SMC | 2 | 1 | 1 |' in summary and 'GainError' in summary


# -- the script ----------------------------------------------------------------------------------
def _script():
    spec = importlib.util.spec_from_file_location('campaign_script', SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_script_runs_resumes_summarises_and_exports_a_case(local_run, tmp_path, capsys):
    import yaml
    out, _run = local_run
    spec = tmp_path / 'tiny.yaml'
    spec.write_text(yaml.safe_dump(tiny()))
    script = _script()
    assert script.main([str(spec), '--out', str(tmp_path / 'o'), '--jobs', '1', '--limit', '3',
                        '--quiet', '--no-figures']) == 0
    assert len(sqlite_rows(tmp_path / 'o')) == 3
    assert script.main([str(spec), '--out', str(tmp_path / 'o'), '--jobs', '2', '--quiet']) == 0
    err = capsys.readouterr().err
    assert '5 case(s) run' in err and '3 already in the table' in err
    assert comparable(sqlite_rows(tmp_path / 'o')) == comparable(sqlite_rows(out))
    summary = (tmp_path / 'o' / 'summary.md').read_text()
    assert '| bias | AFTC-SMC | 2 | 0 | 0 |' in summary and 'AFTC-SSMC / AFTC-SMC' in summary
    figures = sorted(p.name for p in (tmp_path / 'o' / 'figures').glob('*.png'))
    assert figures == sorted(f'{k}_{f}.png' for k in ('bias', 'loss_of_effectiveness')
                             for f in ('rms', 'ratio', 'stability'))
    # --export-case: the resolved scenario file reruns the case with the same metrics
    row = sqlite_rows(out)[5]
    case_file = tmp_path / 'case.yaml'
    assert script.main([str(spec), '--export-case', row['case_id'][:8], str(case_file)]) == 0
    rec = simulate(str(case_file))
    m = metrics.compute(rec, settle=row['settle'])
    assert m['joints']['joint_2']['e_rms_after'] == row['e_rms_after_joint_2']
    assert load_scenario(str(case_file)).laws == (row['controller'],)
    # another campaign into the same directory is refused
    assert script.main([str(spec.parent / 'nope.yaml'), '--out', str(tmp_path / 'o')]) == 2
    other = tmp_path / 'other.yaml'
    other.write_text(yaml.safe_dump(tiny(name='other')))
    assert script.main([str(other), '--out', str(tmp_path / 'o'), '--quiet']) == 2
    assert 'holds the results of campaign' in capsys.readouterr().err


def test_result_table_refuses_a_table_of_other_columns(tmp_path):
    db = sqlite3.connect(tmp_path / 'results.sqlite')
    db.execute('CREATE TABLE cases (case_id TEXT PRIMARY KEY, x REAL)')
    db.commit()
    db.close()
    with pytest.raises(CampaignError, match='other columns'):
        ResultTable(tmp_path)


def test_batches_hold_cases_of_one_batch_key_in_near_equal_parts():
    from ftc_core.simulator import batch_key
    camp = load_campaign(tiny(axes={
        'kind': ['bias'], 'joint': [2], 'magnitude': [20.0, 30.0, 40.0], 'payload_mass': [0.0, 1.0],
        'controller': ['aftc_smc', 'aftc_ssmc']}))
    payloads = [c.payload() for c in camp.cases]
    batches = runner._batches(payloads, 4)
    assert sorted(len(b) for b in batches) == [3, 3, 3, 3]    # two keys of 6 cases, parts of 3
    for batch in batches:
        assert len({batch_key(p['scenario']) for p in batch}) == 1
    assert sorted(p['id'] for b in batches for p in b) == sorted(p['id'] for p in payloads)
