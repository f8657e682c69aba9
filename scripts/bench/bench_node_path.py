#!/usr/bin/env python3
"""What the nodes' computation costs per 500 Hz step: the core calls of one control period at
N = 1, without ROS.

    .venv/bin/python scripts/bench/bench_node_path.py [--steps 3000] [--repeat 3] [--json]

Builds the exp_single_fault run (AFTC-SSMC, 2048-line encoders, model error, no fault within
the first 6 s) as the nodes build it (ftc_core.simulator.build_components: SimulatedDrive,
Controller, FaultObserver, the batched classes at N = 1) and times, per step, what the driver
(sample + apply), the controller (command) and the observer (update) call; the median over the
steps after the first 200, and the median and spread over `--repeat` runs. Not part of the
tests.
"""
import argparse
import json
import statistics
import sys
import time

import numpy as np

from ftc_core.simulator import build_components


def one_run(steps):
    comp = build_components('exp_single_fault', 'aftc_ssmc')
    drive, ctrl, obs = comp.drive, comp.controller, comp.observer
    estimate, classes = np.zeros(3), None
    times = {'driver': [], 'controller': [], 'observer': []}
    clock = time.perf_counter
    for k in range(steps):
        t = k * comp.scenario.dt
        a = clock()
        sample = drive.sample()
        b = clock()
        cmd = ctrl.command(k, t, sample.q_meas, sample.dq_meas, estimate, classes)
        c = clock()
        est = obs.update(k, t, sample.q_meas, sample.effort)
        d = clock()
        drive.apply(cmd.tau)
        e = clock()
        estimate, classes = est.phi_hat_filtered, est.fault_class
        if k >= 200:
            times['driver'].append(b - a + e - d)
            times['controller'].append(c - b)
            times['observer'].append(d - c)
    return {name: 1e6 * statistics.median(values) for name, values in times.items()}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--steps', type=int, default=3000)
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    args = parser.parse_args(argv)
    if args.steps <= 200 or args.repeat < 1:
        parser.error('--steps must be > 200 and --repeat >= 1')
    runs = [one_run(args.steps) for _ in range(args.repeat)]
    result = {name: {'median': statistics.median(r[name] for r in runs),
                     'min': min(r[name] for r in runs), 'max': max(r[name] for r in runs)}
              for name in runs[0]}
    if args.json:
        print(json.dumps(result))
    else:
        for name, r in result.items():
            print(f'{name:10s} {r["median"]:6.1f} us per step ({r["min"]:.1f}-{r["max"]:.1f}, '
                  f'{args.repeat} runs)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
