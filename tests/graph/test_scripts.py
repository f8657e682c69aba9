"""The scripts as a new user runs them, as processes: exit codes (ftc_ros_common.exit_codes), one
line saying what is wrong, no traceback; presets in --help; demo --help; the launcher's output
line by line; the runners' verdicts (run_scenario.py, launch_graph.py) on short lockstep runs."""
import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from fara_bringup.domain import graph_environment
from fara_bringup.harness import child_pids
from fara_bringup.processes import ManagedProcess
from ftc_core.campaign import campaign_names
from ftc_core.scenario import load_scenario, scenario_names
from ftc_ros_common import names
from ftc_ros_common.exit_codes import (EXIT_INTERRUPTED, EXIT_OK, EXIT_RUN_FAILED, EXIT_USAGE)

REPO = Path(__file__).resolve().parents[2]
SCRIPTS = REPO / 'scripts'


def run(script, *args, timeout=120, env=None):
    return subprocess.run([sys.executable, str(SCRIPTS / script), *map(str, args)],
                          capture_output=True, text=True, timeout=timeout, env=env)


def one_line(proc):
    """The single line on stderr (and no traceback)."""
    assert 'Traceback' not in proc.stderr and 'Exception ignored' not in proc.stderr, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    return lines[0]


@pytest.mark.parametrize('script, args', [
    ('launch_graph.py', ()), ('run_scenario.py', ('exp_single_fault',)),
    ('inject_fault.py', ('list',)), ('replay_bag.py', ('some_bag',))])
def test_a_domain_out_of_range_is_one_usage_line(script, args):
    proc = run(script, '--domain', '500', *args)
    assert proc.returncode == EXIT_USAGE
    line = one_line(proc)
    assert '--domain' in line and '0..232' in line and "'500'" in line, line


@pytest.mark.parametrize('script, args, said', [
    ('run_scenario.py', ('no_such_scenario',), "no scenario 'no_such_scenario'"),
    ('launch_graph.py', ('--scenario', 'no_such_scenario'), "no scenario 'no_such_scenario'"),
    ('campaign.py', ('no_such_campaign', '--list'), "no campaign 'no_such_campaign'"),
    ('analyze_bag.py', ('/no/such/bag',), '/no/such/bag: no such bag'),
    ('replay_bag.py', ('/no/such/bag',), '/no/such/bag: no such bag'),
    ('run_scenario.py', ('exp_single_fault', '--clock', 'sometimes'), "invalid choice"),
    ('launch_graph.py', ('--foxglove', '70000'), "must be a TCP port in 0..65535"),
    ('run_scenario.py', ('exp_single_fault', '--foxglove', 'web'), "must be a TCP port"),
    ('launch_graph.py', ('--namespace', '/2arm'), "namespace '/2arm': '2arm' is not a ROS name"),
    ('run_scenario.py', ('exp_single_fault', '--namespace', 'a//b'), "'' is not a ROS name"),
    ('inject_fault.py', ('--namespace', 'arm-1', 'list'), "'arm-1' is not a ROS name token"),
    ('check_campaign_reference.py', ('/no/such/run',), '/no/such/run holds no results.sqlite'),
    ('check_campaign_reference.py', (), 'give either RUN_DIR or --rerun'),
    ('check_campaign_reference.py', ('--rerun', '--write'), '--write takes a RUN_DIR'),
    ('check_campaign_reference.py', ('--rerun', '--jobs', '0'), '--jobs needs --rerun'),
])
def test_bad_input_exits_2_with_one_line(script, args, said):
    proc = run(script, *args)
    assert proc.returncode == EXIT_USAGE, proc.stderr
    assert said in one_line(proc)


def test_help_lists_the_presets_and_says_where_the_replay_plays():
    for script in ('run_scenario.py', 'launch_graph.py'):
        proc = run(script, '--help')
        assert proc.returncode == EXIT_OK
        text = ' '.join(proc.stdout.split())
        assert all(name in text for name in scenario_names()), (script, proc.stdout)
    proc = run('replay_bag.py', '--help')
    assert proc.returncode == EXIT_OK
    text = ' '.join(proc.stdout.split())
    assert 'prints the domain it plays on' in text and 'ROS_DOMAIN_ID=N' in text, proc.stdout
    proc = run('campaign.py', '--help')
    assert proc.returncode == EXIT_OK
    assert all(name in proc.stdout for name in campaign_names()), proc.stdout
    assert len(scenario_names()) >= 6 and len(campaign_names()) >= 2


def test_demo_help_prints_its_usage_and_runs_nothing():
    demo = REPO / 'runs' / 'demo'
    before = (demo.exists(), demo.stat().st_mtime_ns if demo.exists() else None)
    proc = run('demo.py', '--help', timeout=60)
    assert proc.returncode == EXIT_OK and proc.stderr == '', proc.stderr
    assert proc.stdout.startswith('usage: demo.py') and 'runs/demo' in proc.stdout
    assert (demo.exists(), demo.stat().st_mtime_ns if demo.exists() else None) == before
    proc = run('demo.py', '--bogus', timeout=60)
    assert proc.returncode == EXIT_USAGE and 'unrecognized arguments: --bogus' in one_line(proc)


FORWARDER = '''
import os, sys
from fara_bringup.graph import Graph
from fara_bringup.processes import ManagedProcess
child = "import sys\\nfor i in range(3000): print(f'{sys.argv[1]} line {i} ' + 'x' * 60, flush=True)"
procs = [ManagedProcess(f'n{k}', [sys.executable, '-c', child, f'n{k}'], dict(os.environ),
                        Graph._echo) for k in range(4)]
for p in procs:
    p.popen.wait()
for p in procs:
    p._reader.join(30)
'''


def test_the_lines_of_children_printing_together_stay_whole():
    """Four children printing as fast as they can through the launcher's forwarding (the echo
    of fara_bringup.graph.Graph): every line of the launcher's output is one child's line."""
    proc = subprocess.run([sys.executable, '-c', FORWARDER], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.split('\n')
    assert lines[-1] == ''
    bad = [line for line in lines[:-1] if not re.fullmatch(r'\[(n\d)\] \1 line \d+ x{60}', line)]
    assert not bad and len(lines) - 1 == 4 * 3000, bad[:3]


# ---------------------------------------------------------------------------------------------
# Short lockstep runs through the graph


def short_scenario(tmp_path, duration=1.0):
    """exp_single_fault cut to `duration` s with one bias fault at half of it, as a file."""
    raw = dict(load_scenario('exp_single_fault').raw)
    raw.update(name='short', duration=duration, faults=[{'kind': 'bias', 'joint': 2, 'start': duration / 2,
                                           'profile': 'constant', 'amplitude': 5.0}])
    raw.pop('variants', None)
    path = tmp_path / 'short.yaml'
    path.write_text(yaml.safe_dump(json.loads(json.dumps(raw, default=str))))
    return path


@pytest.mark.timeout(300)
def test_run_scenario_twice_into_one_folder_keeps_both_summaries(tmp_path, free_domain):
    scenario = short_scenario(tmp_path)
    out = tmp_path / 'runs'
    summaries = []
    for law in ('aftc_smc', 'aftc_ssmc'):
        proc = run('run_scenario.py', scenario, '--controller', law, '--out', out, '--quiet',
                   '--domain', free_domain(), timeout=240)
        assert proc.returncode == EXIT_OK, proc.stdout[-2000:] + proc.stderr
        assert 'Traceback' not in proc.stderr
        faults = [line for line in proc.stdout.splitlines() if re.search(r'fault \d+:', line)]
        assert faults == ['run_scenario: fault 1: bias on joint_2: constant A=5 N m, B=0 N m; '
                          'from 0.5 s until cleared'], faults
        assert 'verdict: ok (500 periods, 0 late, 0 missed (braked))' in proc.stdout
        summaries.append(out / f'short_{law}_summary.yaml')
        assert f'analysis in {summaries[-1]}' in proc.stdout
    docs = [yaml.safe_load(s.read_text()) for s in summaries]
    assert [d['bags'][0]['metadata']['controller'] for d in docs] == ['aftc_smc', 'aftc_ssmc']
    proc = run('run_scenario.py', scenario, '--controller', 'aftc_smc', '--out', out)
    assert proc.returncode == EXIT_USAGE
    line = one_line(proc)
    assert 'refusing to overwrite' in line and str(summaries[0]) in line


@pytest.mark.timeout(300)
def test_run_scenario_under_a_namespace_records_and_analyses_as_at_the_root(tmp_path,
                                                                           free_domain):
    """run_scenario.py --namespace /arm1: the bag holds the graph's topics under /arm1 only,
    and its analysis (lockstep: the same trajectory) equals that of the run at the root."""
    scenario = short_scenario(tmp_path)
    results = {}
    for ns in ('/', '/arm1'):
        out = tmp_path / (ns.strip('/') or 'root')
        proc = run('run_scenario.py', scenario, '--controller', 'aftc_ssmc', '--out', out,
                   '--quiet', '--domain', free_domain(), '--namespace', ns, timeout=240)
        assert proc.returncode == EXIT_OK, proc.stdout[-2000:] + proc.stderr
        bag = out / 'short_aftc_ssmc'
        info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        recorded = {t['topic_metadata']['name'] for t in info['topics_with_message_count']}
        assert {names.resolve(t, ns) for t in names.GRAPH_TOPICS} <= recorded, recorded
        if ns != '/':
            assert all(t.startswith('/arm1/') for t in recorded), recorded
        doc = yaml.safe_load((out / 'short_aftc_ssmc_summary.yaml').read_text())
        # what differs between any two runs: the path, the start time, the read time, and the
        # message counts (resent copies, dropped as duplicates by the reader; /rosout and
        # /parameter_events are global, not recorded under a namespace)
        results[ns] = {k: v for k, v in doc['bags'][0].items() if k not in (
            'bag', 'label', 'read_time', 'metadata', 'topics', 'dropped_duplicates')}
    differ = sorted(k for k in results['/'] if results['/'][k] != results['/arm1'].get(k))
    assert not differ and results['/arm1'].keys() == results['/'].keys(), differ
    print(f"\nunder /arm1 and at the root: the same analysis ({len(results['/'])} entries)")


def _controller_pid(launcher):
    for pid in child_pids(launcher.pid):
        with open(f'/proc/{pid}/cmdline', 'rb') as fh:
            if b'ftc_controller.controller_node' in fh.read():
                return pid
    raise AssertionError(f'no controller among {child_pids(launcher.pid)}')


@pytest.mark.timeout(120)
def test_launch_graph_fails_a_run_whose_brakes_engaged_and_130_when_interrupted(free_domain):
    domain = free_domain()
    argv = [sys.executable, str(SCRIPTS / 'launch_graph.py'), '--clock', 'lockstep',
            '--duration', '6', '--domain', str(domain)]
    launcher = ManagedProcess('launcher', argv, graph_environment(domain))
    try:
        # a launcher's console is its output to the user (and the nodes' logs, prefixed)
        launcher.wait_for_line(r'graph ready, loop closed', 60)
        controller = _controller_pid(launcher)
        os.kill(controller, signal.SIGSTOP)     # no command for 1.5 s: the watchdog brakes
        try:
            launcher.wait_for_line(r'\[driver\].*brake', 10)
        finally:
            os.kill(controller, signal.SIGCONT)
        assert launcher.popen.wait(60) == EXIT_RUN_FAILED, launcher.output()
        verdict = launcher.wait_for_line(r'launch_graph: verdict:', 1)
        assert re.fullmatch(r'launch_graph: verdict: RUN FAILED: \d+ missed period\(s\): the '
                            r'brakes were engaged.*', verdict), verdict
        assert 'Traceback' not in launcher.output()
    finally:
        launcher.stop()

    domain = free_domain()
    argv[-1] = str(domain)
    argv[argv.index('6')] = '100'
    launcher = ManagedProcess('launcher', argv, graph_environment(domain))
    try:
        launcher.wait_for_line(r'graph ready, loop closed', 60)
        launcher.send(signal.SIGINT)
        assert launcher.popen.wait(30) == EXIT_INTERRUPTED, launcher.output()
        launcher.wait_for_line(r'^launch_graph: interrupted before the planned 100 s$', 1)
        assert 'Traceback' not in launcher.output()
    finally:
        launcher.stop()


@pytest.mark.parametrize('content', [b'not a table', b'\x1f\x8b\x08 truncated',
                                     b'case_id,campaign\nabc,default\n'])
def test_a_reference_that_is_not_one_exits_2_with_one_line(tmp_path, content):
    from ftc_core.campaign import ResultTable
    ResultTable(tmp_path / 'run').close()                 # an empty campaign table
    bad = tmp_path / 'reference.csv.gz'
    bad.write_bytes(content)
    proc = run('check_campaign_reference.py', tmp_path / 'run', '--reference', bad)
    assert proc.returncode == EXIT_USAGE, proc.stderr
    assert 'not a reference table' in one_line(proc)
