#!/usr/bin/env python3
"""Compare a campaign's table with a reference table of the same cases (ftc_core.campaign.reference).

    .venv/bin/python scripts/check_campaign_reference.py RUN_DIR [--reference FILE]
    .venv/bin/python scripts/check_campaign_reference.py --rerun [--jobs N] [--reference FILE]
    .venv/bin/python scripts/check_campaign_reference.py RUN_DIR --write [--reference FILE]

RUN_DIR is a campaign's --out directory (its results.sqlite); --rerun runs the reference's own
cases again instead (each row holds its scenario), in batches on --jobs processes. The
reference defaults to the default preset's, tests/core/data/campaign_default_reference.csv.gz
(docs/campaigns.md, "Reference"), made with

    .venv/bin/python scripts/campaign.py default --out runs/reference --jobs 2
    .venv/bin/python scripts/check_campaign_reference.py runs/reference --write

and its twin with ideal encoders, tests/core/data/campaign_default_ideal_reference.csv.gz,
which only --rerun checks (no preset runs it).

Prints one line per case that breaks the rule (or is missing from RUN_DIR) and a count; exits 0
if every reference case is in RUN_DIR and agrees, 1 if not (EXIT_RUN_FAILED), 2 for bad
arguments.
"""
import argparse
import csv
import pathlib
import sqlite3
import sys
import time

from ftc_core.campaign import CampaignError, ResultTable
from ftc_core.campaign.reference import differences, payload, read_reference, write_reference
from ftc_core.campaign.runner import run_payloads
from ftc_ros_common.exit_codes import EXIT_OK, EXIT_RUN_FAILED, EXIT_USAGE

DEFAULT_REFERENCE = (pathlib.Path(__file__).resolve().parent.parent / 'tests' / 'core' / 'data'
                     / 'campaign_default_reference.csv.gz')


def _usage(text):
    print(f'error: {text}', file=sys.stderr)
    return EXIT_USAGE


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('run_dir', type=pathlib.Path, nargs='?',
                        help='a campaign\'s --out directory')
    parser.add_argument('--reference', type=pathlib.Path, default=DEFAULT_REFERENCE,
                        help=f'reference CSV (default {DEFAULT_REFERENCE})')
    parser.add_argument('--write', action='store_true',
                        help='write RUN_DIR\'s table as the reference instead of comparing')
    parser.add_argument('--rerun', action='store_true',
                        help='run the reference\'s cases again instead of reading RUN_DIR')
    parser.add_argument('--jobs', type=int, default=None,
                        help='with --rerun: local worker processes (default: all cores)')
    args = parser.parse_args(argv)
    if args.rerun == (args.run_dir is not None):
        return _usage('give either RUN_DIR or --rerun')
    if args.write and args.rerun:
        return _usage('--write takes a RUN_DIR, not --rerun')
    if args.jobs is not None and (not args.rerun or args.jobs < 1):
        return _usage('--jobs needs --rerun and a number >= 1')
    rows = []
    if args.run_dir is not None:
        if not (args.run_dir / ResultTable.SQLITE).is_file():
            return _usage(f'{args.run_dir} holds no {ResultTable.SQLITE}')
        try:
            with ResultTable(args.run_dir) as table:
                rows = table.rows()
        except (CampaignError, sqlite3.Error) as err:
            return _usage(f'{args.run_dir}: {err}')
    if args.write:
        try:
            write_reference(rows, args.reference)
        except OSError as err:
            return _usage(f'cannot write {args.reference}: {err}')
        print(f'wrote {len(rows)} cases to {args.reference}')
        return EXIT_OK
    if not args.reference.is_file():
        return _usage(f'no reference {args.reference}')
    try:
        reference = read_reference(args.reference)
    except (OSError, EOFError, ValueError, csv.Error) as err:   # gzip's errors are OSErrors
        return _usage(f'{args.reference}: not a reference table ({err})')
    if args.rerun:
        start = time.monotonic()
        rows = run_payloads([payload(r) for r in reference.values()], jobs=args.jobs)
        print(f'ran the {len(rows)} reference cases again in {time.monotonic() - start:.1f} s')
    got = {row['case_id']: row for row in rows}
    bad = 0
    for cid, want in reference.items():
        problems = differences(want, got[cid]) if cid in got else ['not in the run']
        if problems:
            bad += 1
            print(f'{cid} ({want["fault_kind"]} {want["fault_joint"]} {want["controller"]}): '
                  + '; '.join(problems))
    print(f'{len(reference)} reference cases: {len(reference) - bad} agree, {bad} do not '
          f'({len(set(got) - set(reference))} cases of the run are not in the reference)')
    return EXIT_OK if bad == 0 else EXIT_RUN_FAILED


if __name__ == '__main__':
    sys.exit(main())
