#!/usr/bin/env python3
"""Analyse recorded runs of the graph: metrics per bag and per joint, and a comparison.

    .venv/bin/python scripts/analyze_bag.py BAG [BAG ...] [--json] [--csv FILE|-] [--plot DIR]
                                            [--settle S] [--dt S]

BAG is a rosbag2 directory in MCAP storage (the recorder's, or `ros2 bag record -s mcap`'s).
Prints a table per bag (ftc_core.metrics: tracking, synchronisation, estimation, detection,
torque; late and missed cycles; what the bag lacks) and, with several bags, the second and later
as ratios to the first. --json prints the same as one JSON document instead; --csv writes long
rows (bag, label, joint, metric, unit, value) to FILE or stdout; --plot DIR writes paper-style
PNG figures overlaying the bags (fault estimation with thresholds as Figs. 10/13, tracking errors
as Figs. 11/14, synchronisation errors as Figs. 12/15, commanded torques). Says how long it took.
Exit code 2 with one line on stderr for a path that is not a readable bag.
"""
import argparse
import csv
import json
import sys
import time

from ftc_bag_tools.analysis import (CSV_HEADER, analyze, compare, csv_rows, format_report)
from ftc_bag_tools.bag_reader import BagError, read_bag
from ftc_bag_tools.figures import make_plots
from ftc_core.metrics import DEFAULT_SETTLE

EXIT_BAG = 2


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('bags', nargs='+', metavar='BAG', help='rosbag2 MCAP bag directory')
    parser.add_argument('--json', action='store_true', help='print JSON instead of tables')
    parser.add_argument('--csv', metavar='FILE', help="write CSV rows to FILE ('-' = stdout)")
    parser.add_argument('--plot', metavar='DIR', help='write PNG figures to DIR')
    parser.add_argument('--settle', type=float, default=DEFAULT_SETTLE, metavar='S',
                        help=f's of start-up left out of every metric (default {DEFAULT_SETTLE})')
    parser.add_argument('--dt', type=float, default=None, metavar='S',
                        help='control period in s (default: run metadata, else the stamps)')
    args = parser.parse_args(argv)
    if args.json and args.csv == '-':
        parser.error('--json and --csv - both write to stdout: give --csv a FILE')
    if not args.settle >= 0:
        parser.error(f'--settle must be >= 0 s, got {args.settle}')
    start = time.perf_counter()
    try:
        runs = [read_bag(bag, dt=args.dt) for bag in args.bags]
    except BagError as err:
        print(f'analyze_bag: {err}', file=sys.stderr)
        return EXIT_BAG
    read_time = time.perf_counter() - start
    results = [analyze(run, args.settle) for run in runs]
    comparison = compare(results)
    plots = []
    if args.plot:
        plots = make_plots(runs, results, args.plot)
    elapsed = time.perf_counter() - start
    steps = sum(r['steps'] for r in results)
    timing = (f'analysed {len(runs)} bag(s), {steps} steps, in {elapsed:.2f} s of wall time '
              f'(reading {read_time:.2f} s' + (f', figures {elapsed - read_time:.2f} s'
                                                if plots else '') + ')')
    out = sys.stdout
    if args.csv:
        handle = sys.stdout if args.csv == '-' else open(args.csv, 'w', newline='')
        writer = csv.writer(handle)
        writer.writerow(CSV_HEADER)
        writer.writerows(csv_rows(results, comparison))
        if handle is not sys.stdout:
            handle.close()
        else:
            out = sys.stderr     # keep stdout machine-readable
    if args.json:
        doc = {'bags': results, 'comparison': comparison, 'figures': plots,
               'elapsed': elapsed}
        print(json.dumps(doc, indent=1, allow_nan=False), file=out)
        print(timing, file=sys.stderr)
    else:
        if out is sys.stdout:
            print(format_report(results, comparison), file=out)
            if plots:
                print(f'\nfigures in {args.plot}: {", ".join(plots)}', file=out)
        print(timing, file=out if out is sys.stdout else sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
