"""What the command-line tools share: the --domain argument.

Their exit codes are those of ftc_ros_common.exit_codes (README, "Exit codes").
"""
import argparse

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
