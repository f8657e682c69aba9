#!/usr/bin/env python3
"""The batched core's cost per case and 500 Hz step, beside the Pinocchio calls it makes.

    .venv/bin/python scripts/bench/bench_batch.py [--sizes 1 16 128 1024] [--duration 2] [--json]

For each batch size N, runs N cases of the `default` campaign preset (its first N, repeated
when N is larger; every fault kind, 2048-line encoders, model error) for `--duration` seconds
through the offline simulator's batched loop (ftc_core.simulator.simulate_many: drive with
faults and encoders, controller, observer with detection and classification, divergence
masks) and prints the loop's wall time per case and step. Beside it, the same Pinocchio calls
on (N, 3) arrays alone: per step the plant's RK4 (4 ABA), the ESO's model (1 ABA), the law's
computed torque (1 RNEA) and the torque estimate M phi (2 RNEA), through BatchDynamics. The
ratio of the two is what the design adds to Pinocchio (the issue's limit: 3x at N = 1,024).
Not part of the tests; `make bench` runs it through bench_all.py.
"""
import argparse
import json
import sys
import time

import numpy as np

from ftc_core.campaign import load_campaign
from ftc_core.dynamics import BatchDynamics
from ftc_core.robot_model import load_robot
from ftc_core.simulator import simulate_many


def _cases(count, duration):
    """The first `count` scenarios of the default campaign (repeated), shortened and all of
    one model error so that they make one batch."""
    base = [c.scenario for c in load_campaign('default').cases
            if c.inputs['payload_mass'] == 0.0]
    return [dict(base[i % len(base)], duration=duration) for i in range(count)]


def _pinocchio_per_step(n_runs, repeats=200):
    """us per step of the 8 Pinocchio calls a batched step makes, for N runs."""
    plant, nominal = BatchDynamics(load_robot()), BatchDynamics(load_robot())
    rng = np.random.default_rng(0)
    q, dq, tau = (rng.uniform(-1.0, 1.0, (n_runs, 3)) for _ in range(3))
    start = time.perf_counter()
    for _ in range(repeats):
        for _ in range(4):
            plant.forward_dynamics(q, dq, tau)
        nominal.forward_dynamics(q, dq, tau)
        nominal.inverse_dynamics(q, dq, tau)
        nominal.mass_times(q, tau)
    return 1e6 * (time.perf_counter() - start) / repeats


def measure(n_runs, duration):
    records = simulate_many(_cases(n_runs, duration), batch_size=n_runs)
    failed = [r for r in records if isinstance(r, Exception)]
    if failed:
        raise SystemExit(f'bench_batch: a case failed: {failed[0]}')
    # SimulationRecord.wall_time: the loop's wall time shared out over the batch's runs
    loop = 1e6 * sum(r.wall_time for r in records) / (records[0].steps_planned)
    calls = _pinocchio_per_step(n_runs)
    return {'N': n_runs, 'duration': duration, 'us_per_case_step': loop / n_runs,
            'pinocchio_us_per_case_step': calls / n_runs,
            'ratio': loop / calls, 'diverged': sum(r.diverged for r in records)}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--sizes', type=int, nargs='+', default=[1, 16, 128, 1024])
    parser.add_argument('--duration', type=float, default=2.0, help='s per case (default 2)')
    parser.add_argument('--json', action='store_true', help='one JSON object per size')
    args = parser.parse_args(argv)
    if not all(n >= 1 for n in args.sizes) or not args.duration > 0:
        parser.error('sizes must be >= 1 and --duration > 0')
    if not args.json:
        print(f'{"N":>6} | {"batched step / case":>20} | {"its Pinocchio calls":>20} | ratio')
    for n_runs in args.sizes:
        r = measure(n_runs, args.duration)
        if args.json:
            print(json.dumps(r))
        else:
            print(f'{n_runs:6d} | {r["us_per_case_step"]:17.2f} us | '
                  f'{r["pinocchio_us_per_case_step"]:17.2f} us | {r["ratio"]:5.2f}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
