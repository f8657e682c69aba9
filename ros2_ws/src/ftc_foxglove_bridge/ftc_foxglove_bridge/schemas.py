"""What the Foxglove bridge advertises, built without rclpy: channel and service schemas.

- A topic is a channel with message encoding `cdr` and a `ros2msg` schema named `pkg/msg/Type`
  whose data is the type's full definition as rosbag2 concatenates it (its own text, then every
  type it uses after a line of `=` and `MSG: pkg/Type`): ftc_bag's TypeCatalog, the schema of
  the recorded bags, so that a Foxglove layout made on a bag reads the live graph alike.
- A bridged ROS service is a Foxglove service of the same name and type, request and response
  encoded `cdr` with `ros2msg` schemas `pkg/srv/Name_Request` and `pkg/srv/Name_Response`
  (TypeCatalog.service_definitions), as foxglove_bridge advertises ROS 2 services; Foxglove's
  service-call panel encodes the request from that schema.
"""
import foxglove
from foxglove.websocket import MessageSchema, ServiceSchema

from ftc_ros_common import names

ENCODING = 'cdr'
SCHEMA_ENCODING = 'ros2msg'
# The ROS services offered as Foxglove services, name at the root -> type (docs/interfaces.md):
# the fault injector's and the controller's switch of the control law. Under a namespace the
# bridge offers them by their names there (names.from_root).
BRIDGED_SERVICES = {
    names.service(names.INJECTOR, names.INJECT_FAULT): 'ftc_interfaces/srv/InjectFault',
    names.service(names.INJECTOR, names.CLEAR_FAULTS): 'ftc_interfaces/srv/ClearFaults',
    names.service(names.INJECTOR, names.LIST_FAULTS): 'ftc_interfaces/srv/ListFaults',
    names.service(names.CONTROLLER, names.SET_CONTROLLER): 'ftc_interfaces/srv/SetController',
}


def channel_schema(catalog, type_name):
    """The foxglove.Schema of a topic of type `pkg/msg/Type` (KeyError if no definition)."""
    text, _digest = catalog.definition(type_name)
    return foxglove.Schema(name=type_name, encoding=SCHEMA_ENCODING, data=text.encode())


def service_schema(catalog, service_type):
    """The foxglove ServiceSchema of a service of type `pkg/srv/Name` (KeyError if no .srv)."""
    request, response = catalog.service_definitions(service_type)
    return ServiceSchema(service_type, request=MessageSchema(
        encoding=ENCODING, schema=foxglove.Schema(name=f'{service_type}_Request',
                                                  encoding=SCHEMA_ENCODING,
                                                  data=request.encode())),
        response=MessageSchema(encoding=ENCODING, schema=foxglove.Schema(
            name=f'{service_type}_Response', encoding=SCHEMA_ENCODING, data=response.encode())))
