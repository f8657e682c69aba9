#!/usr/bin/env python3
"""Campaign throughput on this machine: cases per minute and simulated seconds per wall second.

    .venv/bin/python scripts/bench/bench_campaign.py [--jobs 2] [--limit 1024] [--json]

Runs the first `--limit` cases of the `default` campaign preset (14 s cases at 500 Hz: encoders,
model error, every fault kind) with `--jobs` worker processes into a temporary directory, as
`scripts/campaign.py default --jobs 2` does, and times them (pool start-up included). Not part of
the tests; `make bench` runs it through bench_all.py.
"""
import argparse
import json
import os
import sys
import tempfile
import time

from ftc_core.campaign import load_campaign, run_campaign


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--jobs', type=int, default=os.cpu_count())
    parser.add_argument('--limit', type=int, default=1024, help='cases to run (default 1024)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    args = parser.parse_args(argv)
    campaign = load_campaign('default')
    with tempfile.TemporaryDirectory(prefix='bench_campaign_') as out:
        start = time.monotonic()
        summary = run_campaign(campaign, out, jobs=args.jobs, progress=False, limit=args.limit)
        wall = time.monotonic() - start
        summary.table.close()
        rows = summary.rows
    cases = len(rows)
    simulated = sum(row['duration'] for row in rows)
    result = {'jobs': args.jobs, 'cases': cases, 'wall': wall,
              'cases_per_min': 60.0 * cases / wall, 'x_real_time': simulated / wall,
              'statuses': sorted({row['status'] for row in rows})}
    if args.json:
        print(json.dumps(result))
    else:
        print(f"{cases} cases of the default campaign with --jobs {args.jobs}: {wall:.1f} s, "
              f"{result['cases_per_min']:.1f} cases/min, {result['x_real_time']:.1f} simulated "
              f"s per wall s (statuses {', '.join(result['statuses'])})")
    return 0


if __name__ == '__main__':
    sys.exit(main())
