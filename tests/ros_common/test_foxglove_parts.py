"""The rclpy-free parts of the Foxglove bridge and the Foxglove layout, without a graph.

- The schemas the bridge advertises describe the bytes it forwards: a message serialized by
  rclpy decodes, with a ros2msg decoder built from the advertised schema text alone (mcap_ros2's,
  as Foxglove builds one), to the same values; for the graph's own message types and for the
  request and response of every bridged service.
- The layout fara_bringup/config/foxglove_layout.json plots only fields that exist: every message
  path names a topic of the graph and a field of its type (an indexed one an array of the joints).
"""
import json
import re
from pathlib import Path

import pytest
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from rclpy.serialization import serialize_message

from fara_bringup.graph import GRAPH_TOPICS
from ftc_bag.type_registry import TypeCatalog, message_class
from ftc_foxglove_bridge.schemas import (BRIDGED_SERVICES, ENCODING, SCHEMA_ENCODING,
                                         channel_schema, service_schema)
from ftc_interfaces.msg import ControllerState, DriverStatus, FaultEstimate, FaultSpec
from ftc_interfaces.srv import ClearFaults, InjectFault, ListFaults, SetController
from builtin_interfaces.msg import Time

LAYOUT = (Path(__file__).resolve().parents[2] / 'ros2_ws' / 'src' / 'fara_bringup' / 'config'
          / 'foxglove_layout.json')
# The type of every topic a layout may plot (docs/interfaces.md).
TOPIC_TYPES = {
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/joint_torque_command': 'sensor_msgs/msg/JointState',
    '/sim/true_joint_states': 'sensor_msgs/msg/JointState',
    '/sim/driver_status': 'ftc_interfaces/msg/DriverStatus',
    '/ftc/fault_estimate': 'ftc_interfaces/msg/FaultEstimate',
    '/ftc/controller_state': 'ftc_interfaces/msg/ControllerState',
    '/ftc/active_faults': 'ftc_interfaces/msg/ActiveFaults',
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/diagnostics': 'diagnostic_msgs/msg/DiagnosticArray',
}
JOINTS = 3


@pytest.fixture(scope='module')
def catalog():
    return TypeCatalog()


def decode(schema, data):
    """Decode CDR `data` with a decoder made from the foxglove Schema alone."""
    record = Schema(id=1, name=schema.name, encoding=schema.encoding, data=schema.data)
    return DecoderFactory().decoder_for(ENCODING, record)(data)


def plain(value):
    """A field's value comparable across rclpy (arrays) and the decoder (lists)."""
    return value if isinstance(value, (int, float, str, bool)) else list(value)


def fault(**fields):
    return FaultSpec(**dict(dict(id=7, joint='joint_2', kind='bias', profile='sine',
                                 amplitude=20.0, frequency=0.5, start=1.5, duration=3.0), **fields))


def test_channel_schemas_decode_what_rclpy_serializes(catalog):
    messages = [
        FaultEstimate(step=42, joint_names=['joint_1', 'joint_2', 'joint_3'],
                      torque_estimate=[0.5, -12.25, 3.0], threshold_lower=[-3.0, -13.0, -9.0],
                      threshold_upper=[3.0, 13.0, 9.0], detected=[False, True, False],
                      isolated_joint=2, fault_class=['', 'additive', '']),
        ControllerState(step=42, law='aftc_ssmc', error=[1e-3, -2e-3, 5e-4],
                        sync_error=[1e-4, 0.0, -1e-4], torque=[10.0, -20.0, 3.5]),
        DriverStatus(step=42, clock_mode='lockstep', command_latency=2.5e-4, late_cycles=3,
                     saturation_count=[0, 1, 2], brakes_engaged=True),
    ]
    messages[0].header.stamp = Time(sec=1, nanosec=500_000_000)
    for msg in messages:
        type_name = f'ftc_interfaces/msg/{type(msg).__name__}'
        schema = channel_schema(catalog, type_name)
        assert (schema.name, schema.encoding) == (type_name, SCHEMA_ENCODING)
        decoded = decode(schema, serialize_message(msg))
        for field in msg.get_fields_and_field_types():
            if field != 'header':
                assert plain(getattr(decoded, field)) == plain(getattr(msg, field)), field
    assert decode(channel_schema(catalog, 'ftc_interfaces/msg/FaultEstimate'),
                  serialize_message(messages[0])).header.stamp.nanosec == 500_000_000


@pytest.mark.parametrize('name, request_msg, response_msg', [
    ('/ftc_fault_injector/inject_fault', InjectFault.Request(fault=fault(id=0)),
     InjectFault.Response(success=True, id=7, message='fault 7: bias on joint_2')),
    ('/ftc_fault_injector/clear_faults', ClearFaults.Request(id=7, all=False),
     ClearFaults.Response(success=True, cleared=[7], message='cleared 1')),
    ('/ftc_fault_injector/list_faults', ListFaults.Request(),
     ListFaults.Response(faults=[fault(), fault(id=8, joint='joint_3')],
                         states=['active', 'scheduled'], graph_time=2.0)),
    ('/ftc_controller/set_controller', SetController.Request(law='aftc_smc', preset=''),
     SetController.Response(success=False, message='unknown law')),
])
def test_service_schemas_decode_the_request_and_the_reply(catalog, name, request_msg,
                                                          response_msg):
    service_type = BRIDGED_SERVICES[name]
    assert message_class(service_type).Request is type(request_msg)
    schema = service_schema(catalog, service_type)
    assert schema.name == service_type
    assert (schema.request.encoding, schema.response.encoding) == (ENCODING, ENCODING)
    assert (schema.request.schema.name, schema.response.schema.name) == \
        (f'{service_type}_Request', f'{service_type}_Response')
    for msg, part in ((request_msg, schema.request), (response_msg, schema.response)):
        decoded = decode(part.schema, serialize_message(msg))
        for field in msg.get_fields_and_field_types():
            value = getattr(msg, field)
            if field in ('fault', 'faults'):
                faults = [value] if field == 'fault' else list(value)
                got = [getattr(decoded, field)] if field == 'fault' else getattr(decoded, field)
                assert [(f.joint, f.kind, f.amplitude, f.start) for f in got] == \
                    [(f.joint, f.kind, f.amplitude, f.start) for f in faults]
            else:
                assert plain(getattr(decoded, field)) == plain(value), (name, field)


def test_an_unknown_service_type_is_a_key_error_naming_it(catalog):
    with pytest.raises(KeyError, match='ftc_interfaces/srv/NoSuchService'):
        service_schema(catalog, 'ftc_interfaces/srv/NoSuchService')


def layout_paths(node):
    """Every message path ('/topic.field[i]...') of the panels of a layout."""
    if isinstance(node, dict):
        for key, value in node.items():
            if key == 'value' and isinstance(value, str) and value.startswith('/'):
                yield value
            else:
                yield from layout_paths(value)
    elif isinstance(node, list):
        for item in node:
            yield from layout_paths(item)


def test_the_layout_plots_fields_of_the_graph_topics():
    layout = json.loads(LAYOUT.read_text())
    assert set(TOPIC_TYPES) == set(GRAPH_TOPICS)
    paths = list(layout_paths(layout['configById']))
    assert len(paths) >= 20
    for path in paths:
        found = re.fullmatch(r'(/[\w/]+)\.(\w+)(?:\[(\d+)\])?', path)
        assert found, f'{path}: not /topic.field[index]'
        topic, field, index = found.groups()
        assert topic in TOPIC_TYPES, f'{path}: {topic} is not a topic of the graph'
        fields = message_class(TOPIC_TYPES[topic]).get_fields_and_field_types()
        assert field in fields, f'{path}: {TOPIC_TYPES[topic]} has no field {field}'
        if index is not None:
            assert fields[field].startswith('sequence<') and int(index) < JOINTS, path
    # the panels the README promises: tracking, synchronisation, estimates with bands, torques,
    # the driver's loop status
    for wanted in ('controller_state.error[', 'controller_state.sync_error[',
                   'fault_estimate.torque_estimate[', 'fault_estimate.threshold_upper[',
                   'controller_state.torque[', 'driver_status.late_cycles'):
        assert any(wanted in p for p in paths), wanted
    for panel, config in layout['configById'].items():
        if panel.startswith('CallService!'):
            assert config['serviceName'] in BRIDGED_SERVICES
