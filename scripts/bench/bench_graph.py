#!/usr/bin/env python3
"""Speed and timing of the node graph with real computation and the recorder running.

    .venv/bin/python scripts/bench/bench_graph.py --clock lockstep [--composed] [--duration 20]
    .venv/bin/python scripts/bench/bench_graph.py --clock realtime [--fifo] [--duration 60]
        [--repeat N] [--no-recorder] [--foxglove] [--json]

One run of exp_single_fault (AFTC-SSMC, the Eq. 55 faults from 10 s, encoders, model error) per
repeat, from the driver's first step to its last (`duration` of graph time):
- lockstep: control steps per second of wall time and x real time;
- realtime: the driver's run summary (share of periods closed in time, command latency p50/p99,
  tick period jitter p99, late and missed cycles);
- both: CPU per control step of each process (user + system, all threads, from /proc), and the
  bag checked for loss: every step of the run must be a row of `read_bag` (no topic missing).
In lockstep each repeat first runs the reference ring (`fara_bringup.ring`: three nodes
forwarding one JointState per hop, no computation; three processes, or one with `--composed`)
for as many steps, on a private domain of its own, so that the graph's rate is also given as a
ratio to what rclpy allows on the same machine at the same moment (`--no-ring`: without it).
`--fifo` makes the driver and the controller (or the container) ask for SCHED_FIFO 50 (as the
launchers do by default; without it the benchmark measures the default scheduler;
root or CAP_SYS_NICE). `--foxglove` adds the Foxglove bridge and a client of it (in this
process, ftc_foxglove_bridge.ws_client) subscribed to every topic of the graph, so that the bridge
forwards every message (its worst case; without a client it subscribes to nothing), and reports
the messages the client received. Not part of the tests; `make bench` runs it through
bench_all.py.
"""
import argparse
import dataclasses
import json
import os
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

from fara_bringup.domain import graph_environment, reserve_domain
from fara_bringup.graph import COMPOSED_KEY, GRAPH_NODES, GRAPH_TOPICS, Graph, GraphConfig
from fara_bringup.harness import wait_until
from fara_bringup.processes import ManagedProcess, stop_all
from fara_bringup.ring import DONE_PATTERN, ROLES
from fara_bringup.scenario_params import graph_parameters
from ftc_bag_tools.bag_reader import read_bag
from ftc_core.scenario import load_scenario
from ftc_foxglove_bridge.bridge_node import FORWARDER_NODE
from ftc_foxglove_bridge.ws_client import FoxgloveClient

SUMMARY = re.compile(
    r'run summary \((?P<mode>\w+)\): (?P<steps>\d+) steps, late (?P<late>\d+), missed '
    r'(?P<missed>\d+), rejected (?P<rejected>\d+); periods closed in time (?P<in_time>[\d.]+) %; '
    r'command latency p50/p99/max (?P<lat50>[\d.na]+)/(?P<lat99>[\d.na]+)/(?P<latmax>[\d.na]+) '
    r'ms(?:; period p50/p99/max [\d.na]+/(?P<per99>[\d.na]+)/(?P<permax>[\d.na]+) ms, jitter '
    r'p99 (?P<jitter99>[\d.na]+) us)?')


def cpu_seconds(pid):
    """User + system CPU time of a process and all its threads so far [s]."""
    with open(f'/proc/{pid}/stat') as fh:
        fields = fh.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def watch_everything(graph):
    """A Foxglove client subscribed to every topic of the graph, returned once the bridge
    subscribes to each; (client, {topic: list of the messages received})."""
    client = FoxgloveClient(f'ws://127.0.0.1:{graph.foxglove_port()}')
    client.wait_for_channels(GRAPH_TOPICS, timeout=30)
    received = {topic: client.subscribe(topic) for topic in GRAPH_TOPICS}
    for topic in GRAPH_TOPICS:
        wait_until(lambda: any(i.node_name == FORWARDER_NODE for i in
                               graph.probe.get_subscriptions_info_by_topic(topic)), 30,
                   f'the bridge forwarding {topic}')
    return client, received


def run_ring(steps, composed=False):
    """The reference ring for `steps` lockstep steps; a dict of figures (steps/s, CPU per step
    of each process from the ring's first closed step to its last)."""
    ring_args = ['--ros-args', '-p', f'steps:={steps}']
    if composed:
        argv = [sys.executable, '-m', 'fara_bringup.container']
        for role, node_class in ROLES.items():
            argv += ['--node', f'fara_bringup.ring:{node_class.__name__}'] + (
                ring_args if role == 'driver' else [])
        commands = {COMPOSED_KEY: argv}
    else:
        commands = {role: [sys.executable, '-m', 'fara_bringup.ring', '--role', role]
                    + (ring_args if role == 'driver' else []) for role in ROLES}
    with reserve_domain() as domain:
        env = graph_environment(domain.id)
        processes = {key: ManagedProcess(key, argv, env) for key, argv in commands.items()}
        driver = processes[COMPOSED_KEY if composed else 'driver']
        try:
            driver.wait_for_line(r'ring: timing from step 0', timeout=60)
            cpu0 = {key: cpu_seconds(p.pid) for key, p in processes.items()}
            line = driver.wait_for_line(DONE_PATTERN, timeout=60 + steps / 50)
            cpu1 = {key: cpu_seconds(p.pid) for key, p in processes.items()}
        finally:
            codes = stop_all(list(processes.values()))
    if any(codes.values()):
        raise RuntimeError(f'a ring process exited with an error: {codes}')
    wall = float(re.search(DONE_PATTERN, line).group(2))
    return {'steps': steps, 'wall': wall, 'steps_per_s': steps / wall,
            'cpu_us_per_step': {key: 1e6 * (cpu1[key] - cpu0[key]) / steps for key in cpu0}}


def run_once(clock, duration, composed=False, recorder=True, fifo=False, law='aftc_ssmc',
             foxglove=False):
    """One recorded run; returns a dict of figures."""
    scenario = dataclasses.replace(load_scenario('exp_single_fault'), duration=duration)
    nodes = GRAPH_NODES + (('recorder',) if recorder else ()) + (('foxglove',) if foxglove
                                                                 else ())
    with tempfile.TemporaryDirectory(prefix='bench_graph_') as workdir:
        params = graph_parameters(scenario, law, workdir=workdir)
        params['driver']['duration'] = duration
        bag = Path(workdir) / 'bag'
        if recorder:
            params['recorder'] = {'output': str(bag), 'metadata': json.dumps(
                {'controller': law, 'dt': scenario.dt, 'trajectory': scenario.trajectory})}
        if foxglove:
            params['foxglove'] = {'port': 0}
        graph = Graph(GraphConfig(clock_mode=clock, params=params, nodes=nodes, echo=False,
                                  autostart=False, composed=composed, fifo=fifo))
        graph.start()
        client = None
        try:
            graph.wait_ready(timeout=60)
            if recorder:
                graph.wait_recording(GRAPH_TOPICS)
            if foxglove:
                client, received = watch_everything(graph)
            pids = {key: process.pid for key, process in graph.processes.items()}
            cpu0 = {key: cpu_seconds(pid) for key, pid in pids.items()}
            start = time.monotonic()
            graph.begin()
            graph.wait_for_status(lambda s: s.finished, timeout=20 * duration + 60,
                                  what='the end of the run')
            wall = time.monotonic() - start
            cpu1 = {key: cpu_seconds(pid) for key, pid in pids.items()}
            if recorder:
                graph.flush_recording()    # the last messages in the bag before the stop
        finally:
            if client is not None:
                client.close()
            codes = graph.stop()
        if any(codes.values()):
            raise RuntimeError(f'a process exited with an error: {codes}')
        steps = round(duration / scenario.dt)
        out = {'clock': clock, 'composed': composed, 'recorder': recorder, 'fifo': fifo,
               'foxglove': foxglove,
               'duration': duration, 'steps': steps, 'wall': wall,
               'steps_per_s': steps / wall, 'x_real_time': duration / wall,
               'cpu_us_per_step': {key: 1e6 * (cpu1[key] - cpu0[key]) / steps for key in pids}}
        lines = [line for process in graph.processes.values() for line in process.lines]
        found = [m for m in map(SUMMARY.search, lines) if m]
        if found:
            m = found[-1].groupdict()
            out.update({'late': int(m['late']), 'missed': int(m['missed']),
                        'in_time_share': float(m['in_time']) / 100.0,
                        'latency_p50_ms': float(m['lat50']), 'latency_p99_ms': float(m['lat99']),
                        'latency_max_ms': float(m['latmax'])})
            if m['jitter99'] is not None:
                out.update({'period_p99_ms': float(m['per99']),
                            'period_max_ms': float(m['permax']),
                            'jitter_p99_us': float(m['jitter99'])})
        if foxglove:
            out['foxglove_messages'] = sum(map(len, received.values()))
            out['foxglove_joint_states'] = len(received['/joint_states'])
        if recorder:
            rows = read_bag(bag).record.t.size
            out['bag_rows'] = rows
            out['bag_rows_missing'] = steps - rows
    return out


def describe(r):
    what = (f"{r['clock']:8s} {'composed ' if r['composed'] else 'processes'}"
            f"{' +recorder' if r['recorder'] else ''}{' +foxglove' if r['foxglove'] else ''}"
            f"{' fifo' if r['fifo'] else ''}")
    text = f"{what}: {r['steps_per_s']:6.0f} steps/s ({r['x_real_time']:.2f}x real time)"
    if r['clock'] == 'realtime':
        text += (f"; in time {100 * r['in_time_share']:.2f} %, latency p50/p99 "
                 f"{r['latency_p50_ms']:.3f}/{r['latency_p99_ms']:.3f} ms, jitter p99 "
                 f"{r.get('jitter_p99_us', float('nan')):.0f} us, late {r['late']}")
    if r['recorder']:
        text += f"; bag rows missing {r['bag_rows_missing']}"
    if r['foxglove']:
        text += (f"; Foxglove client got {r['foxglove_messages']} messages "
                 f"({r['foxglove_joint_states']} joint states of {r['steps'] + 1})")
    cpu = ', '.join(f'{k} {v:.0f}' for k, v in r['cpu_us_per_step'].items())
    text += f'\n    CPU per step [us]: {cpu} (total {sum(r["cpu_us_per_step"].values()):.0f})'
    ring = r.get('ring')
    if ring:
        cpu = ', '.join(f'{k} {v:.0f}' for k, v in ring['cpu_us_per_step'].items())
        text += (f"\n    ring ({'one process' if r['composed'] else 'three processes'}): "
                 f"{ring['steps_per_s']:.0f} steps/s, graph/ring {r['ring_ratio']:.2f}; "
                 f"CPU per step [us]: {cpu} (total {sum(ring['cpu_us_per_step'].values()):.0f})")
    return text


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--clock', choices=('lockstep', 'realtime'), default='lockstep')
    parser.add_argument('--composed', action='store_true', help='every node in one process')
    parser.add_argument('--fifo', action='store_true', help='driver and controller SCHED_FIFO')
    parser.add_argument('--no-recorder', action='store_true')
    parser.add_argument('--foxglove', action='store_true',
                        help='with the Foxglove bridge and a client watching every topic')
    parser.add_argument('--duration', type=float,
                        help='graph seconds per run (default 20 lockstep, 60 realtime)')
    parser.add_argument('--repeat', type=int, default=1)
    parser.add_argument('--no-ring', action='store_true',
                        help='lockstep: without the reference ring before each run')
    parser.add_argument('--json', action='store_true', help='print one JSON object per run')
    args = parser.parse_args(argv)
    duration = args.duration or (20.0 if args.clock == 'lockstep' else 60.0)
    results = []
    for _ in range(args.repeat):
        ring = None
        if args.clock == 'lockstep' and not args.no_ring:
            ring = run_ring(round(duration / load_scenario('exp_single_fault').dt), args.composed)
        r = run_once(args.clock, duration, args.composed, not args.no_recorder, args.fifo,
                     foxglove=args.foxglove)
        if ring is not None:
            r.update(ring=ring, ring_ratio=r['steps_per_s'] / ring['steps_per_s'])
        results.append(r)
        print(json.dumps(r) if args.json else describe(r), flush=True)
    if args.repeat > 1 and not args.json:
        print(f"median {statistics.median(r['steps_per_s'] for r in results):.0f} steps/s"
              + (f", graph/ring {statistics.median(r['ring_ratio'] for r in results):.2f}"
                 if 'ring' in results[0] else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main())
