"""fara_sim_driver: the simulated 500 Hz FARA-AT2 joint driver (docs/architecture.md).

A thin shell around `ftc_core.drive_loop.DriveLoop` (the step protocol: which command drives
which period, hold, watchdog, brakes, counters, whose active faults are taken) over
`ftc_core.drive.SimulatedDrive` (plant with its model error, encoders, end stops), both built
from the parameters by `ftc_core.run_config` with its checks (RunConfig, LoopSettings; a refusal
names the parameter, exit code 2): the node declares parameters, converts messages, keeps the
wall clock (the realtime thread, the lockstep timers) and publishes. Per step k it publishes,
stamped t_k = k dt, /joint_states (encoder reading, effort = the command applied over the period
just ended) and /sim/true_joint_states (true q, dq, torque truly applied); /clock every
`clock_period` and /sim/driver_status every `status_period` and whenever a counter or flag
changes. Every message costs each subscriber process a wake-up (docs/performance.md), so the
two topics that only monitor the run are sent at a lower rate by default, as Gazebo's /clock and
ros2_control's broadcasters are; 0 sends them every period.

Clock modes (parameter `clock_mode`):

- lockstep: the subscription callback applies the valid command answering state k, integrates
  [t_k, t_{k+1}) and publishes state k+1 at once; a steady timer republishes state k every
  `resend_period` while it waits. A watchdog thread of its own (no flood of messages in the
  executor can delay it) takes braked periods every dt of wall time once the wait reaches
  `lockstep_watchdog_timeout` (DriveLoop.watchdog_wait_ns: the rules, holding a step for a
  restarted controller among them).
- realtime: a loop thread ticks on absolute CLOCK_MONOTONIC deadlines every dt
  (ftc_ros_common.scheduling.sleep_until); the subscription callback only offers the command
  to the loop under a lock, and each tick applies the newest admitted one (DriveLoop.tick: in
  time, late or held). The driver (and the controller) run with SCHED_FIFO (parameter
  realtime_priority, which the launchers set to 50 in realtime).

Both modes hold step 0 (resending it) until the first valid command answering it arrives. The
arithmetic never depends on wall time: the plant sees only the commands and t_k = k dt.
Late and missed cycles are defined in ftc_interfaces/msg/DriverStatus.msg.

Why about 600 lines for a shell: no step rule is here (they are ftc_core.drive_loop's), but the
node owns more ROS and wall-clock plumbing than the others: two clock modes with a thread each
(the realtime deadline loop under SCHED_FIFO, the lockstep watchdog), the resend timer, four
publishers through fixed layouts, the start service, the active-faults subscription renewed
when its publisher changes, the count of commanders, diagnostics and the run summary.

Why this file is long (about 600 lines): every rule of a step (admission, late answers, hold,
watchdog, brakes, release, counters, the realtime deadline grid) is in ftc_core.drive_loop and
the /diagnostics window rule in ftc_core.publication; what stays is ROS and wall-clock plumbing
(the two clock threads, the resend timer, four publishers, the start service, the renewal of the
faults subscription) and the wording of the log lines.
"""
import math
import threading
import time

import numpy as np
import rclpy
import rclpy.logging
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from ftc_interfaces.msg import ActiveFaults, DriverStatus
from ftc_interfaces.srv import StartRun
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterUninitializedException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState

from ftc_core.drive import LoopTiming, command_order
from ftc_core.drive_loop import (FAULTS_RETRY_NS, PENDING, REFUSE, REJECTED, REPEAT, TAKE, WAIT,
                                 ActiveFaultsGate, LoopHealth, next_deadline, start_refusal,
                                 unexpected_publishers)
from ftc_core.faults import FaultSet, FaultSpecError
from ftc_core.publication import Publication, WorstSince
from ftc_core.run_config import (DRIVER_PARAMETERS, LoopSettings, RunConfig, RunConfigError,
                                 build_drive, build_loop, driver_parameters)
from ftc_ros_common import diagnostics, names, qos, stamps
from ftc_ros_common.cdr import Layout, codec
from ftc_ros_common.fault_msgs import spec_from_msg
from ftc_ros_common.node_main import ConfigurationError, run
from ftc_ros_common.scheduling import sleep_until

NODE_NAME = 'fara_sim_driver'
_PUB_RING = 256               # publish times kept for the latency of late answers [steps]
LOOP_HEALTH_WINDOW = 1.0      # s of graph time over which the loop's health is judged
PUBLISHER_CHECK_PERIOD = 1.0  # s of wall time between checks of who publishes the inputs
_WATCHDOG_IDLE_NS = 50_000_000   # ns between looks of the lockstep watchdog before the start
COMMAND_TOPIC, FAULTS_TOPIC = names.JOINT_TORQUE_COMMAND, names.ACTIVE_FAULTS


class DriverNode(Node):
    """The simulated joint driver; see the module docstring."""

    def __init__(self, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        defaults = driver_parameters(RunConfig(), LoopSettings())
        for name, description in DRIVER_PARAMETERS:   # read at start only: read-only
            self.declare_parameter(name, defaults.get(name, Parameter.Type.DOUBLE_ARRAY),
                                   ParameterDescriptor(description=description, read_only=True))
        if self.get_parameter('use_sim_time').value:
            # The driver is the clock source: it must not wait on its own /clock.
            self.set_parameters([Parameter('use_sim_time', value=False)])
            self.get_logger().info('use_sim_time ignored: this node publishes /clock')
        config = self._configure()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._start = threading.Event()
        self._init_state()
        self._init_messages()
        self._init_ros()
        self._publish_state()
        self.get_logger().info(
            f'{self._mode} at {1.0 / self._dt:g} Hz, {self._n} joints, start pose '
            f'{list(config.initial_positions)} rad, plant model error {config.model_error}; '
            'holding step 0 '
            + ('until the first command' if self._armed else 'until ~/start is called'))

    # -- configuration ---------------------------------------------------------------------------

    def _param(self, name):
        try:
            return self.get_parameter(name).value
        except ParameterUninitializedException:   # declared by type, without a default
            return None

    def _configure(self):
        """The drive and its loop from the parameters, through ftc_core.run_config's checks;
        returns the RunConfig."""
        params = {name: self._param(name) for name, _ in DRIVER_PARAMETERS}
        self._dt = params['dt']
        try:
            self._dt_ns = stamps.period_ns(self._dt)
        except (ValueError, OverflowError) as err:
            raise ConfigurationError(f'dt: {err}') from None
        try:
            config = RunConfig.from_parameters(params)
            self._settings = LoopSettings.from_parameters(params)
            self._drive = build_drive(config)
        except RunConfigError as err:
            raise ConfigurationError(str(err)) from None
        self._loop = build_loop(self._drive, self._settings)
        self._mode, self._armed = self._settings.clock_mode, self._settings.autostart
        self._joint_names = list(self._drive.plant.dynamics.joint_names)
        self._n = len(self._joint_names)
        self._clock_rule, self._status_rule = (Publication(self._settings.every(name, self._dt))
                                               for name in ('clock_period', 'status_period'))
        return config

    def _init_state(self):
        self._failed = None             # reason the plant cannot go on (diverged), or None
        self._overruns = 0
        self._pending_faults = None     # realtime: FaultSet to install at the next tick
        self._pending_latency = math.nan  # realtime: latency of the command waiting for a tick
        self._pub_ns = np.zeros(_PUB_RING, dtype=np.int64)   # publish time of state k % ring
        self._last_pub_ns = 0
        self._timing = LoopTiming(self._dt)
        self._health = LoopHealth(round(LOOP_HEALTH_WINDOW / self._dt))
        self._steps_per_second = max(1, round(1.0 / self._dt))
        self._diag = WorstSince()        # what /diagnostics publishes (ftc_core.publication)
        self._last_diag_ns = 0

    def _init_messages(self):
        """The per-step JointStates go out serialized (ftc_ros_common.cdr: a fixed layout,
        about 20 us less per message than rclpy's message objects); the commands come in raw
        and are read through a layout of their own (another layout: the generic codec)."""
        names, zeros = list(self._joint_names), [0.0] * self._n
        self._state_layout = Layout(codec(JointState), {
            'name': names, 'position': zeros, 'velocity': zeros, 'effort': zeros})
        self._command_layout = Layout(codec(JointState), {'name': names, 'effort': zeros})
        self._msg_clock = ClockMsg()
        self._msg_state = self._msg_true = None     # the bytes of the current step's states
        self._msg_status = DriverStatus(clock_mode=self._mode)
        self._period_done = (None, math.nan, 0.0)   # (Period, latency, wall period) of it

    def _init_ros(self):
        self._pub_clock = self.create_publisher(ClockMsg, names.CLOCK, qos.CLOCK)
        self._pub_state = self.create_publisher(JointState, names.JOINT_STATES, qos.CONTROL)
        self._pub_true = self.create_publisher(JointState, names.TRUE_JOINT_STATES,
                                               qos.CONTROL)
        self._pub_status = self.create_publisher(DriverStatus, names.DRIVER_STATUS, qos.CONTROL)
        self._pub_diag = self.create_publisher(DiagnosticArray, names.DIAGNOSTICS,
                                               qos.DIAGNOSTICS)
        self.create_subscription(JointState, COMMAND_TOPIC, self._on_command, qos.CONTROL,
                                 raw=True)
        self._faults_sub = self._subscribe_faults()
        self._fault_gate = ActiveFaultsGate()   # whose active faults are taken
        self.create_service(StartRun, names.START, self._on_start, qos_profile=qos.SERVICES)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._faults_timer = self.create_timer(FAULTS_RETRY_NS / 1e9, self._decide_faults,
                                               clock=steady, autostart=False)
        self._resend_timer = self.create_timer(self._settings.resend_period, self._on_resend,
                                               clock=steady)
        self._rogue = ''               # unexpected publishers of the inputs (checked at 1 Hz)
        self._contests_logged = 0
        self.create_timer(PUBLISHER_CHECK_PERIOD, self._check_publishers, clock=steady)
        # Realtime: the loop's periods; lockstep: the watchdog. A thread of its own, so that no
        # flood of messages in the executor delays a period or the brakes.
        target = self._realtime_loop if self._mode == 'realtime' else self._lockstep_watchdog
        self._loop_thread = threading.Thread(target=target, name='fara_sim_driver_loop',
                                             daemon=True)
        self._loop_thread.start()

    # -- subscriptions -----------------------------------------------------------------------------

    def _on_command(self, data):
        arrival = time.monotonic_ns()
        try:
            msg = self._command_layout.read(data)
        except ValueError as err:           # not a JointState's CDR: refused like any invalid one
            msg, step, order, reason = None, None, None, str(err)
        if msg is not None:
            step = stamps.step_of(msg['header.stamp.sec'], msg['header.stamp.nanosec'],
                                  self._dt_ns)
            effort = np.array(msg['effort'], dtype=float)
            order, reason = command_order(msg['name'], self._joint_names)
        loop = self._loop
        with self._lock:
            if loop.finished or not self._armed:
                return    # held at step 0 until ~/start, or the run is over
            current = loop.step
            if reason is None and self._failed:
                reason = f'plant stopped: {self._failed}'
            if reason is None:
                tau = effort if order is None else effort[order]
                holding = loop.holding_since_ns
                verdict, reason = loop.offer(tau, step, arrival)
                if verdict == PENDING:
                    self._pending_latency = (arrival - int(self._pub_ns[step % _PUB_RING])) / 1e9
                    self._start.set()
                    return
                if verdict == REPEAT:
                    return
                if verdict == REJECTED and holding is None and loop.holding_since_ns is not None:
                    self.get_logger().info(
                        f'braked: a valid command answering step {step} shows a controller '
                        f'answering again; holding step {current} for its answer (up to '
                        f'{self._settings.lockstep_timeout_ns / 1e9:g} s)')
            else:
                loop.reject(reason)
            if reason is not None:
                self._reject(reason, step, current, arrival)
                recount = loop.recount_due(reason, arrival)
            else:
                self._lockstep_advance(tau, arrival)
                return
        if recount:        # a second answer: is there a second commander?
            self._check_publishers()

    def _reject(self, reason, step, current, arrival):
        """Report an invalid command (under the lock; the loop counted it)."""
        if step is not None and current - _PUB_RING < step < current:
            # a late answer: its latency still tells how late the loop was
            self._timing.latency((arrival - int(self._pub_ns[step % _PUB_RING])) / 1e9)
        loop = self._loop
        if loop.contests > self._contests_logged:
            self._contests_logged = loop.contests
            self.get_logger().error(f'{loop.contest_reason()} (contest {loop.contests}); the '
                                    'arm is braked until one remains')
        self.get_logger().warning(f'command rejected ({reason}); {loop.rejected} rejected '
                                  'so far, the previous command stays applied',
                                  throttle_duration_sec=1.0)

    def _subscribe_faults(self):
        return self.create_subscription(ActiveFaults, FAULTS_TOPIC, self._on_faults, qos.LATCHED)

    def _publisher_names(self, topic):
        return [f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                for i in self.get_publishers_info_by_topic(topic)]

    def _on_faults(self, msg):
        self._decide_faults(msg)

    def _decide_faults(self, msg=None):
        """Take the newest active-faults message, refuse it, or look again while a publisher is
        not named yet (ftc_core.drive_loop.ActiveFaultsGate: the injector alone is obeyed)."""
        verdict, decided, others = self._fault_gate.decide(
            self._publisher_names(FAULTS_TOPIC), time.monotonic_ns(), msg)
        if verdict == WAIT:
            if self._faults_timer.is_canceled():
                self._faults_timer.reset()
            return
        self._faults_timer.cancel()
        if verdict == REFUSE:
            self.get_logger().error(
                f'active faults refused ({self._fault_gate.refused} so far): {", ".join(others)} '
                f'publish on {FAULTS_TOPIC} beside the injector; the '
                f'{len(self._drive.faults.specs)} faults installed stay until only the injector '
                'publishes there')
        elif verdict == TAKE:
            self._install_faults(decided)

    def _install_faults(self, msg):
        faults = FaultSet(self._joint_names)
        skipped = 0
        for spec_msg in msg.faults:
            try:
                faults.add(spec_from_msg(spec_msg, self._joint_names))
            except FaultSpecError as err:
                skipped += 1
                self.get_logger().error(f'active fault {spec_msg.id} skipped: {err}')
        with self._lock:
            if self._mode == 'realtime':
                self._pending_faults = faults
            else:
                self._drive.faults = faults
        self.get_logger().info(f'active faults: {len(faults.specs)} installed'
                               + (f', {skipped} invalid skipped' if skipped else ''))

    def _on_start(self, request, response):
        """~/start: let the run begin (with the next valid command answering step 0) once the
        subscriptions the request names are matched (ftc_core.drive_loop.start_refusal)."""
        matched = {pub.topic_name: pub.get_subscription_count() for pub in (
            self._pub_clock, self._pub_state, self._pub_true, self._pub_status)}
        with self._lock:
            if self._armed:
                response.started, response.message = False, (
                    'already started' if self._loop.started else 'already armed (autostart)')
                return response
            refusal = start_refusal(list(request.topics), list(request.subscriptions), matched)
            if not refusal and self._fault_gate.message is not None:
                refusal = 'waiting for the active faults: a publisher is not named yet'
            if refusal:
                response.started, response.message = False, refusal
                return response
            self._armed = True
            self._republish()    # prompt the controller's answer to step 0
        self.get_logger().info('start requested: the run begins with the next command for step 0')
        response.started, response.message = True, 'started'
        return response

    def _check_publishers(self):
        """Who publishes on the driver's inputs (ftc_core.drive_loop.unexpected_publishers): a
        second commander, or an active-faults publisher other than the injector, is logged once
        and shown on the loop diagnostic. rclpy gives no publisher identity per message, so the
        loop learns how many commanders there are: two that answer the same steps contest it
        (DriveLoop: nothing is applied until one remains)."""
        commanders = self._publisher_names(COMMAND_TOPIC)
        fault_publishers = self._publisher_names(FAULTS_TOPIC)
        with self._lock:
            self._loop.count_commanders(len(commanders), time.monotonic_ns())
        if self._fault_gate.resubscribe(fault_publishers):
            self.destroy_subscription(self._faults_sub)
            self._faults_sub = self._subscribe_faults()
            self.get_logger().info(f'only the injector publishes on {FAULTS_TOPIC} again; '
                                   'taking its latest active faults')
        rogue = unexpected_publishers(sorted(commanders), sorted(fault_publishers))
        if rogue and rogue != self._rogue:
            self.get_logger().warning(f'unexpected publishers of the driver\'s inputs: {rogue}; '
                                      'two commanders answering the same steps brake the arm '
                                      'until one remains')
        self._rogue = rogue

    # -- lockstep ----------------------------------------------------------------------------------

    def _lockstep_advance(self, tau, arrival):
        """Apply the valid command answering the current state, step, publish the next state."""
        latency = (arrival - self._last_pub_ns) / 1e9
        self._timing.latency(latency)
        self._timing.tick(None, True)
        braked = self._loop.brakes
        self._step_period(lambda: self._loop.advance(tau, time.monotonic_ns()), latency=latency)
        if braked:
            self._log_release()

    def _log_release(self):
        self.get_logger().info(f'valid command for step {self._loop.applied_step}: brakes '
                               f'released after {self._loop.braked_streak} braked periods')

    def _lockstep_watchdog(self):
        """Lockstep: take a braked period when the loop's watchdog is due (DriveLoop
        .watchdog_wait_ns), then one every dt of wall time while no valid command comes."""
        wait_ns = 0
        while not self._stop.wait(wait_ns / 1e9):
            now = time.monotonic_ns()
            with self._lock:
                if self._loop.finished or self._failed:
                    return
                wait_ns = self._loop.watchdog_wait_ns(now)
                if wait_ns == 0:
                    self._watchdog_period(now)
                    wait_ns = max(0, now + self._dt_ns - time.monotonic_ns())
                elif wait_ns is None:
                    wait_ns = _WATCHDOG_IDLE_NS    # not started: nothing to watch yet

    def _watchdog_period(self, now):
        """A braked period (under the lock): no valid command for the current state in time."""
        loop = self._loop
        holding, braked = loop.holding_since_ns is not None, loop.brakes
        if not loop.watchdog_due(now):
            return
        if holding:
            self.get_logger().warning(
                f'braked: no answer for step {loop.step} within '
                f'{self._settings.lockstep_timeout_ns / 1e6:.0f} ms of holding it; stepping '
                'on the wall clock again with the brakes on')
        elif not braked:
            self.get_logger().warning(
                f'no valid command for step {loop.step} within '
                f'{(now - loop.waiting_since_ns) / 1e6:.0f} ms of wall time: brakes engaged; '
                'stepping on the wall clock until a valid command arrives')
        self._timing.tick(None, False)
        self._step_period(loop.tick)

    def _republish(self):
        """Publish the current step's clock, states and status again (the driver waits on it)."""
        self._pub_clock.publish(self._fill_clock())
        self._pub_state.publish(self._msg_state)
        self._pub_true.publish(self._msg_true)
        self._pub_status.publish(self._fill_status())

    def _on_resend(self):
        """Republish the state the driver waits on (wall-clock timer, every resend_period)."""
        now = time.monotonic_ns()
        with self._lock:
            if self._mode == 'realtime' and self._loop.started:
                self._resend_timer.cancel()    # the loop publishes every period from now on
                return
            # (braked stepping publishes every dt; a held braked step is resent like any other)
            if now - self._last_pub_ns < 0.5 * self._settings.resend_period * 1e9:
                return
            self._republish()
            self._last_pub_ns = now
            self._pub_ns[self._loop.step % _PUB_RING] = now   # latency counts from the latest copy
            if now - self._last_diag_ns >= stamps.NS_PER_S:
                self._publish_diagnostics(self._loop.drive_status(self._failed, self._armed))

    # -- realtime ----------------------------------------------------------------------------------

    def _realtime_loop(self):
        try:
            while not self._start.wait(0.1):
                if self._stop.is_set():
                    return
            self._run_realtime()
        except Exception as err:  # noqa: BLE001 - report, then end the process cleanly
            if rclpy.ok() and not self._stop.is_set():
                self.get_logger().fatal(f'realtime loop failed: {type(err).__name__}: {err}')
                rclpy.try_shutdown()

    def _run_realtime(self):
        dt_ns = self._dt_ns
        loop = self._loop
        deadline = time.monotonic_ns()     # tick 1 at once: the deadline clock starts here
        previous = None
        while not self._stop.is_set() and not self._failed and not loop.finished:
            sleep_until(deadline)
            now = time.monotonic_ns()
            with self._lock:
                got = loop.pending is not None
                latency = self._pending_latency if got else math.nan
                faults, self._pending_faults = self._pending_faults, None
                if faults is not None:
                    self._drive.faults = faults
                braked = loop.brakes
                done = self._integrate(loop.tick)
            if done is None:
                break
            period = None if previous is None else (now - previous) / 1e9
            previous = now
            if got:
                self._timing.latency(latency)
            self._timing.tick(period, not done.late)
            self._after_period(done, latency, period or 0.0)
            if loop.brakes and not braked:
                self.get_logger().warning(f'no valid command for {loop.watchdog.limit} periods: '
                                          'brakes engaged until a valid command arrives')
            elif braked and not loop.brakes:
                self._log_release()
            deadline, skipped, behind = next_deadline(deadline, time.monotonic_ns(), dt_ns)
            if skipped:
                self._overruns += 1
                self.get_logger().warning(f'loop overran by {behind / 1e6:.2f} ms, {skipped} '
                                          'deadline(s) skipped', throttle_duration_sec=1.0)

    # -- one step ----------------------------------------------------------------------------------

    def _integrate(self, integrate):
        """Integrate the current period (`integrate`: a DriveLoop method returning the Period);
        None if the plant diverged (reported)."""
        try:
            return integrate()
        except (ValueError, OverflowError) as err:
            # The encoder cannot count a non-finite position: the plant diverged. The process
            # ends with exit code 1 and this reason: a one-shot timer raises it in the executor
            # (from the subscription callback of lockstep or the loop thread of realtime).
            self._failed = f'plant state not finite at step {self._drive.step_index}: {err}'
            self.get_logger().fatal(self._failed)
            self._publish_diagnostics((DiagnosticStatus.ERROR, self._failed))
            self.create_timer(0.0, self._exit_failed,
                              clock=Clock(clock_type=ClockType.STEADY_TIME))
            return None

    def _step_period(self, integrate, latency=math.nan):
        """Lockstep: integrate the current period and publish the next state."""
        done = self._integrate(integrate)
        if done is not None:
            self._after_period(done, latency, 0.0)

    def _after_period(self, done, latency, period):
        """Publish the state after period `done` (a Period) and report what changed."""
        self._health.record(done, latency)
        loop = self._loop
        if loop.finished:
            self._resend_timer.cancel()
            self.get_logger().info(f'run finished at step {loop.step} '
                                   f'(duration {loop.step * self._dt:g} s); no more steps')
        self._publish_state(done, latency, period)
        for name in loop.newly_at_limit():
            self.get_logger().warning(f'{name} hit its position limit at step {loop.step} and '
                                      'was stopped there')

    def _exit_failed(self):
        """End the process (exit code 1, the reason on stderr) after the plant failed."""
        raise SystemExit(f'{NODE_NAME}: {self._failed}')

    def _publish_state(self, done=None, latency=math.nan, period=0.0):
        """Publish state k (after period `done`, a Period, or None for the start): /joint_states
        first (the controller waits on it), then the truth, and /clock and /sim/driver_status
        every clock_period / status_period (a status also when a counter or flag changed, and
        for the first and the last step)."""
        sample = self._drive.sample()
        k = sample.step
        loop = self._loop
        sec, nanosec = divmod(k * self._dt_ns, stamps.NS_PER_S)
        pack = self._state_layout.pack
        self._msg_state = pack(sec, nanosec, sample.q_meas.tolist(), sample.dq_meas.tolist(),
                               sample.effort.tolist())
        now = time.monotonic_ns()
        self._pub_state.publish(self._msg_state)
        self._last_pub_ns = now
        self._pub_ns[k % _PUB_RING] = now
        self._msg_true = pack(sec, nanosec, sample.q.tolist(), sample.dq.tolist(),
                              sample.tau_applied.tolist())
        self._pub_true.publish(self._msg_true)
        self._period_done = (done, latency, period)
        if self._clock_rule.due(k, force=loop.finished):
            self._pub_clock.publish(self._fill_clock())
        drive = self._drive
        flags = (loop.late, loop.missed, loop.rejected, drive.brakes, loop.started,
                 loop.finished, drive.position_limit_hit.tobytes())
        if self._status_rule.due(k, flags):
            self._pub_status.publish(self._fill_status())
        self._diagnose(periodic=k % self._steps_per_second == 0)

    def _fill_clock(self):
        """/clock of the current step (filled only when sent: most steps send none)."""
        self._msg_clock.clock = stamps.step_stamp(self._loop.step, self._dt_ns)
        return self._msg_clock

    def _fill_status(self):
        """DriverStatus of the current step, after the period `_period_done` (filled only
        when sent)."""
        status = self._msg_status
        status.header.stamp = self._fill_clock().clock
        for name, value in self._loop.status_values(*self._period_done).items():
            setattr(status, name, value)
        return status

    # -- diagnostics -------------------------------------------------------------------------------

    def _diagnose(self, periodic):
        """Publish at 1 Hz of graph time (the worst status since the last one) and at once when
        the drive's or the loop's status gets worse than the one last published."""
        level, message = self._loop.drive_status(self._failed, self._armed)
        if self._diag.offer(level, message, self._health.level()[0]) or periodic:
            self._publish_diagnostics(self._diag.window)

    def _publish_diagnostics(self, level_message):
        """Two statuses: `fara_sim_driver: drive` (the plant and actuators) and
        `fara_sim_driver: loop` (loop health: late and braked periods, latency; a loop fault,
        not an actuator fault)."""
        level, message = level_message
        drive, loop = self._drive, self._loop
        values = loop.drive_values(self._overruns, self._fault_gate.refused)
        statuses = [diagnostics.status(f'{NODE_NAME}: drive', level, message, **values)]
        loop_level, loop_message = loop.loop_status(self._health.level(), self._failed,
                                                    self._rogue)
        statuses.append(diagnostics.status(f'{NODE_NAME}: loop', loop_level, loop_message,
                                           **self._health.values(), late_cycles=loop.late,
                                           command_publishers=loop.commanders, contests=loop.contests,
                                           missed_cycles=loop.missed, overruns=self._overruns,
                                           brakes_engaged=bool(drive.brakes)))
        self._pub_diag.publish(diagnostics.array(stamps.step_stamp(loop.step, self._dt_ns),
                                                 statuses))
        self._diag.sent(max(level, loop_level))
        self._last_diag_ns = time.monotonic_ns()

    # -- shutdown ----------------------------------------------------------------------------------

    def destroy_node(self):
        self._stop.set()
        if self._loop_thread is not None:
            self._loop_thread.join(timeout=1.0)
        # After SIGINT the context is already shut down and the node logger's /rosout publisher
        # is dead; a logger of another name logs to the console only.
        logger = self.get_logger() if rclpy.ok() else rclpy.logging.get_logger(
            f'{NODE_NAME}.shutdown')
        logger.info(self.summary())
        return super().destroy_node()

    def summary(self):
        """One line of run statistics (logged on shutdown)."""
        return self._loop.summary(self._timing.summary(), self._overruns, self._failed)


def main(args=None):
    run(DriverNode, args, name=NODE_NAME)


if __name__ == '__main__':
    main()
