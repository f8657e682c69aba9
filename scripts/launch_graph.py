#!/usr/bin/env python3
"""Start the FARA-AT2 FTC graph: driver, observer, controller and fault injector.

    .venv/bin/python scripts/launch_graph.py [--controller aftc_ssmc] [--preset paper_experiment]
        [--clock lockstep|realtime] [--duration S] [--scenario NAME|FILE] [--domain N]
        [--namespace NS] [--composed] [--no-fifo] [--foxglove [PORT]]

Each node runs in a process of its own, or, with --composed, all of them in one container
process under one executor (fara_bringup.container, as a ROS 2 component container runs
components). In realtime mode the driver and the controller (or the container) ask for
SCHED_FIFO priority 50, as ros2_control's controller manager does, which a real-time loop on a
loaded machine needs (docs/performance.md); where the system refuses (no root, CAP_SYS_NICE or
rtprio limit) each says so in one warning and runs on. --no-fifo keeps the default scheduler.
--foxglove [PORT] also starts the Foxglove bridge (ftc_foxglove_bridge; port 8765 by default, 0
for a free one): open ws://127.0.0.1:PORT in Foxglove to watch the graph live, with the layout
ros2_ws/src/fara_bringup/config/foxglove_layout.json (README, "Live in Foxglove").

The graph runs on a private ROS_DOMAIN_ID (one is reserved unless --domain is given) with
discovery kept on localhost, at the root or under --namespace (ftc_ros_common.names); the
launcher prints the domain, waits until every node is up and the first closed-loop step has
happened, prefixes each node's log lines with its name, and runs until the graph time reaches
--duration or until Ctrl-C / SIGTERM, then stops every child within 5 s.
If a node dies, the launcher stops the others, says which node died and exits 1.

Exit codes (ftc_ros_common.exit_codes): 0 the run lasted its --duration with a healthy loop, or
(--duration 0) ran until Ctrl-C; 1 a node died, or the verdict on the driver's last
/sim/driver_status failed (ftc_core.run_verdict: it ended early, a period was missed with the
brakes engaged, or more than 1 % of the periods were late), said in one line; 2 bad arguments or
an unknown scenario; 3 the graph did not come up within --ready-timeout; 130 interrupted (Ctrl-C
or SIGTERM) before the planned duration.
"""
import faulthandler
import signal
import sys
import tempfile
import threading
import time

from fara_bringup.graph import FOXGLOVE_PORT, GRAPH_NODES, Graph, GraphConfig
from fara_bringup.processes import forward_line
from fara_bringup.scenario_params import graph_parameters
from ftc_core.control_laws import LAWS
from ftc_core.run_verdict import status_verdict
from ftc_core.scenario import ScenarioError, load_scenario, scenario_names
from ftc_ros_common.cli import ArgumentParser, domain_id, namespace, port_number
from ftc_ros_common.exit_codes import (EXIT_INTERRUPTED, EXIT_OK, EXIT_RUN_FAILED,
                                       EXIT_UNREACHABLE, EXIT_USAGE)


def parse_args(argv):
    parser = ArgumentParser(description=__doc__.split('\n\n')[0],
                            epilog=f'scenario presets (ftc_core/scenarios/, docs/scenarios.md): '
                                   f'{", ".join(scenario_names())}')
    parser.add_argument('--scenario', help='scenario preset name (listed below) or YAML file '
                        '(faults, model error, trajectory, gains, duration); default '
                        'exp_single_fault')
    parser.add_argument('--controller', choices=LAWS,
                        help="control law (default: the scenario's first)")
    parser.add_argument('--preset', help="gain preset (default: the scenario's)")
    parser.add_argument('--clock', choices=('lockstep', 'realtime'), default='realtime',
                        help='driver clock mode (default realtime)')
    parser.add_argument('--duration', type=float,
                        help="graph seconds to run (default: the scenario's; 0 = until Ctrl-C); "
                        'the driver stops stepping exactly there')
    parser.add_argument('--domain', type=domain_id,
                        help='ROS_DOMAIN_ID, 0..232 (default: a free private one)')
    parser.add_argument('--namespace', type=namespace, default='/',
                        help='ROS namespace of the graph (default /): its topics and services '
                        'under it, e.g. /arm1/joint_states, and /clock, /diagnostics remapped '
                        'into it, so that graphs in one domain do not meet')
    parser.add_argument('--composed', action='store_true',
                        help='run every node in one process under one executor')
    parser.add_argument('--no-fifo', dest='fifo', action='store_false',
                        help='realtime: keep the default scheduler for the driver and the '
                        'controller (default: they ask for SCHED_FIFO 50)')
    parser.add_argument('--foxglove', nargs='?', type=port_number, const=FOXGLOVE_PORT,
                        metavar='PORT', help='also start the Foxglove bridge, its WebSocket '
                        f'server on PORT (default {FOXGLOVE_PORT}; 0 = a free port)')
    parser.add_argument('--ready-timeout', type=float, default=60.0,
                        help='seconds to wait for the graph to come up (default 60)')
    return parser.parse_args(argv)


def fail(code, message):
    """One line on stderr; returns the exit code."""
    print(f'launch_graph: {message}', file=sys.stderr, flush=True)
    return code


def main(argv=None):
    # A crash of the launcher itself (seen once, SIGSEGV at a Ctrl-C right after the graph came
    # up, not reproduced) prints every thread's Python stack to stderr.
    faulthandler.enable()
    args = parse_args(argv)
    try:
        scenario = load_scenario(args.scenario or 'exp_single_fault')
    except ScenarioError as err:
        return fail(EXIT_USAGE, err)
    law = args.controller or scenario.laws[0]
    duration = scenario.duration if args.duration is None else args.duration
    workdir = tempfile.TemporaryDirectory(prefix='launch_graph_')
    try:
        params = graph_parameters(scenario, law, preset=args.preset, workdir=workdir.name)
    except ValueError as err:            # a scenario the graph cannot run (an offline setting)
        return fail(EXIT_USAGE, err)
    params['driver']['duration'] = duration
    nodes = GRAPH_NODES
    if args.foxglove is not None:
        nodes += ('foxglove',)
        params['foxglove'] = {'port': args.foxglove}
    graph = Graph(GraphConfig(clock_mode=args.clock, params=params, domain_id=args.domain,
                              namespace=args.namespace, nodes=nodes, autostart=False,
                              composed=args.composed, fifo=args.fifo))

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())

    try:
        graph.start()
    except RuntimeError as err:          # the --domain asked for is in use
        return fail(EXIT_USAGE, err)
    # while the nodes run, a line of the launcher's own is one write among theirs
    forward_line(f'launch_graph: ROS_DOMAIN_ID={graph.domain.id}'
                 f'{"" if graph.namespace == "/" else ", namespace " + graph.namespace}, '
                 f'scenario {scenario.name}, '
                 f'{law}, {args.clock}{", composed" if args.composed else ""}'
                 f'{", SCHED_FIFO requested" if args.fifo and args.clock == "realtime" else ""}')
    died = unreachable = None
    try:
        try:
            graph.wait_ready(args.ready_timeout)
        except TimeoutError as err:
            unreachable = err
            raise
        if args.foxglove is not None:
            forward_line(f'launch_graph: Foxglove: open ws://127.0.0.1:{graph.foxglove_port()} '
                         '(Open connection, Foxglove WebSocket)')
        graph.begin()
        forward_line('launch_graph: graph ready, loop closed')
        started = time.monotonic()
        while not stop.wait(0.1):
            died = graph.dead()
            if died or graph.status.finished:
                break
        if not died:
            elapsed = time.monotonic() - started
            forward_line(f'launch_graph: stopping at graph time {graph.graph_time():.3f} s '
                         f'({elapsed:.1f} s of wall time)')
    except (TimeoutError, RuntimeError) as err:
        print(f'launch_graph: {err}', file=sys.stderr, flush=True)
        if unreachable is None:
            died = died or graph.dead() or 'startup'
    finally:
        started_stop = time.monotonic()
        codes = graph.stop()
        print(f'launch_graph: all nodes stopped in {time.monotonic() - started_stop:.1f} s, '
              f'exit codes {codes}', flush=True)
    if unreachable is not None:
        return EXIT_UNREACHABLE
    if died:
        if died in graph.processes:
            fail(EXIT_RUN_FAILED, f'node {died} died with exit code {codes[died]}')
        return EXIT_RUN_FAILED
    status = graph.status
    if stop.is_set() and duration and not status.finished:
        return fail(EXIT_INTERRUPTED, f'interrupted before the planned {duration:g} s')
    verdict = status_verdict(status, duration, scenario.dt)
    print(f'launch_graph: {verdict.line()}', file=sys.stderr if verdict.failed else sys.stdout,
          flush=True)
    return EXIT_RUN_FAILED if verdict.failed else EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
