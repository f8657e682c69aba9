"""The ftc_fault_injector node as a process: its services through rclpy and through
scripts/inject_fault.py, its latched /ftc/active_faults, its /diagnostics and its schedule.

One injector process (schedule eq52) serves the module, on a private ROS_DOMAIN_ID with
localhost discovery; the test process publishes /clock (graph time 50 s on, 4 x real time),
as the driver would. The tests run in file order: the first checks the schedule loaded at
start, the last clears every fault.
"""
import math
import os
import random
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

from conftest import TEST_DOMAINS
from fara_bringup.domain import reserve_domain
from ftc_core.faults import KINDS, PROFILES, paper_faults
from ftc_interfaces.msg import ActiveFaults, FaultSpec
from ftc_interfaces.srv import ClearFaults, InjectFault, ListFaults
from ftc_ros_common import diagnostics, qos
from ftc_ros_common.fault_msgs import spec_from_msg

ROOT = Path(__file__).resolve().parents[2]
CONFIG = ROOT / 'ros2_ws/src/ftc_fault_injector/config/ftc_fault_injector.yaml'
CLI = ROOT / 'scripts/inject_fault.py'
NAMES = ('joint_1', 'joint_2', 'joint_3')
PREFIX = '/ftc_fault_injector'
WAIT = 15.0  # s of wall time for any condition (service discovery on a loaded 2-core machine)
CLOCK_START, CLOCK_TICK, CLOCK_RATE = 50.0, 0.05, 4.0  # s, wall s per message, graph s / wall s


def _env(domain):
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')


def start_injector(domain, log_dir, *params):
    args = [sys.executable, '-m', 'ftc_fault_injector.injector_node', '--ros-args',
            '--params-file', str(CONFIG)]
    for param in params:
        args += ['-p', param]
    log_dir.mkdir(parents=True, exist_ok=True)
    out = open(log_dir / 'stdout.txt', 'w')
    err = open(log_dir / 'stderr.txt', 'w')
    with out, err:
        return subprocess.Popen(args, env=_env(domain), stdout=out, stderr=err)


def stop(proc):
    """SIGINT by PID; the node exits 0 after a clean shutdown (SIGKILL only as a last resort)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


def wait_for(condition, timeout=WAIT, what='condition'):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.01)
    raise AssertionError(f'timed out after {timeout} s waiting for {what}')


class GraphSide:
    """The test's side of the graph: a /clock source, service clients, subscriptions."""

    def __init__(self, domain):
        self.domain = domain
        self.context = rclpy.Context()
        rclpy.init(args=[], context=self.context, domain_id=domain)
        self.node = Node('test_fault_injector', context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._lock = threading.Lock()
        self._clock_pub = self.node.create_publisher(Clock, '/clock', qos.CLOCK)
        self._clock_t0 = None
        self.node.create_timer(CLOCK_TICK, self._tick)
        self.clients = {name: self.node.create_client(srv, f'{PREFIX}/{name}')
                        for name, srv in (('inject_fault', InjectFault),
                                          ('clear_faults', ClearFaults),
                                          ('list_faults', ListFaults))}
        self.diagnostics = []
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                      qos.DIAGNOSTICS)
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # the context was shut down while spinning
                if self.context.ok():
                    raise

    def _tick(self):
        if self._clock_t0 is None:
            self._clock_t0 = time.monotonic()
        t = self.clock_now()
        self._clock_pub.publish(Clock(clock=rclpy.time.Time(nanoseconds=round(t * 1e9))
                                      .to_msg()))

    def clock_now(self):
        """The graph time the test publishes now [s] (0.05 s grid)."""
        if self._clock_t0 is None:
            return CLOCK_START
        ticks = math.floor((time.monotonic() - self._clock_t0) / CLOCK_TICK)
        return CLOCK_START + ticks * CLOCK_TICK * CLOCK_RATE

    def _on_diagnostics(self, msg):
        with self._lock:
            self.diagnostics.append(msg)

    def call(self, name, request, timeout=WAIT):
        future = self.clients[name].call_async(request)
        done = threading.Event()
        future.add_done_callback(lambda _: done.set())
        assert done.wait(timeout), f'{name} did not answer within {timeout} s'
        return future.result()

    def wait_injector_time(self, at_least):
        """Until the injector's own clock (the stamp of its /diagnostics, graph time) has
        reached `at_least` s: its time source has received our /clock."""
        def reached():
            with self._lock:
                return any(m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec >= at_least
                           for m in self.diagnostics)
        wait_for(reached, what=f'the injector clock at {at_least} s')

    def inject(self, **fields):
        return self.call('inject_fault', InjectFault.Request(fault=FaultSpec(**fields)))

    def listed(self):
        return self.call('list_faults', ListFaults.Request()).faults

    def latched(self):
        """The first ActiveFaults a subscription made now receives (transient local)."""
        received = []
        sub = self.node.create_subscription(ActiveFaults, '/ftc/active_faults', received.append,
                                            qos.LATCHED)
        try:
            return wait_for(lambda: received, what='latched /ftc/active_faults')[0]
        finally:   # in the spinning thread: destroyed from here, it can kill that thread
            task = self.executor.create_task(self.node.destroy_subscription, sub)
            wait_for(task.done, what='the subscription destroyed')

    def close(self):
        self.executor.remove_node(self.node)  # stops the spin thread's work first
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=5)
        self.node.destroy_node()


def reserved_test_domain():
    """A ROS domain of the graph tests' range that no other graph holds, reserved as the
    harness reserves its own (fara_bringup.domain), so no parallel run shares it."""
    candidates = list(TEST_DOMAINS)
    random.shuffle(candidates)
    for domain in candidates:
        try:
            return reserve_domain(domain)
        except RuntimeError:
            continue
    pytest.skip(f'no free ROS domain in {TEST_DOMAINS.start}..{TEST_DOMAINS.stop - 1}')


@pytest.fixture(scope='module')
def injector(tmp_path_factory):
    saved = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'  # read by this process's context
    reservation = reserved_test_domain()     # held (flock) until the module ends
    domain = reservation.id
    log_dir = tmp_path_factory.mktemp('injector')
    proc = start_injector(domain, log_dir, 'schedule:=eq52')
    g = GraphSide(domain)
    g.proc, g.log_dir = proc, log_dir
    try:
        deadline = time.monotonic() + WAIT
        while not all(c.service_is_ready() for c in g.clients.values()):
            assert proc.poll() is None, \
                f'injector exited {proc.returncode}: {(log_dir / "stderr.txt").read_text()}'
            assert time.monotonic() < deadline, f'injector services not up within {WAIT} s'
            g.clients['list_faults'].wait_for_service(timeout_sec=0.1)
        yield g
    finally:
        code = stop(proc)
        g.close()
        reservation.release()
        if saved is None:
            os.environ.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)
        else:
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = saved
    assert code == 0, f'injector exited {code}: {(log_dir / "stderr.txt").read_text()}'


def run_cli(injector, *args, timeout=WAIT, domain_option=False):
    """scripts/inject_fault.py in the injector's domain (by env, or --domain with a wrong env)."""
    env = _env(injector.domain)
    prefix = []
    if domain_option:
        env['ROS_DOMAIN_ID'] = str(150 + (injector.domain - 150 + 1) % 81)
        prefix = ['--domain', str(injector.domain)]
    return subprocess.run([sys.executable, str(CLI), *prefix, *args], env=env,
                          capture_output=True, text=True, timeout=timeout + 30)


def fields(msg):
    return (msg.id, msg.joint, msg.kind, msg.profile, msg.amplitude, msg.offset, msg.frequency,
            msg.phase, msg.rise_time, msg.start, msg.duration)


# --- schedule, inject, list -------------------------------------------------------------------

def test_schedule_preset_is_loaded_at_start(injector):
    listed = injector.listed()
    assert [f.id for f in listed] == [1, 2, 3, 4]
    assert [spec_from_msg(f, NAMES) for f in listed] == paper_faults('eq52')
    assert [f.id for f in injector.latched().faults] == [1, 2, 3, 4]


def test_valid_bias_fault_is_accepted_and_listed(injector):
    start = injector.clock_now() + 100.0
    response = injector.inject(joint='joint_2', kind='bias', profile='sine', amplitude=20.0,
                            frequency=0.5, start=start, duration=3.0)
    assert response.success, response.message
    assert response.id > 4
    assert response.message.startswith(f'fault {response.id}: bias on joint_2: sine A=20 N m')
    listed = {f.id: f for f in injector.listed()}
    fault = listed[response.id]
    assert (fault.joint, fault.kind, fault.profile, fault.amplitude, fault.frequency,
            fault.start, fault.duration) == ('joint_2', 'bias', 'sine', 20.0, 0.5, start, 3.0)


def test_start_in_the_past_acts_from_now(injector):
    injector.wait_injector_time(CLOCK_START)
    before = injector.clock_now()
    response = injector.inject(joint='joint_1', kind='total_failure', start=1.0, duration=2.0)
    after = injector.clock_now()
    assert response.success, response.message
    assert 'requested start 1 s was before now' in response.message
    fault = {f.id: f for f in injector.listed()}[response.id]
    # the injector's clock may lag one message; times are seconds from (sec, nanosec) stamps
    assert before - 1.0 <= fault.start <= after + 1e-6
    assert fault.duration == 2.0


INVALID = [
    (dict(joint='joint_9', kind='bias', profile='constant', amplitude=1.0), 'unknown joint'),
    (dict(joint='joint_2', kind='loss_of_effectiveness', profile='constant', amplitude=1.5),
     r'must stay in \[-1, 1\]'),
    (dict(joint='joint_2', kind='bias', profile='constant', amplitude=math.nan),
     'amplitude must be finite'),
    (dict(joint='joint_2', kind='bias', profile='constant', offset=math.inf),
     'offset must be finite'),
    (dict(joint='joint_2', kind='bias', profile='constant', duration=-1.0),
     'duration must be >= 0'),
    (dict(joint='joint_2', kind='bias', profile='constant', start=-2.0), 'start must be >= 0'),
    (dict(joint='joint_2', kind='wobble', profile='constant'), 'unknown fault kind'),
    (dict(joint='joint_2', kind='bias', profile='square'), 'unknown profile'),
    (dict(joint='joint_2', kind='bias', profile='constant', frequency=2.0),
     "profile 'constant' does not use frequency"),
    (dict(joint='joint_2', kind='lock_in_place', profile='constant'),
     'lock_in_place takes no profile parameters'),
]


def test_invalid_requests_are_refused_and_change_nothing(injector):
    first = injector.inject(joint='joint_3', kind='bias', profile='constant', amplitude=1.0)
    assert first.success, first.message
    before = [fields(f) for f in injector.listed()]
    for request, reason in INVALID:
        response = injector.inject(**request)
        assert not response.success, request
        assert response.id == 0
        assert re.search(reason, response.message), (request, response.message)
    assert [fields(f) for f in injector.listed()] == before
    assert [fields(f) for f in injector.latched().faults] == before
    second = injector.inject(joint='joint_3', kind='bias', profile='constant', amplitude=2.0)
    assert second.id == first.id + 1  # no refused request took an id


def test_latched_active_faults_reach_a_late_subscriber(injector):
    response = injector.inject(joint='joint_1', kind='loss_of_effectiveness', profile='ramp',
                            amplitude=0.5, rise_time=2.0, start=injector.clock_now() + 1000.0)
    assert response.success, response.message
    msg = injector.latched()  # subscription made after the injection
    assert [fields(f) for f in msg.faults] == [fields(f) for f in injector.listed()]
    assert response.id in [f.id for f in msg.faults]
    assert msg.header.stamp.sec >= CLOCK_START  # stamped with graph time


def test_diagnostics_at_1_hz_of_graph_time_list_the_active_faults(injector):
    with injector._lock:
        injector.diagnostics.clear()
    wait_for(lambda: len(injector.diagnostics) >= 3, what='3 diagnostics messages')
    with injector._lock:
        msgs = list(injector.diagnostics)
    stamps = [m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 for m in msgs]
    assert all(abs(b - a - 1.0) < 0.25 for a, b in zip(stamps, stamps[1:])), stamps
    status = msgs[-1].status[0]
    values = diagnostics.values(status)
    held = injector.listed()
    now = stamps[-1]
    active = [f.id for f in held if f.start <= now and (f.duration == 0.0
                                                         or now < f.start + f.duration)]
    assert status.level == status.OK and status.name == 'ftc_fault_injector: faults'
    assert status.message == f'{len(held)} fault(s) held, {len(active)} active'
    assert values['active_ids'].split() == [str(i) for i in active]
    assert {1, 2, 3, 4} <= set(active)  # eq52 acts from 5 s on
    assert values['active fault 1'] == 'bias on joint_1: constant A=60 N m, B=0 N m; from 5 s ' \
                                       'until cleared'


# --- clear --------------------------------------------------------------------------------

def test_clear_one_and_refuse_an_unknown_id(injector):
    a = injector.inject(joint='joint_1', kind='bias', profile='constant', amplitude=3.0).id
    b = injector.inject(joint='joint_2', kind='bias', profile='constant', amplitude=4.0).id
    response = injector.call('clear_faults', ClearFaults.Request(id=a))
    assert response.success and list(response.cleared) == [a], response.message
    ids = [f.id for f in injector.listed()]
    assert a not in ids and b in ids
    before = [fields(f) for f in injector.listed()]
    response = injector.call('clear_faults', ClearFaults.Request(id=a))
    assert not response.success and list(response.cleared) == []
    assert f'no fault with id {a}' in response.message
    assert [fields(f) for f in injector.listed()] == before


# --- command-line client ------------------------------------------------------------------

def test_cli_help_lists_every_kind_and_profile():
    result = subprocess.run([sys.executable, str(CLI), '--help'], capture_output=True,
                            text=True, timeout=30)
    assert result.returncode == 0, result.stderr
    for name in KINDS + PROFILES:
        assert re.search(rf'^\s+{name}\s+\S', result.stdout, re.M), name
    for unit in ('N m', 'Hz', 'rad'):
        assert unit in result.stdout
    usage = subprocess.run([sys.executable, str(CLI), 'clear'], capture_output=True, text=True,
                           timeout=30)
    assert usage.returncode == 2 and 'ID --all' in usage.stderr


def test_cli_injects_lists_and_clears(injector):
    before = injector.clock_now()
    result = run_cli(injector, 'inject', 'joint_3', 'loss_of_effectiveness', '--profile', 'step',
                     '--amplitude', '0.3', '--rise-time', '0.5', '--in', '2.5',
                     '--duration', '4', domain_option=True)
    after = injector.clock_now()
    assert result.returncode == 0, result.stderr
    fault_id = int(re.match(r'accepted: fault (\d+): loss_of_effectiveness on joint_3',
                            result.stdout).group(1))
    fault = {f.id: f for f in injector.listed()}[fault_id]
    assert before + 2.5 - CLOCK_TICK * CLOCK_RATE <= fault.start <= after + 2.5
    assert (fault.amplitude, fault.rise_time, fault.duration) == (0.3, 0.5, 4.0)

    result = run_cli(injector, 'list')
    assert result.returncode == 0, result.stderr
    row = next(line for line in result.stdout.splitlines() if line.startswith(f'{fault_id} '))
    assert row.split()[0] == str(fault_id) and row.split()[1] in ('scheduled', 'active', 'over')
    assert row.split()[2:5] == ['joint_3', 'loss_of_effectiveness', 'step']
    assert 'amplitude=0.3 offset=0 rise_time=0.5' in row

    result = run_cli(injector, 'inject', 'joint_2', 'bias', '--profile', 'constant',
                     '--amplitude', 'nan')
    assert result.returncode == 2 and 'amplitude must be finite' in result.stderr

    result = run_cli(injector, 'clear', str(fault_id))
    assert result.returncode == 0 and f'cleared 1 fault(s): {fault_id}' in result.stdout
    assert fault_id not in [f.id for f in injector.listed()]


def test_cli_takes_joint_numbers_and_refuses_in_one_line(injector):
    result = run_cli(injector, 'inject', '2', 'bias', '--profile', 'constant', '--amplitude', '4')
    assert result.returncode == 0 and result.stderr == '', result.stderr   # no __del__ noise
    assert re.match(r'accepted: fault \d+: bias on joint_2: constant A=4 N m', result.stdout)
    refused = {
        ('7', 'bias', '--profile', 'constant', '--amplitude', '1'):
            'unknown joint 7; valid joints: joint_1, joint_2, joint_3 or their numbers 1..3',
        ('joint_1', 'bias', '--profile', 'constant', '--amplitude', 'nan'):
            'amplitude must be finite',
        ('joint_1', 'bias', '--profile', 'constant', '--amplitude', 'inf'):
            'amplitude must be finite',
        ('joint_1', 'loss_of_effectiveness', '--profile', 'constant', '--amplitude', '3'):
            'loss_of_effectiveness must stay in [-1, 1]',
        ('joint_1', 'bias', '--amplitude', '1'): 'bias needs a profile',
        ('joint_1', 'stuck'): "unknown fault kind 'stuck'",
    }
    for args, reason in refused.items():
        result = run_cli(injector, 'inject', *args)
        assert result.returncode == 2, (args, result.stderr)
        lines = result.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith('refused: ') and reason in lines[0], \
            (args, result.stderr)      # no 'Exception ignored in: Executor.__del__' after it


def test_cli_list_says_which_faults_are_scheduled_active_or_over(injector):
    ids = {}
    for state, args in (('scheduled', ('--in', '1000')), ('active', ()),
                        ('over', ('--duration', '0.05'))):
        result = run_cli(injector, 'inject', 'joint_1', 'bias', '--profile', 'constant',
                         '--amplitude', '1', *args)
        assert result.returncode == 0, result.stderr
        ids[state] = re.match(r'accepted: fault (\d+)', result.stdout).group(1)
    over_end = {f.id: f for f in injector.listed()}[int(ids['over'])]
    wait_for(lambda: injector.clock_now() > over_end.start + over_end.duration + 0.2,
             what='the short fault to be over')
    result = run_cli(injector, 'list')
    assert result.returncode == 0 and result.stderr == '', result.stderr
    rows = {line.split()[0]: line.split()[1] for line in result.stdout.splitlines()
            if line.split() and line.split()[0].isdigit()}
    assert {rows[i] for i in ids.values()} == set(ids) and all(rows[i] == s for s, i in
                                                               ids.items())
    assert re.search(r"state at the injector's graph time \d+(\.\d+)? s", result.stdout)


def test_cli_exits_3_without_the_service(injector):
    result = run_cli(injector, '--node', '/no_such_injector', '--timeout', '1', 'list')
    assert result.returncode == 3 and 'not available within 1 s' in result.stderr


def test_clear_all(injector):
    ids = [f.id for f in injector.listed()]
    assert ids
    response = injector.call('clear_faults', ClearFaults.Request(all=True))
    assert response.success and list(response.cleared) == ids, response.message
    assert injector.listed() == []
    assert injector.latched().faults == []


# --- start-up with other schedules --------------------------------------------------------

def test_schedule_file_and_invalid_schedule(tmp_path):
    domain = random.randint(150, 230)
    bad = start_injector(domain, tmp_path / 'bad', 'schedule:=eq99')
    assert bad.wait(timeout=30) == 2
    lines = (tmp_path / 'bad' / 'stderr.txt').read_text().strip().splitlines()
    assert len(lines) == 1 and "parameter 'schedule'" in lines[0] and 'eq45' in lines[0]

    schedule = tmp_path / 'faults.yaml'
    schedule.write_text('- {kind: bias, joint: 2, start: 3.0, profile: step, amplitude: 7.0,'
                        ' rise_time: 0.2}\n- {kind: lock_in_place, joint: joint_3, start: 8.0,'
                        ' duration: 1.0}\n')
    proc = start_injector(domain, tmp_path / 'good', f'schedule:={schedule}')
    saved = os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    context = rclpy.Context()
    try:
        rclpy.init(args=[], context=context, domain_id=domain)
        node = Node('test_schedule_file', context=context)
        client = node.create_client(ListFaults, f'{PREFIX}/list_faults')
        assert client.wait_for_service(timeout_sec=WAIT), 'list_faults not up'
        future = client.call_async(ListFaults.Request())
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        executor.spin_until_future_complete(future, timeout_sec=WAIT)
        faults = future.result().faults
        assert [(f.id, f.joint, f.kind, f.profile, f.amplitude, f.rise_time, f.start, f.duration)
                for f in faults] == [(1, 'joint_2', 'bias', 'step', 7.0, 0.2, 3.0, 0.0),
                                     (2, 'joint_3', 'lock_in_place', '', 0.0, 0.0, 8.0, 1.0)]
        executor.remove_node(node)
        node.destroy_node()
    finally:
        code = stop(proc)
        rclpy.try_shutdown(context=context)
        if saved is None:
            os.environ.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)
        else:
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = saved
    assert code == 0
