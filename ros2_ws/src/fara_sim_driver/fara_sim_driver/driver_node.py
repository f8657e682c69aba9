"""fara_sim_driver: the simulated 500 Hz FARA-AT2 joint driver (docs/architecture.md).

(Longer than a thin node should be, about 700 lines, because it holds the wall-clock machinery
of both clock modes (the realtime thread with its absolute-deadline sleep, the lockstep timers),
the checks of its 20 parameters, and five topics and two diagnostics; every rule of a control
step is in ftc_core.drive_loop, unit-tested there.)

A thin shell around `ftc_core.drive_loop.DriveLoop` (the step protocol: which command drives
which period, hold, watchdog, brakes, counters) over `ftc_core.drive.SimulatedDrive` (plant with
its model error, encoders, end stops): the node declares parameters, converts messages, keeps the
wall clock (the realtime thread, the lockstep timers) and publishes. Per step k it publishes, stamped
t_k = k dt, /joint_states (encoder reading, effort = the command applied over the period just
ended) and /sim/true_joint_states (true q, dq, torque truly applied); /clock every `clock_period`
and /sim/driver_status every `status_period` and whenever a counter or flag changes. Every
message costs each subscriber process a wake-up (docs/performance.md), so the two topics that
only monitor the run are sent at a lower rate by default, as Gazebo's /clock and ros2_control's
broadcasters are; 0 sends them every period.

Clock modes (parameter `clock_mode`):

- lockstep: the subscription callback applies the valid command answering state k, integrates
  [t_k, t_{k+1}) and publishes state k+1 at once. While it waits, a steady timer republishes
  state k every `resend_period`; after the first command a watchdog thread of its own (no flood
  of messages in the executor can delay it) wakes when the wait for the current step's command
  reaches `lockstep_watchdog_timeout`: the brakes engage and it steps the plant every dt of wall
  time with the brakes on, until a valid command for the current step releases them. A
  valid but stale command while braked shows that a controller answers again (a restarted one
  catching up): the driver then holds the current step for its answer, up to
  `lockstep_watchdog_timeout`, so the loop closes again however slowly it runs.
- realtime: a loop thread ticks on absolute CLOCK_MONOTONIC deadlines every dt (clock_nanosleep
  with TIMER_ABSTIME through ctypes: Python 3.11 has no time.clock_nanosleep). The subscription
  callback only stores the newest valid command answering one of the last max_command_age + 1
  states, under a lock. At tick k+1 the newest is applied (late if it does not answer state k),
  else the previous one is held (a held period, a loop fault; the watchdog counts it).
  For a loop that closes in time on a loaded machine the driver (and the controller) run with
  SCHED_FIFO (parameter realtime_priority, which the launchers set to 50 in realtime).

Both modes hold step 0 (resending it) until the first valid command answering it arrives. The
arithmetic never depends on wall time: the plant sees only the commands and t_k = k dt.
Late and missed cycles are defined in ftc_interfaces/msg/DriverStatus.msg.
"""
import ctypes
import ctypes.util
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

from ftc_core.drive import LoopTiming, SimulatedDrive, command_order
from ftc_core.drive_loop import (PENDING, REJECTED, REPEAT, DriveLoop, LoopHealth,
                                 TAKE, WAIT, active_faults_verdict, foreign_fault_publishers,
                                 start_refusal, unexpected_publishers)
from ftc_core.encoder import Encoder
from ftc_core.faults import FaultSet, FaultSpecError
from ftc_core.robot_model import ModelError, load_robot
from ftc_ros_common import diagnostics, names, qos, stamps
from ftc_ros_common.cdr import Layout, codec
from ftc_ros_common.fault_msgs import spec_from_msg
from ftc_ros_common.node_main import ConfigurationError, run

NODE_NAME = 'fara_sim_driver'
CLOCK_MODES = ('realtime', 'lockstep')
_PUB_RING = 256               # publish times kept for the latency of late answers [steps]
LOOP_HEALTH_WINDOW = 1.0      # s of graph time over which the loop's health is judged
PUBLISHER_CHECK_PERIOD = 1.0  # s of wall time between checks of who publishes the inputs
RECHECK_NS = 100_000_000     # ns: at most this often again when a second answer comes
_WATCHDOG_IDLE_NS = 50_000_000   # ns between looks of the lockstep watchdog before the start
FAULTS_RETRY = 0.02             # s between looks at the unnamed publishers of the active faults
FAULTS_WAIT_NS = 2_000_000_000  # ns an unnamed publisher is waited for before a refusal
COMMAND_TOPIC, FAULTS_TOPIC = names.JOINT_TORQUE_COMMAND, names.ACTIVE_FAULTS

# (name, default or type, description with unit)
_PARAMETERS = (
    ('clock_mode', 'realtime', "realtime (absolute-deadline loop at dt on the wall clock) or "
     "lockstep (advance when the command answering the current state arrives)"),
    ('dt', 0.002, 'control period [s], a whole number of nanoseconds (0.002 = 500 Hz)'),
    ('plant_substeps', 1, 'RK4 integration steps per control period [-], >= 1'),
    ('initial_positions', [0.0, 0.0, 0.0], 'start pose [rad] in URDF joint order, inside the '
     'position limits; the arm starts at rest and the encoders are homed there'),
    ('model_error.payload_mass', 0.0, 'plant model error: payload point mass on link_3 [kg], >= 0'),
    ('model_error.payload_com', Parameter.Type.DOUBLE_ARRAY, 'plant model error: payload '
     'position (x, y, z) in the link_3 frame [m]; unset = the tool-flange origin'),
    ('model_error.mass_scale', 1.0, 'plant model error: factor on every link mass and inertia '
     '[-], > 0'),
    ('model_error.friction_scale', 1.0, 'plant model error: factor on the Coulomb and viscous '
     'friction of Eq. 44 [-], >= 0'),
    ('actuator_limits', True, 'true: saturate the command to the torque limits and stop the '
     'joints at the position limits; false: ideal actuators, neither (the paper\'s Section 5 '
     'setting) [bool]'),
    ('encoder.ideal', False, 'true: report the true q and dq instead of the encoder reading '
     '[bool]'),
    ('encoder.velocity_cutoff_hz', 0.0, 'cut-off of the low-pass on the count-difference '
     'velocity [Hz], 0 = unfiltered'),
    ('watchdog_cycles', 25, 'realtime: control periods without a valid command before the '
     'brakes engage [periods], >= 1 (25 = 50 ms at 500 Hz)'),
    ('max_command_age', 2, 'realtime: a command answering a state up to this many periods '
     'before the current one is still applied (late) instead of holding an older one '
     '[periods], >= 0; 0 = only an answer to the current state'),
    ('lockstep_watchdog_timeout', 1.0, 'lockstep: wall time waiting for the command of the '
     'current step before the brakes engage, and braked, holding a step for a controller that '
     'answers again [s], > 0; long enough that a loaded machine does '
     'not trip it, since a braked step breaks the bit-identity of lockstep runs'),
    ('resend_period', 0.1, 'wall time between republications of a state the driver waits on '
     '[s], > 0'),
    ('autostart', True, 'start the run with the first valid command answering step 0 [bool]; '
     'false: hold step 0 until the ~/start service is called (a launcher that must have its '
     'recorder subscribed first)'),
    ('duration', 0.0, 'graph time after which the driver stops stepping and reports the run '
     'finished [s], >= 0; 0 = until the node is stopped'),
    ('clock_period', 0.05, 'graph time between /clock messages [s], >= 0, rounded to whole '
     'periods; 0 = every period (each /clock costs every use_sim_time node a wake-up)'),
    ('status_period', 0.1, 'graph time between /sim/driver_status messages [s], >= 0, rounded '
     'to whole periods; 0 = every period; a change of a counter or flag is published at once'),
)


# -- absolute-deadline sleep ---------------------------------------------------------------------

class _Timespec(ctypes.Structure):
    _fields_ = [('tv_sec', ctypes.c_long), ('tv_nsec', ctypes.c_long)]


def _make_sleep_until():
    """sleep_until(deadline_ns) on CLOCK_MONOTONIC (time.monotonic_ns's clock)."""
    if hasattr(time, 'clock_nanosleep'):   # not in Python 3.11
        def sleep_until(deadline_ns):
            time.clock_nanosleep(time.CLOCK_MONOTONIC, time.TIMER_ABSTIME, deadline_ns)
        return sleep_until
    try:
        libc = ctypes.CDLL(ctypes.util.find_library('c') or 'libc.so.6', use_errno=True)
        nanosleep = libc.clock_nanosleep
        nanosleep.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(_Timespec),
                              ctypes.c_void_p]
        nanosleep.restype = ctypes.c_int
    except (OSError, AttributeError):
        def sleep_until(deadline_ns):
            delay = deadline_ns - time.monotonic_ns()
            if delay > 0:
                time.sleep(delay / 1e9)
        return sleep_until
    timer_abstime = 1   # TIMER_ABSTIME on Linux

    def sleep_until(deadline_ns):
        ts = _Timespec(*divmod(deadline_ns, stamps.NS_PER_S))
        while nanosleep(time.CLOCK_MONOTONIC, timer_abstime, ctypes.byref(ts), None) == 4:
            pass     # EINTR: a signal woke us; sleep on to the same deadline
    return sleep_until


sleep_until = _make_sleep_until()


class DriverNode(Node):
    """The simulated joint driver; see the module docstring."""

    def __init__(self, **node_kwargs):
        super().__init__(NODE_NAME, **node_kwargs)
        for name, default, description in _PARAMETERS:   # read at start only: read-only
            self.declare_parameter(name, default, ParameterDescriptor(description=description,
                                                                      read_only=True))
        if self.get_parameter('use_sim_time').value:
            # The driver is the clock source: it must not wait on its own /clock.
            self.set_parameters([Parameter('use_sim_time', value=False)])
            self.get_logger().info('use_sim_time ignored: this node publishes /clock')
        self._configure()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._start = threading.Event()
        self._init_state()
        self._init_messages()
        self._init_ros()
        self._publish_state()
        self.get_logger().info(
            f'{self._mode} at {1.0 / self._dt:g} Hz, {self._n} joints, start pose '
            f'{self._q0.tolist()} rad, plant model error {self._model_error}; holding step 0 '
            + ('until the first command' if self._armed else 'until ~/start is called'))

    # -- configuration ---------------------------------------------------------------------------

    def _param(self, name):
        try:
            return self.get_parameter(name).value
        except ParameterUninitializedException:   # declared by type, without a default
            return None

    def _configure(self):
        self._mode = self._param('clock_mode')
        if self._mode not in CLOCK_MODES:
            raise ConfigurationError(f'clock_mode: must be one of {", ".join(CLOCK_MODES)}, '
                                     f'got {self._mode!r}')
        self._dt = self._param('dt')
        try:
            self._dt_ns = stamps.period_ns(self._dt)
        except (ValueError, OverflowError) as err:
            raise ConfigurationError(f'dt: {err}') from None
        com = self._param('model_error.payload_com')
        try:
            self._model_error = ModelError(
                payload_mass=self._param('model_error.payload_mass'),
                payload_com=None if com is None else tuple(com),
                mass_scale=self._param('model_error.mass_scale'),
                friction_scale=self._param('model_error.friction_scale'))
        except ValueError as err:
            raise ConfigurationError(str(err).replace('ModelError.', 'model_error.')) from None
        robot = load_robot(self._model_error)
        self._n, self._joint_names = robot.n, list(robot.joint_names)
        q0 = np.array(self._param('initial_positions'), dtype=float)
        if q0.shape != (self._n,) or not np.all(np.isfinite(q0)):
            raise ConfigurationError(f'initial_positions: need {self._n} finite values [rad], '
                                     f'got {q0.tolist()}')
        outside = (q0 < robot.position_lower) | (q0 > robot.position_upper)
        if outside.any():
            j = int(np.argmax(outside))
            raise ConfigurationError(
                f'initial_positions: {self._joint_names[j]} = {q0[j]:g} rad is outside its '
                f'limits [{robot.position_lower[j]:g}, {robot.position_upper[j]:g}] rad')
        self._q0 = q0
        cutoff = self._param('encoder.velocity_cutoff_hz')
        if not (math.isfinite(cutoff) and cutoff >= 0.0):
            raise ConfigurationError(f'encoder.velocity_cutoff_hz: must be finite and >= 0 Hz, '
                                     f'got {cutoff}')
        substeps = self._param('plant_substeps')
        if substeps < 1:
            raise ConfigurationError(f'plant_substeps: must be >= 1, got {substeps}')
        cycles = self._param('watchdog_cycles')
        if cycles < 1:
            raise ConfigurationError(f'watchdog_cycles: must be >= 1 period, got {cycles}')
        timeout = self._param('lockstep_watchdog_timeout')
        if not (math.isfinite(timeout) and timeout > 0.0):
            raise ConfigurationError(f'lockstep_watchdog_timeout: must be finite and > 0 s, got '
                                     f'{timeout}')
        # Lockstep: the brakes engage once the wait for the current step's command has lasted
        # this long on the monotonic clock (measured, not counted in timer ticks, which a busy
        # executor delivers late).
        self._lockstep_timeout_ns = round(timeout * 1e9)
        self._resend_period = self._param('resend_period')
        if not (math.isfinite(self._resend_period) and self._resend_period > 0.0):
            raise ConfigurationError(f'resend_period: must be finite and > 0 s, got '
                                     f'{self._resend_period}')
        duration = self._param('duration')
        if not (math.isfinite(duration) and duration >= 0.0):
            raise ConfigurationError(f'duration: must be finite and >= 0 s, got {duration}')
        self._final_step = round(duration / self._dt) if duration > 0.0 else None
        self._clock_every, self._status_every = (self._every(name)
                                                 for name in ('clock_period', 'status_period'))
        self._armed = self._param('autostart')
        train = robot.drive_train
        encoder = Encoder(train.encoder_lines, train.gear_ratio, self._dt, cutoff_hz=cutoff,
                          ideal=self._param('encoder.ideal'))
        self._drive = SimulatedDrive(robot, FaultSet(self._joint_names), encoder, self._dt,
                                     substeps, self._param('actuator_limits'))
        self._drive.reset(q0)
        age = self._param('max_command_age')
        if age < 0:
            raise ConfigurationError(f'max_command_age: must be >= 0 periods, got {age}')
        self._loop = DriveLoop(self._drive, self._mode, watchdog_cycles=cycles,
                               lockstep_timeout_ns=self._lockstep_timeout_ns,
                               max_command_age=age, final_step=self._final_step)

    def _every(self, name):
        """A publication period parameter [s] as a whole number of control periods >= 1."""
        period = self._param(name)
        if not (math.isfinite(period) and period >= 0.0):
            raise ConfigurationError(f'{name}: must be finite and >= 0 s, got {period}')
        return max(1, round(period / self._dt))

    def _init_state(self):
        n = self._n
        self._failed = None             # reason the plant cannot go on (diverged), or None
        self._overruns = 0
        self._pending_faults = None     # realtime: FaultSet to install at the next tick
        self._pending_latency = math.nan  # realtime: latency of the command waiting for a tick
        self._pub_ns = np.zeros(_PUB_RING, dtype=np.int64)   # publish time of state k % ring
        self._last_pub_ns = 0
        self._timing = LoopTiming(self._dt)
        self._health = LoopHealth(round(LOOP_HEALTH_WINDOW / self._dt))
        self._limit_warned = np.zeros(n, dtype=bool)
        self._steps_per_second = max(1, round(1.0 / self._dt))
        self._diag_window = (DiagnosticStatus.OK, '')   # worst since the last publication
        self._diag_published = None                     # level last published
        self._last_diag_ns = 0
        self._status_published = None   # the counters and flags of the last DriverStatus sent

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
        self._faults_refused = 0       # active-faults messages not taken (a foreign publisher)
        self._faults_stale = False     # one was refused: take the injector's again once alone
        self._faults_msg = None        # the newest active faults, while not decided
        self._faults_since_ns = 0
        self.create_service(StartRun, names.START, self._on_start, qos_profile=qos.SERVICES)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._faults_timer = self.create_timer(FAULTS_RETRY, self._decide_faults,
                                               clock=steady, autostart=False)
        self._resend_timer = self.create_timer(self._resend_period, self._on_resend, clock=steady)
        self._rogue = ''               # unexpected publishers of the inputs (checked at 1 Hz)
        self._publishers_checked_ns = 0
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
                        f'{self._lockstep_timeout_ns / 1e9:g} s)')
            else:
                loop.rejected += 1
                loop.last_rejection = reason
            if reason is not None:
                self._reject(reason, step, current, arrival)
                recheck = (reason.startswith('a second') and loop.commanders <= 1
                           and arrival - self._publishers_checked_ns > RECHECK_NS)
            else:
                self._lockstep_advance(tau, arrival)
                return
        if recheck:        # a second answer: is there a second commander?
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

    def _fault_publishers(self):
        return [f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                for i in self.get_publishers_info_by_topic(FAULTS_TOPIC)]

    def _on_faults(self, msg):
        self._faults_msg = msg          # decided now, or once every publisher is named
        self._decide_faults()

    def _decide_faults(self):
        """Take the newest active-faults message while the injector alone publishes them
        (ftc_core.drive_loop.active_faults_verdict); rclpy gives no publisher identity per
        message, so while another node publishes there every message is refused and the faults
        installed stay. A publisher the graph has not named yet is waited for (every
        FAULTS_RETRY s, up to FAULTS_WAIT s, then refused)."""
        msg = self._faults_msg
        if msg is None:
            return
        verdict, others = active_faults_verdict(self._fault_publishers())
        if verdict == WAIT:
            now = time.monotonic_ns()
            if self._faults_timer.is_canceled():       # the first look: wait from now
                self._faults_since_ns = now
                self._faults_timer.reset()
                return
            if now - self._faults_since_ns < FAULTS_WAIT_NS:
                return
        self._faults_timer.cancel()
        self._faults_msg = None
        if verdict != TAKE:
            self._faults_refused += 1
            self._faults_stale = True
            self.get_logger().error(
                f'active faults refused ({self._faults_refused} so far): {", ".join(others)} '
                f'publish on {FAULTS_TOPIC} beside the injector; the '
                f'{len(self._drive.faults.specs)} faults installed stay until only the injector '
                'publishes there')
            return
        self._install_faults(msg)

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
            if not refusal and self._faults_msg is not None:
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
        commanders = [f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                      for i in self.get_publishers_info_by_topic(COMMAND_TOPIC)]
        fault_publishers = self._fault_publishers()
        self._publishers_checked_ns = time.monotonic_ns()
        with self._lock:
            self._loop.commanders = len(commanders)
        if self._faults_stale and not foreign_fault_publishers(fault_publishers):
            # the injector alone again: subscribe anew to be given its latest (latched) list
            self._faults_stale = False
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
                f'{self._lockstep_timeout_ns / 1e6:.0f} ms of holding it; stepping on the wall '
                'clock again with the brakes on')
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
            if now - self._last_pub_ns < 0.5 * self._resend_period * 1e9:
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
            deadline += dt_ns
            behind = time.monotonic_ns() - deadline
            if behind > dt_ns:    # a whole period lost: skip to the next grid point
                skipped = behind // dt_ns
                deadline += skipped * dt_ns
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
        drive = self._drive
        newly = drive.position_limit_hit & ~self._limit_warned
        if newly.any():
            self._limit_warned |= newly
            for j in np.flatnonzero(newly):
                self.get_logger().warning(
                    f'{self._joint_names[j]} hit its position limit at step {loop.step} and was '
                    'stopped there')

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
        if k % self._clock_every == 0 or loop.finished:
            self._pub_clock.publish(self._fill_clock())
        drive = self._drive
        flags = (loop.late, loop.missed, loop.rejected, drive.brakes, loop.started,
                 loop.finished, drive.position_limit_hit.tobytes())
        if k % self._status_every == 0 or flags != self._status_published:
            self._pub_status.publish(self._fill_status())
            self._status_published = flags
        self._diagnose(periodic=k % self._steps_per_second == 0)

    def _fill_clock(self):
        """/clock of the current step (filled only when sent: most steps send none)."""
        self._msg_clock.clock = stamps.step_stamp(self._loop.step, self._dt_ns)
        return self._msg_clock

    def _fill_status(self):
        """DriverStatus of the current step, after the period `_period_done` (filled only
        when sent)."""
        done, latency, period = self._period_done
        loop, drive, status = self._loop, self._drive, self._msg_status
        self._fill_clock()
        status.header.stamp = self._msg_clock.clock
        status.step = loop.step
        status.period = float(period)
        status.command_latency = float(latency)
        status.command_late = done is not None and done.late
        status.command_age = -1 if done is None else done.command_age
        status.command_held = done is not None and done.held
        status.late_cycles = loop.late
        status.missed_cycles = loop.missed
        status.rejected_commands = loop.rejected
        status.saturation_count = drive.saturation_count.tolist()
        status.position_limit_hit = drive.position_limit_hit.tolist()
        status.brakes_engaged = bool(drive.brakes)
        status.started = loop.started
        status.finished = loop.finished
        return status

    # -- diagnostics -------------------------------------------------------------------------------

    def _diagnose(self, periodic):
        """Publish at 1 Hz of graph time (the worst status since the last one) and at once when
        the drive's or the loop's status gets worse than the one last published."""
        level, message = self._loop.drive_status(self._failed, self._armed)
        if level > self._diag_window[0] or not self._diag_window[1]:
            self._diag_window = (level, message)
        loop_level = self._health.level()[0]
        worst = max(level, loop_level)
        if periodic or self._diag_published is None or worst > self._diag_published:
            self._publish_diagnostics(self._diag_window)

    def _publish_diagnostics(self, level_message):
        """Two statuses: `fara_sim_driver: drive` (the plant and actuators) and
        `fara_sim_driver: loop` (loop health: late and braked periods, latency; a loop fault,
        not an actuator fault)."""
        level, message = level_message
        drive, loop = self._drive, self._loop
        values = dict(step=loop.step, clock_mode=self._mode, late_cycles=loop.late,
                      missed_cycles=loop.missed, rejected_commands=loop.rejected,
                      last_rejection=loop.last_rejection or '-', overruns=self._overruns,
                      brakes_engaged=bool(drive.brakes),
                      active_faults=len(drive.faults.specs),
                      active_faults_refused=self._faults_refused)
        for j, name in enumerate(self._joint_names):
            values[f'saturation_count.{name}'] = int(drive.saturation_count[j])
            values[f'position_limit_hit.{name}'] = bool(drive.position_limit_hit[j])
        statuses = [diagnostics.status(f'{NODE_NAME}: drive', level, message, **values)]
        loop_level, loop_message = self._health.level()
        rogue = self._rogue
        if self._failed:
            loop_level, loop_message = DiagnosticStatus.ERROR, 'stopped: the plant diverged'
        elif loop.contested:
            loop_level, loop_message = DiagnosticStatus.ERROR, f'{loop.contest_reason()}; {rogue}'
        elif rogue:
            loop_level = max(loop_level, DiagnosticStatus.WARN)
            loop_message = f'{loop_message}; {rogue}'
        statuses.append(diagnostics.status(f'{NODE_NAME}: loop', loop_level, loop_message,
                                           **self._health.values(), late_cycles=loop.late,
                                           command_publishers=loop.commanders, contests=loop.contests,
                                           missed_cycles=loop.missed, overruns=self._overruns,
                                           brakes_engaged=bool(drive.brakes)))
        self._pub_diag.publish(diagnostics.array(stamps.step_stamp(loop.step, self._dt_ns),
                                                 statuses))
        self._diag_published = max(level, loop_level)
        self._diag_window = (DiagnosticStatus.OK, '')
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
        s = self._timing.summary()
        loop = self._loop
        text = (f'run summary ({self._mode}): {loop.step} steps, late {loop.late}, missed '
                f'{loop.missed}, rejected {loop.rejected}; periods closed in time '
                f'{100.0 * s["in_time_share"]:.2f} %; command latency p50/p99/max '
                f'{s["latency_p50"] * 1e3:.3f}/{s["latency_p99"] * 1e3:.3f}/'
                f'{s["latency_max"] * 1e3:.3f} ms')
        if self._failed:
            text += f'; plant stopped: {self._failed}'
        if self._mode == 'realtime':
            text += (f'; period p50/p99/max {s["period_p50"] * 1e3:.3f}/'
                     f'{s["period_p99"] * 1e3:.3f}/{s["period_max"] * 1e3:.3f} ms, jitter p99 '
                     f'{s["jitter_p99"] * 1e6:.0f} us, overruns {self._overruns}')
        return text


def main(args=None):
    run(DriverNode, args, name=NODE_NAME)


if __name__ == '__main__':
    main()
