#!/usr/bin/env python3
"""Run a scenario through the node graph, record it to MCAP, and print its analysis.

    .venv/bin/python scripts/run_scenario.py SCENARIO [--controller LAW [LAW ...]]
        [--clock lockstep|realtime] [--out DIR] [--variant LABEL] [--domain N]
        [--composed] [--no-fifo]

For each controller (default: every law the scenario compares) the graph is started with the
recorder on a private ROS domain; the scenario's faults are applied through the injector's
InjectFault service before the run begins; the run lasts exactly the scenario's duration of graph
time (the driver stops there), with a progress bar; once the recorder holds the nodes' answers
to the final state and has written everything it received (Graph.flush_recording), every
process is stopped (the recorder finalises the bag) and the bags are analysed and compared.
Bags go to DIR/<scenario>_<law>/.
--composed runs every node, the recorder included, in one process (scripts/launch_graph.py);
In realtime the driver and the controller (or that process) ask for SCHED_FIFO 50 (as
scripts/launch_graph.py; refused: one warning each); --no-fifo keeps the default scheduler.
"""
import argparse
import json
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml

from fara_bringup.graph import GRAPH_NODES, GRAPH_TOPICS, Graph, GraphConfig
from fara_bringup.scenario_params import graph_parameters
from ftc_bag_tools.analysis import analyze, compare, format_report
from ftc_bag_tools.bag_reader import read_bag
from ftc_bag_tools.figures import make_plots
from ftc_core.control_laws import LAWS
from ftc_core.robot_model import load_robot
from ftc_core.scenario import ScenarioError, load_scenario
from ftc_interfaces.srv import InjectFault
from ftc_ros_common.fault_msgs import spec_to_msg

REPO = Path(__file__).resolve().parents[1]


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('scenario', help='scenario preset name or YAML file')
    parser.add_argument('--controller', nargs='+', choices=LAWS,
                        help="laws to run, one recorded run each (default: the scenario's)")
    parser.add_argument('--clock', choices=('lockstep', 'realtime'), default='lockstep',
                        help='driver clock mode (default lockstep: deterministic)')
    parser.add_argument('--out', default='runs', help='output directory (default runs/)')
    parser.add_argument('--variant', help='variant label of the scenario, if it has variants')
    parser.add_argument('--domain', type=int, help='ROS_DOMAIN_ID (default: a free private one)')
    parser.add_argument('--plot', metavar='DIR', help='write the figures of the runs to DIR')
    parser.add_argument('--composed', action='store_true',
                        help='run every node in one process under one executor')
    parser.add_argument('--no-fifo', dest='fifo', action='store_false',
                        help='realtime: keep the default scheduler for the driver and the '
                        'controller (default: they ask for SCHED_FIFO 50)')
    parser.add_argument('--quiet', action='store_true', help="do not echo the nodes' logs")
    return parser.parse_args(argv)


def project_version():
    try:
        return subprocess.run(['git', 'describe', '--always', '--dirty'], cwd=REPO, text=True,
                              capture_output=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return 'unknown'


def run_metadata(scenario, law, clock_mode):
    """What a recording needs to be understood later (stored in the bag as `ftc_run`)."""
    preset = scenario.gain_preset()
    robot = load_robot(scenario.model_error)
    return {
        'scenario': scenario.name, 'variant': scenario.variant, 'paper': scenario.paper,
        'scenario_source': scenario.source,
        'scenario_definition': json.loads(json.dumps(scenario.raw, default=str)),
        'controller': law, 'clock_mode': clock_mode, 'dt': scenario.dt,
        'duration': scenario.duration, 'gain_preset': scenario.gains,
        'gains': {'eso': vars(preset.eso), 'detection': vars(preset.detection),
                  'controller': vars(preset.controllers[law])},
        'trajectory': scenario.trajectory, 'encoder': scenario.encoder.describe(),
        'model_error': {k: v for k, v in vars(scenario.model_error).items()},
        'plant': {'joint_names': list(robot.joint_names),
                  'torque_limit': robot.torque_limit.tolist(),
                  'coulomb': robot.coulomb.tolist(), 'viscous': robot.viscous.tolist()},
        'project_version': project_version(),
    }


class Progress:
    """A progress bar of graph time on stderr (a line every 10 % when stderr is not a tty)."""

    def __init__(self, label, total):
        self.label, self.total = label, total
        self.tty = sys.stderr.isatty()
        self.reported = -1

    def show(self, t):
        share = min(1.0, t / self.total) if self.total else 1.0
        if self.tty:
            bar = '#' * int(30 * share)
            sys.stderr.write(f'\r{self.label} [{bar:<30}] {t:6.2f}/{self.total:g} s')
            sys.stderr.flush()
        elif int(share * 10) > self.reported:
            self.reported = int(share * 10)
            print(f'{self.label}: {100 * share:3.0f} % ({t:.2f}/{self.total:g} s)',
                  file=sys.stderr, flush=True)

    def done(self):
        if self.tty:
            sys.stderr.write('\n')


def run_one(scenario, law, clock_mode, bag, domain, echo, stop, composed=False, fifo=True):
    """One recorded run of `law`; returns the exit codes of the nodes."""
    with tempfile.TemporaryDirectory(prefix='run_scenario_') as workdir:
        params = graph_parameters(scenario, law, workdir=workdir)
        params['driver']['duration'] = scenario.duration
        params['injector']['schedule'] = ''      # the faults come through the service
        params['recorder'] = {'output': str(bag),
                              'metadata': json.dumps(run_metadata(scenario, law, clock_mode))}
        graph = Graph(GraphConfig(clock_mode=clock_mode, params=params, domain_id=domain,
                                  nodes=GRAPH_NODES + ('recorder',), autostart=False, echo=echo,
                                  composed=composed, fifo=fifo))
        graph.start()
        try:
            graph.wait_ready(timeout=60)
            joint_names = load_robot().joint_names
            for spec in scenario.faults:
                response = graph.call_service(
                    InjectFault, '/ftc_fault_injector/inject_fault',
                    InjectFault.Request(fault=spec_to_msg(spec, joint_names)))
                if not response.success:
                    raise RuntimeError(f'the injector refused a fault of the scenario: '
                                       f'{response.message}')
                print(f'run_scenario: fault {response.id}: {response.message}', flush=True)
            graph.wait_recording(GRAPH_TOPICS)   # every topic recorded, publishers matched
            graph.begin()
            progress = Progress(f'{scenario.name} {law}', scenario.duration)
            while not stop.is_set():
                status = graph.status
                progress.show(graph.graph_time())
                if status.finished:
                    break
                dead = graph.dead()
                if dead:
                    raise RuntimeError(f'node {dead} died with exit code '
                                       f'{graph.processes[dead].returncode}')
                stop.wait(0.2)
            progress.done()
            if graph.status.finished:      # the last messages in the bag before the stop
                recording = graph.flush_recording()
                print(f'run_scenario: {recording.message_count} messages recorded', flush=True)
        finally:
            codes = graph.stop()
    return codes


def main(argv=None):
    args = parse_args(argv)
    try:
        scenario = load_scenario(args.scenario).resolve(args.variant)
    except ScenarioError as err:
        sys.exit(f'run_scenario: {err}')
    laws = args.controller or list(scenario.controllers)
    out = Path(args.out)
    bags = [out / f'{scenario.name}{"_" + scenario.variant if scenario.variant else ""}_{law}'
            for law in laws]
    existing = [str(b) for b in bags if b.exists()]
    if existing:
        sys.exit(f'run_scenario: refusing to overwrite {", ".join(existing)}; choose another '
                 '--out or remove them')
    out.mkdir(parents=True, exist_ok=True)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    started = time.monotonic()
    for law, bag in zip(laws, bags):
        print(f'run_scenario: {scenario.name} with {law}, {args.clock}, '
              f'{scenario.duration:g} s -> {bag}', flush=True)
        try:
            codes = run_one(scenario, law, args.clock, bag, args.domain, not args.quiet, stop,
                            args.composed, args.fifo)
        except (RuntimeError, TimeoutError) as err:
            sys.exit(f'run_scenario: {law}: {err}')
        if any(code != 0 for code in codes.values()):
            sys.exit(f'run_scenario: {law}: a node exited with an error: {codes}')
        if stop.is_set():
            sys.exit(f'run_scenario: interrupted; the bag so far is in {bag}')
    print(f'run_scenario: {len(bags)} run(s) in {time.monotonic() - started:.1f} s of wall '
          'time', flush=True)
    runs = [read_bag(bag) for bag in bags]
    results = [analyze(run) for run in runs]
    comparison = compare(results)
    print(format_report(results, comparison))
    summary = out / f'{scenario.name}_summary.yaml'
    summary.write_text(yaml.safe_dump({'bags': results, 'comparison': comparison},
                                      sort_keys=False))
    print(f'run_scenario: bags in {out}/, analysis in {summary}')
    if args.plot:
        figures = make_plots(runs, results, args.plot)
        print(f'run_scenario: figures in {args.plot}/: {", ".join(figures)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
