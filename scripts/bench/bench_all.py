#!/usr/bin/env python3
"""Run every benchmark and write their figures as a table into docs/performance.md.

    .venv/bin/python scripts/bench/bench_all.py [--out docs/performance.md] [--quick]

(`make bench`.) Each figure comes from one of the scripts beside this one, run as a child process
with `--json`; the table gives, per figure, the target of the performance issue, the median and
the spread over the runs (or the p50 / p99 within a run, where the figure is a distribution),
and the command that reproduces it. The table replaces the part of the file between the
`bench_all` markers; the rest of the file (the analysis) is left as it is. About 12 minutes on
the 2-core machine (`--quick`: shorter runs, about 4 minutes, for a look, not for the docs).
"""
import argparse
import datetime
import json
import os
import platform
import statistics
import subprocess
import sys
from importlib import metadata
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
BEGIN, END = '<!-- bench_all:begin -->', '<!-- bench_all:end -->'


RAW = ROOT / 'runs' / 'bench' / 'bench_all.jsonl'   # every result as it comes (runs/: not in git)


def bench(script, *args):
    """The JSON objects a bench script prints, one per line (also appended to RAW)."""
    argv = [sys.executable, str(HERE / script), *map(str, args), '--json']
    print('bench_all: ' + ' '.join(['.venv/bin/python', f'scripts/bench/{script}',
                                    *map(str, args)]), flush=True)
    done = subprocess.run(argv, capture_output=True, text=True, cwd=ROOT)
    if done.returncode != 0:
        sys.exit(f'bench_all: {script} failed ({done.returncode}):\n{done.stdout}{done.stderr}')
    results = [json.loads(line) for line in done.stdout.splitlines()
               if line.startswith(('{', '['))]
    with RAW.open('a') as fh:
        fh.write(json.dumps({'script': script, 'args': list(map(str, args)),
                             'results': results}) + '\n')
    return results


def command(script, *args):
    return '`' + ' '.join(['.venv/bin/python', f'scripts/bench/{script}', *map(str, args)]) + '`'


def spread(values, fmt):
    values = sorted(values)
    text = fmt.format(statistics.median(values))
    if len(values) > 1:
        text += f' ({fmt.format(values[0])}-{fmt.format(values[-1])}, {len(values)} runs)'
    return text


def machine():
    try:
        load = '{:.2f} / {:.2f} / {:.2f}'.format(*os.getloadavg())
    except OSError:
        load = 'n/a'
    with open('/proc/cpuinfo') as fh:
        model = next((line.split(':', 1)[1].strip() for line in fh
                      if line.startswith('model name')), platform.processor())
    versions = ', '.join(f'{name} {metadata.version(dist)}' for name, dist in (
        ('rclpy', 'ros-jazzy-rclpy'), ('Fast DDS', 'ros-fastrtps'), ('numpy', 'numpy'),
        ('pinocchio', 'pin'), ('mcap', 'mcap'), ('rosbags', 'rosbags')))
    return (f'{datetime.date.today().isoformat()}; {model}, {os.cpu_count()} cores, load '
            f'average before the runs {load}; Python {platform.python_version()}, {versions}')


def run_all(quick):
    rows = []   # (figure, target, value, command)
    lock_s, rt_s, repeat = (8, 20, 2) if quick else (20, 60, 3)

    sim = bench('bench_simulator.py', '--repeat', 3)[0]
    for r in sim:
        rows.append((f"offline simulator, {r['scenario']} ({r['law']}, dt {r['dt_ms']:g} ms)",
                     '>= 50x real time', f"{r['x_real_time']:.1f}x real time "
                     f"({r['steps_per_s']:.0f} steps/s, median of 3)",
                     command('bench_simulator.py', '--repeat', 3)))
    sizes = ['1', '16', '128', '1024']
    for r in bench('bench_batch.py', '--sizes', *sizes, '--duration', 2):
        rows.append((f"batched core, {r['N']} runs of `default` (500 Hz): per case and step",
                     '<= 3x its Pinocchio calls at N = 1024' if r['N'] == 1024 else '-',
                     f"{r['us_per_case_step']:.2f} us, {r['ratio']:.2f}x its Pinocchio calls "
                     f"({r['pinocchio_us_per_case_step']:.2f} us)",
                     command('bench_batch.py', '--sizes', *sizes, '--duration', 2)))
    limit = 256 if quick else 1024
    camp = bench('bench_campaign.py', '--jobs', 2, '--limit', limit)[0]
    rows.append((f'campaign throughput, {limit} cases of `default` (14 s each), 2 jobs',
                 '>= 1000 cases/min (10,000 in 10 min)',
                 f"{camp['cases_per_min']:.0f} cases/min ({camp['x_real_time']:.0f} simulated "
                 's per wall s)', command('bench_campaign.py', '--jobs', 2, '--limit', limit)))
    for composed in (False, True):
        args = ['--clock', 'lockstep', '--duration', lock_s, '--repeat', repeat] + (
            ['--composed'] if composed else [])
        runs = bench('bench_graph.py', *args)
        what = 'one process (composed)' if composed else 'a process per node'
        target = ('>= 10x real time, >= 0.3 of the ring' if composed else
                  '>= 2.5x real time, >= 0.6 of the ring')
        ring = 'one-process' if composed else 'three-process'
        rows.append((f'lockstep graph + recorder, {what}', target,
                     spread([r['x_real_time'] for r in runs], '{:.2f}x') + ' real time; '
                     + spread([r['steps_per_s'] for r in runs], '{:.0f}') + ' steps/s; '
                     + spread([r['ring_ratio'] for r in runs], '{:.2f}') + f' of the {ring} '
                     'ring (' + spread([r['ring']['steps_per_s'] for r in runs], '{:.0f}')
                     + ' steps/s, measured before each run)', command('bench_graph.py', *args)))
        missing = sum(r['bag_rows_missing'] for r in runs)
        rows.append((f'recorder, lockstep, {what}', 'no message lost',
                     f'{missing} of {sum(r["steps"] for r in runs)} steps missing from the bags',
                     command('bench_graph.py', *args)))
        cpu = {k: statistics.median(r['cpu_us_per_step'][k] for r in runs)
               for k in runs[0]['cpu_us_per_step']}
        ring_cpu = statistics.median(sum(r['ring']['cpu_us_per_step'].values()) for r in runs)
        rows.append((f'CPU per step, lockstep, {what}', '<= 1.2 ms in all' if not composed
                     else '-', f'{sum(cpu.values()):.0f} us in all: '
                     + ', '.join(f'{k} {v:.0f} us' for k, v in cpu.items())
                     + f' (the {ring} ring: {ring_cpu:.0f} us in all)',
                     command('bench_graph.py', *args)))
    for fifo in (False, True):
        args = ['--clock', 'realtime', '--duration', rt_s] + (['--fifo'] if fifo else [])
        (r,) = bench('bench_graph.py', *args)
        what = f"realtime 500 Hz + recorder, {rt_s} s{', SCHED_FIFO' if fifo else ''}"
        rows.append((f'{what}: periods closed in time', '>= 99.9 %' if fifo else '>= 99 %',
                     f"{100 * r['in_time_share']:.2f} % ({r['late']} late of {r['steps']})",
                     command('bench_graph.py', *args)))
        rows.append((f'{what}: state-to-command latency', 'p99 < 1 ms',
                     f"p50 {r['latency_p50_ms']:.3f} ms, p99 {r['latency_p99_ms']:.3f} ms, "
                     f"max {r['latency_max_ms']:.1f} ms", command('bench_graph.py', *args)))
        rows.append((f'{what}: driver period jitter', 'p99 < 0.2 ms',
                     f"p99 {r['jitter_p99_us']:.0f} us (period p99 {r['period_p99_ms']:.3f} "
                     f"ms, max {r['period_max_ms']:.1f} ms)", command('bench_graph.py', *args)))
    reads = [bench('bench_analyze_bag.py', '--duration', 60)[0] for _ in range(repeat)]
    rows.append(('analysis of a 60 s bag (read + metrics)', '< 3 s',
                 spread([r['read_and_metrics'] for r in reads], '{:.2f} s'),
                 command('bench_analyze_bag.py', '--duration', 60)))
    return rows


def table(rows, quick, measured):
    lines = [BEGIN, '', f'Measured {measured}.' + (' Quick runs (--quick).' if quick else ''),
             '', '| figure | target | measured | command |', '|---|---|---|---|']
    lines += [f'| {a} | {b} | {c} | {d} |' for a, b, c, d in rows]
    return '\n'.join(lines + ['', END])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--out', default=str(ROOT / 'docs' / 'performance.md'))
    parser.add_argument('--quick', action='store_true', help='shorter runs (not for the docs)')
    args = parser.parse_args(argv)
    measured = machine()        # before the runs (and so that a missing version fails at once)
    RAW.parent.mkdir(parents=True, exist_ok=True)
    RAW.write_text('')
    text = table(run_all(args.quick), args.quick, measured)
    out = Path(args.out)
    old = out.read_text() if out.exists() else f'# Performance\n\n{BEGIN}\n{END}\n'
    if BEGIN not in old or END not in old:
        sys.exit(f'bench_all: {out} has no {BEGIN} ... {END} section to replace')
    head, rest = old.split(BEGIN, 1)
    out.write_text(head + text + rest.split(END, 1)[1])
    print(text)
    print(f'bench_all: table written to {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
