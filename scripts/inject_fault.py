#!/usr/bin/env python3
"""Command-line client of the fault injector's services (there is no `ros2 service call` here).

    inject_fault.py inject joint_2 bias --profile sine --amplitude 60 --frequency 0.25 --in 1
    inject_fault.py inject 2 bias --profile constant --amplitude 30     # joint by its number
    inject_fault.py list              # every fault held: scheduled, active or over
    inject_fault.py clear 3 | --all
    inject_fault.py --domain N --namespace /arm1 list   # a graph launched with --namespace /arm1

Exit codes (ftc_ros_common.exit_codes): 0 accepted, 2 usage error or a request the node refused
(its reason is printed in one line), 3 service (or, for --in, /clock) not available in time,
130 interrupted.
"""
import argparse
import math
import os
import sys
import textwrap
import time

from ftc_core.faults import (KIND_DESCRIPTIONS, KINDS, PROFILE_DESCRIPTIONS, PROFILE_PARAMETERS,
                             PROFILES)
from ftc_ros_common import names
from ftc_ros_common.cli import ArgumentParser, domain_id, namespace
from ftc_ros_common.exit_codes import EXIT_INTERRUPTED, EXIT_OK, EXIT_UNREACHABLE, EXIT_USAGE

_PARAMS = ('amplitude', 'offset', 'frequency', 'phase', 'rise_time')


class Unavailable(Exception):
    """The service or /clock did not answer within the timeout."""


def _catalogue(width=90):
    """Every fault kind and profile with its meaning and unit, from ftc_core.faults."""
    name_width = max(map(len, KINDS + PROFILES))

    def entry(name, text):
        return textwrap.fill(text, width, initial_indent=f'  {name:<{name_width}}  ',
                             subsequent_indent=' ' * (name_width + 4))

    lines = ['fault kinds:']
    lines += [entry(kind, KIND_DESCRIPTIONS[kind]) for kind in KINDS]
    lines += ['profiles (bias and loss_of_effectiveness; A amplitude, B offset, t graph time):']
    lines += [entry(profile, PROFILE_DESCRIPTIONS[profile]) for profile in PROFILES]
    lines += [textwrap.fill(
        'Times are graph time, the driver\'s /clock [s]. A start earlier than the injector\'s '
        'current graph time acts from now on, for its whole duration. Exit codes: 0 accepted, '
        '2 usage error or refused by the node, 3 service (or /clock) not available in time, '
        '130 interrupted.',
        width)]
    return '\n'.join(lines)


def _non_negative(text):
    value = float(text)
    if not value >= 0.0:
        raise argparse.ArgumentTypeError(f'must be >= 0 s, got {text}')
    return value


def _positive(text):
    value = float(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f'must be > 0 s, got {text}')
    return value


def build_parser():
    formatter = argparse.RawDescriptionHelpFormatter
    parser = ArgumentParser(
        prog='inject_fault.py', formatter_class=formatter, epilog=_catalogue(),
        description='Inject, clear and list actuator faults (paper Eq. 4-6) through the '
                    'ftc_fault_injector services.')
    parser.add_argument('--node', default='/' + names.INJECTOR,
                        help='the injector node, whose services are NODE/inject_fault, ... '
                             '(default: %(default)s)')
    parser.add_argument('--timeout', type=_positive, default=5.0,
                        help='seconds of wall time to wait for the service (and /clock) '
                             '(default: %(default)s)')
    parser.add_argument('--namespace', type=namespace, default='/',
                        help='ROS namespace of the graph (launch_graph.py --namespace); NODE '
                             'and /clock are looked up in it (default: %(default)s)')
    parser.add_argument('--domain', type=domain_id, default=None,
                        help='ROS_DOMAIN_ID to use (default: the caller\'s ROS_DOMAIN_ID)')
    commands = parser.add_subparsers(dest='command', required=True, metavar='COMMAND')

    inject = commands.add_parser(
        'inject', formatter_class=formatter, epilog=_catalogue(),
        help='add one fault', description='Add one fault; the node validates it.')
    inject.add_argument('joint', metavar='JOINT',
                        help='joint name or number: joint_1..joint_3 or 1..3')
    inject.add_argument('kind', metavar='KIND', help=f'fault kind: {", ".join(KINDS)}')
    inject.add_argument('--profile', default='',
                        help=f'{", ".join(PROFILES)} (bias and loss_of_effectiveness only)')
    inject.add_argument('--amplitude', type=float, default=0.0,
                        help='A: N m for bias, dimensionless rho for loss_of_effectiveness')
    inject.add_argument('--offset', type=float, default=0.0, help='B: same unit as amplitude')
    inject.add_argument('--frequency', type=float, default=0.0, help='F [Hz] (sine)')
    inject.add_argument('--phase', type=float, default=0.0, help='P [rad] (sine)')
    inject.add_argument('--rise-time', type=float, default=0.0, dest='rise_time',
                        help='T [s] (step, ramp)')
    when = inject.add_mutually_exclusive_group()
    when.add_argument('--start', type=float, default=0.0,
                      help='window start [s of graph time] (default 0: now)')
    when.add_argument('--in', type=_non_negative, default=None, dest='delay', metavar='S',
                      help='start S seconds after the current graph time (one /clock message)')
    inject.add_argument('--duration', type=float, default=0.0,
                        help='window length [s]; 0 or inf keeps the fault until cleared '
                             '(default 0)')

    clear = commands.add_parser('clear', help='remove one fault by id, or all',
                                description='Remove one fault by id, or all of them.')
    target = clear.add_mutually_exclusive_group(required=True)
    target.add_argument('id', nargs='?', type=int, metavar='ID', help='the fault\'s id')
    target.add_argument('--all', action='store_true', help='remove every fault')

    commands.add_parser('list', help='show every fault held: scheduled, active or over',
                        description='Show every fault the injector holds and its state at the '
                                    "injector's graph time: scheduled (its window has not "
                                    'opened), active (inside it) or over (after it).')
    return parser


def _format_table(faults, states, graph_time):
    if not faults:
        return f'no faults held (graph time {graph_time:g} s)'
    header = ('id', 'state', 'joint', 'kind', 'profile', 'start [s]', 'duration [s]',
              'parameters')
    rows = []
    for f, state in zip(faults, states):
        used = PROFILE_PARAMETERS.get(f.profile, ())
        rows.append((str(f.id), state, f.joint, f.kind, f.profile or '-', f'{f.start:g}',
                     'until cleared' if f.duration == 0.0 or math.isinf(f.duration)
                     else f'{f.duration:g}',
                     ' '.join(f'{name}={getattr(f, name):g}' for name in used) or '-'))
    widths = [max(len(r[i]) for r in rows + [header]) for i in range(len(header))]
    lines = ['  '.join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in [header] + rows]
    lines.append(f'state at the injector\'s graph time {graph_time:g} s; units: amplitude and offset N m (bias) or dimensionless (loss_of_effectiveness);'
                 ' frequency Hz; phase rad; rise_time s')
    return '\n'.join(lines)


class Client:
    """One rclpy node calling the injector's services."""

    def __init__(self, args):
        import rclpy
        from rclpy.node import Node
        self._rclpy = rclpy
        self.timeout = args.timeout
        self.prefix = names.from_root('/' + args.node.strip('/'), args.namespace)
        self.clock_topic = names.resolve(names.CLOCK, args.namespace)
        self.context = rclpy.Context()
        init = {'domain_id': args.domain} if args.domain is not None else {}
        rclpy.init(args=[], context=self.context, **init)
        self.node = Node('inject_fault_cli', context=self.context,
                         start_parameter_services=False)
        from rclpy.executors import SingleThreadedExecutor
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)

    def close(self):
        # The executor first: left to the garbage collector after the context's shutdown, its
        # guard condition is already invalid ("Exception ignored in Executor.__del__").
        self.executor.shutdown()
        self.node.destroy_node()
        self._rclpy.try_shutdown(context=self.context)

    def call(self, srv_type, name, request):
        client = self.node.create_client(srv_type, f'{self.prefix}/{name}')
        if not client.wait_for_service(timeout_sec=self.timeout):
            raise Unavailable(f'service {self.prefix}/{name} not available within '
                              f'{self.timeout:g} s (domain {self.context.get_domain_id()})')
        future = client.call_async(request)
        self._spin_until(future.done)
        if not future.done():
            raise Unavailable(f'service {self.prefix}/{name} did not answer within '
                              f'{self.timeout:g} s')
        return future.result()

    def graph_time(self):
        """The graph time [s] of one /clock message."""
        from ftc_ros_common import qos
        from rosgraph_msgs.msg import Clock
        stamps = []
        self.node.create_subscription(Clock, self.clock_topic,
                                      lambda msg: stamps.append(msg.clock), qos.CLOCK)
        self._spin_until(lambda: stamps)
        if not stamps:
            raise Unavailable(f'no /clock message within {self.timeout:g} s (is the driver '
                              f'running? domain {self.context.get_domain_id()})')
        return stamps[0].sec + stamps[0].nanosec * 1e-9

    def _spin_until(self, condition):
        deadline = time.monotonic() + self.timeout
        while not condition() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.05)


def _inject(client, args):
    from ftc_interfaces.msg import FaultSpec
    from ftc_interfaces.srv import InjectFault
    start = args.start if args.delay is None else client.graph_time() + args.delay
    fault = FaultSpec(joint=args.joint, kind=args.kind, profile=args.profile, start=start,
                      duration=args.duration, **{name: getattr(args, name) for name in _PARAMS})
    response = client.call(InjectFault, 'inject_fault', InjectFault.Request(fault=fault))
    if not response.success:
        print(f'refused: {response.message}', file=sys.stderr)
        return EXIT_USAGE
    print(f'accepted: {response.message}')
    return EXIT_OK


def _clear(client, args):
    from ftc_interfaces.srv import ClearFaults
    request = ClearFaults.Request(all=args.all, id=0 if args.all else args.id)
    response = client.call(ClearFaults, 'clear_faults', request)
    if not response.success:
        print(f'refused: {response.message}', file=sys.stderr)
        return EXIT_USAGE
    print(response.message)
    return EXIT_OK


def _list(client, args):
    from ftc_interfaces.srv import ListFaults
    response = client.call(ListFaults, 'list_faults', ListFaults.Request())
    print(_format_table(response.faults, response.states, response.graph_time))
    return EXIT_OK


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)  # exits 2 on a usage error
    if args.command == 'clear' and args.id is not None and args.id <= 0:
        parser.error('ID must be a positive fault id (ids start at 1)')
    env_domain = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if args.domain is None and env_domain and not env_domain.isdigit():
        parser.error(f'ROS_DOMAIN_ID={env_domain!r} is not a domain id; use --domain N')
    client = Client(args)
    try:
        return {'inject': _inject, 'clear': _clear, 'list': _list}[args.command](client, args)
    except Unavailable as err:
        print(f'unavailable: {err}', file=sys.stderr)
        return EXIT_UNREACHABLE
    except KeyboardInterrupt:
        print('inject_fault: interrupted', file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        client.close()


if __name__ == '__main__':
    sys.exit(main())
