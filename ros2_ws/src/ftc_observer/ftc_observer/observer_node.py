"""The observer node `ftc_observer`: the ESO, its filter and fault detection on the graph.

A thin shell around `ftc_core.fault_observer.FaultObserver` (nominal model, gains of a preset of
ftc_core/presets/gains.yaml, optionally overridden by parameters through the scenario files' merge,
ftc_ros_common.gain_parameters). Per joint state of step k
(docs/architecture.md, step order, 3):

    /joint_states (k: q_meas_k, effort = sat(tau_{k-1}))  ->  FaultObserver.update  ->
    /ftc/fault_estimate (estimate of step k, used by the controller at step k+1)

- Which state to act on is the core's step gate (ftc_core.step_gate): a repeated state (the
  driver resends the step it waits on) is answered with the cached estimate, never a second
  update; a stale one is dropped; a far-future one is a loop fault, dropped, never a new
  reference; step 0 after the run's states stopped is a new run and resets the observer; a step
  that skips ahead (lost samples) is a period the observer did not see, and one whose effort is NaN ran braked: both are unobserved periods,
  excluded from the estimate and from detection (ftc_core.fault_observer: a loop fault is not an
  actuator fault), with a throttled warning.
- /diagnostics at 1 Hz of graph time and at once when a detection flag changes: one status per
  joint, OK, or WARN with the size of the fault (torque estimate), its detection time and its
  classification (ftc_core.classification; also in every FaultEstimate).
- The joint states are taken raw and the estimates published serialized through fixed layouts
  (ftc_ros_common.cdr), not as rclpy message objects; a joint state of another layout is read
  by the generic codec.
"""
import time

import numpy as np
import rclpy.node
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from sensor_msgs.msg import JointState

from ftc_core.fault_observer import FaultObserver
from ftc_core.gains import PRESETS_FILE, GainError, load_preset, with_overrides
from ftc_core.robot_model import load_robot
from ftc_core.step_gate import JUMP, NEW_RUN, REANCHOR, REPEAT, STALE, StepGate
from ftc_interfaces.msg import DriverStatus, FaultEstimate
from ftc_ros_common import diagnostics, names, qos, stamps
from ftc_ros_common.cdr import Layout, codec
from ftc_ros_common.gain_parameters import declare_overrides
from ftc_ros_common.joint_order import JointOrder
from ftc_ros_common.node_main import ConfigurationError, run

NODE_NAME = 'ftc_observer'
DIAGNOSTICS_PERIOD = 1.0  # s of graph time
WARN_THROTTLE = 1.0       # s between repeated per-step warnings


class ObserverNode(rclpy.node.Node):
    """ESO + filter + detection of one arm; see the module docstring."""

    def __init__(self, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        self.model = load_robot()
        self.joint_names = list(self.model.joint_names)
        n = self.model.n
        preset_name = self.declare_parameter(
            'preset', 'paper_experiment',
            ParameterDescriptor(type=ParameterType.PARAMETER_STRING, read_only=True,
                                description='gain preset of the presets file whose eso and '
                                'detection sections are used (paper_experiment, '
                                'paper_simulation)')).value
        presets_file = self.declare_parameter(
            'presets_file', str(PRESETS_FILE),
            ParameterDescriptor(type=ParameterType.PARAMETER_STRING, read_only=True,
                                description='YAML file of gain presets (schema: '
                                "ftc_core/presets/gains.yaml); default: the project's presets")
        ).value
        dt = self.declare_parameter(
            'dt', 0.002,
            ParameterDescriptor(type=ParameterType.PARAMETER_DOUBLE, read_only=True,
                                description='control period, s (the driver\'s; stamps are k dt)')
        ).value
        try:
            self.dt_ns = stamps.period_ns(dt)
        except ValueError as err:
            raise ConfigurationError(f'parameter dt = {dt}: {err}') from None
        self.dt = self.dt_ns / stamps.NS_PER_S
        try:
            preset = load_preset(preset_name, n, path=presets_file)
        except GainError as err:
            raise ConfigurationError(f'parameter preset = {preset_name!r}: {err}') from None
        overrides, overridden = declare_overrides(self)
        try:
            preset = with_overrides(preset, **overrides)
        except (GainError, TypeError, ValueError) as err:
            raise ConfigurationError(f'parameter {err} (preset {preset_name!r}, overridden: '
                                     f'{", ".join(overridden) or "none"})') from None
        self.eso_gains, self.detection = preset.eso, preset.detection
        actuator_limits = self.declare_parameter(
            'actuator_limits', True,
            ParameterDescriptor(type=ParameterType.PARAMETER_BOOL, read_only=True,
                                description="the driver's: true when it saturates the command "
                                'to the torque limits (the classification\'s no-response test '
                                'looks for a saturated command)')).value
        self.observer = FaultObserver(self.model, self.eso_gains, self.detection, self.dt,
                                      actuator_limits=bool(actuator_limits))

        self._gate = StepGate()           # which states to act on (ftc_core.step_gate)
        self._cached = None               # the FaultEstimate of the last step, serialized
        self._detected = [False] * n
        self._last_estimate = None
        self._skipped = 0                 # steps lost (gaps) so far
        self._suspended = False           # detection suspended (an unobserved period)
        self._joints = JointOrder(self.joint_names)
        self._msg_template = {'joint_names': self.joint_names,
                              'threshold_lower': list(self.detection.lower),
                              'threshold_upper': list(self.detection.upper)}
        zeros = [0.0] * n
        self._state_layout = Layout(codec(JointState), {
            'name': self.joint_names, 'position': zeros, 'velocity': zeros, 'effort': zeros})
        self._estimate_layouts = {}       # fault classes -> Layout of FaultEstimate

        self.pub_estimate = self.create_publisher(FaultEstimate, names.FAULT_ESTIMATE,
                                                  qos.CONTROL)
        self.pub_diag = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        self.create_subscription(JointState, names.JOINT_STATES, self._on_joint_state, qos.CONTROL,
                                 raw=True)
        # The drive's own account of each degraded period (every late or braked period is
        # published): a loop fault suspends detection (ftc_core.fault_observer).
        self.create_subscription(DriverStatus, names.DRIVER_STATUS, self._on_driver_status,
                                 qos.CONTROL)
        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        self.get_logger().info(
            f'preset {preset_name} (overridden: {", ".join(overridden) or "none"}): '
            f'eso alpha={self.eso_gains.alpha} eps={self.eso_gains.eps} v={self.eso_gains.v}, '
            f'detection [{self.detection.lower}, {self.detection.upper}] N m x '
            f'{self.detection.persistence} samples, dt={self.dt} s')

    # -- conversion ----------------------------------------------------------------------------

    def _arrays(self, msg):
        """(q_meas, effort, dq_meas or None) in URDF joint order, or None (with the reason
        logged) if unusable; a NaN effort (a braked period) is usable."""
        fields = dict(positions=msg['position'], efforts=msg['effort'])
        if len(msg['velocity']):
            fields['velocities'] = msg['velocity']
        arrays, reason = self._joints.pick(msg['name'], nan_ok=('efforts',), **fields)
        if arrays is None:
            self._warn(f'unusable joint state ({reason}); ignored, the observer is not advanced '
                       'with it')
            return None
        return arrays[0], arrays[1], arrays[2] if len(arrays) > 2 else None

    def _warn(self, text):
        self.get_logger().warning(text, throttle_duration_sec=WARN_THROTTLE)

    # -- one step ------------------------------------------------------------------------------

    def _on_joint_state(self, data):
        try:
            msg, stamp, k = stamps.read_step(self._state_layout, data, self.dt_ns, 'joint state')
        except ValueError as err:
            self._warn(str(err))
            return
        verdict = self._gate.admit(k, time.monotonic_ns())
        if verdict == REPEAT:                   # resent while the driver waits: same answer
            if self._cached is not None:
                self.pub_estimate.publish(self._cached)
            return
        if verdict in (STALE, JUMP):
            self._warn(self._gate.describe(verdict, k))
            return
        if verdict == NEW_RUN:
            self.get_logger().info('step 0: new run, observer reset')
            self.observer.reset()
        elif verdict == REANCHOR:
            self.get_logger().warning(self._gate.describe(verdict, k))
        observed = self._gate.gap == 0          # the period [t_{k-1}, t_k) was seen
        if not observed:
            self._skipped += self._gate.gap
            self._warn(f'joint states skipped before step {k} (gap of {self._gate.gap} steps, '
                       f'{self._skipped} lost so far): unobserved, excluded from the estimate and '
                       'from detection')
        arrays = self._arrays(msg)
        if arrays is None:
            return
        q, effort, dq = arrays
        est = self.observer.update(k, k * self.dt, q, effort, dq, period_valid=observed)
        if est.suspended != self._suspended:
            self._suspended = est.suspended
            if est.suspended:
                self._warn(f'step {k}: a degraded loop (late, braked or lost periods) is a loop '
                           'fault, not an actuator fault; detection suspended until '
                           f'{self.observer.settle_steps * self.dt:g} s after it')
            else:
                self.get_logger().info(f'step {k}: detection resumed')
            self._publish_diagnostics()
        classes = tuple(est.fault_class)
        values = {'header.stamp.sec': stamp[0], 'header.stamp.nanosec': stamp[1], 'step': k,
                  'isolated_joint': est.isolated_joint, 'detection_suspended': est.suspended,
                  'phi_hat': est.phi_hat.tolist(),
                  'phi_hat_filtered': est.phi_hat_filtered.tolist(),
                  'torque_estimate': est.torque_estimate.tolist(),
                  'detected': est.detected.tolist(), 'detection_time': est.detection_time.tolist(),
                  'fault_class': list(classes), 'classification_time': list(est.class_time),
                  'classification_margin': list(est.class_margin), **self._msg_template}
        layout = self._estimate_layouts.get(classes)
        if layout is None:
            layout = self._estimate_layouts[classes] = Layout(codec(FaultEstimate), values)
        out = layout.pack(*(values[path] for path in layout.paths))
        self.pub_estimate.publish(out)
        self._cached, self._last_estimate = out, est
        detected = values['detected']
        if detected != self._detected:
            for j in np.flatnonzero(np.array(detected) & ~np.array(self._detected)):
                self.get_logger().warning(
                    f'fault detected on {self.joint_names[j]} at t = {est.detection_time[j]:.3f} s:'
                    f' torque estimate {est.torque_estimate[j]:.2f} N m outside '
                    f'[{self.detection.lower[j]:g}, {self.detection.upper[j]:g}]')
            if not any(detected):
                self.get_logger().info('detection flags cleared')
            self._detected = list(detected)
            self._publish_diagnostics()

    def _on_driver_status(self, msg):
        """A late or braked period of this run (a status of an earlier run, or one whose
        suspension would be over, is ignored)."""
        last, settle = self._gate.last, self.observer.settle_steps
        if (msg.started and (msg.command_held or msg.brakes_engaged)
                and (last is None or last - settle <= msg.step <= last + settle)):
            self.observer.note_loop_fault(msg.step)

    # -- diagnostics ---------------------------------------------------------------------------

    def _publish_diagnostics(self):
        est = self._last_estimate
        statuses = []
        for j, joint in enumerate(self.joint_names):
            name = f'{NODE_NAME}: {joint}'
            band = dict(threshold_lower=self.detection.lower[j],
                        threshold_upper=self.detection.upper[j])
            if est is None:
                statuses.append(diagnostics.status(name, diagnostics.OK, 'no joint state yet',
                                                   **band))
                continue
            torque = float(est.torque_estimate[j])
            values = dict(torque_estimate=torque, step=est.step, fault_class=est.fault_class[j],
                          **band)
            if est.detected[j]:
                when = float(est.detection_time[j])
                statuses.append(diagnostics.status(
                    name, diagnostics.WARN,
                    f'fault detected at t = {when:.3f} s, torque estimate {torque:.2f} N m, '
                    f'classified {est.fault_class[j]}', detection_time=when,
                    classification_time=float(est.class_time[j]), **values))
            else:
                statuses.append(diagnostics.status(name, diagnostics.OK, 'no fault detected',
                                                   **values))
        if est is None:
            level, text = diagnostics.OK, 'waiting for /joint_states'
        elif est.suspended:
            level, text = diagnostics.WARN, ('detection suspended: a degraded loop (braked or '
                                             'lost periods), not an actuator fault')
        else:
            level, text = diagnostics.OK, 'running'
        statuses.append(diagnostics.status(
            f'{NODE_NAME}: estimator', level, text,
            step=-1 if est is None else est.step, skipped_steps=self._skipped,
            unobserved_periods=self.observer.unobserved_periods,
            loop_faults=self.observer.loop_faults,
            detection_suspended=bool(est is not None and est.suspended),
            isolated_joint=-1 if est is None else est.isolated_joint))
        self.pub_diag.publish(diagnostics.array(self.get_clock().now().to_msg(), statuses))


def main(args=None):
    run(ObserverNode, args, name=NODE_NAME)


if __name__ == '__main__':
    main()
