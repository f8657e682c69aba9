#!/usr/bin/env python3
"""Time scripts/analyze_bag.py's reading and metrics on a synthetic 60 s run at 500 Hz.

    .venv/bin/python scripts/bench/bench_analyze_bag.py [--duration 60] [--keep DIR] [--json]

Simulates exp_single_fault (AFTC-SSMC, faults moved to half the duration) offline, writes it as a
bag of the graph's topics with the project's writer (tests/graph/bag_factory.py), then times
read_bag (bulk CDR decoding) and the metrics, and checks the record against the simulation.
"""
import argparse
import dataclasses
import json
import pathlib
import sys
import tempfile
import time

import numpy as np

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'tests' / 'graph'))

from bag_factory import write_bag  # noqa: E402
from ftc_bag_tools.analysis import analyze  # noqa: E402
from ftc_bag_tools.bag_reader import read_bag  # noqa: E402
from ftc_core.scenario import load_scenario  # noqa: E402
from ftc_core.simulator import simulate  # noqa: E402


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--duration', type=float, default=60.0, help='s of run (default 60)')
    parser.add_argument('--keep', help='write the bag to this new directory and keep it')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    args = parser.parse_args(argv)
    base = load_scenario('exp_single_fault')
    sc = dataclasses.replace(base, duration=args.duration, faults_label='custom', faults=tuple(
        dataclasses.replace(f, start=args.duration / 2) for f in base.faults))
    sim = simulate(sc, 'aftc_ssmc')
    with tempfile.TemporaryDirectory() as tmp:
        bag = pathlib.Path(args.keep) if args.keep else pathlib.Path(tmp) / 'bench_bag'
        start = time.perf_counter()
        write_bag(sim, bag, faults=sc.faults)
        written = time.perf_counter() - start
        size = sum(f.stat().st_size for f in bag.iterdir())
        start = time.perf_counter()
        run = read_bag(bag)
        read = time.perf_counter() - start
        analyze(run)
        total = time.perf_counter() - start
    same = np.array_equal(run.record.q, sim.q[:-1]) and np.array_equal(
        run.record.torque_estimate, sim.torque_estimate[:-1])
    if args.json:
        print(json.dumps({'duration': args.duration, 'steps': int(sim.t.size),
                          'bag_mib': size / 2**20, 'read': read, 'read_and_metrics': total,
                          'same': bool(same)}))
    else:
        print(f'{args.duration:g} s run, {sim.t.size} steps, bag {size / 2**20:.1f} MiB '
              f'(written in {written:.1f} s): read {read:.2f} s, read + metrics {total:.2f} s; '
              f'record equals the simulation: {same}')
    return 0 if same else 1


if __name__ == '__main__':
    sys.exit(main())
