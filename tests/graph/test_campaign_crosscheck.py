"""A campaign case rerun through the lockstep graph gives the metrics of the campaign table
(issue "Fault campaigns", cross-check): the case is exported as a scenario file
(`scripts/campaign.py --export-case`), the graph runs it with the recorder, and the bag's metrics
(ftc_bag_tools.bag_reader.read_bag + analysis.analyze) equal the table's row within 1e-9."""
import importlib.util
import json
import math
from pathlib import Path

import pytest

from fara_bringup.graph import GRAPH_NODES
from fara_bringup.scenario_params import graph_parameters
from ftc_bag_tools.analysis import analyze
from ftc_bag_tools.bag_reader import read_bag
from ftc_core import metrics
from ftc_core.campaign import load_campaign, run_campaign
from ftc_core.scenario import load_scenario

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / 'scripts' / 'campaign.py'
SETTLE = 0.5
RECORDED = ('/sim/true_joint_states', '/joint_states', '/joint_torque_command',
            '/ftc/fault_estimate', '/ftc/active_faults', '/ftc/controller_state',
            '/sim/driver_status')
# 4 cases of 2 s (500 Hz, encoders, model error); the graph reruns two of them
CAMPAIGN = {
    'name': 'crosscheck', 'description': 'two short cases for the graph cross-check',
    'base': 'exp_single_fault', 'overrides': {'duration': 2.0}, 'settle': SETTLE,
    'axes': {'kind': ['bias', 'loss_of_effectiveness'], 'joint': [2],
             'magnitude': {'bias': [40.0], 'loss_of_effectiveness': [0.6]},
             'profile': ['ramp'], 'onset': [1.0], 'controller': ['aftc_smc', 'aftc_ssmc']},
    'fault': {'ramp': {'rise_time': 0.25}}}


@pytest.fixture(scope='module')
def table(tmp_path_factory):
    out = tmp_path_factory.mktemp('campaign')
    run = run_campaign(CAMPAIGN, out, jobs=1, progress=False)
    run.table.close()
    assert [r['status'] for r in run.rows] == ['ok'] * 4
    return out, {r['case_id']: r for r in run.rows}


def export(case_id, path):
    spec = importlib.util.spec_from_file_location('campaign_script', SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    campaign_file = path.parent / 'crosscheck.yaml'
    campaign_file.write_text(json.dumps(CAMPAIGN))         # JSON is YAML
    assert module.main([str(campaign_file), '--export-case', case_id, str(path)]) == 0
    return load_scenario(str(path))


def record_through_the_graph(start_graph, scenario, law, workdir):
    params = graph_parameters(scenario, law, workdir=workdir)
    params['driver']['duration'] = scenario.duration
    bag = workdir / 'bag'
    params['recorder'] = {'output': str(bag), 'metadata': json.dumps(
        {'controller': law, 'dt': scenario.dt, 'scenario': scenario.name})}
    graph = start_graph(clock_mode='lockstep', nodes=GRAPH_NODES + ('recorder',), params=params,
                        autostart=False)
    graph.wait_ready(timeout=60)
    graph.wait_recording(RECORDED)   # recorded, every publisher matched
    graph.begin()
    graph.wait_for_status(lambda s: s.finished, timeout=120,
                          what=f'the end of the {scenario.duration:g} s run')
    graph.flush_recording()          # the answers to the final state are in the bag
    assert graph.processes['recorder'].stop() == 0
    start_graph.stop(graph)
    return read_bag(bag)


@pytest.mark.parametrize('which', [0, 3], ids=['bias-aftc_smc', 'loss-aftc_ssmc'])
def test_a_campaign_case_through_the_lockstep_graph_gives_the_table_metrics(
        start_graph, table, tmp_path, which):
    _out, rows = table
    case = load_campaign(CAMPAIGN).cases[which]
    row = rows[case.id]
    scenario = export(case.id, tmp_path / 'case.yaml')
    (law,) = scenario.laws
    assert law == row['controller'] and scenario.fault_onset == row['fault_onset']
    run = record_through_the_graph(start_graph, scenario, law, tmp_path)
    assert run.late_cycles == 0 and run.missed_cycles == 0 and not run.unavailable, run.notes
    result = analyze(run, settle=row['settle'])
    assert result['fault_onset'] == row['fault_onset']
    assert result['isolated_joint'] == row['isolated_joint']
    assert result['absent'] == []
    compared = 0
    for joint, values in result['joints'].items():
        for key, _label, _unit in metrics.ROWS:
            got, want = values[key], row[f'{key}_{joint}']
            if want is None or got is None:
                assert got is None and want is None, (joint, key, got, want)
            elif isinstance(got, bool):
                assert int(got) == want, (joint, key)
            else:
                assert math.isclose(got, want, rel_tol=0, abs_tol=1e-9), (joint, key, got, want)
                compared += 1
    assert compared >= 30
    # the case is a real one: the fault acted and was estimated on joint 2
    assert row['fault_torque_rms_joint_2'] > 1.0 and row['e_rms_after_joint_2'] > 0
