"""The Foxglove bridge node: the running graph live in Foxglove.

The Python graph's counterpart of foxglove_bridge (C++), on foxglove-sdk's WebSocket server (the
Foxglove WebSocket protocol; foxglove-sdk 0.30 speaks the subprotocol `foxglove.sdk.v1`). Open
Foxglove, "Open connection", Foxglove WebSocket, `ws://127.0.0.1:8765` (README, "Live in
Foxglove").

- Topics: every `discovery_period` s the node polls the graph and advertises each new topic
  (every topic of the graph but hidden ones, as the recorder: ftc_bag's TopicFilter) as a
  channel of encoding `cdr` with its `ros2msg` schema (ftc_foxglove_bridge.schemas: the schema of
  the recorded bags). Under a namespace (`launch_graph.py --namespace /arm1`) these are the
  topics of that namespace only, as the recorder's (names.in_namespace: not another graph's of
  the domain, nor the global /rosout), by their full names (/arm1/joint_states): a channel is
  then the ROS topic itself, named as `ros2 topic list`, the bags recorded there and the bridged
  services (/arm1/ftc_fault_injector/...) name it, and two arms' bridges of one domain never
  show one name for different arms' topics. The layout (fara_bringup/config/
  foxglove_layout.json) names the root's topics; under a namespace its panels are pointed at
  the namespace's. It subscribes to a topic only while a client is subscribed to its channel
  (at the next poll), raw (`raw=True`: the serialized CDR, forwarded as it came, never
  re-encoded), with the QoS that matches every publisher (ftc_ros_common.qos.matching_profile,
  as the recorder's), so a graph that nobody watches pays the bridge nothing but its poll of the
  graph.
- Forwarding in batches: the forwarding subscriptions belong to a second node of this process,
  `ftc_foxglove_bridge_forwarder`, that no executor spins, so the middleware keeps their messages
  (keep-last `queue_depth`) without waking Python for each one; every `forward_period` s of wall
  time a timer takes every message waiting on each watched topic and hands it to the server in
  order. Six 500 Hz topics cost one wake-up per period instead of 3,000 a second
  (docs/performance.md); a message waits at most `forward_period` s, and more than `queue_depth`
  messages of a topic within one period lose the oldest. A message's log time is the node's
  clock when it is taken: graph time (/clock) with `use_sim_time`, as in the bags, to within
  `forward_period`; Foxglove's plots of the layout use the header stamps.
- Services: the injector's inject_fault, clear_faults and list_faults and the controller's
  set_controller (schemas.BRIDGED_SERVICES) are Foxglove services of the same names, request and
  response in `cdr` with `ros2msg` schemas. A call's request is deserialized into the ROS request,
  sent to the ROS service, and answered with the ROS reply serialized; a service that is not up
  within `service_timeout` s, or does not answer within as long again, or a request that does
  not decode, is a service-call
  failure whose message says why. foxglove-sdk runs each call on a thread of its own, outside the
  executor, which meanwhile takes the ROS reply.

The server binds to `address` (loopback by default, as every socket of the graph; the bring-up
passes 0.0.0.0 with FTC_NETWORK=open) and `port` (0: a free port); it logs
`foxglove: listening on ws://ADDRESS:PORT` once it listens. A port in use ends the node at start
with exit code 2.
"""
import threading

import foxglove
from foxglove.websocket import Capability, Service
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

from ftc_bag.topics import TopicFilter
from ftc_bag.type_registry import TypeCatalog, message_class
from ftc_foxglove_bridge.schemas import BRIDGED_SERVICES, ENCODING, channel_schema, service_schema
from ftc_ros_common import names, qos
from ftc_ros_common.node_main import ConfigurationError, run
from ftc_ros_common.rclpy_internals import clock_now, raw_taker

NODE_NAME = 'ftc_foxglove_bridge'
FORWARDER_NODE = f'{NODE_NAME}_forwarder'   # owns the forwarding subscriptions


class _Subscribers:
    """The channels that clients are subscribed to (foxglove-sdk calls the listener on its own
    threads; the node reads the set at each poll)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._count = {}    # channel id -> subscribed clients

    def on_subscribe(self, client, channel):
        with self._lock:
            self._count[channel.id] = self._count.get(channel.id, 0) + 1

    def on_unsubscribe(self, client, channel):
        with self._lock:
            left = self._count.get(channel.id, 0) - 1
            if left > 0:
                self._count[channel.id] = left
            else:
                self._count.pop(channel.id, None)

    def channels(self):
        with self._lock:
            return set(self._count)


class FoxgloveBridgeNode(Node):
    """The graph on the Foxglove WebSocket protocol; see the module docstring."""

    def __init__(self, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        S, D, I = (ParameterType.PARAMETER_STRING, ParameterType.PARAMETER_DOUBLE,
                   ParameterType.PARAMETER_INTEGER)
        params = {
            'address': ('127.0.0.1', 'address the WebSocket server binds to', S),
            'port': (8765, 'TCP port of the WebSocket server (0 = a free port)', I),
            'discovery_period': (0.2, 's of wall time between two polls of the graph for new '
                                      'topics and for the channels clients subscribed to', D),
            'forward_period': (0.02, 's of wall time between two batches of forwarded '
                                     'messages', D),
            'queue_depth': (100, 'messages: keep-last depth of each forwarding subscription '
                                 '(what waits for the next batch)', I),
            'service_timeout': (5.0, 's a bridged service call waits for the ROS service, '
                                'then as long for its reply', D),
        }
        for name, (default, description, kind) in params.items():
            self.declare_parameter(name, default, ParameterDescriptor(
                description=description, type=kind, read_only=True))
        p = {name: self.get_parameter(name).value for name in params}
        if not 0 <= p['port'] <= 65535:
            raise ConfigurationError(f"port: must be in 0..65535, got {p['port']}")
        for name in ('discovery_period', 'forward_period', 'service_timeout'):
            if not p[name] > 0:
                raise ConfigurationError(f'{name}: must be > 0 s, got {p[name]}')
        if p['queue_depth'] < 1:
            raise ConfigurationError(f"queue_depth: must be >= 1, got {p['queue_depth']}")
        self._queue_depth = p['queue_depth']
        self._service_timeout = p['service_timeout']

        self._catalog = TypeCatalog()
        self._filter = TopicFilter((), '', '', False)    # every topic of the graph, not hidden
        self._namespace = self.get_namespace()
        self._foxglove = foxglove.Context()
        self._subscribers = _Subscribers()
        self._channels = {}        # topic -> foxglove Channel
        self._types = {}           # topic -> type name
        self._forwarding = {}      # topic -> (raw Subscription, taker, Channel.log) while watched
        # (not the process's --ros-args: the bridge's parameters and remappings are its own)
        self._forwarder = Node(FORWARDER_NODE, context=self.context, use_global_arguments=False,
                               start_parameter_services=False, enable_rosout=False)
        self._skipped = set()      # topics that cannot be advertised (warned once)
        self._bridged = {}         # service name -> (rclpy Client, service class)
        services = []
        for root_name, service_type in BRIDGED_SERVICES.items():
            name = names.from_root(root_name, self.get_namespace())
            srv_class = message_class(service_type)
            self._bridged[name] = (
                self.create_client(srv_class, name, qos_profile=qos.SERVICES), srv_class)
            services.append(Service(name, schema=service_schema(self._catalog, service_type),
                                    handler=self._on_call))
        try:
            self._server = foxglove.start_server(
                name=NODE_NAME, host=p['address'], port=p['port'],
                capabilities=[Capability.Services], supported_encodings=[ENCODING],
                services=services, server_listener=self._subscribers, context=self._foxglove)
        except Exception as err:     # foxglove-sdk raises a RuntimeError of its own (bind)
            raise ConfigurationError(f"port: cannot listen on {p['address']}:{p['port']}: "
                                     f'{err}') from None
        self.get_logger().info(f"foxglove: listening on ws://{p['address']}:{self._server.port}"
                               f' ({len(services)} services bridged)')
        self._now = clock_now(self.get_clock())
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._forward_period = p['forward_period']
        self._forward_timer = None     # runs while a topic is forwarded
        self._poll_timer = self.create_timer(p['discovery_period'], self._poll,
                                             clock=self._steady)
        self._poll()

    # -- topics ------------------------------------------------------------------------------
    def _poll(self):
        for topic, types in self.get_topic_names_and_types():
            if topic in self._channels or topic in self._skipped or not self._filter.wants(topic) \
                    or not names.in_namespace(topic, self._namespace):
                continue
            if len(types) != 1:
                self._skip(topic, f'more than one type on the topic ({", ".join(types)})')
                continue
            try:
                schema = channel_schema(self._catalog, types[0])
            except KeyError as err:
                self._skip(topic, f'no message definition ({err})')
                continue
            self._channels[topic] = foxglove.Channel(topic, schema=schema,
                                                     message_encoding=ENCODING,
                                                     context=self._foxglove)
            self._types[topic] = types[0]
        watched = self._subscribers.channels()
        for topic, channel in self._channels.items():
            wanted = channel.id() in watched
            if wanted and topic not in self._forwarding:
                self._forward(topic, channel)
            elif not wanted and topic in self._forwarding:
                self._forwarder.destroy_subscription(self._forwarding.pop(topic)[0])
                self.get_logger().info(f'foxglove: no client on {topic}; not forwarded')
        if self._forwarding and self._forward_timer is None:
            self._forward_timer = self.create_timer(self._forward_period, self._forward_batch,
                                                    clock=self._steady)
        elif not self._forwarding and self._forward_timer is not None:
            self.destroy_timer(self._forward_timer)
            self._forward_timer = None

    def _skip(self, topic, reason):
        self._skipped.add(topic)
        self.get_logger().warning(f'foxglove: not advertising {topic}: {reason}')

    def _forward(self, topic, channel):
        publishers = self.get_publishers_info_by_topic(topic)
        if not publishers:
            return       # no publisher left: retried at the next poll
        profile = qos.matching_profile([qos.endpoint_qos(i.qos_profile) for i in publishers],
                                       self._queue_depth)
        # The callback never runs: no executor spins the forwarder; _forward_batch takes.
        subscription = self._forwarder.create_subscription(
            message_class(self._types[topic]), topic, lambda _data: None, profile, raw=True)
        self._forwarding[topic] = (subscription, raw_taker(subscription), channel.log)
        self.get_logger().info(f'foxglove: forwarding {topic} [{self._types[topic]}]')

    def _forward_batch(self):
        """Every message waiting on each watched topic, to the server (serialized, as taken)."""
        log_time = self._now().nanoseconds
        for _subscription, take, log in self._forwarding.values():
            for data, _received in take():
                log(data, log_time=log_time)

    # -- services ----------------------------------------------------------------------------
    def _on_call(self, request):
        """A Foxglove service call (on a foxglove-sdk thread): the ROS call's reply, serialized.
        An exception is the call's failure; foxglove-sdk sends its message to the client."""
        client, srv_class = self._bridged[request.service_name]
        if request.encoding != ENCODING:
            raise ValueError(f'request encoding must be {ENCODING}, got {request.encoding!r}')
        if srv_class.Request.get_fields_and_field_types():
            try:
                ros_request = deserialize_message(request.payload, srv_class.Request)
            except Exception as err:     # rclpy raises a bare Exception for bad CDR
                raise ValueError(f'request does not decode as {srv_class.__name__} request: '
                                 f'{err}') from None
        else:        # a request without fields carries nothing (its CDR is a padding byte)
            ros_request = srv_class.Request()
        # Waited for, not only checked: the bridge's client may match a service seconds after
        # the service came up (DDS discovery on a loaded machine).
        if not client.wait_for_service(timeout_sec=self._service_timeout):
            raise RuntimeError(f'ROS service {request.service_name} is not available (waited '
                               f'{self._service_timeout} s)')
        done = threading.Event()
        future = client.call_async(ros_request)
        future.add_done_callback(lambda _: done.set())
        if not done.wait(self._service_timeout):
            client.remove_pending_request(future)
            raise TimeoutError(f'ROS service {request.service_name} did not answer within '
                               f'{self._service_timeout} s')
        return serialize_message(future.result())

    def destroy_node(self):
        server = getattr(self, '_server', None)
        if server is not None:
            server.stop()
            self._server = None
        forwarder = getattr(self, '_forwarder', None)
        if forwarder is not None:
            forwarder.destroy_node()
            self._forwarder = None
        return super().destroy_node()


def main(args=None):
    run(FoxgloveBridgeNode, args, name=NODE_NAME)


if __name__ == '__main__':
    main()
