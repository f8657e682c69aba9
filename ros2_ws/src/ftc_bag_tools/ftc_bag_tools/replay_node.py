"""The replay node `ftc_replay`: `ros2 bag play` for the bags of this graph (there is no rosbag2).

    replay_bag.py BAG [--rate R] [--loop] [--topics T ...] [--topic-regex RE] [--start-offset S]
                      [--clock] [--clock-rate HZ] [--domain N] [--remap OLD:=NEW ...]
                      [--delay S] [--wait-for-subscribers S] [--min-subscribers TOPIC:=N ...]
                      [--ack-timeout S] [--queue-depth N] [--progress-period S]
                      [--ros-args ...]
    python -m ftc_bag_tools.replay_node --ros-args -p bag:=/path/to/bag -p rate:=2.0 ...

The two forms are the same node: the command-line flags are turned into the node's parameters
(`--ros-args -p name:=value`, the table below) and the node runs through
`ftc_ros_common.node_main.run`, so a bad value ends the process with one line on stderr and exit
code 2, as every node of the graph.

What is replayed, and how (the rclpy-free part, ftc_bag.reading.Bag and
ftc_bag.replay_plan.ReplayPlan, holds all of it; the node only creates the publishers and
publishes what the plan yields when the plan says):

- Bytes: every message is republished as the CDR bytes it was recorded as (rclpy's
  `Publisher.publish(bytes)`, i.e. `publish_raw`; the publisher is created with the message
  class of the recorded type, so the type and its hash match the graph's).
- Timing: message i of the bag is published at wall time `t0 + (log_time_i - origin) / rate`,
  with `origin = bag start + start_offset` and `t0` the wall (monotonic) time at which playback
  starts: absolute deadlines, so a late message does not delay the ones after it. Messages with
  the same log_time are published back to back in the order of the file. log_time is the
  recorder's graph time (ftc_recorder), so a lockstep bag plays at its graph-time pace.
- QoS: reliability and durability from the channel's `offered_qos_profiles` (reliable when every
  recorded publisher offered reliable, transient local when every one offered it: the rule of
  `ftc_bag.qos.subscription_qos`, rosbag2's). Transient-local topics are latched
  (keep-last, the recorded depth or 1 when the bag says 0 / unknown, which is what
  ftc_recorder writes): a subscriber that joins later, while the replay runs, receives the
  latest value. Volatile topics: keep-last `queue_depth` (1000, as qos.CONTROL). Deadline,
  lifespan and liveliness are not reproduced.
- Selection: `topics` (by name) and `topic_regex` (matched in full) replay their union; both
  empty replay every topic. A listed topic that is not in the bag, or a regex that selects
  nothing, is a configuration error.
- `start_offset`: messages logged before `bag start + start_offset` are skipped, except that the
  latest one of each transient-local topic before that time is published first (at the offset),
  as a latched topic would hold it then.
- `loop`: the bag is played again and again; pass i starts at `t0 + i * (bag end - origin) /
  rate` (no drift over the passes), until SIGINT/SIGTERM.
- `clock`: /clock (rosgraph_msgs/Clock, qos.CLOCK) carries the bag time: one message at the
  origin, one just before the first message of every distinct log_time (so a `use_sim_time`
  node's clock reads the message's time when it gets the message) and, in gaps between
  messages, one every 1/`clock_rate` s of bag time (100 Hz by default), up to the bag's end.
  With a loop, the clock jumps back at each pass (the observer then sees step 0 again: a new
  run). A bag that recorded /clock itself: with `clock`, the recorded /clock is NOT replayed
  (any selected topic whose output name is /clock is dropped, and the summary says so), so
  that one clock is published, not two; without `clock`, a recorded /clock is a topic like any
  other (replayed when selected).
- `remap`: `OLD:=NEW` publishes the bag topic OLD on NEW (OLD must be in the bag). ROS remapping
  (`--ros-args -r OLD:=NEW`) acts on the node's publishers too, but is not checked.
- Start and end: after up to `wait_for_subscribers` s until every publisher has a subscriber
  (N for a `min_subscribers` rule TOPIC:=N) and is matched with every subscription the graph
  already knows on its topic (then it plays anyway, with a warning naming the others), and then
  `delay` s: a volatile sample reaches only the subscribers matched when it is sent. A node
  whose participant is not discovered yet is not known (this took seconds at times on a loaded
  2-core machine): name the count, e.g. /clock:=2 for an observer and a recorder. At the end, up to `ack_timeout` s for
  the reliable subscribers to acknowledge every sample, then a summary (messages per topic) and
  the process exits 0; a bag that turns out damaged during playback exits 1 after the summary.
- Progress: a line every `progress_period` s of wall time (bag time reached, messages so far).

The replay node itself runs on the wall clock (it is a clock source, like the driver in
lockstep): leave `use_sim_time` false.

Why about 450 lines for a shell: the plan (selection, remaps, timing of every event) and the
bag reading are ftc_bag.replay_plan's and ftc_bag.reading's; what stays is ROS plumbing with
its own parameters (about 15 of them, the command-line form), a publisher per recorded topic
with its recorded QoS, the wait for subscribers, the paced publish loop with /clock, progress
and the end's acknowledgement wait.

Why this file is long (about 450 lines): the replay plan (selection, remapping, timing, looping,
start offset) and the bag reading are in ftc_bag (replay_plan, reading); what stays is the publishers,
the paced publish loop on the wall clock and the wait for the subscribers' acknowledgement.
"""
import argparse
import json
import math
import os
import signal
import sys
import threading
import time
from pathlib import Path

from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMsg

from ftc_bag.layout import NS_PER_S, BagError, first_line
from ftc_bag.qos import publisher_qos
from ftc_bag.reading import Bag
from ftc_bag.replay_plan import CLOCK, CLOCK_TOPIC, ReplayError, open_plan, parse_counts
from ftc_bag.type_registry import message_class
from ftc_ros_common import qos, stamps
from ftc_ros_common.cli import ArgumentParser, domain_id
from ftc_ros_common.exit_codes import EXIT_OK, EXIT_RUN_FAILED
from ftc_ros_common.node_main import ConfigurationError, run

NODE_NAME = 'ftc_replay'


# ---------------------------------------------------------------------------------------------
# The node

_EXIT = {'code': EXIT_OK}    # set by the node, the process's exit code after node_main's teardown

_PARAMETERS = (
    # name, default, type key, description (with the unit)
    ('bag', '', 'string', 'the bag to replay: a rosbag2 directory (metadata.yaml + MCAP) or '
                          'one .mcap file (path); required'),
    ('rate', 1.0, 'double', 'playback speed factor, dimensionless (bag seconds per wall '
                            'second; 2 plays twice as fast), > 0'),
    ('loop', False, 'bool', 'play the bag again and again until stopped'),
    ('topics', [], 'string_array', 'bag topics to replay (names, list of strings); [] with '
                                   "topic_regex '' = every topic"),
    ('topic_regex', '', 'string', "Python regex (matched in full) of bag topics to replay, "
                                  "in addition to 'topics'; '' = none"),
    ('start_offset', 0.0, 'double', 's of bag time skipped at the start (from the first '
                                    'message of the bag), >= 0'),
    ('clock', False, 'bool', 'publish /clock from the bag time (a recorded /clock is then not '
                             'replayed)'),
    ('clock_rate', 100.0, 'double', 'Hz of bag time: least rate of /clock in gaps between '
                                    'messages (it is also published at every message time)'),
    ('remap', [], 'string_array', "'OLD:=NEW' rules: bag topic OLD is published on NEW "
                                  '(list of strings)'),
    ('queue_depth', 1000, 'integer', 'messages: keep-last depth of the volatile publishers'),
    ('delay', 0.0, 'double', 's of wall time to wait before playing, >= 0'),
    ('wait_for_subscribers', 0.0, 'double', 's of wall time: wait up to this long until every '
                                            'publisher has a subscriber before playing; 0 = '
                                            'do not wait'),
    ('min_subscribers', [], 'string_array', "'TOPIC:=N' rules for wait_for_subscribers: wait "
                                            'for N subscribers on TOPIC (an output name, or '
                                            '/clock), not 1 (list of strings)'),
    ('ack_timeout', 5.0, 'double', 's of wall time: at the end, wait up to this long for the '
                                   'reliable subscribers to acknowledge every sample'),
    ('progress_period', 1.0, 'double', 's of wall time between two progress lines; 0 = none'),
)


_TYPES = {'string': ParameterType.PARAMETER_STRING, 'double': ParameterType.PARAMETER_DOUBLE,
          'bool': ParameterType.PARAMETER_BOOL, 'integer': ParameterType.PARAMETER_INTEGER,
          'string_array': ParameterType.PARAMETER_STRING_ARRAY}
class ReplayNode(Node):
    """Republishes a bag; see the module docstring."""

    def __init__(self, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        p = {}
        for name, default, kind, description in _PARAMETERS:
            # An empty list cannot carry its type: string arrays are declared by type, unset = [].
            value = Parameter.Type.STRING_ARRAY if kind == 'string_array' else default
            p[name] = self.declare_parameter(
                name, value, ParameterDescriptor(description=description, type=_TYPES[kind],
                                                 read_only=True)).value
            if p[name] is None:
                p[name] = default
        for name in ('delay', 'wait_for_subscribers', 'ack_timeout', 'progress_period'):
            if not (math.isfinite(p[name]) and p[name] >= 0):
                raise ConfigurationError(f'{name}: must be >= 0 s, got {p[name]}')
        if p['queue_depth'] < 1:
            raise ConfigurationError(f"queue_depth: must be >= 1, got {p['queue_depth']}")
        if not p['bag']:
            raise ConfigurationError('bag: required (the bag directory or .mcap file)')
        try:
            bag = Bag(p['bag'])
        except BagError as err:
            raise ConfigurationError(f'bag: {err}') from None
        try:
            self.plan = open_plan(
                bag, list(p['topics']), p['topic_regex'], list(p['remap']), rate=p['rate'],
                loop=p['loop'], start_offset=p['start_offset'], clock=p['clock'],
                clock_rate=p['clock_rate'])
        except ReplayError as err:
            raise ConfigurationError(str(err)) from None
        self._p = p
        outputs = [self.plan.output(t) for t in self.plan.topics]
        try:
            self._min_subscribers = parse_counts(
                p['min_subscribers'], outputs + ([CLOCK_TOPIC] if self.plan.clock else []))
        except ReplayError as err:
            raise ConfigurationError(str(err)) from None
        specs = {}      # every check before the first publisher, so an error is one line
        for topic in self.plan.topics:
            info = bag.topics[topic]
            try:
                msg_class = message_class(info.type)
            except (ImportError, AttributeError, ValueError) as err:
                raise ConfigurationError(
                    f'{topic}: type {info.type!r} is not importable here ({err}); leave the '
                    f'topic out (topics / topic_regex)') from None
            specs[topic] = (info, msg_class, publisher_qos(info.offered_qos_profiles,
                                                           p['queue_depth']))
        self._replay_pubs = {}
        for topic, (info, msg_class, (reliability, durability, depth)) in specs.items():
            self._replay_pubs[topic] = self.create_publisher(
                msg_class, self.plan.output(topic), qos.profile(reliability, durability, depth))
            self.get_logger().info(f'{topic} [{info.type}] -> {self.plan.output(topic)} '
                                   f'({reliability}, {durability}, depth {depth}; '
                                   f'{info.message_count} messages in the bag)')
        for topic, why in self.plan.dropped:
            self.get_logger().warning(f'{topic}: {why}')
        self._clock_pub = (self.create_publisher(ClockMsg, CLOCK_TOPIC, qos.CLOCK)
                           if self.plan.clock else None)
        self.counts = {topic: 0 for topic in self.plan.topics}
        self.clock_count = 0
        self._stop = threading.Event()
        self._thread = None
        # Playback starts from the executor, i.e. after node_main has accepted the node.
        self._start_timer = self.create_timer(
            0.01, self._start, clock=Clock(clock_type=ClockType.STEADY_TIME))

    # -- playback ------------------------------------------------------------------------
    def _start(self):
        self.destroy_timer(self._start_timer)
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name='replay', daemon=True)
            self._thread.start()

    def _say(self, text):
        print(f'{NODE_NAME}: {text}', flush=True)

    def _all_publishers(self):
        pubs = dict(self._replay_pubs)
        if self._clock_pub is not None:
            pubs[CLOCK_TOPIC + ' (generated)'] = self._clock_pub
        return pubs

    def _subscribers(self):
        """{publisher: (matched subscriptions, subscriptions the graph knows on its topic)}."""
        return {name: (pub.get_subscription_count(),
                       len(self.get_subscriptions_info_by_topic(pub.topic_name)))
                for name, pub in self._all_publishers().items()}

    def _wanted(self, name):
        topic = CLOCK_TOPIC if name == CLOCK_TOPIC + ' (generated)' else self.plan.output(name)
        return self._min_subscribers.get(topic, 1)

    def _wait_for_subscribers(self):
        """Until every publisher has its subscribers (1, or min_subscribers' N) and is matched
        with every subscription the graph knows on its topic. A node whose participant is not
        discovered yet is not known: min_subscribers is how to wait for it."""
        timeout = self._p['wait_for_subscribers']
        deadline = time.monotonic() + timeout
        while not self._stop.is_set():
            missing = [name for name, (matched, known) in self._subscribers().items()
                       if matched < max(self._wanted(name), known)]
            if not missing:
                return
            if time.monotonic() >= deadline:
                self.get_logger().warning(f'subscribers not all matched within {timeout} s on '
                                          f'{", ".join(missing)}; playing anyway')
                return
            self._stop.wait(0.02)

    def _run(self):
        try:
            if self._p['wait_for_subscribers'] > 0:
                self._wait_for_subscribers()
            if self._p['delay'] > 0:
                self._stop.wait(self._p['delay'])
            self._play()
        finally:
            if not self._stop.is_set():
                # End of the bag: stop the process through node_main's own SIGINT path
                # (loop ends, node destroyed, exit code 0 or the one set above).
                os.kill(os.getpid(), signal.SIGINT)

    def _play(self):
        plan, stop = self.plan, self._stop
        pubs, clock_pub = self._replay_pubs, self._clock_pub
        counts, rate = self.counts, plan.rate
        period = self._p['progress_period']
        bag_s = plan.bag.duration_ns / NS_PER_S
        self._say(f'playing {plan.bag.path} on ROS_DOMAIN_ID='
                  f'{self.context.get_domain_id()} ({plan.bag.message_count} messages, '
                  f'{bag_s:.3f} s) from {plan.start_offset:g} s at rate {rate:g}: '
                  f'{len(pubs)} topic(s){", /clock from the bag time" if clock_pub else ""}'
                  f'{", looping" if plan.loop else ""}')
        self._say('subscribers (matched/known): ' + ', '.join(
            f'{name} {matched}/{known}' for name, (matched, known) in self._subscribers().items()))
        t_start = time.monotonic()
        next_progress = t_start + period
        last_t, last_pass, error = plan.origin_ns, 0, None
        try:
            for pass_index, t_ns, topic, data in plan.events():
                delay = t_start + plan.wall_offset(pass_index, t_ns) - time.monotonic()
                if delay > 0 and stop.wait(delay):
                    break
                if stop.is_set():
                    break
                if topic is CLOCK:
                    clock_pub.publish(ClockMsg(clock=stamps.step_stamp(t_ns, 1)))
                    self.clock_count += 1
                else:
                    pubs[topic].publish(data)
                    counts[topic] += 1
                last_t, last_pass = t_ns, pass_index
                if period and time.monotonic() >= next_progress:
                    next_progress = time.monotonic() + period
                    self._say(f'{(last_t - plan.bag.start_ns) / NS_PER_S:.3f} / {bag_s:.3f}'
                              f' s of the bag (pass {last_pass + 1}), '
                              f'{sum(counts.values())} messages')
        except Exception as err:  # a damaged chunk found while reading (CRC, truncation)
            error = err
        wall = time.monotonic() - t_start
        if error is None and not stop.is_set() and self._p['ack_timeout'] > 0:
            timeout = Duration(seconds=self._p['ack_timeout'])
            unacked = [name for name, pub in self._all_publishers().items()
                       if pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
                       and not pub.wait_for_all_acked(timeout)]
            if unacked:
                self.get_logger().warning(f'not acknowledged within '
                                          f"{self._p['ack_timeout']} s: "
                                          f'{", ".join(unacked)}')
        self._summary(wall, last_t, last_pass, error)

    def _summary(self, wall, last_t, last_pass, error):
        plan = self.plan
        total = sum(self.counts.values())
        how = 'interrupted' if self._stop.is_set() else 'done'
        if error is not None:
            how = 'stopped by a damaged bag'
        self._say(f'{how}: {total} messages on {len(self.counts)} topic(s) in {wall:.3f} s of '
                  f'wall time; bag time {(plan.origin_ns - plan.bag.start_ns) / NS_PER_S:.3f}'
                  f' to {(last_t - plan.bag.start_ns) / NS_PER_S:.3f} s, rate {plan.rate:g},'
                  f' {last_pass + 1} pass(es)')
        width = max([len(plan.output(t)) for t in self.counts] + [len(CLOCK_TOPIC)])
        for topic, count in self.counts.items():
            out = plan.output(topic)
            note = f' (bag topic {topic})' if out != topic else ''
            self._say(f'  {out:<{width}}  {count}{note}')
        if self._clock_pub is not None:
            self._say(f'  {CLOCK_TOPIC:<{width}}  {self.clock_count} (generated from the '
                      f'bag time, >= {plan.clock_rate:g} Hz)')
        for topic, why in plan.dropped:
            self._say(f'  {topic:<{width}}  0 ({why})')
        self._say('summary ' + json.dumps({
            'status': how, 'messages': {plan.output(t): c for t, c in self.counts.items()},
            'clock': self.clock_count, 'wall_time': round(wall, 6),
            'passes': last_pass + 1, 'dropped': [t for t, _ in plan.dropped]}))
        if error is not None:
            print(f'{NODE_NAME}: {plan.bag.path}: damaged bag: {type(error).__name__}: '
                  f'{first_line(error)}', file=sys.stderr, flush=True)
            _EXIT['code'] = EXIT_RUN_FAILED

    def destroy_node(self):
        self._stop.set()
        thread = getattr(self, '_thread', None)
        if thread is not None and thread is not threading.current_thread():
            thread.join()
        return super().destroy_node()



# ---------------------------------------------------------------------------------------------
# Command line


def _float(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    return value


def build_parser(prog='replay_bag.py'):
    parser = ArgumentParser(
        prog=prog, description='Replay a rosbag2 MCAP bag of the graph (ros2 bag play): the '
        'recorded CDR bytes, with their timing (log_time / rate, on the wall clock) and QoS. '
        'Exit codes: 0 played, 1 the bag turned out damaged while playing, 2 usage or '
        'configuration error.',
        epilog='The replay plays on ROS_DOMAIN_ID of the environment (0 when unset) or on '
               '--domain N, and prints the domain it plays on. A graph or a viewer sees it on '
               'that domain only: start it with ROS_DOMAIN_ID=N in its environment (and '
               'ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, as the graph uses), e.g. '
               '`ROS_DOMAIN_ID=N rviz2`; the scripts take --domain N. Options that take '
               'several values (--topics, --remap) go after BAG. Anything after --ros-args goes '
               'to the node (e.g. -p queue_depth:=100). The node\'s parameters are in '
               'ftc_bag_tools/config/ftc_replay.yaml.')
    parser.add_argument('bag', metavar='BAG', help='the bag directory (or one .mcap file)')
    parser.add_argument('--rate', type=_float, default=1.0,
                        help='speed factor, > 0 (default %(default)s)')
    parser.add_argument('--loop', action='store_true', help='play again and again until stopped')
    parser.add_argument('--topics', nargs='+', default=[], metavar='T',
                        help='bag topics to replay (default: all)')
    parser.add_argument('--topic-regex', default='', metavar='RE',
                        help='Python regex of bag topics to replay (matched in full; union with '
                             '--topics)')
    parser.add_argument('--start-offset', type=_float, default=0.0, metavar='S',
                        help='skip the first S s of the bag (latched topics keep their latest '
                             'value)')
    parser.add_argument('--clock', action='store_true',
                        help='publish /clock from the bag time (at every message time and at '
                             'least --clock-rate Hz of bag time); a recorded /clock is then not '
                             'replayed')
    parser.add_argument('--clock-rate', type=_float, default=100.0, metavar='HZ',
                        help='least /clock rate in gaps, Hz of bag time (default %(default)s)')
    parser.add_argument('--domain', type=domain_id, default=None, metavar='N',
                        help='ROS domain id, 0..232 (default: ROS_DOMAIN_ID of the environment, '
                             'else 0); printed when playing starts')
    parser.add_argument('--remap', nargs='+', default=[], metavar='OLD:=NEW',
                        help='publish bag topic OLD on NEW')
    parser.add_argument('--delay', type=_float, default=0.0, metavar='S',
                        help='wait S s of wall time before playing')
    parser.add_argument('--wait-for-subscribers', type=_float, default=0.0, metavar='S',
                        help='wait up to S s until every replayed topic has a subscriber')
    parser.add_argument('--min-subscribers', nargs='+', default=[], metavar='TOPIC:=N',
                        help='with --wait-for-subscribers: wait for N subscribers on TOPIC, not '
                             '1 (e.g. /clock:=2 for two use_sim_time nodes)')
    parser.add_argument('--ack-timeout', type=_float, default=5.0, metavar='S',
                        help='at the end, wait up to S s for reliable subscribers to acknowledge')
    parser.add_argument('--queue-depth', type=int, default=1000, metavar='N',
                        help='keep-last depth of the volatile publishers (messages)')
    parser.add_argument('--progress-period', type=_float, default=1.0, metavar='S',
                        help='s of wall time between progress lines; 0 = none')
    return parser


def ros_arguments(options):
    """argparse options -> `--ros-args -p name:=value ...` (values as JSON, which rcl reads as
    YAML; empty lists are left out: rcl cannot type them, and [] is the default)."""
    values = {'bag': str(options.bag), 'rate': options.rate, 'loop': options.loop,
              'topics': list(options.topics), 'topic_regex': options.topic_regex,
              'start_offset': options.start_offset, 'clock': options.clock,
              'clock_rate': options.clock_rate, 'remap': list(options.remap),
              'queue_depth': options.queue_depth, 'delay': options.delay,
              'wait_for_subscribers': options.wait_for_subscribers,
              'min_subscribers': list(options.min_subscribers),
              'ack_timeout': options.ack_timeout, 'progress_period': options.progress_period}
    argv = ['--ros-args']
    for name, value in values.items():
        if value == []:
            continue
        argv += ['-p', f'{name}:={json.dumps(value)}']
    return argv


def main(args=None, prog=None):
    """`ftc_replay BAG [options]` (see build_parser), or `ftc_replay --ros-args -p bag:=...`."""
    argv = list(sys.argv if args is None else args)
    program, rest = (argv[0], argv[1:]) if argv else (NODE_NAME, [])
    cut = rest.index('--ros-args') if '--ros-args' in rest else len(rest)
    cli, ros = rest[:cut], rest[cut:]
    if cli:
        options = build_parser(prog or Path(program).name).parse_args(cli)
        if options.domain is not None:
            os.environ['ROS_DOMAIN_ID'] = str(options.domain)
        ros = ros_arguments(options) + ros
    _EXIT['code'] = EXIT_OK
    run(ReplayNode, [program] + ros, name=NODE_NAME, exit_code=lambda: _EXIT['code'])


if __name__ == '__main__':
    main()
