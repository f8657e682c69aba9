"""The controller node `ftc_controller`: the sliding mode controller on the graph.

A thin shell around `ftc_core.controller.Controller` (nominal model, a trajectory preset of
ftc_core.trajectories, a gain preset whose ESO the parameters eso.* may override for the
closed-loop check, merged as a scenario's are, ftc_core.gains.with_overrides; a law). Per joint
state of step k (docs/architecture.md, step order, 2):

    /joint_states (k: q_meas_k, dq_meas_k) + /ftc/fault_estimate of step k-1
        -> Controller.command -> /joint_torque_command (first: it is on the critical path),
           /ftc/controller_state (with the desired state q_d, dq_d of step k) every
           `state_period` of graph time (default 20 ms = every 10th step, a monitoring rate as
           ros2_control's state publishers have) and at once when the law, the use of the
           estimate or a joint's exclusion changes; 0 = every step. The bag reader takes the
           desired state of the other steps from the trajectory the state names (a pure
           function of the trajectory and t_k) and the law and exclusions from the last state
           before them (they change only where a state is published).

- The estimate: zeros at step 0 (the observer's state at reset). At k >= 1, with
  `wait_for_estimate` (lockstep) the estimate of step k-1 is waited for, up to `estimate_timeout`
  of wall time from the start of the wait (a newer state arriving meanwhile replaces the one
  waiting, and the wait goes on: ftc_core.estimate_wait); without it (realtime) the newest
  estimate of a step before k is used if it is at most `max_estimate_age` steps old. Without a
  usable estimate the controller runs uncompensated (the core's bumpless fallback, PFTC-SMC
  behaviour), says so (warning log, WARN diagnostics) and stops waiting for estimates until one
  is back (a lockstep run would otherwise crawl at one step per timeout); when estimates return,
  compensation resumes, bumplessly.
- Which state to act on is the core's step gate (ftc_core.step_gate): a repeated state (the
  driver resends the step it waits on) is answered with the cached command, never a second
  Controller.command call; a stale one is dropped; a far-future one is a loop fault, dropped,
  never a new reference (a forged stamp cannot freeze the loop); step 0 after the run's states
  stopped is a new run and resets the controller.
- Switching at run time: the service ~/set_controller and the parameters `controller` / `preset`
  (set_parameters) go through one parameter callback: the core resolves the request
  (ftc_core.law_switch: which changed, the answers) and validates the new set
  (Controller.configure); a refused one answers success=false with the core's reason and changes
  nothing, an accepted one is bumpless from the next command. The other laws of the start-up
  preset are validated at start-up, so switching among them does not stall the loop (the
  sampled-loop check takes about 0.1 s; the core remembers sets that passed).
- Reconfiguration (parameter `reconfiguration`, default true): the classification that comes
  with the estimate of step k-1 (FaultEstimate.fault_class) goes to Controller.command with it,
  so the core takes a stuck or failed joint out of the law exactly as in the offline simulator;
  ControllerState and /diagnostics report which joint, when and why.
- /diagnostics at 1 Hz of graph time and at once on a change of law, preset, estimate use or
  reconfiguration: levels, texts and values from ftc_core.controller_status.
- The per-step messages are taken raw and published serialized through fixed layouts
  (ftc_ros_common.cdr), not as rclpy message objects; a message of another layout (other joint
  names, a classification) is read by the generic codec.

Why about 460 lines for a shell: the rules are the core's (Controller, StepGate, EstimateWait,
LawSwitch, controller_status); what stays is a dozen declared and checked parameters, two raw
subscriptions with their layouts, three publishers (the command, the state with its rate rule,
diagnostics), the switch service and parameter callback, and the logging of each transition.

Why this file is long (about 450 lines): the law, the fallback, the bumpless switch and the
reconfiguration are ftc_core.controller, the step gating ftc_core.step_gate, the estimate wait
ftc_core.estimate_wait, the switch policy ftc_core.law_switch and the diagnostics'
decisions ftc_core.controller_status; what stays is the parameters and services, and mapping
the estimate's joint order and classes onto the node's joints (message-to-array work).
"""
import time

import numpy as np
import rclpy.node
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from ftc_core.controller import DEFAULT_SWITCH_TIME_CONSTANT, POLICIES, Controller
from ftc_core.controller_status import ControllerReport
from ftc_core.estimate_wait import EstimateWait
from ftc_core.gains import PRESETS_FILE, GainError, load_preset, with_overrides
from ftc_core.law_switch import (ALREADY_RUNNING, LAW_PARAMETER, NO_CHANGE, PRESET_PARAMETER,
                                 LawSwitch, Selection, refusal)
from ftc_core.publication import Publication, period_steps
from ftc_core.step_gate import JUMP, NEW_RUN, REANCHOR, REPEAT, STALE, EstimateBuffer, StepGate
from ftc_core.robot_model import load_robot
from ftc_core.trajectories import TRAJECTORY_PRESETS, trajectory
from ftc_interfaces.msg import ControllerState, FaultEstimate
from ftc_interfaces.srv import SetController
from ftc_ros_common import diagnostics, names, qos, stamps
from ftc_ros_common.cdr import Layout, codec
from ftc_ros_common.gain_parameters import declare_overrides
from ftc_ros_common.joint_order import JointOrder
from ftc_ros_common.node_main import ConfigurationError, run

NODE_NAME = 'ftc_controller'
DIAGNOSTICS_PERIOD = 1.0  # s of graph time
WARN_THROTTLE = 1.0       # s between repeated per-step warnings
WAIT_CHECKS = 10          # checks of the estimate wait per estimate_timeout (its resolution)
DEFAULT_STATE_PERIOD = 0.02  # s of graph time between two ControllerStates (monitoring rate)


def _descriptor(kind, description, read_only=True):
    return ParameterDescriptor(type=kind, description=description, read_only=read_only)


class ControllerNode(rclpy.node.Node):
    """PFTC-SMC / AFTC-SMC / AFTC-SSMC of one arm; see the module docstring."""

    def __init__(self, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        self.model = load_robot()
        self.joint_names = list(self.model.joint_names)
        self.n = self.model.n
        S, D, B, I = (ParameterType.PARAMETER_STRING, ParameterType.PARAMETER_DOUBLE,
                      ParameterType.PARAMETER_BOOL, ParameterType.PARAMETER_INTEGER)
        law = self.declare_parameter(LAW_PARAMETER, 'aftc_ssmc', _descriptor(
            S, 'control law: pftc_smc | aftc_smc | aftc_ssmc (changeable at run time, '
            'bumpless)', read_only=False)).value
        preset_name = self.declare_parameter(PRESET_PARAMETER, 'paper_experiment', _descriptor(
            S, 'gain preset of the presets file (changeable at run time, bumpless)',
            read_only=False)).value
        self.presets_file = self.declare_parameter('presets_file', str(PRESETS_FILE), _descriptor(
            S, 'YAML file of gain presets (schema: ftc_core/presets/gains.yaml); default: '
            "the project's presets")).value
        trajectory_name = self.declare_parameter('trajectory', 'paper_experiment', _descriptor(
            S, f'desired trajectory preset: {" | ".join(TRAJECTORY_PRESETS)} (rad, t in s of '
            'graph time)')).value
        dt = self.declare_parameter('dt', 0.002, _descriptor(
            D, 'control period, s (the driver\'s; stamps are k dt)')).value
        tau_switch = self.declare_parameter(
            'switch_time_constant', DEFAULT_SWITCH_TIME_CONSTANT, _descriptor(
                D, 'time constant of the bumpless-transfer torque offset after a switch of law '
                'or preset or a change of estimate use, s (> 0)')).value
        self.wait_for_estimate = self.declare_parameter('wait_for_estimate', False, _descriptor(
            B, 'true in lockstep: answer state k only with the estimate of step k-1 (waiting '
            'up to estimate_timeout); false in realtime: use the newest estimate')).value
        self.estimate_timeout = self.declare_parameter('estimate_timeout', 0.5, _descriptor(
            D, 'lockstep: wall time to wait for the estimate of step k-1 before answering '
            'without compensation, s (> 0)')).value
        self.max_estimate_age = self.declare_parameter('max_estimate_age', 10, _descriptor(
            I, 'realtime: an estimate more than this many steps older than the state is not '
            'used, steps (>= 1)')).value
        state_period = self.declare_parameter('state_period', DEFAULT_STATE_PERIOD, _descriptor(
            D, 'graph time between /ftc/controller_state messages, s, rounded to whole periods '
            '(and at once when the law, the estimate use or an exclusion changes); 0 = every '
            'step')).value
        reconfiguration = self.declare_parameter('reconfiguration', True, _descriptor(
            B, 'take a joint the observer classifies stuck or total_failure out of the law '
            '(hold: its gravity torque / own: its own SMC law; the ring over the other joints); '
            'false: the paper\'s law'
        )).value

        try:
            self.dt_ns = stamps.period_ns(dt)
        except ValueError as err:
            raise ConfigurationError(f'parameter dt = {dt}: {err}') from None
        self.dt = self.dt_ns / stamps.NS_PER_S
        if not (np.isfinite(state_period) and state_period >= 0):
            raise ConfigurationError(f'parameter state_period = {state_period}: need a finite '
                                     'period >= 0 s (0 = every step)')
        # /ftc/controller_state: every state_period and at a change of (law, estimate used,
        # exclusions)
        self._state_rule = Publication(period_steps(state_period, self.dt))
        if not tau_switch > 0:
            raise ConfigurationError(f'parameter switch_time_constant = {tau_switch}: need > 0 s')
        if not self.estimate_timeout > 0:
            raise ConfigurationError(f'parameter estimate_timeout = {self.estimate_timeout}: '
                                     'need > 0 s')
        if self.max_estimate_age < 1:
            raise ConfigurationError(f'parameter max_estimate_age = {self.max_estimate_age}: '
                                     'need >= 1 step')
        try:
            desired = trajectory(trajectory_name)
        except KeyError as err:
            raise ConfigurationError(f'parameter trajectory = {trajectory_name!r}: '
                                     f'{err.args[0]}') from None
        if desired.n != self.n:
            raise ConfigurationError(f'parameter trajectory = {trajectory_name!r}: {desired.n} '
                                     f'joints, the arm has {self.n}')
        self.trajectory_name = trajectory_name
        # ESO overrides: the closed-loop check of a law runs with the observer's gains
        self.overrides, self.overridden = declare_overrides(
            self, ('eso',), use='the ESO of the closed-loop check of every law; ')
        preset = self._load_preset(preset_name, ConfigurationError)
        try:
            self.controller = Controller(self.model, desired, preset, law, self.dt, tau_switch,
                                         reconfiguration)
        except GainError as err:
            raise ConfigurationError(refusal(Selection(law, preset_name), self.dt, err)) from None
        for other in preset.controllers:     # so that switching among them does not stall
            try:
                self.controller.check(preset, other)
            except GainError as err:
                self.get_logger().warning(f'{other} of preset {preset_name} would be refused: '
                                          f'{err}')
        self.preset_name = preset_name

        # per-step state
        self._gate = StepGate()          # which states to act on (ftc_core.step_gate)
        self._last_step = None           # the step last answered
        self._cached = None              # (its torque command, serialized; its stamp)
        # the estimate each step uses (ftc_core.step_gate.EstimateBuffer): (phi, classes)
        self._estimates = EstimateBuffer(self.wait_for_estimate, self.max_estimate_age)
        self._zero = np.zeros(self.n)
        # when a state is answered: at once, or once its estimate of k-1 came or the wait timed
        # out (ftc_core.estimate_wait); the state is (stamp, q, dq)
        self._wait = EstimateWait(self._estimates, self.estimate_timeout, (self._zero, None))
        self._last_command = None
        self._switch_message = ''
        self._reported = None            # ControllerReport.key of the diagnostics last sent
        self._joints = JointOrder(self.joint_names)
        zeros = [0.0] * self.n
        self._state_layout = Layout(codec(JointState), {
            'name': self.joint_names, 'position': zeros, 'velocity': zeros, 'effort': zeros})
        self._command_layout = Layout(codec(JointState), {'name': self.joint_names,
                                                          'effort': zeros})
        self._estimate_layout = Layout(codec(FaultEstimate), {
            'joint_names': self.joint_names, 'fault_class': ['none'] * self.n,
            **{path: zeros for path in ('phi_hat', 'phi_hat_filtered', 'torque_estimate',
                                        'threshold_lower', 'threshold_upper', 'detected',
                                        'detection_time', 'classification_time',
                                        'classification_margin')}})
        self._controller_layouts = {}    # (law, reasons) -> Layout of ControllerState

        self.pub_torque = self.create_publisher(JointState, names.JOINT_TORQUE_COMMAND,
                                                qos.CONTROL)
        self.pub_state = self.create_publisher(ControllerState, names.CONTROLLER_STATE,
                                               qos.CONTROL)
        self.pub_diag = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS, qos.DIAGNOSTICS)
        self.create_subscription(FaultEstimate, names.FAULT_ESTIMATE, self._on_estimate,
                                 qos.CONTROL, raw=True)
        self.create_subscription(JointState, names.JOINT_STATES, self._on_joint_state, qos.NEWEST,
                                 raw=True)
        self.create_service(SetController, names.SET_CONTROLLER, self._on_set_controller,
                            qos_profile=qos.SERVICES)
        self.add_on_set_parameters_callback(self._on_set_parameters)
        if self.wait_for_estimate:
            # A steady timer checks the age of the wait, which a newer state does not restart
            # (ftc_core.estimate_wait says why).
            self.create_timer(self.estimate_timeout / WAIT_CHECKS, self._on_wait_check,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
        self.create_timer(DIAGNOSTICS_PERIOD, self._publish_diagnostics)
        self.get_logger().info(
            f'{law} with preset {preset_name}, trajectory {trajectory_name}, dt={self.dt} s, '
            + ('lockstep: waits for the estimate of step k-1 up to '
               f'{self.estimate_timeout} s' if self.wait_for_estimate else
               f'realtime: newest estimate up to {self.max_estimate_age} steps old'))

    # -- configuration -------------------------------------------------------------------------

    def _load_preset(self, name, error=GainError):
        """Preset `name` with the ESO overrides (the scenario files' merge)."""
        try:
            preset = load_preset(name, self.n, path=self.presets_file)
        except GainError as err:
            raise error(f'parameter preset = {name!r}: {err}') from None
        try:
            return with_overrides(preset, **self.overrides)
        except (GainError, TypeError, ValueError) as err:
            raise error(f'parameter {err} (preset {name!r}, overridden: '
                        f'{", ".join(self.overridden)})') from None

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        switch = LawSwitch.requested(Selection(self.controller.law, self.preset_name),
                                     ((p.name, p.value) for p in params))
        if not switch.changed:
            return SetParametersResult(successful=True, reason=NO_CHANGE)
        law, preset_name = switch.after
        try:
            preset = (self._load_preset(preset_name) if switch.preset_changed
                      else self.controller.preset)
            self.controller.configure(preset, law)
        except GainError as err:
            reason = switch.refusal(self.dt, err)
            self.get_logger().warning(f'switch refused, still {self.controller.law} of preset '
                                      f'{self.preset_name}: {reason}')
            return SetParametersResult(successful=False, reason=reason)
        self.preset_name = preset_name
        reason = switch.accepted(self._last_step, self.controller.switch_time_constant)
        self.get_logger().info(reason)
        self._switch_message = reason
        return SetParametersResult(successful=True, reason=reason)

    def _on_set_controller(self, request: SetController.Request,
                           response: SetController.Response) -> SetController.Response:
        # rclpy returns the result of the last parameter callback (the time source's, for
        # example), not necessarily ours: take the message of an accepted switch from here.
        self._switch_message = ALREADY_RUNNING
        result = self.set_parameters_atomically([
            Parameter(LAW_PARAMETER, Parameter.Type.STRING, request.law),
            Parameter(PRESET_PARAMETER, Parameter.Type.STRING,
                      request.preset or self.preset_name)])
        response.success = result.successful
        response.message = self._switch_message if result.successful else result.reason
        if result.successful:
            self._publish_diagnostics_on_change()
        return response

    # -- conversion ----------------------------------------------------------------------------

    def _read(self, layout, data, what):
        """{field path: value} of a raw message, or None (throttled warning) if unreadable."""
        try:
            return layout.read(data)
        except ValueError as err:
            self._warn(f'unreadable {what} ({err}); ignored')
            return None

    def _joint_arrays(self, msg):
        """(q_meas, dq_meas) in URDF order, or None (throttled warning) if unusable."""
        arrays, reason = self._joints.pick(msg['name'], positions=msg['position'],
                                           velocities=msg['velocity'])
        if arrays is None:
            self._warn(f'unusable joint state ({reason}); ignored')
        return arrays

    def _warn(self, text):
        self.get_logger().warning(text, throttle_duration_sec=WARN_THROTTLE)

    # -- fault estimates -----------------------------------------------------------------------

    def _on_estimate(self, data):
        msg = self._read(self._estimate_layout, data, 'fault estimate')
        if msg is None:
            return
        names = msg['joint_names']
        arrays, reason = self._joints.pick(names, phi_hat_filtered=msg['phi_hat_filtered'])
        if arrays is None:
            self._warn(f'unusable fault estimate ({reason}); ignored')
            return
        (phi,) = arrays
        index = self._joints.index(names)
        classes = list(msg['fault_class'])
        if len(classes) != len(names or self.joint_names):
            classes = None                  # no classification in this estimate
        elif index is not None:
            classes = [classes[i] for i in index]
        answer = self._wait.estimate(msg['step'], (phi, classes))
        if answer is not None:
            self._answer(answer)

    def _on_wait_check(self):
        answer = self._wait.check(time.monotonic_ns())
        if answer is not None:
            self._answer(answer)

    # -- one step ------------------------------------------------------------------------------

    def _on_joint_state(self, data):
        try:
            msg, stamp, k = stamps.read_step(self._state_layout, data, self.dt_ns, 'joint state')
        except ValueError as err:
            self._warn(str(err))
            return
        if self._wait.waits_on(k):
            return                          # resent while we wait for its estimate
        verdict = self._gate.admit(k, time.monotonic_ns())
        if verdict == REPEAT:
            if self._cached is not None:
                command, stamp = self._cached
                self.pub_torque.publish(command)
                # and the rest again, for a recorder or a test that joined while the driver waits
                self._publish_extras(k, stamp, self._last_command, resent=True)
            return
        if verdict in (STALE, JUMP):
            self._warn(self._gate.describe(verdict, k))
            return
        self._wait.drop()                   # a newer (or new-run) state replaces it
        if verdict == NEW_RUN:
            self.get_logger().info('step 0: new run, controller reset')
            self.controller.reset()
            self._estimates.reset()
        elif verdict == REANCHOR:
            self.get_logger().warning(self._gate.describe(verdict, k))
        elif self._gate.gap:
            self._warn(f'joint states skipped before step {k} (gap of {self._gate.gap} steps)')
        arrays = self._joint_arrays(msg)
        if arrays is None:
            return
        answer = self._wait.state(k, (stamp, *arrays), time.monotonic_ns())
        if answer is not None:
            self._answer(answer)

    def _answer(self, answer):
        """Controller.command for an ftc_core.estimate_wait.Answer, and its publications."""
        k, (stamp, q, dq), estimate, why = answer
        phi, classes = (None, None) if estimate is None else estimate
        cmd = self.controller.command(k, k * self.dt, q, dq, phi, classes)
        out = self._command_layout.pack(*stamp, cmd.tau.tolist())
        self.pub_torque.publish(out)        # first: the driver waits for it
        self._cached, self._last_step, self._last_command = (out, stamp), k, cmd
        self._publish_extras(k, stamp, cmd)
        if self._estimates.note(k, estimate is not None, why):
            if self._estimates.available:
                self.get_logger().info(f'fault estimates are back at step {k}: '
                                       f'{cmd.law} compensates again (bumpless)')
            else:
                self.get_logger().warning(
                    f'step {k}: {self._estimates.why}; {cmd.law} runs without compensation '
                    '(PFTC-SMC behaviour, bumpless) until estimates return')
        self._publish_diagnostics_on_change()

    def _publish_extras(self, k, stamp, cmd, resent=False):
        """/ftc/controller_state of step k, which carries the desired state as well (as
        ros2_control's controller states carry reference, feedback and error: one message
        less per step than a topic of its own): off the critical path, every `state_period`,
        on a change of law, estimate use or exclusion, and again with a resent command;
        skipped when nobody listens."""
        reasons = tuple(cmd.reconfiguration_reason)
        if not self._state_rule.due(k, (cmd.law, cmd.estimate_used, reasons), force=resent):
            return
        if self.pub_state.get_subscription_count():
            st = cmd.state
            values = {'header.stamp.sec': stamp[0], 'header.stamp.nanosec': stamp[1], 'step': k,
                      'joint_names': self.joint_names, 'law': cmd.law,
                      'trajectory': self.trajectory_name,
                      'estimate_used': cmd.estimate_used, 'desired_position': cmd.qd.tolist(),
                      'desired_velocity': cmd.dqd.tolist(), 'error': st.e.tolist(),
                      'error_rate': st.de.tolist(), 'sync_error': st.sync_error.tolist(),
                      'cross_coupling_error': st.xi.tolist(),
                      'xi_integral': st.xi_integral.tolist(), 'sliding_surface': st.s.tolist(),
                      'torque': cmd.tau.tolist(), 'torque_compensation': st.tau_ob.tolist(),
                      'reconfiguration': self.controller.reconfiguration,
                      'excluded': cmd.excluded.tolist(),
                      'reconfiguration_time': cmd.reconfiguration_time.tolist(),
                      'reconfiguration_reason': list(reasons),
                      'joint_policy': [POLICIES.get(r, 'law') for r in reasons]}
            layout = self._controller_layouts.get((cmd.law, reasons))
            if layout is None:
                layout = self._controller_layouts[cmd.law, reasons] = Layout(
                    codec(ControllerState), values)
            self.pub_state.publish(layout.pack(*(values[path] for path in layout.paths)))

    # -- diagnostics ---------------------------------------------------------------------------

    def _report(self) -> ControllerReport:
        return ControllerReport(
            self.controller.law, self.preset_name, self._last_command,
            self._estimates.available, self._estimates.why, self._estimates.fallback_steps,
            self.wait_for_estimate,
            self.controller.reconfiguration, self.joint_names)

    def _publish_diagnostics_on_change(self) -> None:
        report = self._report()
        if report.key != self._reported:
            self._publish_diagnostics(report)

    def _publish_diagnostics(self, report: ControllerReport | None = None) -> None:
        """/diagnostics: the two statuses of ftc_core.controller_status, of `report` (the
        timer's call: the state now)."""
        if report is None:
            report = self._report()
        self._reported = report.key
        law, reconfiguration = report.law_status(), report.reconfiguration_status()
        self.pub_diag.publish(diagnostics.array(
            self.get_clock().now().to_msg(),
            [diagnostics.status(f'{NODE_NAME}: control law', law.level, law.message,
                                **law.values),
             diagnostics.status(f'{NODE_NAME}: reconfiguration', reconfiguration.level,
                                reconfiguration.message, **reconfiguration.values)]))


def main(args=None):
    run(ControllerNode, args, name=NODE_NAME)


if __name__ == '__main__':
    main()
