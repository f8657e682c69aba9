#!/usr/bin/env python3
"""Run a scenario through the node graph, record it to MCAP, and print its analysis.

    .venv/bin/python scripts/run_scenario.py SCENARIO [--controller LAW [LAW ...]]
        [--clock lockstep|realtime] [--out DIR] [--variant LABEL] [--domain N] [--namespace NS]
        [--plot DIR [--format png|svg|pdf]] [--composed] [--no-fifo] [--foxglove [PORT]]

For each controller (default: every law the scenario compares) the graph is started with the
recorder on a private ROS domain; the scenario's faults are applied through the injector's
InjectFault service before the run begins; the run lasts exactly the scenario's duration of graph
time (the driver stops there), with a progress bar; once the recorder holds the nodes' answers
to the final state and has written everything it received (Graph.flush_recording), every
process is stopped (the recorder finalises the bag) and the bags are analysed and compared.
Bags go to DIR/<scenario>_<law>/, the analysis to DIR/<scenario>_<law>[_<law> ...]_summary.yaml
(named by the laws it compares; like the bags, never overwritten).
--namespace NS runs the graph, the recorder included, under NS (as scripts/launch_graph.py);
the bags then hold /NS/joint_states, ..., and read as the root's (ftc_bag_tools.bag_reader).
--composed runs every node, the recorder included, in one process (scripts/launch_graph.py);
In realtime the driver and the controller (or that process) ask for SCHED_FIFO 50 (as
scripts/launch_graph.py; refused: one warning each); --no-fifo keeps the default scheduler.
--foxglove [PORT] also starts the Foxglove bridge (as scripts/launch_graph.py): each run is live
in Foxglove at ws://127.0.0.1:PORT (8765 by default) while it is recorded.

Exit codes (ftc_ros_common.exit_codes): 0 every run lasted its duration with a healthy loop;
1 a run FAILED: a node exited with an error, or its verdict from the recorded /sim/driver_status
(ftc_core.run_verdict: it ended early, a period was missed with the brakes engaged, or more than
1 % of the periods were late) failed, said in one line; 2 bad arguments, an unknown scenario or
a fault the injector refused, or an output that exists; 3 the graph did not come up in time;
130 interrupted (Ctrl-C or SIGTERM), the bag so far kept.
"""
import json
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import yaml

from fara_bringup.graph import FOXGLOVE_PORT, GRAPH_NODES, Graph, GraphConfig
from fara_bringup.processes import forward_line
from fara_bringup.scenario_params import graph_parameters
from ftc_bag_tools.analysis import analyze, compare, format_report
from ftc_bag_tools.bag_reader import read_bag
from ftc_bag_tools.figures import make_plots
from ftc_core.control_laws import LAWS
from ftc_core.plots import FORMATS
from ftc_core.progress import Progress
from ftc_core.robot_model import joint_names, load_robot
from ftc_core.scenario import ScenarioError, load_scenario, scenario_names
from ftc_interfaces.srv import InjectFault
from ftc_ros_common import names
from ftc_ros_common.cli import ArgumentParser, domain_id, namespace, port_number
from ftc_ros_common.exit_codes import (EXIT_INTERRUPTED, EXIT_OK, EXIT_RUN_FAILED,
                                       EXIT_UNREACHABLE, EXIT_USAGE)
from ftc_ros_common.fault_msgs import spec_to_msg

REPO = Path(__file__).resolve().parents[1]
# graph time on stderr: a bar with the time left on a terminal, a line per 10 % elsewhere
BAR_FORMAT = '{desc}: {percentage:3.0f}%|{bar}| {n:.2f}/{total:g} s [{elapsed}<{remaining}]'


def parse_args(argv):
    parser = ArgumentParser(
        description=__doc__.split('\n\n')[0],
        epilog=f'scenario presets (ftc_core/scenarios/, docs/scenarios.md): '
               f'{", ".join(scenario_names())}')
    parser.add_argument('scenario', help='scenario preset name (listed below) or YAML file')
    parser.add_argument('--controller', nargs='+', choices=LAWS,
                        help="laws to run, one recorded run each (default: the scenario's)")
    parser.add_argument('--clock', choices=('lockstep', 'realtime'), default='lockstep',
                        help='driver clock mode (default lockstep: deterministic)')
    parser.add_argument('--out', default='runs', help='output directory (default runs/)')
    parser.add_argument('--variant', help='variant label of the scenario, if it has variants')
    parser.add_argument('--domain', type=domain_id,
                        help='ROS_DOMAIN_ID, 0..232 (default: a free private one)')
    parser.add_argument('--namespace', type=namespace, default='/',
                        help='ROS namespace of the graph (default /): its topics and services '
                        'under it, e.g. /arm1/joint_states, and /clock, /diagnostics remapped '
                        'into it, so that graphs in one domain do not meet')
    parser.add_argument('--plot', metavar='DIR', help='write the figures of the runs to DIR')
    parser.add_argument('--format', choices=FORMATS, default='png',
                        help='file format of the figures (default png, 200 dpi)')
    parser.add_argument('--composed', action='store_true',
                        help='run every node in one process under one executor')
    parser.add_argument('--no-fifo', dest='fifo', action='store_false',
                        help='realtime: keep the default scheduler for the driver and the '
                        'controller (default: they ask for SCHED_FIFO 50)')
    parser.add_argument('--foxglove', nargs='?', type=port_number, const=FOXGLOVE_PORT,
                        metavar='PORT', help='also start the Foxglove bridge, its WebSocket '
                        f'server on PORT (default {FOXGLOVE_PORT}; 0 = a free port)')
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


class BadInput(Exception):
    """Nothing was run: the scenario has an offline-only setting, the injector refused a fault of
    the scenario, or the domain is taken."""


class Unreachable(Exception):
    """The graph did not come up in time."""


def run_one(scenario, law, clock_mode, bag, domain, echo, stop, composed=False, fifo=True,
            foxglove=None, namespace='/'):
    """One recorded run of `law` (with the Foxglove bridge on port `foxglove` unless None);
    returns the exit codes of the nodes."""
    with tempfile.TemporaryDirectory(prefix='run_scenario_') as workdir:
        try:
            params = graph_parameters(scenario, law, workdir=workdir)
        except ValueError as err:          # a scenario the graph cannot run (an offline setting)
            raise BadInput(str(err)) from None
        params['driver']['duration'] = scenario.duration
        params['injector']['schedule'] = ''      # the faults come through the service
        params['recorder'] = {'output': str(bag),
                              'metadata': json.dumps(run_metadata(scenario, law, clock_mode))}
        nodes = GRAPH_NODES + ('recorder',)
        if foxglove is not None:
            nodes += ('foxglove',)
            params['foxglove'] = {'port': foxglove}
        graph = Graph(GraphConfig(clock_mode=clock_mode, params=params, domain_id=domain,
                                  namespace=namespace, nodes=nodes, autostart=False, echo=echo,
                                  composed=composed, fifo=fifo))
        try:
            graph.start()
        except RuntimeError as err:        # the --domain asked for is in use
            raise BadInput(str(err)) from None
        try:
            try:
                graph.wait_ready(timeout=60)
            except TimeoutError as err:
                raise Unreachable(str(err)) from None
            joints = joint_names()
            for spec in scenario.faults:
                response = graph.call_service(
                    InjectFault, graph.name((names.INJECTOR, names.INJECT_FAULT)),
                    InjectFault.Request(fault=spec_to_msg(spec, joints)))
                if not response.success:
                    raise BadInput(f'the injector refused a fault of the scenario: '
                                   f'{response.message}')
                forward_line(f'run_scenario: {response.message}')   # 'fault N: ...'
            graph.wait_recording()   # every topic of the graph recorded, publishers matched
            if foxglove is not None:
                forward_line(f'run_scenario: Foxglove: open ws://127.0.0.1:'
                             f'{graph.foxglove_port()} (Open connection, Foxglove WebSocket)')
            graph.begin()
            progress = Progress(scenario.duration, desc=f'{scenario.name} {law}', unit='s',
                                bar_format=BAR_FORMAT, line_count=10, line_period=None)
            while not stop.is_set():
                status = graph.status
                progress.moveto(graph.graph_time())
                if status.finished:
                    break
                dead = graph.dead()
                if dead:
                    raise RuntimeError(f'node {dead} died with exit code '
                                       f'{graph.processes[dead].returncode}')
                stop.wait(0.2)
            progress.close()
            if graph.status.finished:      # the last messages in the bag before the stop
                recording = graph.flush_recording()
                forward_line(f'run_scenario: {recording.message_count} messages recorded')
        finally:
            codes = graph.stop()
    return codes


def summary_path(out, scenario, laws):
    """DIR/<scenario>[_<variant>]_<law>[_<law> ...]_summary.yaml: named by what it compares."""
    variant = f'_{scenario.variant}' if scenario.variant else ''
    return out / f'{scenario.name}{variant}_{"_".join(laws)}_summary.yaml'


def fail(code, message):
    """One line on stderr; returns the exit code."""
    print(f'run_scenario: {message}', file=sys.stderr, flush=True)
    return code


def main(argv=None):
    args = parse_args(argv)
    try:
        scenario = load_scenario(args.scenario).resolve(args.variant)
    except ScenarioError as err:
        return fail(EXIT_USAGE, err)
    laws = args.controller or list(scenario.laws)
    out = Path(args.out)
    bags = [out / f'{scenario.name}{"_" + scenario.variant if scenario.variant else ""}_{law}'
            for law in laws]
    summary = summary_path(out, scenario, laws)
    existing = [str(p) for p in bags + [summary] if p.exists()]
    if existing:
        return fail(EXIT_USAGE, f'refusing to overwrite {", ".join(existing)}; choose another '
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
                            args.composed, args.fifo, args.foxglove, args.namespace)
        except BadInput as err:
            return fail(EXIT_USAGE, f'{law}: {err}')
        except Unreachable as err:
            return fail(EXIT_UNREACHABLE, f'{law}: {err}')
        except (RuntimeError, TimeoutError) as err:
            return fail(EXIT_RUN_FAILED, f'{law}: {err}')
        if stop.is_set():
            return fail(EXIT_INTERRUPTED, f'interrupted; the bag so far is in {bag}')
        if any(code != 0 for code in codes.values()):
            return fail(EXIT_RUN_FAILED, f'{law}: a node exited with an error: {codes}')
    print(f'run_scenario: {len(bags)} run(s) in {time.monotonic() - started:.1f} s of wall '
          'time', flush=True)
    runs = [read_bag(bag) for bag in bags]
    results = [analyze(run) for run in runs]
    comparison = compare(results)
    print(format_report(results, comparison))
    summary.write_text(yaml.safe_dump({'bags': results, 'comparison': comparison},
                                      sort_keys=False))
    print(f'run_scenario: bags in {out}/, analysis in {summary}')
    if args.plot:
        figures = make_plots(runs, results, args.plot, args.format)
        print(f'run_scenario: figures in {args.plot}/: {", ".join(figures)}')
    failed = [r for r in results if r['verdict'] and r['verdict']['failed']]
    for r in failed:
        fail(EXIT_RUN_FAILED, f"{r['bag']}: {r['verdict']['line']}")
    return EXIT_RUN_FAILED if failed else EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
