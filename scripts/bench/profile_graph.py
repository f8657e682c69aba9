#!/usr/bin/env python3
"""Where the time of a control step goes: profile every process of a running lockstep graph.

    .venv/bin/python scripts/bench/profile_graph.py [--tool perf|py-spy] [--composed]
        [--seconds 8] [--out DIR]

Starts exp_single_fault (AFTC-SSMC) with the recorder in lockstep, lets it run 2 s, then samples
each process for `--seconds` s while the graph runs, and prints per process its CPU per control
step and
- `--tool perf` (default; Debian `linux-perf`): the share of the CPU samples per shared object:
  the Python interpreter, Fast DDS, rclpy, numpy, Pinocchio, libc, the kernel;
- `--tool py-spy` (`pip install -r requirements-bench.txt`): the Python lines with the most
  samples, by their own time and including callees (native time is charged to the Python line
  that called it).
The raw profiles stay in `--out` (perf.data files or py-spy collapsed stacks). `make profile`.
"""
import argparse
import collections
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_graph import cpu_seconds  # noqa: E402

from fara_bringup.graph import GRAPH_NODES, Graph, GraphConfig  # noqa: E402
from fara_bringup.scenario_params import graph_parameters  # noqa: E402
from ftc_core.scenario import load_scenario  # noqa: E402


def profiler(tool, pid, seconds, out):
    if tool == 'perf':
        return ['perf', 'record', '-F', '499', '-o', str(out), '-p', str(pid), '--', 'sleep',
                str(seconds)]
    return ['py-spy', 'record', '-d', str(seconds), '-r', '200', '-f', 'raw', '-o', str(out),
            '--pid', str(pid), '--nonblocking']


def perf_shares(path, top=8):
    done = subprocess.run(['perf', 'report', '-i', str(path), '--no-children', '--sort', 'dso',
                           '--stdio'], capture_output=True, text=True)
    rows = [line.split() for line in done.stdout.splitlines()
            if line.strip() and not line.startswith('#')]
    return [(float(r[0].rstrip('%')), r[1]) for r in rows[:top] if r[0].endswith('%')]


def pyspy_lines(path, top=8):
    own, total, samples = collections.Counter(), collections.Counter(), 0
    for line in Path(path).read_text().splitlines():
        stack, _, count = line.rpartition(' ')
        if not stack:
            continue
        frames, n = stack.split(';'), int(count)
        samples += n
        own[frames[-1]] += n
        for frame in set(frames):
            total[frame] += n
    return ([(100.0 * n / samples, f) for f, n in own.most_common(top)],
            [(100.0 * n / samples, f) for f, n in total.most_common(top + 4)
             if not f.startswith(('Thread.', '_bootstrap'))][:top])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--tool', choices=('perf', 'py-spy'), default='perf')
    parser.add_argument('--composed', action='store_true', help='every node in one process')
    parser.add_argument('--seconds', type=int, default=8)
    parser.add_argument('--out', help='directory for the raw profiles (default: a new temp dir)')
    args = parser.parse_args(argv)
    if shutil.which(args.tool) is None:
        sys.exit(f'profile_graph: {args.tool} not found (perf: apt-get install linux-perf; '
                 'py-spy: .venv/bin/pip install -r requirements-bench.txt)')
    out = Path(args.out or tempfile.mkdtemp(prefix='profile_graph_'))
    out.mkdir(parents=True, exist_ok=True)
    scenario = load_scenario('exp_single_fault')
    with tempfile.TemporaryDirectory(prefix='profile_graph_') as workdir:
        params = graph_parameters(scenario, 'aftc_ssmc', workdir=workdir)
        params['driver']['duration'] = 0.0
        params['recorder'] = {'output': str(Path(workdir) / 'bag'),
                              'metadata': json.dumps({'controller': 'aftc_ssmc'})}
        graph = Graph(GraphConfig(clock_mode='lockstep', params=params, echo=False,
                                  nodes=GRAPH_NODES + ('recorder',), autostart=False,
                                  composed=args.composed))
        graph.start()
        try:
            graph.wait_ready(timeout=60)
            graph.wait_recording()
            graph.begin()
            time.sleep(2.0)
            pids = {key: process.pid for key, process in graph.processes.items()}
            files = {key: out / f'{key}.{"data" if args.tool == "perf" else "txt"}'
                     for key in pids}
            cpu0, step0 = {k: cpu_seconds(p) for k, p in pids.items()}, graph.status.step
            start = time.monotonic()
            running = [subprocess.Popen(profiler(args.tool, pid, args.seconds, files[key]),
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                       for key, pid in pids.items()]
            for process in running:
                process.wait()
            wall = time.monotonic() - start
            cpu1, steps = {k: cpu_seconds(p) for k, p in pids.items()}, graph.status.step - step0
        finally:
            graph.stop()
    print(f'lockstep{" composed" if args.composed else ""}: {steps / wall:.0f} steps/s while '
          f'profiled ({args.tool}); raw profiles in {out}')
    for key in pids:
        print(f'== {key}: {1e6 * (cpu1[key] - cpu0[key]) / max(steps, 1):.0f} us of CPU per step')
        if args.tool == 'perf':
            for share, dso in perf_shares(files[key]):
                print(f'  {share:5.1f} %  {dso}')
        else:
            own, total = pyspy_lines(files[key])
            print('  own time:')
            for share, frame in own:
                print(f'  {share:5.1f} %  {frame[:110]}')
            print('  including callees:')
            for share, frame in total:
                print(f'  {share:5.1f} %  {frame[:110]}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
