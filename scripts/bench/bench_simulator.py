#!/usr/bin/env python3
"""Speed of the offline simulator: one run of each scenario preset (its first controller and
first variant), median of 3, as control steps per second, microseconds per step and simulated
seconds per wall second.

    .venv/bin/python scripts/bench/bench_simulator.py [--repeat 3] [--duration S] [--json]

Not part of the tests. The loop time is measured inside simulate() (set-up and the sampled-loop
check of the controller, ~0.1 s, excluded).
"""
import argparse
import json
import os
import platform
import statistics
import sys

import numpy as np
import pinocchio

from ftc_core.scenario import load_scenario, scenario_names
from ftc_core.simulator import simulate


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--repeat', type=int, default=3)
    parser.add_argument('--duration', type=float, default=None,
                        help='override the scenario duration [s] (default: the preset\'s)')
    parser.add_argument('--json', action='store_true',
                        help='print one JSON list of the rows instead of the table')
    args = parser.parse_args(argv)
    try:
        load = os.getloadavg()
    except OSError:
        load = (float('nan'),) * 3
    out = (lambda *a, **k: None) if args.json else print
    out(f'machine: {platform.machine()} {platform.processor() or ""}, {os.cpu_count()} cores, '
          f'load average {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f}; Python '
          f'{platform.python_version()}, numpy {np.__version__}, pinocchio {pinocchio.__version__}')
    out(f'{"scenario":22s} {"law":10s} {"dt [ms]":>8s} {"steps":>7s} {"steps/s":>9s} '
          f'{"us/step":>8s} {"x real time":>12s}')
    rows = []
    for name in scenario_names():
        sc = load_scenario(name)
        raw = dict(sc.raw)
        if args.duration:
            raw['duration'] = args.duration
        sc = load_scenario(raw)
        law, variant = sc.runs()[0]
        walls = []
        for _ in range(args.repeat):
            rec = simulate(sc, law, variant)
            walls.append(rec.wall_time)
        wall = statistics.median(walls)
        steps = rec.t.size
        rows.append({'scenario': name, 'law': law, 'dt_ms': sc.dt * 1e3, 'steps': steps,
                     'steps_per_s': steps / wall, 'us_per_step': wall / steps * 1e6,
                     'x_real_time': steps * sc.dt / wall})
        out(f'{name:22s} {law:10s} {sc.dt * 1e3:8.2f} {steps:7d} {steps / wall:9.0f} '
            f'{wall / steps * 1e6:8.1f} {steps * sc.dt / wall:12.1f}')
    if args.json:
        print(json.dumps(rows))
    return 0


if __name__ == '__main__':
    sys.exit(main())
