"""The recorder node: every topic of the graph (or a list, or a regex) into a rosbag2 MCAP bag.

The equivalent of `ros2 bag record -s mcap` for this graph (there is no rosbag2 here). The node
is thin: it polls the graph every `discovery_period` of wall time, subscribes raw (serialized
CDR, `raw=True`) to each new topic it wants with a QoS that matches what the publishers offer,
and hands every message to `ftc_bag.writing.BagWriter`, which holds the format.

It takes in batches, as the Foxglove bridge forwards: the recording subscriptions belong to a
second node (`ftc_recorder_taker`, in the same namespace) that no executor spins, and every
`take_period` of wall time (0.02 s) a timer takes what waits on each of them and writes it, in
the order the middleware received the messages across topics (their received_timestamp). So the
recorder wakes 50 times a second instead of once per message (five per control step at 500 Hz);
the subscription's keep-last `queue_depth` (1000 messages, 2 s of a 500 Hz topic) holds what
arrives between two takes.
Under a namespace (a graph launched with --namespace) it records the topics in its namespace
only (/arm1/joint_states, /arm1/clock, ...: not another graph's of the same domain, nor the
global /rosout) unless one is listed by name; listed names resolve in its namespace.

Times of a message: log_time = the node's clock when the message arrived, as rosbag2 writes it,
so that a replay follows the graph's clock. Without `use_sim_time` that is the middleware's
received_timestamp (the system clock). With `use_sim_time: true` it is graph time: the time of
the newest /clock message received before it, taken from the recorded /clock in the batch's
order of arrival (what the node's clock said when the message arrived); when /clock is not
recorded, the node's clock at the take.
publish_time = log_time and sequence = 0, as rosbags' writer and rosbag2 before Jazzy write them:
rosbag2 Jazzy takes publish_time from the DDS source timestamp (wall clock), but a subscription
callback that receives the MessageInfo fails on rclpy 7.1.6's EventsExecutor (SystemError: null
argument to internal routine), and node_main runs every node on that executor. The step a
message belongs to is in its header stamp. Before the first /clock message arrives, graph time
is 0 and so is log_time.

The service `~/flush` (ftc_interfaces/FlushRecording, i.e. /<ns>/ftc_recorder/flush) makes the two
conditions around a recorded run observable (fara_bringup's `Graph.wait_recording` before it,
`Graph.flush_recording` after it). Its answer comes after every message that reached the
recorder before the request has been written, and the open chunk has been closed and handed to
the OS, so that a reader of the file (unfinished: every closed chunk reads, see `ftc_bag.recovery`) finds
every message up to then. Per recorded topic it gives the publishers matched by the recording
subscription now (`get_publisher_count()`: whether what is published next reaches the recorder),
the messages written so far and the stamp of the newest one. Why "before the request" holds: the
service takes and writes every message waiting on every recording subscription before it
answers, so every message the recorder's readers had received when the request is handled is
in. With Fast DDS a
message is delivered to the recorder's process by the time its publish() returns (shared
memory, whose port one thread reads in order; in-process delivery in the composed container), so
a message published before its node (or the driver, e.g. `finished` in /sim/driver_status) was
seen to report something arrives before a request sent after that was seen. What a node
publishes after that report (the controller's answer to the driver's final state) is another
matter: `Graph.flush_recording` waits for it through the newest stamps.

The bag is finalised (last chunk, summary, footer, metadata.yaml with the counts) when the node
is destroyed, which `ftc_ros_common.node_main.run` does on SIGINT and SIGTERM. After a SIGKILL,
`ftc_bag_recover <bag>` (or `python -m ftc_bag_tools.recover <bag>`) rebuilds it.

Why about 380 lines for a shell: the format is ftc_bag's (writing, metadata, topics, type
registry); what stays is ROS plumbing: a dozen checked parameters, the discovery of topics with
QoS matching, the batched take with its log times, the flush service, diagnostics and the
finalisation at the end.

Why this file is long (about 370 lines): the MCAP writing, the order and log-time rule
(ftc_bag.arrival), the topic filter (ftc_bag.topics) and the QoS matching are in ftc_bag; what
stays is discovery, the taker node and its timer, the flush service and the parameters. One
selection rule stays in `_poll`: a topic outside the recorder's namespace is recorded only when
listed (ftc_ros_common.names.in_namespace; ftc_bag does not depend on ftc_ros_common).
"""
import re
import sys
import time

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter

from ftc_bag.arrival import LogTimes, cdr_stamp
from ftc_bag.layout import PRESETS, RECORDING_RECORD, RUN_RECORD, BagError, package_version
from ftc_bag.metadata import host_facts, run_metadata
from ftc_bag.topics import TopicFilter
from ftc_bag.type_registry import TypeCatalog, message_class
from ftc_bag.writing import BagWriter
from ftc_interfaces.srv import FlushRecording
from ftc_ros_common import diagnostics, names, qos
from ftc_ros_common.node_main import ConfigurationError, run
from ftc_ros_common.rclpy_internals import clock_now, raw_taker

NODE_NAME = 'ftc_recorder'
TAKER_NODE = f'{NODE_NAME}_taker'   # owns the recording subscriptions (module docstring)
# messages/s of the fastest topic a take must hold: a lockstep graph runs up to about 2,000
# steps/s (docs/performance.md), one message per step on each loop topic
MAX_TOPIC_RATE = 2000


def _descriptor(description, kind, **extra):
    """Every parameter is read at start only: read-only, a change at run time is refused."""
    return ParameterDescriptor(description=description, type=kind, read_only=True, **extra)


def _stamped(msg_type):
    """True when the type's serialized form starts with a stamp (a std_msgs/Header or a
    builtin_interfaces/Time first field)."""
    fields = msg_type.get_fields_and_field_types()
    first = next(iter(fields.values()), None)
    return first in ('std_msgs/Header', 'builtin_interfaces/Time')


class RecorderNode(Node):
    """Records the graph into a rosbag2 MCAP bag; see the module docstring."""

    def _value(self, name):
        try:
            return self.get_parameter(name).value
        except ParameterUninitializedException:   # declared by type and not given
            return None

    def __init__(self, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        S, D, I, B = (ParameterType.PARAMETER_STRING, ParameterType.PARAMETER_DOUBLE,
                      ParameterType.PARAMETER_INTEGER, ParameterType.PARAMETER_BOOL)
        params = {
            'output': ('', _descriptor(
                "bag directory (path); '' = rosbag2_YYYY_MM_DD-HH_MM_SS in the working "
                'directory; an existing one is refused', S)),
            # Declared by type: a [] default would make rclpy type it as a byte array.
            'topics': (Parameter.Type.STRING_ARRAY, _descriptor(
                'topic names to record (list of strings); [] with topic_regex empty = every '
                'topic of the graph', ParameterType.PARAMETER_STRING_ARRAY)),
            'topic_regex': ('', _descriptor(
                "Python regex (matched in full) of topics to record, in addition to 'topics'; "
                "'' = none", S)),
            'exclude_regex': ('', _descriptor(
                "Python regex (matched in full) of topics never to record; '' = none", S)),
            'include_hidden_topics': (False, _descriptor(
                "record hidden topics (a name part starting with '_') without listing them", B)),
            'metadata': ('', _descriptor(
                'JSON object describing the run (scenario, controller, gains, presets, clock '
                "mode, model parameters, version); written as the MCAP metadata record "
                "'ftc_run' and metadata.yaml custom_data; '' = {}", S)),
            'chunk_interval': (1.0, _descriptor(
                's of wall time: an open MCAP chunk is closed and flushed at least this often, '
                'so a killed recorder loses at most this much', D)),
            'storage_preset': ('none', _descriptor(
                "MCAP storage preset as rosbag2's: 'none' (no compression, 768 KiB chunks), "
                "'zstd_fast' (zstd chunks), 'zstd_small' (zstd, 4 MiB chunks)", S)),
            'queue_depth': (1000, _descriptor(
                'messages: keep-last depth of each recording subscription (the reader-side '
                'buffer that absorbs a recorder falling behind)', I)),
            'discovery_period': (0.2, _descriptor(
                's of wall time between two polls of the graph for new topics', D)),
            'take_period': (0.02, _descriptor(
                's of wall time between two takes of the messages waiting on the recording '
                'subscriptions (the recorder wakes at this rate, not per message); '
                'queue_depth must hold what a topic brings in that time', D)),
        }
        for name, (default, descriptor) in params.items():
            self.declare_parameter(name, default, descriptor)
        p = {name: self._value(name) for name in params}
        p['topics'] = p['topics'] or []

        if p['chunk_interval'] is None or not p['chunk_interval'] > 0:
            raise ConfigurationError(f"chunk_interval: must be > 0 s, got {p['chunk_interval']}")
        if p['storage_preset'] not in PRESETS:
            raise ConfigurationError(f"storage_preset: unknown preset {p['storage_preset']!r} "
                                     f"(valid: {', '.join(PRESETS)})")
        if p['queue_depth'] < 1:
            raise ConfigurationError(f"queue_depth: must be >= 1, got {p['queue_depth']}")
        for period in ('discovery_period', 'take_period'):
            if p[period] is None or not p[period] > 0:
                raise ConfigurationError(f'{period}: must be > 0 s, got {p[period]}')
        if p['take_period'] * MAX_TOPIC_RATE > p['queue_depth']:
            raise ConfigurationError(
                f"take_period: {p['take_period']} s of a topic at up to {MAX_TOPIC_RATE} "
                f"messages/s (a lockstep graph) is more than queue_depth = {p['queue_depth']} "
                'messages hold between two takes: lower take_period or raise queue_depth')
        listed = []
        for topic in filter(None, p['topics']):
            try:   # resolved in the recorder's namespace, as a subscription's name would be
                listed.append(self.resolve_topic_name(topic))
            except Exception as err:  # rclpy raises its private RCLError  # noqa: BLE001
                raise ConfigurationError(f'topics: {topic!r} is not a topic name: '
                                         f'{str(err).split(", at ")[0]}') from None
        try:
            self._filter = TopicFilter(tuple(listed), p['topic_regex'], p['exclude_regex'],
                                       p['include_hidden_topics'])
        except re.error as err:
            raise ConfigurationError(f'topic_regex/exclude_regex: invalid regex: {err}') from None
        start_wall = time.time()
        try:
            self._run = run_metadata(
                p['metadata'],
                recorder_start_time=time.strftime('%Y-%m-%dT%H:%M:%S%z',
                                                  time.localtime(start_wall)),
                recorder_start_wall_ns=int(start_wall * 1e9),
                recorder_start_graph_ns=self.get_clock().now().nanoseconds,
                use_sim_time=self.get_parameter('use_sim_time').value,
                topics_requested=list(self._filter.topics) or 'all',
                topic_regex=p['topic_regex'], exclude_regex=p['exclude_regex'],
                storage_preset=p['storage_preset'], chunk_interval=p['chunk_interval'],
                queue_depth=p['queue_depth'], recorder_version=package_version('ftc_recorder'),
                ftc_core_version=package_version('ftc_core'), **host_facts())
        except ValueError as err:
            raise ConfigurationError(f'metadata: {err}') from None
        output = p['output'] or time.strftime('rosbag2_%Y_%m_%d-%H_%M_%S',
                                              time.localtime(start_wall))
        self._writer = BagWriter(output, storage_preset=p['storage_preset'],
                                 chunk_interval=p['chunk_interval'], catalog=TypeCatalog())
        self._writer.custom_data = dict(self._run)
        try:
            self._writer.open()
        except BagError as err:
            raise ConfigurationError(f'output: {err}') from None
        self._writer.add_metadata(RUN_RECORD, self._run)

        self._queue_depth = p['queue_depth']
        self._recording = {}   # topic -> Subscription (of the taker node)
        self._takers = []      # (channel id, raw_taker of its subscription)
        # (not the process's --ros-args: remappings and parameters are the recorder's own; the
        # names it subscribes to are resolved already)
        self._taker = Node(TAKER_NODE, namespace=self.get_namespace(), context=self.context,
                           use_global_arguments=False, start_parameter_services=False,
                           enable_rosout=False)
        self._now = clock_now(self.get_clock())     # graph time with use_sim_time, no Time object
        self._log_times = LogTimes(bool(self.get_parameter('use_sim_time').value))
        self._clock_topic = self.resolve_topic_name(names.CLOCK)    # remapped under a namespace
        self._stamped = {}     # topic -> the type starts with a stamp (cdr_stamp applies)
        self._newest = {}      # channel id -> the newest message written (serialized)
        self._skipped = {}         # topic -> reason (warned once)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._diag_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS,
                                               qos.DIAGNOSTICS)
        self._last_diag = (time.monotonic(), 0)
        self._poll_timer = self.create_timer(p['discovery_period'], self._poll,
                                             clock=self._steady)
        self._diag_timer = self.create_timer(1.0, self._publish_diagnostics, clock=self._steady)
        self._take_timer = self.create_timer(p['take_period'], self._take, clock=self._steady)
        self._flush_service = self.create_service(FlushRecording, names.FLUSH, self._on_flush,
                                                  qos_profile=qos.SERVICES)
        self.get_logger().info(f'recording to {self._writer.path} (preset {p["storage_preset"]}, '
                               f'chunks closed every {p["chunk_interval"]} s)')
        self._poll()

    # -- discovery ---------------------------------------------------------------------------
    def _skip(self, topic, reason):
        if topic not in self._skipped:
            self._skipped[topic] = reason
            self.get_logger().warning(f'not recording {topic}: {reason}')

    def _poll(self):
        self._writer.tick()
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recording or topic in self._skipped:
                continue
            if not self._filter.wants(topic):
                continue
            if not names.in_namespace(topic, self.get_namespace()) \
                    and topic not in self._filter.topics:
                continue   # another graph's, or a global one: recorded only when listed
            if len(types) != 1:
                self._skip(topic, f'more than one type on the topic ({", ".join(types)})')
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # only subscribers so far: retried on the next poll
            self._subscribe(topic, types[0], publishers)

    def _subscribe(self, topic, type_name, publishers):
        try:
            msg_type = message_class(type_name)
        except (ImportError, AttributeError, ValueError) as err:
            self._skip(topic, f'type {type_name} not importable ({err})')
            return
        offered = [qos.endpoint_qos(info.qos_profile) for info in publishers]
        type_hash = next((str(i.topic_type_hash) for i in publishers
                          if str(i.topic_type_hash).startswith('RIHS')), None)
        try:
            channel = self._writer.add_topic(topic, type_name, offered, type_hash=type_hash)
        except KeyError as err:
            self._skip(topic, f'no message definition ({err})')
            return
        profile = qos.matching_profile(offered, self._queue_depth)
        self._stamped[topic] = _stamped(msg_type)
        # The callback never runs: no executor spins the taker node; _take takes.
        subscription = self._taker.create_subscription(msg_type, topic, lambda _data: None,
                                                       profile, raw=True)
        self._recording[topic] = subscription
        self._takers.append((channel, raw_taker(subscription)))
        if topic == self._clock_topic:
            self._log_times.clock_channel = channel
        self.get_logger().info(f'recording {topic} [{type_name}] ('
                               f'{profile.reliability.name.lower()}, '
                               f'{profile.durability.name.lower()})')

    def _take(self):
        """Every message waiting on the recording subscriptions, written in the order the
        middleware received them, each with its log_time (ftc_bag.arrival)."""
        batch = [(received, channel, data) for channel, take in self._takers
                 for data, received in take()]
        if not batch:
            return
        write, newest = self._writer.write, self._newest
        for log_time, channel, data in self._log_times.order(batch, self._now().nanoseconds):
            write(channel, log_time, data)
            newest[channel] = data

    # -- ~/flush -----------------------------------------------------------------------------
    def _on_flush(self, request, response):
        """~/flush: every message waiting on the recording subscriptions taken and written, the
        open chunk closed and handed to the OS, then the figures per topic (module docstring)."""
        writer = self._writer
        if writer.is_open:
            self._take()
            writer.flush()
        response.message_count = writer.message_count
        counts = writer.topic_counts()
        for topic, subscription in self._recording.items():
            newest = self._newest.get(writer.topics[topic].channel_id)
            sec, nanosec = cdr_stamp(newest) if newest is not None and self._stamped[topic] \
                else (0, 0)
            response.topics.append(topic)
            response.publishers.append(subscription.get_publisher_count())
            response.message_counts.append(counts[topic])
            response.last_stamps.append(Time(sec=sec, nanosec=nanosec))
        return response

    # -- status ------------------------------------------------------------------------------
    def _publish_diagnostics(self):
        now, count = time.monotonic(), self._writer.message_count
        last_time, last_count = self._last_diag
        rate = (count - last_count) / max(now - last_time, 1e-9)
        self._last_diag = (now, count)
        level = diagnostics.WARN if self._skipped else diagnostics.OK
        message = (f'recording {len(self._recording)} topics' if not self._skipped else
                   f'recording {len(self._recording)} topics, {len(self._skipped)} skipped')
        status = diagnostics.status(
            f'{NODE_NAME}: bag', level, message, path=str(self._writer.path),
            topics=len(self._recording), messages=count, rate=float(rate),
            chunks=self._writer.chunks_closed, skipped=','.join(sorted(self._skipped)))
        self._diag_pub.publish(diagnostics.array(self.get_clock().now().to_msg(), [status]))

    # -- end ---------------------------------------------------------------------------------
    def close_bag(self):
        """Finalise the bag (idempotent); called by destroy_node."""
        writer = getattr(self, '_writer', None)
        if writer is None or not writer.is_open:
            return
        self._take()
        writer.add_metadata(RECORDING_RECORD, run_metadata(
            None, recorder_stop_wall_ns=time.time_ns(),
            recorder_stop_graph_ns=self.get_clock().now().nanoseconds,
            message_count=writer.message_count,
            topics={t.name: {'type': t.type, 'message_count': t.count}
                    for t in writer.topics.values()},
            skipped_topics=self._skipped))
        writer.close()
        line = (f'bag {writer.path} closed: {writer.message_count} messages on '
                f'{len(writer.topics)} topics')
        if self.context.ok():
            self.get_logger().info(line)
        else:  # after SIGINT/SIGTERM the context is shut down: /rosout is gone
            print(f'[{NODE_NAME}] {line}', file=sys.stderr, flush=True)

    def destroy_node(self):
        self.close_bag()
        taker = getattr(self, '_taker', None)
        if taker is not None:
            taker.destroy_node()
        return super().destroy_node()


def main(args=None):
    run(RecorderNode, args, name=NODE_NAME)


if __name__ == '__main__':
    main()
