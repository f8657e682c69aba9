"""Bring up the FARA-AT2 FTC graph: the plain-Python launch file.

`Graph` starts the nodes (driver, observer, controller, fault injector) as child processes with
their parameter files and overrides, one process per node, or all of them in one container
process (`composed`, fara_bringup.container, as ROS 2 component containers do), on a private
ROS domain with discovery kept on this machine, and watches them through a probe node of its own:

- `wait_ready()` returns once every node is discovered, the services are available and the first
  closed-loop step has happened (the driver has stepped past step 0), the equivalent of
  launch_testing's ReadyToTest; on timeout it says what is missing;
- `dead()` names a child that exited while the graph should run;
- with the recorder: `wait_recording()` before a run (every topic recorded, its publishers
  matched) and `flush_recording()` after it (the nodes' answers to the final state recorded,
  everything received on disk), both through the recorder's ~/flush service;
- with the Foxglove bridge (node key `foxglove`, not in GRAPH_NODES): `foxglove_port()`, the
  port its WebSocket server listens on;
- `call_service()` calls a service of the graph (the scenario's faults, for the runner);
- `stop()` ends every child within about 5 s (processes.stop_all) and frees the domain.

`GraphConfig.namespace` runs every node, and the probe, under a namespace
(ftc_ros_common.names.remap_rules: /arm1/joint_states, /arm1/clock, ...), so that graphs in
one ROS domain do not meet; `Graph(config, domain=other.domain.share())` runs a graph on the
domain another graph reserved. The helpers of tests and benchmarks (watching topics, publishing
into the graph, the process table) are in fara_bringup.harness.

The processes are started as `python -m <module>` with this interpreter, so the graph runs from
the venv without any environment set by hand.
"""
import json
import os
import re
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import rclpy
from rclpy.client import Client
from rclpy.executors import SingleThreadedExecutor
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription

from fara_bringup.domain import apply_network, graph_environment, reserve_domain
from fara_bringup.processes import ManagedProcess, forward_line, stop_all
from ftc_interfaces.msg import DriverStatus
from ftc_interfaces.srv import FlushRecording, StartRun
from ftc_ros_common import names, qos


@dataclass(frozen=True)
class NodeSpec:
    key: str          # short name used by the launcher and in log prefixes
    package: str
    module: str
    node_name: str
    node_class: str   # the class in `module`, what the composed container loads

    @property
    def plugin(self):
        return f'{self.module}:{self.node_class}'


NODES = (
    NodeSpec('driver', 'fara_sim_driver', 'fara_sim_driver.driver_node', names.DRIVER,
             'DriverNode'),
    NodeSpec('observer', 'ftc_observer', 'ftc_observer.observer_node', names.OBSERVER,
             'ObserverNode'),
    NodeSpec('controller', 'ftc_controller', 'ftc_controller.controller_node', names.CONTROLLER,
             'ControllerNode'),
    NodeSpec('injector', 'ftc_fault_injector', 'ftc_fault_injector.injector_node',
             names.INJECTOR, 'InjectorNode'),
    NodeSpec('recorder', 'ftc_recorder', 'ftc_recorder.recorder_node', names.RECORDER,
             'RecorderNode'),
    NodeSpec('foxglove', 'ftc_foxglove_bridge', 'ftc_foxglove_bridge.bridge_node',
             'ftc_foxglove_bridge', 'FoxgloveBridgeNode'),
)
FOXGLOVE_PORT = 8765    # the bridge's default port (Foxglove's, as foxglove_bridge's)
COMPOSED_KEY = 'container'   # the one process of a composed graph
FIFO_PRIORITY = 50                      # SCHED_FIFO of a realtime graph's critical path, as
FIFO_NODES = ('driver', 'controller')   # ros2_control's: state k -> command k -> tick k+1
NODE_BY_KEY = {spec.key: spec for spec in NODES}
GRAPH_NODES = ('driver', 'observer', 'controller', 'injector')   # the graph without a recorder
# Every topic the graph's nodes publish, what a recording must hold, at the root.
GRAPH_TOPICS = tuple(names.resolve(topic) for topic in names.GRAPH_TOPICS)
# The services each node offers, waited for by wait_ready: (node name, private name).
SERVICES = {'driver': ((names.DRIVER, names.START),),
            'injector': tuple((names.INJECTOR, service) for service in (
                names.INJECT_FAULT, names.CLEAR_FAULTS, names.LIST_FAULTS)),
            'controller': ((names.CONTROLLER, names.SET_CONTROLLER),),
            'recorder': ((names.RECORDER, names.FLUSH),)}


def config_file(package, node_name):
    """The node's parameter file: from the ROS share directory when the workspace is installed
    with colcon and sourced, else from the source tree (the editable install of `make setup`)."""
    module = __import__(package)
    source = Path(module.__file__).resolve().parent.parent / 'config' / f'{node_name}.yaml'
    if source.is_file():
        return source
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory(package)) / 'config' / f'{node_name}.yaml'


def parameter_argument(name, value):
    """`name:=value` for --ros-args -p. rcl parses the value as YAML; JSON is YAML, and a JSON
    string stays a string even when it looks like a number, a list or a mapping."""
    return f'{name}:={json.dumps(value)}'


@dataclass(frozen=True)
class Recording:
    """The recorder's answer to ~/flush, by recorded topic: `publishers` matched by its
    subscription, `messages` written to the bag, `last_stamp_ns` of the newest message (0 when
    none or the type has no stamp). Every message the recorder had received is on disk."""

    message_count: int
    publishers: dict
    messages: dict
    last_stamp_ns: dict

    @classmethod
    def from_response(cls, response):
        topics = list(response.topics)
        return cls(int(response.message_count),
                   dict(zip(topics, map(int, response.publishers))),
                   dict(zip(topics, map(int, response.message_counts))),
                   {t: s.sec * 1_000_000_000 + s.nanosec
                    for t, s in zip(topics, response.last_stamps)})


@dataclass
class GraphConfig:
    """What to start. `params` maps a node key to parameter overrides of its YAML file;
    `params_files` maps a node key to a parameter file used instead of the package's."""

    clock_mode: str = 'lockstep'
    nodes: tuple = GRAPH_NODES
    params: dict = field(default_factory=dict)
    params_files: dict = field(default_factory=dict)
    domain_id: int | None = None
    namespace: str = '/'         # of every node and the probe (names.remap_rules)
    echo: bool = True            # print the children's lines, prefixed with their key
    autostart: bool = True       # False: the driver holds step 0 until begin() is called
    composed: bool = False       # True: every node in one process (fara_bringup.container)
    # A command prefix per process key (a node's key, or COMPOSED_KEY), as launch_ros's
    # Node(prefix=...): e.g. ['chrt', '-f', '50'] for SCHED_FIFO, ['taskset', '-c', '1'].
    prefix: dict = field(default_factory=dict)
    # Extra environment variables of every process, as launch's additional_env: e.g.
    # {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'} for a graph of which nodes will be SIGKILLed
    # (docs/architecture.md, "Killing nodes").
    env: dict = field(default_factory=dict)
    # Realtime graphs: the driver and the controller ask for SCHED_FIFO FIFO_PRIORITY
    # (their realtime_priority parameter; refused: one warning each, and they run on).
    fifo: bool = True


class Graph:
    """A running graph (use as a context manager, or call start() and stop()).

    `domain`: a DomainReservation to run on instead of reserving one (another graph's
    `domain.share()`: two graphs in one domain, under two namespaces); the graph releases it at
    stop(), and the domain is free once every holder has released it."""

    def __init__(self, config, domain=None):
        if config.clock_mode not in ('lockstep', 'realtime'):
            raise ValueError(f'clock mode must be lockstep or realtime, got {config.clock_mode!r}')
        unknown = set(config.nodes) - set(NODE_BY_KEY)
        if unknown:
            raise ValueError(f'unknown node(s) {sorted(unknown)}; known: {sorted(NODE_BY_KEY)}')
        keys = {COMPOSED_KEY} if config.composed else set(config.nodes)
        if set(config.prefix) - keys:
            raise ValueError(f'prefix for {sorted(set(config.prefix) - keys)}: not a process of '
                             f'this graph ({", ".join(sorted(keys))})')
        if not all(isinstance(v, str) for item in config.env.items() for v in item):
            raise ValueError(f'env: names and values must be strings, got {config.env!r}')
        self.namespace = names.namespace(config.namespace)
        if domain is not None and config.domain_id not in (None, domain.id):
            raise ValueError(f'domain_id {config.domain_id} given with a reservation of domain '
                             f'{domain.id}')
        self.config = config
        self.processes = {}
        self.ended = []          # processes replaced by start_node (kept for their output)
        self.domain = None
        self._shared_domain = domain
        self._status = None
        self._status_lock = threading.Lock()
        self._status_event = threading.Condition(self._status_lock)

    # -- lifecycle ------------------------------------------------------------------------------
    def __enter__(self):
        self.start()
        return self

    def __exit__(self, *exc):
        self.stop()

    def start(self):
        self.domain = self._shared_domain or reserve_domain(self.config.domain_id)
        if self.domain.stale_ports:
            forward_line(f'graph: removed the stale Fast DDS shared-memory ports '
                         f'{", ".join(map(str, self.domain.stale_ports))} of domain '
                         f'{self.domain.id} (left by a killed process)')
        self._env = graph_environment(self.domain.id, dict(os.environ, **self.config.env))
        # The probe is a participant of this process: on loopback as well (Fast DDS reads the
        # profile when this process creates its first participant).
        apply_network(os.environ, dict(os.environ, **self.config.env))
        self._start_probe()
        if self.config.composed:
            self._start_process(COMPOSED_KEY, self.composed_command())
        else:
            for key in self.config.nodes:
                self.start_node(key)
        return self

    def start_node(self, key):
        """Start (or start again, after it exited) the node `key` of this graph."""
        if self.config.composed:
            raise RuntimeError('a composed graph runs every node in one process; start_node '
                               'needs one process per node')
        return self._start_process(key, self.command(NODE_BY_KEY[key]))

    def _start_process(self, key, argv):
        old = self.processes.get(key)
        if old is not None and old.alive():
            raise RuntimeError(f'{key} is still running (pid {old.pid})')
        argv = list(self.config.prefix.get(key, ())) + argv
        self.processes[key] = ManagedProcess(key, argv, self._env,
                                             self._echo if self.config.echo else None)
        if old is not None:
            self.ended.append(old)
        return self.processes[key]

    def command(self, spec):
        """The argv that starts one node in a process of its own."""
        return [sys.executable, '-m', spec.module] + self.ros_arguments(spec)

    def composed_command(self):
        """The argv that starts every node of the graph in one container process."""
        argv = [sys.executable, '-m', 'fara_bringup.container']
        for key in self.config.nodes:
            spec = NODE_BY_KEY[key]
            argv += ['--node', spec.plugin] + self.ros_arguments(spec)
        return argv

    def ros_arguments(self, spec):
        """One node's --ros-args: its parameter file and overrides."""
        params = {'use_sim_time': spec.key != 'driver'}
        if spec.key == 'driver':
            params['clock_mode'] = self.config.clock_mode
            params['autostart'] = self.config.autostart
        if spec.key == 'controller':
            params['wait_for_estimate'] = self.config.clock_mode == 'lockstep'
        if spec.key in FIFO_NODES and self.config.fifo and self.config.clock_mode == 'realtime':
            params['realtime_priority'] = FIFO_PRIORITY
        if spec.key == 'foxglove' and dict(os.environ, **self.config.env).get('FTC_NETWORK') \
                == 'open':     # the graph opened on purpose: the WebSocket server as well
            params['address'] = '0.0.0.0'
        params.update(self.config.params.get(spec.key, {}))
        params_file = self.config.params_files.get(spec.key) or config_file(spec.package,
                                                                              spec.node_name)
        argv = ['--ros-args', '--params-file', str(params_file)]
        for name, value in params.items():
            argv += ['-p', parameter_argument(name, value)]
        for rule in names.remap_rules(self.namespace):
            argv += ['-r', rule]
        return argv

    def name(self, interface):
        """The fully qualified name of a topic of the graph (names.resolve), or of a node's
        private service given as (node name, '~/name'), in this graph's namespace."""
        if isinstance(interface, tuple):
            return names.service(*interface, self.namespace)
        return names.resolve(interface, self.namespace)

    def stop(self, grace=3.0):
        """Stop every child within grace + 2 s; returns {key: exit code}."""
        codes = stop_all(list(self.processes.values()), grace)
        self._stop_probe()
        if self.domain is not None:
            self.domain.release()
        return codes

    @staticmethod
    def _echo(key, line):
        forward_line(f'[{key}] {line}')

    # -- the probe ------------------------------------------------------------------------------
    def _start_probe(self):
        self._context = rclpy.Context()
        rclpy.init(context=self._context, domain_id=self.domain.id)
        # In the graph's namespace, /clock and /diagnostics remapped as the nodes' are, so that
        # the graph's names resolve for the probe as for its nodes.
        self.probe = rclpy.create_node(
            'fara_bringup_probe', context=self._context, start_parameter_services=False,
            cli_args=['--ros-args'] + [a for rule in names.remap_rules(self.namespace)
                                       for a in ('-r', rule)])
        self.probe.create_subscription(DriverStatus, names.DRIVER_STATUS, self._on_status,
                                       qos.CONTROL)
        self._flush_client = None    # the recorder's ~/flush, created at the first call
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.probe)
        self._spinner = threading.Thread(target=self._executor.spin, name='probe', daemon=True)
        self._spinner.start()

    def _stop_probe(self):
        if getattr(self, '_executor', None) is None:
            return
        self._executor.shutdown(timeout_sec=2.0)
        self._spinner.join(2.0)
        self.probe.destroy_node()
        rclpy.try_shutdown(context=self._context)
        self._executor = None

    def destroy_in_probe(self, entity, timeout=2.0):
        """Destroy a subscription, publisher or client of the probe in the probe's own thread.

        rclpy's entities are not safe to destroy from another thread while an executor waits
        on them: the spinning thread then meets the destroyed handle and dies
        (`InvalidHandle: cannot use Destroyable because destruction was requested`), and with
        it every message the probe would take. A task of the executor runs between two waits.
        """
        destroy = {Subscription: self.probe.destroy_subscription,
                   Publisher: self.probe.destroy_publisher,
                   Client: self.probe.destroy_client}[type(entity)]
        if getattr(self, '_executor', None) is None or threading.current_thread() is self._spinner:
            destroy(entity)        # no executor, or called from one of its callbacks
            return
        done = threading.Event()

        def task():
            destroy(entity)
            done.set()
        self._executor.create_task(task)
        if not done.wait(timeout):
            raise TimeoutError(f'the probe did not destroy {entity!r} within {timeout} s')

    def _on_status(self, msg):
        with self._status_event:
            self._status = msg
            self._status_event.notify_all()

    # -- watching -------------------------------------------------------------------------------
    @property
    def status(self):
        """The newest DriverStatus (step, graph time, counters), or None."""
        with self._status_lock:
            return self._status

    def graph_time(self):
        status = self.status
        if status is None:
            return 0.0
        return status.header.stamp.sec + 1e-9 * status.header.stamp.nanosec

    def wait_for_status(self, predicate, timeout, what):
        """Wait until the newest DriverStatus satisfies `predicate`; TimeoutError says `what`."""
        deadline = time.monotonic() + timeout
        with self._status_event:
            while self._status is None or not predicate(self._status):
                left = deadline - time.monotonic()
                dead = self.dead()
                if dead or left <= 0:
                    seen = 'none' if self._status is None else f'step {self._status.step}'
                    reason = f'{dead} died' if dead else f'not within {timeout} s'
                    raise TimeoutError(f'waited for {what}: {reason}; newest driver status: '
                                       f'{seen}')
                self._status_event.wait(min(left, 0.2))
            return self._status

    def dead(self):
        """Key of the first child that has exited, or None."""
        for key, process in self.processes.items():
            if not process.alive():
                return key
        return None

    def wait_ready(self, timeout=60.0):
        """Until every node is discovered and its services are up, and then, with autostart,
        until the loop has closed once (without: until the driver holds step 0)."""
        deadline = time.monotonic() + timeout
        wanted_nodes = {(NODE_BY_KEY[key].node_name, self.namespace)
                        for key in self.config.nodes}
        wanted_services = {self.name(service) for key in self.config.nodes
                           for service in SERVICES.get(key, ())}
        while True:
            dead = self.dead()
            if dead:
                process = self.processes[dead]
                raise RuntimeError(f'{dead} exited with code {process.returncode} before the '
                                   f'graph was ready:\n' + '\n'.join(process.lines[-15:]))
            nodes = set(self.probe.get_node_names_and_namespaces())
            # servers, not names: a client (the Foxglove bridge's) makes a name appear too
            services = {name for name in wanted_services if self.probe.count_services(name)}
            missing = sorted(wanted_nodes - nodes) + sorted(wanted_services - services)
            if not missing:
                break
            if time.monotonic() > deadline:
                raise TimeoutError(f'graph not ready within {timeout} s; missing: {missing}')
            time.sleep(0.05)
        left = max(1.0, deadline - time.monotonic())
        if not self.config.autostart:
            self.wait_for_status(lambda s: True, left, 'the driver holding step 0')
        elif {'driver', 'controller'} <= set(self.config.nodes):
            self.wait_for_status(lambda s: s.step >= 1, left, 'the first closed-loop step')

    def foxglove_port(self, timeout=30.0):
        """The TCP port the Foxglove bridge listens on, from its start-up line (its `port`
        parameter may be 0: a free port); TimeoutError if it does not listen in time."""
        process = self.processes[COMPOSED_KEY if self.config.composed else 'foxglove']
        line = process.wait_for_line(r'foxglove: listening on ws://\S+:\d+', timeout)
        return int(re.search(r'ws://\S+:(\d+)', line).group(1))

    def flush_recorder(self, timeout=10.0):
        """Call the recorder's ~/flush once: every message it received before the call is
        written and on disk. Returns the Recording (counts per topic)."""
        client = self._flush_client
        service = self.name((names.RECORDER, names.FLUSH))
        if client is None:
            client = self._flush_client = self.probe.create_client(
                FlushRecording, service, qos_profile=qos.SERVICES)
        if not client.wait_for_service(timeout_sec=timeout):
            raise TimeoutError(f'service {service} not available within {timeout} s')
        done = threading.Event()
        future = client.call_async(FlushRecording.Request())
        future.add_done_callback(lambda _: done.set())
        if not done.wait(timeout):
            client.remove_pending_request(future)
            raise TimeoutError(f'service {service} did not answer within {timeout} s')
        return Recording.from_response(future.result())

    def wait_recording(self, topics=names.GRAPH_TOPICS, timeout=30.0):
        """Before a run: until the recorder records every topic of `topics` (names of the
        graph, resolved in its namespace) with its subscription matched to every publisher of
        the topic (at least one), so that it receives whatever is published from then on.
        Returns the Recording; TimeoutError names the topics missing and why.

        Discovery is per side: the recorder's reader can match a publisher before that
        publisher's writer matches the reader, and what is published in between never reaches
        the recorder (a recorded lockstep run lost the observer's first estimates so, its
        subscription created 34 ms before the start). So in a graph with the driver, which
        resends the state it holds until the run starts and whose state every node answers, a
        topic of FINAL_STEP_TOPICS must also have reached the recorder once: its writer has
        matched the recorder's reader. (Without the driver, nothing flows before a run: an
        observer fed by a replay.)"""
        topics = [self.name(topic) for topic in topics]
        flowing = ({self.name(topic) for topic in names.FINAL_STEP_TOPICS}
                   if 'driver' in self.config.nodes else set())
        deadline = time.monotonic() + timeout
        while True:
            dead = self.dead()
            if dead:
                raise RuntimeError(f'{dead} exited with code {self.processes[dead].returncode} '
                                   'while waiting for the recorder')
            recording = self.flush_recorder(max(1.0, deadline - time.monotonic()))
            missing = []
            for topic in topics:
                matched = recording.publishers.get(topic)
                if matched is None:
                    missing.append(f'{topic} (not recorded)')
                    continue
                wanted = max(1, len(self.probe.get_publishers_info_by_topic(topic)))
                if matched < wanted:
                    missing.append(f'{topic} ({matched} of {wanted} publishers matched)')
                elif topic in flowing and not recording.messages.get(topic):
                    missing.append(f'{topic} (no message received yet)')
            if not missing:
                return recording
            if time.monotonic() > deadline:
                raise TimeoutError(f'the recorder does not record {", ".join(missing)} within '
                                   f'{timeout} s')
            time.sleep(0.05)

    def flush_recording(self, final_topics=names.FINAL_STEP_TOPICS, timeout=30.0):
        """After a run, before stop(): once the driver has finished, until the recorder holds the
        final step on each topic of `final_topics` it records (the nodes have answered the final
        state: what they publish after the driver's `finished`, e.g. the controller's state of
        the step before, is in the bag), then every message it received is written and on disk
        (~/flush). Without a finished run: one flush. Returns the Recording; TimeoutError names
        the topics still short of the final step."""
        status = self.status
        if status is None or not status.finished:
            return self.flush_recorder(timeout)
        final_ns = status.header.stamp.sec * 1_000_000_000 + status.header.stamp.nanosec
        final_topics = [self.name(topic) for topic in final_topics]
        deadline = time.monotonic() + timeout
        while True:
            recording = self.flush_recorder(max(1.0, deadline - time.monotonic()))
            short = [f'{t} (newest {recording.last_stamp_ns[t] / 1e9:g} s)' for t in final_topics
                     if recording.last_stamp_ns.get(t, final_ns) < final_ns]
            if not short:
                return recording
            dead = self.dead()
            if dead or time.monotonic() > deadline:
                reason = f'{dead} died' if dead else f'not within {timeout} s'
                raise TimeoutError(f'the recorder did not get the final step '
                                   f'({final_ns / 1e9:g} s) on {", ".join(short)}: {reason}')
            time.sleep(0.02)

    def begin(self, timeout=30.0):
        """Start a run held at step 0 (autostart off) and wait for the first closed-loop step.

        Every subscription this process sees on the driver's outputs (the recorder's, the
        observer's, the controller's, this probe's) gets the run from step 0: the start request
        names them, and the driver refuses until its publishers have matched them all
        (ftc_interfaces/StartRun); the request is repeated until then, within `timeout`."""
        deadline = time.monotonic() + timeout
        while True:
            outputs = [self.name(topic) for topic in names.DRIVER_OUTPUTS]
            request = StartRun.Request(topics=outputs, subscriptions=[
                self.probe.count_subscribers(topic) for topic in outputs])
            response = self.call_service(StartRun, self.name((names.DRIVER, names.START)),
                                         request, max(1.0, deadline - time.monotonic()))
            if response.started:
                break
            if not response.message.startswith('waiting') or time.monotonic() > deadline:
                raise RuntimeError(f'the driver did not start: {response.message}')
            time.sleep(0.02)
        return self.wait_for_status(lambda s: s.step >= 1, max(1.0, deadline - time.monotonic()),
                                    'the first closed-loop step')

    # -- services ------------------------------------------------------------------------------
    def call_service(self, srv_type, name, request, timeout=10.0):
        """Call a service of the graph and return its response; TimeoutError if it does not
        answer (or is not available) within `timeout` s."""
        client = self.probe.create_client(srv_type, name, qos_profile=qos.SERVICES)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise TimeoutError(f'service {name} not available within {timeout} s')
            done = threading.Event()
            future = client.call_async(request)
            future.add_done_callback(lambda _: done.set())
            if not done.wait(timeout):
                raise TimeoutError(f'service {name} did not answer within {timeout} s')
            return future.result()
        finally:
            self.destroy_in_probe(client)
