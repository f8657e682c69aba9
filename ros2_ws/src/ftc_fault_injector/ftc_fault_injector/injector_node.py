"""The fault-injector node: typed services to inject, clear and list actuator faults (Eq. 4-6).

The node holds an `ftc_core.faults.FaultSet` for the robot's joints and publishes every fault it
holds, active or scheduled, on the latched `/ftc/active_faults`; the driver evaluates the
windows. Times are graph time (the driver's /clock, use_sim_time true).

- `~/inject_fault` (ftc_interfaces/InjectFault): the request is validated by the core
  (ftc_ros_common.fault_msgs.spec_from_msg) and held to the physical bounds of
  `ftc_core.faults.check_fault_bounds` (the robot's peak torques, the loop period `dt`) and
  to the set's MAX_FAULTS; a refused request changes nothing and answers success=false, id=0
  and the core's reason. A start earlier than the node's current graph time is moved to now,
  keeping the duration (`FaultSpec.starting_from`): a fault requested in the past acts from
  now on, for its whole duration. start = 0 therefore means "now". The request's
  `fault.id` is ignored (the node assigns ids 1, 2, ..., never reused).
- `~/clear_faults` (ftc_interfaces/ClearFaults): one id, or all; an unknown id is refused.
- `~/list_faults` (ftc_interfaces/ListFaults): every fault held, with its id, in id order, and
  its state at the node's graph time (scheduled, active or over; `FaultSpec.state`).
- Parameter `schedule`: faults loaded at start (a paper preset or a YAML file of fault mappings,
  `ftc_core.faults.load_fault_schedule`), subject to the same rule for a start in the past and
  to the same bounds. Parameter `dt`: the loop period the bounds are held to.
- `/diagnostics`: at 1 Hz of graph time and after every change, OK with the number of faults
  held and the ones active now (window contains the current graph time).
"""
import math

from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.node import Node

from ftc_core.faults import FaultSet, FaultSpecError, check_fault_bounds, load_fault_schedule
from ftc_core.robot_model import load_robot
from ftc_interfaces.msg import ActiveFaults
from ftc_interfaces.srv import ClearFaults, InjectFault, ListFaults
from ftc_ros_common import diagnostics, names, qos
from ftc_ros_common.fault_msgs import spec_from_msg, spec_to_msg
from ftc_ros_common.node_main import ConfigurationError, run

NODE_NAME = names.INJECTOR
DIAGNOSTICS_PERIOD = 1.0  # s of graph time


class InjectorNode(Node):
    """Services around one FaultSet; publishes the set (latched) and its diagnostics."""

    def __init__(self, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        robot = load_robot()
        self._joint_names, self._torque_limit = robot.joint_names, robot.torque_limit
        self._faults = FaultSet(self._joint_names)
        self._dt = self.declare_parameter('dt', 0.002, ParameterDescriptor(
            type=ParameterType.PARAMETER_DOUBLE,
            description='control period of the loop [s], > 0: a sine fault must stay below its '
                        'Nyquist rate 1 / (2 dt)', read_only=True)).value
        if not (math.isfinite(self._dt) and self._dt > 0.0):
            raise ConfigurationError(f"parameter 'dt': must be finite and > 0 s, got {self._dt}")

        schedule = self.declare_parameter('schedule', '', ParameterDescriptor(
            type=ParameterType.PARAMETER_STRING,
            description='faults loaded at start: empty (none), a paper preset (eq45, eq50, '
                        'eq51_c1..c3, eq52, eq55, eq56) or the path of a YAML file with a list '
                        'of fault mappings (times in s of graph time, bias in N m, '
                        'loss_of_effectiveness dimensionless, frequency Hz, phase rad)',
            read_only=True)).value
        try:
            specs = load_fault_schedule(schedule, self._joint_names)
        except FaultSpecError as err:
            raise ConfigurationError(f"parameter 'schedule': {err}") from None
        now = self._now()
        for number, spec in enumerate(specs, start=1):
            try:
                self._faults.add(self._bounded(spec.starting_from(now), now))
            except FaultSpecError as err:
                raise ConfigurationError(f"parameter 'schedule': fault {number}: {err}") from None

        self._faults_pub = self.create_publisher(ActiveFaults, names.ACTIVE_FAULTS, qos.LATCHED)
        self._diag_pub = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS,
                                               qos.DIAGNOSTICS)
        self.create_service(InjectFault, names.INJECT_FAULT, self._on_inject,
                            qos_profile=qos.SERVICES)
        self.create_service(ClearFaults, names.CLEAR_FAULTS, self._on_clear,
                            qos_profile=qos.SERVICES)
        self.create_service(ListFaults, names.LIST_FAULTS, self._on_list,
                            qos_profile=qos.SERVICES)
        # The node's clock is graph time (use_sim_time): the timer runs on /clock.
        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        self._publish_change()
        self.get_logger().info(
            f'{len(specs)} fault(s) loaded from schedule {schedule!r}' if schedule
            else 'no fault schedule; waiting for requests')

    # --- helpers -----------------------------------------------------------------------------

    def _now(self):
        """Current graph time [s] (0 until the first /clock message)."""
        return self.get_clock().now().nanoseconds * 1e-9

    def _bounded(self, spec, now):
        """`spec` if it is within the physical bounds (ftc_core.faults.check_fault_bounds)."""
        return check_fault_bounds(spec, self._torque_limit, self._dt, self._joint_names, now)

    def _fault_msgs(self):
        return [spec_to_msg(spec, self._joint_names, fault_id)
                for fault_id, spec in sorted(self._faults.specs.items())]

    def _publish_change(self):
        """After start-up and every change: the whole set (latched), then the diagnostics."""
        stamp = self.get_clock().now().to_msg()
        msg = ActiveFaults(faults=self._fault_msgs())
        msg.header.stamp = stamp
        self._faults_pub.publish(msg)
        self._publish_diagnostics()

    def _publish_diagnostics(self):
        now = self.get_clock().now()
        t = now.nanoseconds * 1e-9
        held = self._faults.specs
        active = self._faults.active(t)
        scheduled = sorted(i for i, s in held.items() if s.start > t)
        values = {'graph_time': t, 'held': len(held),
                  'active_ids': ' '.join(map(str, sorted(active))) or 'none',
                  'scheduled_ids': ' '.join(map(str, scheduled)) or 'none'}
        values.update({f'active fault {i}': spec.describe(self._joint_names)
                       for i, spec in sorted(active.items())})
        status = diagnostics.status(
            f'{self.get_name()}: faults', diagnostics.OK,
            f'{len(held)} fault(s) held, {len(active)} active', **values)
        self._diag_pub.publish(diagnostics.array(now.to_msg(), [status]))

    # --- services ----------------------------------------------------------------------------

    def _on_inject(self, request, response):
        now = self._now()
        try:
            spec = spec_from_msg(request.fault, self._joint_names)
            effective = self._bounded(spec.starting_from(now), now)
            fault_id = self._faults.add(effective)
        except FaultSpecError as err:
            response.success, response.id, response.message = False, 0, str(err)
            self.get_logger().warning(f'inject_fault refused: {err}', throttle_duration_sec=1.0)
            return response
        message = f'fault {fault_id}: {effective.describe(self._joint_names)}'
        if effective is not spec:
            message += f' (requested start {spec.start:g} s was before now, {now:g} s)'
        response.success, response.id, response.message = True, fault_id, message
        self.get_logger().info(f'injected {message}')
        self._publish_change()
        return response

    def _on_clear(self, request, response):
        if request.all:
            ids = sorted(self._faults.specs)
            self._faults.clear()
        else:
            try:
                self._faults.remove(request.id)
            except KeyError as err:
                response.success, response.cleared = False, []
                response.message = err.args[0]
                self.get_logger().warning(f'clear_faults refused: {response.message}')
                return response
            ids = [request.id]
        response.success, response.cleared = True, ids
        response.message = (f'cleared {len(ids)} fault(s): {" ".join(map(str, ids))}' if ids
                            else 'no fault to clear')
        self.get_logger().info(response.message)
        if ids:
            self._publish_change()
        return response

    def _on_list(self, request, response):
        now = self._now()
        response.faults = self._fault_msgs()
        response.states = [spec.state(now) for _, spec in sorted(self._faults.specs.items())]
        response.graph_time = now
        return response


def main(args=None):
    run(InjectorNode, args, name=NODE_NAME)


if __name__ == '__main__':
    main()
