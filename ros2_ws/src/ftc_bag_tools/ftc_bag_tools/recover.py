"""`ftc_bag_recover BAG`: the command line of ftc_bag.recovery.recover (one line per loss)."""
import argparse
import sys

from ftc_bag.layout import BagError
from ftc_bag.recovery import recover
from ftc_ros_common.exit_codes import EXIT_OK, EXIT_RUN_FAILED, EXIT_USAGE


def main(argv=None):
    """`ftc_bag_recover BAG` (or `python -m ftc_bag_tools.recover BAG`): verify a bag and make
    it readable again (a bag left by a killed recorder, or a damaged one); exit 0 if nothing was
    lost, 1 if something was (a damaged chunk skipped, an unfinished end dropped), 2 if the bag
    cannot be read at all."""
    parser = argparse.ArgumentParser(prog='ftc_bag_recover',
                                     description=main.__doc__.split('\n')[0].split(': ', 1)[1])
    parser.add_argument('bag', help='bag directory or its .mcap file')
    args = parser.parse_args(argv)
    try:
        report = recover(args.bag)
    except (BagError, OSError) as err:
        print(f'ftc_bag_recover: {err}', file=sys.stderr)
        return EXIT_USAGE
    for damage in report.damaged:
        print(f'ftc_bag_recover: {report.path}: {damage.describe()}; skipped', file=sys.stderr)
    if report.orphaned:
        print(f'ftc_bag_recover: {report.path}: {report.orphaned} messages dropped: their '
              'channel or schema was in a damaged record', file=sys.stderr)
    if report.dropped_bytes:
        print(f'ftc_bag_recover: {report.path}: {report.dropped_bytes} bytes of an unfinished '
              'record at the end dropped', file=sys.stderr)
    state = ('complete and verified (metadata.yaml rebuilt)' if report.complete else
             'recovered with losses' if report.lost else 'rewritten (nothing lost)')
    claimed = '' if report.claimed in (None, report.messages) else \
        f' (metadata.yaml claimed {report.claimed})'
    print(f'{report.path}: {state}: {report.messages} messages{claimed} in '
          f'{len(report.topics)} topics, {report.chunks} chunks kept, {len(report.damaged)} '
          f'damaged record(s) skipped, {report.dropped_bytes} bytes dropped')
    return EXIT_RUN_FAILED if report.lost else EXIT_OK


if __name__ == '__main__':
    sys.exit(main())
