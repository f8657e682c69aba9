#!/usr/bin/env python3
"""Run a fault campaign: many faults, many controllers, one table (docs/campaigns.md).

    .venv/bin/python scripts/campaign.py CAMPAIGN --out DIR [--jobs N] [--scheduler ADDRESS]
        [--limit N] [--retry-errors] [--no-figures] [--quiet]
    .venv/bin/python scripts/campaign.py CAMPAIGN --list
    .venv/bin/python scripts/campaign.py CAMPAIGN --export-case ID FILE

CAMPAIGN is a preset of ftc_core/campaigns/ (default, paper_sim3) or a campaign YAML file. The
cases run in the offline simulator on the local cores (--jobs, default all of them) or on a Dask
distributed cluster (--scheduler tcp://host:8786; the workers need this project's venv). Results:
DIR/results.sqlite (table `cases`), DIR/results.csv, DIR/summary.md and DIR/figures/*.png. The
table is written as cases finish; a run that is interrupted (Ctrl-C) keeps them, and the same
command resumes with the cases that are not in the table yet. Exit codes: 0 done, 1 some case
ended with an error, 2 bad input, 130 interrupted.

--export-case writes the resolved scenario of one case (its id, or a unique prefix, from the
table or --list) as a scenario file: ftc_core.simulator.simulate(FILE) reruns it offline and
scripts/run_scenario.py FILE through the node graph.
"""
import pathlib
import sys

from ftc_core.campaign import (CampaignError, campaign_names, export_case, load_campaign,
                               make_figures, run_campaign, summary_markdown)
from ftc_ros_common.cli import ArgumentParser
from ftc_ros_common.exit_codes import EXIT_INTERRUPTED, EXIT_OK, EXIT_RUN_FAILED, EXIT_USAGE


def parse_args(argv):
    parser = ArgumentParser(description=__doc__.split('\n\n')[0],
                            epilog=f'campaign presets (ftc_core/campaigns/, docs/campaigns.md): '
                                   f'{", ".join(campaign_names())}')
    parser.add_argument('campaign', help='campaign preset name (listed below) or YAML file')
    parser.add_argument('--out', help='output directory (table, summary, figures)')
    parser.add_argument('--jobs', type=int, help='local worker processes (default: all cores)')
    parser.add_argument('--scheduler', metavar='ADDRESS',
                        help='run on the Dask distributed cluster of this scheduler address')
    parser.add_argument('--limit', type=int, metavar='N', help='run at most N new cases')
    parser.add_argument('--retry-errors', action='store_true',
                        help='run again the cases the table records as errors')
    parser.add_argument('--no-figures', action='store_true', help='do not draw the figures')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    parser.add_argument('--list', action='store_true', help='print the cases and exit')
    parser.add_argument('--export-case', nargs=2, metavar=('ID', 'FILE'),
                        help='write the resolved scenario of case ID to FILE and exit')
    args = parser.parse_args(argv)
    if not (args.list or args.export_case or args.out):
        parser.error('--out DIR is needed to run a campaign')
    if args.jobs is not None and args.jobs < 1:
        parser.error('--jobs must be >= 1')
    return args


def list_cases(campaign):
    cols = ('case_id', 'controller', 'gains', 'fault_kind', 'fault_joint', 'fault_magnitude',
            'fault_profile', 'fault_onset', 'payload_mass', 'mass_scale', 'friction_scale')
    print('\t'.join(cols))
    for case in campaign.cases:
        print('\t'.join('-' if case.inputs[c] is None else str(case.inputs[c]) for c in cols))
    print(f'{len(campaign.cases)} cases ({campaign.dropped_duplicates} duplicate draws dropped)',
          file=sys.stderr)


def main(argv=None):
    args = parse_args(argv)
    try:
        campaign = load_campaign(args.campaign)
        if args.list:
            list_cases(campaign)
            return EXIT_OK
        if args.export_case:
            case = export_case(campaign, args.export_case[0], args.export_case[1])
            print(f'campaign: case {case.id} ({case.inputs["controller"]}, '
                  f'{case.inputs["fault_kind"]}) written to {args.export_case[1]}')
            return EXIT_OK
        out = pathlib.Path(args.out)
        where = f'the cluster at {args.scheduler}' if args.scheduler else \
            f'{args.jobs or "all"} local worker(s)'
        print(f'campaign {campaign.name}: {len(campaign.cases)} cases on {where} -> {out}/',
              file=sys.stderr, flush=True)
        run = run_campaign(campaign, out, jobs=args.jobs, scheduler=args.scheduler,
                           progress=not args.quiet, limit=args.limit,
                           retry_errors=args.retry_errors)
    except CampaignError as err:
        print(f'campaign: {err}', file=sys.stderr)
        return EXIT_USAGE
    summary = out / 'summary.md'
    summary.write_text(summary_markdown(campaign, run.rows, run), encoding='utf-8')
    figures = [] if args.no_figures or not run.rows else make_figures(run.rows, out / 'figures')
    run.table.close()
    counts = {s: sum(r['status'] == s for r in run.rows) for s in ('ok', 'diverged', 'error')}
    print(f'campaign {campaign.name}: {run.ran} case(s) run in {run.wall_time:.1f} s, '
          f'{run.skipped} already in the table; {len(run.rows)}/{run.total} in the table '
          f'({counts["ok"]} ok, {counts["diverged"]} diverged, {counts["error"]} errors)',
          file=sys.stderr)
    print(f'campaign: table {out / "results.sqlite"} and {out / "results.csv"}, summary '
          f'{summary}' + (f', {len(figures)} figures in {out / "figures"}/' if figures else ''),
          file=sys.stderr)
    if run.interrupted:
        print('campaign: interrupted; run the same command again to resume', file=sys.stderr)
        return EXIT_INTERRUPTED
    return EXIT_RUN_FAILED if counts['error'] else EXIT_OK


if __name__ == '__main__':
    try:
        sys.exit(main())
    except KeyboardInterrupt:          # after the run: while writing the summary or figures
        print('campaign: interrupted after the run; the table is complete, run the same command '
              'again for the summary and figures', file=sys.stderr)
        sys.exit(EXIT_INTERRUPTED)
