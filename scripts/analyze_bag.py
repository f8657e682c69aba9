#!/usr/bin/env python3
"""Analyse recorded runs of the graph: metrics per bag and per joint, and a comparison.

    .venv/bin/python scripts/analyze_bag.py BAG [BAG ...] [--json] [--csv FILE|-] [--plot DIR]
                                            [--format png|svg|pdf] [--settle S] [--dt S]

BAG is a rosbag2 directory in MCAP storage (the recorder's, or `ros2 bag record -s mcap`'s).
Prints a table per bag (ftc_core.metrics: tracking, synchronisation, estimation, detection,
torque; what the bag lacks; the run's verdict from its recorded /sim/driver_status: did it last
its planned duration with at most 1 % of its periods late and none missed, ftc_core.run_verdict)
and, with several bags, the second and later as ratios to the first. --json prints the same as one JSON document instead; --csv writes long
rows (bag, label, joint, metric, unit, value) to FILE or stdout; --plot DIR writes paper-style
figures overlaying the bags (fault estimation with thresholds as Figs. 10/13, tracking errors
as Figs. 11/14, synchronisation errors as Figs. 12/15, commanded torques), as PNG at 200 dpi or,
with --format, SVG or PDF. Says how long it took.
Exit codes (ftc_ros_common.exit_codes): 0 done; 1 a run FAILED its verdict (one line per such bag
on stderr; the analysis is printed all the same); 2 with one line on stderr for a path that is
not a readable bag or a bad option; 130 interrupted.
"""
import csv
import json
import sys
import time

from ftc_bag_tools.analysis import (CSV_HEADER, analyze, compare, csv_rows, format_report)
from ftc_bag.layout import BagError
from ftc_bag_tools.bag_reader import read_bag
from ftc_bag_tools.figures import make_plots
from ftc_core.metrics import DEFAULT_SETTLE
from ftc_core.plots import FORMATS
from ftc_ros_common.cli import ArgumentParser
from ftc_ros_common.exit_codes import EXIT_INTERRUPTED, EXIT_OK, EXIT_RUN_FAILED, EXIT_USAGE


def main(argv=None):
    try:
        return analyse(argv)
    except KeyboardInterrupt:
        print('analyze_bag: interrupted', file=sys.stderr)
        return EXIT_INTERRUPTED


def analyse(argv):
    parser = ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('bags', nargs='+', metavar='BAG', help='rosbag2 MCAP bag directory')
    parser.add_argument('--json', action='store_true', help='print JSON instead of tables')
    parser.add_argument('--csv', metavar='FILE', help="write CSV rows to FILE ('-' = stdout)")
    parser.add_argument('--plot', metavar='DIR', help='write the figures to DIR')
    parser.add_argument('--format', choices=FORMATS, default='png',
                        help='file format of the figures (default png, 200 dpi)')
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
        return EXIT_USAGE
    read_time = time.perf_counter() - start
    results = [analyze(run, args.settle) for run in runs]
    comparison = compare(results)
    plots = []
    if args.plot:
        plots = make_plots(runs, results, args.plot, args.format)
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
    failed = [r for r in results if r['verdict'] and r['verdict']['failed']]
    for r in failed:
        print(f"analyze_bag: {r['bag']}: {r['verdict']['line']}", file=sys.stderr)
    return EXIT_RUN_FAILED if failed else EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
