"""What the command-line tools share: their argument parser, the --domain and --namespace
arguments and TCP ports.

Their exit codes are those of ftc_ros_common.exit_codes (README, "Exit codes").
"""
import argparse

from ftc_ros_common import names
from ftc_ros_common.exit_codes import EXIT_USAGE

DOMAIN_MAX = 232   # the largest ROS_DOMAIN_ID Fast DDS accepts (its port formula)


def domain_id(text):
    """argparse type of --domain: an integer ROS domain id in 0..DOMAIN_MAX (argparse then exits
    2 with one line naming the option)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= DOMAIN_MAX:
        raise argparse.ArgumentTypeError(f'must be a ROS domain id in 0..{DOMAIN_MAX}, '
                                         f'got {text!r}')
    return value


def namespace(text):
    """argparse type of --namespace: a ROS namespace, returned fully qualified ('arm1' ->
    '/arm1'; argparse then exits 2 with one line naming the option and the rule broken)."""
    try:
        return names.namespace(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def port_number(text):
    """argparse type of a TCP port to listen on (--foxglove): an integer in 0..65535, 0 meaning a
    free port (argparse then exits 2 with one line naming the option)."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f'must be a TCP port in 0..65535, got {text!r}')
    return value


class ArgumentParser(argparse.ArgumentParser):
    """argparse's parser whose usage errors are one line on stderr, `PROG: error: MESSAGE (see
    --help)`, with exit code EXIT_USAGE (2), instead of the usage block and the message."""

    def error(self, message):
        self.exit(EXIT_USAGE, f'{self.prog}: error: {message} (see --help)\n')
