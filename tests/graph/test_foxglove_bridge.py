"""The Foxglove bridge on a running graph, seen by a client of the Foxglove WebSocket protocol.

The graph runs with the bridge (node key `foxglove`, port 0: a free one), a client connects with
the protocol's subprotocol (foxglove-sdk 0.30 names it foxglove.sdk.v1), and:

- every topic of the graph is advertised with encoding cdr and its ros2msg schema, the full
  concatenated definition the recorder writes into the bags;
- the payloads of /joint_states decode (rclpy deserialize_message) to the JointStates the driver
  published in this run, step by step, compared with a probe subscriber of the same topic; the
  final state of the run is among them;
- the injector's services answer through Foxglove service calls: a fault injected through the
  bridge is in the injector's list (asked directly over ROS and through the bridge, alike), a
  request that does not decode is a service-call failure saying so, and clear removes the fault;
  the controller's switch refuses an unknown law with its reason and switches to a known one;
- under a namespace, with another graph in the same domain (/arm1 and /arm2), the bridge of /arm1
  advertises /arm1's topics by their full names and nothing else (not /arm2's, not /rosout), and
  its services are /arm1's;
- one flag does it: `launch_graph.py --foxglove PORT` prints the address, and a client there
  receives the graph's joint states until Ctrl-C ends the launcher with exit code 0.
"""
import re
import signal
import sys
import time
from pathlib import Path

import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from fara_bringup.domain import graph_environment
from ftc_bag.type_registry import TypeCatalog
from fara_bringup.graph import GRAPH_NODES, GRAPH_TOPICS
from fara_bringup.harness import by_step, wait_until
from fara_bringup.processes import ManagedProcess
from ftc_foxglove_bridge.bridge_node import FORWARDER_NODE
from ftc_foxglove_bridge.ws_client import FoxgloveClient, ServiceCallError
from ftc_interfaces.msg import ControllerState, FaultSpec
from ftc_interfaces.srv import ClearFaults, InjectFault, ListFaults, SetController
from ftc_ros_common import names
from ftc_ros_common.exit_codes import EXIT_OK

RUN = 1.0                 # s of graph time
STEPS = round(RUN / 0.002)
MIN_MATCHED = 100         # forwarded states compared with the probe's (the run has STEPS + 1)
INJECTOR = '/ftc_fault_injector'
LAUNCHER = Path(__file__).resolve().parents[2] / 'scripts' / 'launch_graph.py'


def stamps_ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


@pytest.fixture
def bridged_graph(start_graph):
    graph = start_graph(clock_mode='lockstep', nodes=GRAPH_NODES + ('foxglove',),
                        autostart=False, params={'foxglove': {'port': 0},
                                                 'driver': {'duration': RUN}})
    graph.wait_ready(timeout=60)
    with FoxgloveClient(f'ws://127.0.0.1:{graph.foxglove_port()}') as client:
        yield graph, client


def test_topics_are_advertised_with_the_schemas_of_the_bags(bridged_graph):
    graph, client = bridged_graph
    channels = client.wait_for_channels(GRAPH_TOPICS, timeout=20)
    types = dict(graph.probe.get_topic_names_and_types())
    catalog = TypeCatalog()
    for topic, channel in channels.items():
        (type_name,) = types[topic]
        assert (channel['encoding'], channel['schemaEncoding'], channel['schemaName']) == \
            ('cdr', 'ros2msg', type_name), topic
        assert channel['schema'] == catalog.definition(type_name)[0], topic


def test_joint_states_arrive_as_the_cdr_the_driver_published(bridged_graph):
    graph, client = bridged_graph
    published = graph.collect(JointState, '/joint_states')
    forwarded = client.subscribe('/joint_states')
    wait_until(lambda: any(info.node_name == FORWARDER_NODE for info in
                           graph.probe.get_subscriptions_info_by_topic('/joint_states')),
               20, 'the bridge subscribing to /joint_states')
    graph.begin()
    graph.wait_for_status(lambda s: s.finished, timeout=60, what=f'the end of the {RUN} s run')
    wait_until(lambda: by_step([deserialize_message(p, JointState) for _t, p in forwarded])
               .get(STEPS), 20, f'the final state (step {STEPS}) through the bridge')
    decoded = by_step([deserialize_message(payload, JointState) for _t, payload in forwarded])
    probe = by_step(published)
    matched = sorted(set(decoded) & set(probe))
    assert len(matched) >= MIN_MATCHED, f'{len(matched)} states forwarded and probed'
    for k in matched:
        mine, theirs = decoded[k], probe[k]
        assert mine.header.stamp == theirs.header.stamp
        assert list(mine.name) == list(theirs.name) == ['joint_1', 'joint_2', 'joint_3']
        assert list(mine.position) == list(theirs.position), k
        assert list(mine.velocity) == list(theirs.velocity), k
        assert list(mine.effort) == list(theirs.effort), k
    assert any(p != 0.0 for k in matched[1:] for p in decoded[k].velocity), 'the arm moved'


def test_injector_services_answer_through_foxglove_service_calls(bridged_graph):
    graph, client = bridged_graph
    fault = FaultSpec(joint='joint_2', kind='bias', profile='constant', amplitude=12.5,
                      start=100.0, duration=2.0)
    reply = deserialize_message(client.call(f'{INJECTOR}/inject_fault', serialize_message(
        InjectFault.Request(fault=fault))), InjectFault.Response)
    assert reply.success, reply.message
    assert reply.message.startswith(f'fault {reply.id}: bias on joint_2')

    bridged = deserialize_message(client.call(f'{INJECTOR}/list_faults', serialize_message(
        ListFaults.Request())), ListFaults.Response)
    direct = graph.call_service(ListFaults, f'{INJECTOR}/list_faults', ListFaults.Request())
    assert [f.id for f in bridged.faults] == [f.id for f in direct.faults] == [reply.id]
    assert list(bridged.states) == list(direct.states) == ['scheduled']
    listed = bridged.faults[0]
    assert (listed.joint, listed.kind, listed.amplitude, listed.start, listed.duration) == \
        ('joint_2', 'bias', 12.5, 100.0, 2.0)

    with pytest.raises(ServiceCallError, match='does not decode as InjectFault request'):
        client.call(f'{INJECTOR}/inject_fault', b'\x00\x01\x00\x00\x07')

    cleared = deserialize_message(client.call(f'{INJECTOR}/clear_faults', serialize_message(
        ClearFaults.Request(id=reply.id))), ClearFaults.Response)
    assert cleared.success and list(cleared.cleared) == [reply.id], cleared.message
    left = graph.call_service(ListFaults, f'{INJECTOR}/list_faults', ListFaults.Request())
    assert list(left.faults) == []


def test_the_controller_switch_answers_through_a_foxglove_service_call(bridged_graph):
    graph, client = bridged_graph
    service = '/ftc_controller/set_controller'
    refused = deserialize_message(client.call(service, serialize_message(
        SetController.Request(law='no_such_law'))), SetController.Response)
    assert not refused.success and 'no_such_law' in refused.message, refused.message
    switched = deserialize_message(client.call(service, serialize_message(
        SetController.Request(law='aftc_smc'))), SetController.Response)
    assert switched.success, switched.message
    states = graph.collect(ControllerState, '/ftc/controller_state')
    graph.begin()
    wait_until(lambda: any(m.step >= 10 for m in states), 30, 'step 10 of the run')
    # step 0, held before the run began, was answered before the switch
    assert {m.law for m in states if m.step >= 1} == {'aftc_smc'}


@pytest.mark.timeout(180)
def test_a_bridge_under_a_namespace_advertises_the_topics_of_its_namespace_only(start_graph):
    a = start_graph(clock_mode='lockstep', namespace='/arm1', autostart=False,
                    nodes=GRAPH_NODES + ('foxglove',), params={'foxglove': {'port': 0}})
    b = start_graph(clock_mode='lockstep', namespace='/arm2', autostart=False,
                    share_domain_with=a)
    a.wait_ready(timeout=90)
    b.wait_ready(timeout=90)
    mine = [a.name(topic) for topic in names.GRAPH_TOPICS]
    theirs = [b.name(topic) for topic in names.GRAPH_TOPICS]
    with FoxgloveClient(f'ws://127.0.0.1:{a.foxglove_port()}') as client:
        client.wait_for_channels(mine, timeout=20)
        wait_until(lambda: set(theirs) <= {t for t, _ in a.probe.get_topic_names_and_types()},
                   20, "/arm2's topics in the domain")
        time.sleep(1.0)      # five polls of the bridge (discovery_period 0.2 s) after that
        advertised = sorted(client.channels)
        reply = deserialize_message(client.call(a.name((names.INJECTOR, names.LIST_FAULTS)),
                                                serialize_message(ListFaults.Request())),
                                    ListFaults.Response)
    assert advertised == sorted(mine), f'/arm1 bridge advertises {advertised}'
    assert list(reply.faults) == []


@pytest.mark.timeout(120)
def test_launch_graph_with_one_flag_is_live_in_foxglove(free_domain):
    domain = free_domain()
    argv = [sys.executable, str(LAUNCHER), '--clock', 'lockstep', '--duration', '0',
            '--domain', str(domain), '--foxglove', '0']
    launcher = ManagedProcess('launcher', argv, graph_environment(domain))
    try:
        # the address to open is the launcher's output to its user
        line = launcher.wait_for_line(r'launch_graph: Foxglove: open ws://127\.0\.0\.1:\d+', 60)
        port = int(re.search(r':(\d+) ', line).group(1))
        with FoxgloveClient(f'ws://127.0.0.1:{port}') as client:
            forwarded = client.subscribe('/joint_states', timeout=20)

            def stamps():
                return [stamps_ns(deserialize_message(p, JointState).header.stamp)
                        for _t, p in list(forwarded)]
            wait_until(lambda: max(stamps(), default=0) >= 10 * 2_000_000, 30,
                       'the joint state of step 10 through the bridge')
        received = stamps()     # the run goes on: step 0 (held before it began) then onwards
        assert received == sorted(received), received
        launcher.send(signal.SIGINT)
        assert launcher.popen.wait(30) == EXIT_OK, launcher.output()
        assert 'Traceback' not in launcher.output()
    finally:
        launcher.stop()
