#!/usr/bin/env python3
"""Start the FARA-AT2 FTC graph: driver, observer, controller and fault injector.

    .venv/bin/python scripts/launch_graph.py [--controller aftc_ssmc] [--preset paper_experiment]
        [--clock lockstep|realtime] [--duration S] [--scenario NAME|FILE] [--domain N]
        [--composed] [--no-fifo]

Each node runs in a process of its own, or, with --composed, all of them in one container
process under one executor (fara_bringup.container, as a ROS 2 component container runs
components). In realtime mode the driver and the controller (or the container) ask for
SCHED_FIFO priority 50, as ros2_control's controller manager does, which a real-time loop on a
loaded machine needs (docs/performance.md); where the system refuses (no root, CAP_SYS_NICE or
rtprio limit) each says so in one warning and runs on. --no-fifo keeps the default scheduler.

The graph runs on a private ROS_DOMAIN_ID (one is reserved unless --domain is given) with
discovery kept on localhost; the launcher prints the domain, waits until every node is up and the
first closed-loop step has happened, prefixes each node's log lines with its name, and runs until
the graph time reaches --duration or until Ctrl-C / SIGTERM, then stops every child within 5 s.
If a node dies, the launcher stops the others, says which node died and exits 1.
"""
import argparse
import signal
import sys
import tempfile
import threading
import time

from fara_bringup.graph import Graph, GraphConfig
from fara_bringup.scenario_params import graph_parameters
from ftc_core.control_laws import LAWS
from ftc_core.scenario import ScenarioError, load_scenario


def parse_args(argv):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--scenario', help='scenario preset name or YAML file (faults, model '
                        'error, trajectory, gains, duration); default exp_single_fault')
    parser.add_argument('--controller', choices=LAWS,
                        help="control law (default: the scenario's first)")
    parser.add_argument('--preset', help="gain preset (default: the scenario's)")
    parser.add_argument('--clock', choices=('lockstep', 'realtime'), default='realtime',
                        help='driver clock mode (default realtime)')
    parser.add_argument('--duration', type=float,
                        help="graph seconds to run (default: the scenario's; 0 = until Ctrl-C); "
                        'the driver stops stepping exactly there')
    parser.add_argument('--domain', type=int, help='ROS_DOMAIN_ID (default: a free private one)')
    parser.add_argument('--composed', action='store_true',
                        help='run every node in one process under one executor')
    parser.add_argument('--no-fifo', dest='fifo', action='store_false',
                        help='realtime: keep the default scheduler for the driver and the '
                        'controller (default: they ask for SCHED_FIFO 50)')
    parser.add_argument('--ready-timeout', type=float, default=60.0,
                        help='seconds to wait for the graph to come up (default 60)')
    return parser.parse_args(argv)


def main(argv=None):
    args = parse_args(argv)
    try:
        scenario = load_scenario(args.scenario or 'exp_single_fault')
    except ScenarioError as err:
        sys.exit(f'launch_graph: {err}')
    controller = args.controller or scenario.controllers[0]
    duration = scenario.duration if args.duration is None else args.duration
    workdir = tempfile.TemporaryDirectory(prefix='launch_graph_')
    params = graph_parameters(scenario, controller, preset=args.preset, workdir=workdir.name)
    params['driver']['duration'] = duration
    graph = Graph(GraphConfig(clock_mode=args.clock, params=params, domain_id=args.domain,
                              autostart=False, composed=args.composed,
                              fifo=args.fifo))

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())

    graph.start()
    print(f'launch_graph: ROS_DOMAIN_ID={graph.domain.id}, scenario {scenario.name}, '
          f'{controller}, {args.clock}{", composed" if args.composed else ""}'
          f'{", SCHED_FIFO requested" if args.fifo and args.clock == "realtime" else ""}',
          flush=True)
    died = None
    try:
        graph.wait_ready(args.ready_timeout)
        graph.begin()
        print('launch_graph: graph ready, loop closed', flush=True)
        started = time.monotonic()
        while not stop.wait(0.1):
            died = graph.dead()
            if died or graph.status.finished:
                break
        if not died:
            elapsed = time.monotonic() - started
            print(f'launch_graph: stopping at graph time {graph.graph_time():.3f} s '
                  f'({elapsed:.1f} s of wall time)', flush=True)
    except (TimeoutError, RuntimeError) as err:
        print(f'launch_graph: {err}', file=sys.stderr, flush=True)
        died = died or graph.dead() or 'startup'
    finally:
        started_stop = time.monotonic()
        codes = graph.stop()
        print(f'launch_graph: all nodes stopped in {time.monotonic() - started_stop:.1f} s, '
              f'exit codes {codes}', flush=True)
    if died:
        if died in graph.processes:
            print(f'launch_graph: node {died} died with exit code {codes[died]}',
                  file=sys.stderr, flush=True)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
