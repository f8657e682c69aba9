"""The replay (scripts/replay_bag.py, node ftc_replay in ftc_bag_tools.replay_node): ros2 bag play.

Each test writes its own small bag with ftc_bag.writing (no sample data), starts the
replay as a subprocess on a private ROS domain (the harness's Graph, with its probe node to
receive, and for the ESO rerun the observer and the recorder), and checks what arrives: the
same messages by value and in order, at the asked rate (generous bounds: a 2-core machine),
topic selection, start offset, /clock from the bag time, latched topics for a late subscriber,
and the use case: an ESO rerun with other gains recorded into a new bag. The plan (what is
published when) is also checked without DDS.
"""
import json
import math
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

from fara_bringup.domain import graph_environment, reserve_domain
from fara_bringup.processes import ManagedProcess, stop_all
from ftc_bag.qos import qos_dict
from ftc_bag.replay_plan import CLOCK, ReplayPlan, open_plan
from ftc_bag.writing import BagWriter
from ftc_interfaces.msg import ActiveFaults, FaultEstimate, FaultSpec
from ftc_ros_common import qos, stamps

REPO = Path(__file__).resolve().parents[2]
SCRIPT = REPO / 'scripts' / 'replay_bag.py'
NS = 1_000_000_000
MS = 1_000_000
JOINTS = ['joint_1', 'joint_2', 'joint_3']
VOLATILE = qos_dict('unknown', 0, 'reliable', 'volatile')       # as ftc_recorder writes them
LATCHED = qos_dict('unknown', 0, 'reliable', 'transient_local')
RECEIVE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                     reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)

# The basic bag: starts at 5 s of graph time, 2 s long.
START_NS = 5 * NS
COUNT = 201                      # /t/joint_states every 10 ms: 5.00 .. 7.00 s
PERIOD_NS = 10 * MS


def time_msg(ns):
    return stamps.step_stamp(ns, 1)


def joint_state(k, ns):
    msg = JointState(name=JOINTS, position=[float(k), 0.5, -0.25], velocity=[0.1, 0.2, 0.3],
                     effort=[1.0, -2.0, k * 1e-3])
    msg.header.stamp = time_msg(ns)
    return msg


def estimate(k, ns):
    msg = FaultEstimate(step=k, joint_names=JOINTS, phi_hat=[999.0] * 3,
                        phi_hat_filtered=[999.0] * 3, torque_estimate=[999.0] * 3,
                        threshold_lower=[-1.0] * 3, threshold_upper=[1.0] * 3,
                        detected=[False] * 3, detection_time=[math.nan] * 3, isolated_joint=-1)
    msg.header.stamp = time_msg(ns)
    return msg


def active_faults(ns):
    msg = ActiveFaults(faults=[FaultSpec(id=3, joint='joint_2', kind='bias', profile='step',
                                         amplitude=4.5, start=1.0)])
    msg.header.stamp = time_msg(ns)
    return msg


def write_bag(path, entries):
    """entries: [(topic, type, qos dict, [(log_time ns, message), ...])] -> a closed bag."""
    writer = BagWriter(path)
    writer.open()
    channels = {topic: writer.add_topic(topic, kind, [profile])
                for topic, kind, profile, _ in entries}
    messages = sorted(((t, i, topic, msg) for topic, _, _, msgs in entries
                       for i, (t, msg) in enumerate(msgs)), key=lambda m: (m[0], m[1]))
    for t, _i, topic, msg in messages:
        writer.write(channels[topic], t, serialize_message(msg))
    writer.close()
    return path


@pytest.fixture
def basic_bag(tmp_path):
    """/t/joint_states (100 Hz), /t/estimate (50 Hz), latched /t/active_faults (once, at the
    start), and a recorded /clock whose values (1000 s + t) no replayed clock may show."""
    states = [(START_NS + k * PERIOD_NS, joint_state(k, START_NS + k * PERIOD_NS))
              for k in range(COUNT)]
    estimates = [(START_NS + k * 2 * PERIOD_NS, estimate(k, START_NS + k * 2 * PERIOD_NS))
                 for k in range(COUNT // 2 + 1)]
    clocks = [(t, Clock(clock=time_msg(1000 * NS + t))) for t, _ in states]
    return write_bag(tmp_path / 'basic', [
        ('/t/joint_states', 'sensor_msgs/msg/JointState', VOLATILE, states),
        ('/t/estimate', 'ftc_interfaces/msg/FaultEstimate', VOLATILE, estimates),
        ('/t/active_faults', 'ftc_interfaces/msg/ActiveFaults', LATCHED,
         [(START_NS, active_faults(START_NS))]),
        ('/clock', 'rosgraph_msgs/msg/Clock', VOLATILE, clocks),
    ])


# ---------------------------------------------------------------------------------------------
# Processes


@pytest.fixture
def replay(start_graph):
    """start(*args) -> (graph, process): a probe on a private domain and the replay on it."""
    started = []
    graph = start_graph(nodes=())

    def start(*args, graph=graph):
        process = ManagedProcess('replay', [sys.executable, str(SCRIPT), *map(str, args)],
                                 graph_environment(graph.domain.id))
        started.append(process)
        return graph, process

    yield start
    stop_all(started)     # exit codes are checked by finish() in the tests


def finish(process, timeout=30.0):
    """Wait for the replay to end; its summary (the JSON line) and exit code 0 are required."""
    try:
        code = process.popen.wait(timeout)
    except subprocess.TimeoutExpired:
        pytest.fail(f'replay still running after {timeout} s:\n{process.output()}')
    process._reader.join(2.0)
    assert code == 0, process.output()
    line = process.wait_for_line(r'^ftc_replay: summary ', 1.0)   # its documented JSON output
    return json.loads(line.split('summary ', 1)[1])


def receive(graph, msg_type, topic, profile=RECEIVE):
    """[(monotonic time, msg)] of everything that arrives on topic from now on."""
    got = []
    lock = threading.Lock()

    def on_message(msg):
        with lock:
            got.append((time.monotonic(), msg))
    graph.probe.create_subscription(msg_type, topic, on_message, profile)
    return got


def wait_until(predicate, timeout, what):
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            pytest.fail(f'not within {timeout} s: {what}')
        time.sleep(0.02)


# ---------------------------------------------------------------------------------------------
# The plan, no DDS


def test_plan_times_and_clock(basic_bag):
    plan = open_plan(basic_bag, ['/t/joint_states', '/clock'], rate=2.0, clock=True,
                     clock_rate=500.0)
    assert plan.topics == ['/t/joint_states'] and [t for t, _ in plan.dropped] == ['/clock']
    events = list(plan.events())
    states = [(t, data) for _, t, topic, data in events if topic == '/t/joint_states']
    assert [t for t, _ in states] == [START_NS + k * PERIOD_NS for k in range(COUNT)]
    clocks = [t for _, t, topic, _ in events if topic is CLOCK]
    assert clocks == list(range(START_NS, START_NS + 2 * NS + 1, 2 * MS))   # 500 Hz, exact
    # every state is preceded by the clock of its time
    for i, (_, t, topic, _) in enumerate(events):
        if topic == '/t/joint_states':
            assert any(e[2] is CLOCK and e[1] == t for e in events[:i])
    assert plan.wall_offset(0, START_NS + 2 * NS) == pytest.approx(1.0)      # rate 2
    looped = ReplayPlan(plan.bag, ['/t/joint_states'], loop=True)
    first = [e for _, e in zip(range(2 * COUNT), looped.events())]
    assert [e[0] for e in first] == [0] * COUNT + [1] * COUNT
    assert looped.wall_offset(1, START_NS) == pytest.approx(2.0)            # no drift


def test_plan_selection_by_regex_and_remap(basic_bag):
    plan = open_plan(basic_bag, [], '/t/(est|joint).*', ['/t/estimate:=/other/estimate'])
    assert plan.topics == ['/t/estimate', '/t/joint_states']
    assert plan.output('/t/estimate') == '/other/estimate'
    assert {topic for _, _, topic, _ in plan.events()} == set(plan.topics)
    assert open_plan(basic_bag, ['/t/active_faults'], '/t/est.*').topics == \
        ['/t/active_faults', '/t/estimate']
    assert len(open_plan(basic_bag).topics) == 4


def test_plan_start_offset_seeds_latched_topics(basic_bag):
    plan = open_plan(basic_bag, ['/t/joint_states', '/t/active_faults'], start_offset=1.0)
    events = list(plan.events())
    assert events[0][1:3] == (START_NS + NS, '/t/active_faults')           # latest, at offset
    assert [t for _, t, topic, _ in events if topic == '/t/joint_states'] == \
        [START_NS + k * PERIOD_NS for k in range(100, COUNT)]


# ---------------------------------------------------------------------------------------------
# The replay process


def test_same_messages_in_order_at_the_asked_rate(replay, basic_bag):
    graph, process = replay(basic_bag, '--rate', 2, '--topics', '/t/joint_states',
                            '--wait-for-subscribers', 20)
    got = receive(graph, JointState, '/t/joint_states')
    summary = finish(process)
    wait_until(lambda: len(got) >= COUNT, 5.0, f'{COUNT} joint states ({len(got)} came)')
    assert [msg for _, msg in got] == [joint_state(k, START_NS + k * PERIOD_NS)
                                       for k in range(COUNT)]
    assert f'ftc_replay: playing {basic_bag} on ROS_DOMAIN_ID={graph.domain.id} (' \
        in process.output()
    span = got[-1][0] - got[0][0]
    # The bag spans 2 s: at rate 2 about 1 s (1 s ignoring the rate would be 2 s, no timing 0).
    assert 0.7 < span < 1.6, f'{COUNT} messages over {span:.3f} s, expected about 1 s'
    assert summary['messages'] == {'/t/joint_states': COUNT}
    assert 0.9 < summary['wall_time'] < 1.6


def test_topic_selection(replay, basic_bag):
    graph, process = replay(basic_bag, '--rate', 4, '--topics', '/t/estimate',
                            '--wait-for-subscribers', 20)
    estimates = receive(graph, FaultEstimate, '/t/estimate')
    states = receive(graph, JointState, '/t/joint_states')
    summary = finish(process)
    wait_until(lambda: len(estimates) >= COUNT // 2 + 1, 5.0, 'every estimate')
    assert [m.step for _, m in estimates] == list(range(COUNT // 2 + 1))
    time.sleep(0.2)
    assert states == []
    assert summary['messages'] == {'/t/estimate': COUNT // 2 + 1}


def test_start_offset_skips_the_beginning(replay, basic_bag):
    graph, process = replay(basic_bag, '--rate', 2, '--start-offset', 1.0, '--topics',
                            '/t/joint_states', '/t/active_faults', '--wait-for-subscribers', 20)
    states = receive(graph, JointState, '/t/joint_states')
    faults = receive(graph, ActiveFaults, '/t/active_faults', qos.LATCHED)
    summary = finish(process)
    wait_until(lambda: len(states) >= COUNT - 100, 5.0, 'the joint states after the offset')
    assert [int(m.position[0]) for _, m in states] == list(range(100, COUNT))
    # The latched set of faults of t = 0 s is still given (as it held at the offset).
    assert [m for _, m in faults] == [active_faults(START_NS)]
    assert summary['messages'] == {'/t/joint_states': COUNT - 100, '/t/active_faults': 1}
    assert 0.3 < summary['wall_time'] < 1.2          # 1 s of bag at rate 2


def test_clock_publishes_the_bag_time(replay, basic_bag):
    graph, process = replay(basic_bag, '--clock', '--clock-rate', 200, '--topics',
                            '/t/joint_states', '/clock', '--rate', 2,
                            '--wait-for-subscribers', 20)
    clocks = receive(graph, Clock, '/clock')
    states = receive(graph, JointState, '/t/joint_states')
    summary = finish(process)
    wait_until(lambda: len(states) >= COUNT, 5.0, 'every joint state')
    # 200 Hz: a tick every 5 ms of bag time between the 10 ms messages, 5.000 .. 7.000 s.
    assert summary['clock'] == 401 and summary['dropped'] == ['/clock']
    assert '/clock' not in summary['messages']
    values = [m.clock.sec * NS + m.clock.nanosec for _, m in clocks]
    assert len(values) >= 0.9 * 401, f'{len(values)} /clock messages of 401'
    assert values == sorted(values)
    assert START_NS <= values[0] and values[-1] <= START_NS + 2 * NS   # bag time, not 1000 s +
    assert set(values) <= set(range(START_NS, START_NS + 2 * NS + 1, 5 * MS))
    assert values[-1] == START_NS + 2 * NS


def test_transient_local_reaches_a_late_subscriber(replay, basic_bag):
    # At a quarter of the bag's rate, 8 s of playing: the late subscriber has 7.5 s to match
    # the replay's publisher (at full rate, 1.5 s was too short once on a loaded machine).
    graph, process = replay(basic_bag, '--topics', '/t/active_faults', '/t/joint_states',
                            '--rate', '0.25')
    process.wait_for_line(r'^ftc_replay: playing ', 20.0)   # its console line: it has begun
    time.sleep(0.5)          # the latched message (t = 0 of the bag) is out; 7.5 s left
    late = receive(graph, JointState, '/t/joint_states')
    got = graph.wait_for_message(ActiveFaults, '/t/active_faults', timeout=5.0,
                                 qos_profile=qos.LATCHED)
    assert got == active_faults(START_NS)
    assert process.alive(), 'the replay ended before the late subscriber joined'
    finish(process)
    assert late and int(late[0][1].position[0]) > 0     # it was late for the volatile topic


def test_damaged_chunk_stops_the_replay_with_exit_1(tmp_path):
    """A bag whose summary is fine but one chunk is damaged (CRC): summary, then exit 1."""
    bag = write_bag(tmp_path / 'bag', [
        ('/t/joint_states', 'sensor_msgs/msg/JointState', VOLATILE,
         [(k * MS, joint_state(k, k * MS)) for k in range(50)])])
    mcap = bag / 'bag_0.mcap'
    data = bytearray(mcap.read_bytes())
    from mcap.reader import make_reader
    with open(mcap, 'rb') as f:
        chunk = make_reader(f).get_summary().chunk_indexes[0]
    data[chunk.chunk_start_offset + chunk.chunk_length // 2] ^= 0xFF
    mcap.write_bytes(bytes(data))
    with reserve_domain() as domain:
        result = subprocess.run([sys.executable, str(SCRIPT), str(bag), '--rate', '10'],
                                env=graph_environment(domain.id), capture_output=True,
                                text=True, timeout=30)
    assert result.returncode == 1, result.stdout + result.stderr
    assert 'ftc_replay: stopped by a damaged bag' in result.stdout
    assert 'damaged bag' in result.stderr


# ---------------------------------------------------------------------------------------------
# Bad input: one line on stderr, exit code 2


def _truncated(tmp_path, basic_bag):
    mcap = basic_bag / 'basic_0.mcap'
    mcap.write_bytes(mcap.read_bytes()[:-4000])
    return basic_bag


def _garbage(tmp_path, basic_bag):
    (basic_bag / 'basic_0.mcap').write_bytes(b'not an mcap file at all' * 10)
    return basic_bag


@pytest.mark.parametrize('make, args, needle', [
    (lambda tmp, bag: tmp / 'missing', [], 'no such bag'),
    (_truncated, [], 'MCAP file'),
    (_garbage, [], 'not an MCAP file'),
    (lambda tmp, bag: tmp / 'basic', ['--topics', '/nope'], '/nope not in the bag'),
    (lambda tmp, bag: tmp / 'basic', ['--rate', '0'], 'rate: must be'),
    (lambda tmp, bag: tmp / 'basic', ['--rate', 'fast'], "not a number: 'fast'"),
    (lambda tmp, bag: tmp / 'basic', ['--start-offset', '3'], 'past the end of the bag'),
], ids=['missing', 'truncated', 'garbage', 'unknown-topic', 'rate-0', 'rate-text',
        'offset-past-end'])
def test_bad_input_exits_2_with_one_line(tmp_path, basic_bag, make, args, needle):
    bag = make(tmp_path, basic_bag)
    with reserve_domain() as domain:
        result = subprocess.run([sys.executable, str(SCRIPT), str(bag), *args],
                                env=graph_environment(domain.id), capture_output=True,
                                text=True, timeout=30)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, result.stdout + result.stderr
    assert len(lines) == 1 and needle in lines[0], result.stderr


# ---------------------------------------------------------------------------------------------
# The use case: rerun the ESO on a recorded run with other gains, record the new estimates


def _run_bag(tmp_path, steps):
    """A recorded run as the graph writes it: /joint_states of steps 0..steps-1 (step 0 sent
    three times, as the driver resends the step it waits on), the original /ftc/fault_estimate
    (which the rerun must not see) and /clock."""
    t = np.arange(steps) * 0.002
    q = np.stack([0.3 * np.sin(2 * np.pi * 0.5 * t), 0.2 * np.sin(2 * np.pi * t),
                  -0.1 * np.cos(2 * np.pi * 1.5 * t)], axis=1)
    effort = np.stack([5.0 + 2.0 * np.sin(2 * np.pi * t), 20.0 * np.cos(np.pi * t),
                       3.0 * np.ones_like(t)], axis=1)
    states, originals = [], []
    for k in [0, 0, 0] + list(range(1, steps)):
        ns = k * 2 * MS
        msg = JointState(name=JOINTS, position=q[k].tolist(), velocity=[0.0] * 3,
                         effort=effort[k].tolist())
        msg.header.stamp = time_msg(ns)
        states.append((ns, msg))
        originals.append((ns, estimate(k, ns)))
    clocks = [(k * 2 * MS, Clock(clock=time_msg(k * 2 * MS))) for k in range(steps)]
    write_bag(tmp_path / 'run', [
        ('/joint_states', 'sensor_msgs/msg/JointState', VOLATILE, states),
        ('/ftc/fault_estimate', 'ftc_interfaces/msg/FaultEstimate', VOLATILE, originals),
        ('/clock', 'rosgraph_msgs/msg/Clock', VOLATILE, clocks)])
    return tmp_path / 'run', [msg for _, msg in states]


def _offline_estimates(states, v):
    """What the observer computes for these joint states (its core, as the node calls it)."""
    from ftc_core.fault_observer import FaultObserver
    from ftc_core.gains import EsoGains, load_preset
    from ftc_core.robot_model import load_robot
    model = load_robot()
    preset = load_preset('paper_experiment', model.n)
    gains = EsoGains.create(model.n, preset.eso.alpha, preset.eso.eps, v)
    observer = FaultObserver(model, gains, preset.detection, 0.002)
    out, last = [], None
    for msg in states:
        k = stamps.stamp_step(msg.header.stamp, 2 * MS)
        if k != last:
            last = k
            est = observer.update(k, k * 0.002, np.array(msg.position), np.array(msg.effort))
        out.append(est.phi_hat_filtered)
    return np.array(out)


def test_eso_rerun_with_other_gains_records_one_estimate_per_joint_state(start_graph, tmp_path):
    from rosbags.highlevel import AnyReader
    bag, states = _run_bag(tmp_path, 300)
    new_bag = tmp_path / 'rerun'
    graph = start_graph(nodes=('observer', 'recorder'), params={
        'observer': {'eso.v': 0.2},
        # topic_regex, not topics: the recorder refuses a list for 'topics' (declared with
        # default [], which rclpy types as a byte array).
        'recorder': {'output': str(new_bag), 'topic_regex': '/ftc/fault_estimate'}})
    graph.wait_ready(60.0)
    graph.wait_recording(['/ftc/fault_estimate'], timeout=30.0)   # the recorder's ~/flush
    seen = graph.collect(FaultEstimate, '/ftc/fault_estimate', RECEIVE)
    # /clock has two subscribers (observer and recorder run on sim time): wait for both, or
    # the recorder may log everything at time 0 (seen: its participant discovered late).
    process = ManagedProcess('replay', [sys.executable, str(SCRIPT), str(bag), '--clock',
                                        '--topics', '/joint_states',
                                        '--wait-for-subscribers', '20',
                                        '--min-subscribers', '/clock:=2'],
                             graph_environment(graph.domain.id))
    try:
        summary = finish(process)
    finally:
        stop_all([process])
    assert summary['messages'] == {'/joint_states': len(states)}
    wait_until(lambda: len(seen) >= len(states), 10.0,
               f'{len(states)} estimates from the observer ({len(seen)} came)')
    wait_until(lambda: graph.flush_recorder().messages.get('/ftc/fault_estimate', 0)
               >= len(states), 10.0, f'{len(states)} estimates in the bag')
    assert graph.processes['recorder'].stop() == 0
    with AnyReader([new_bag]) as reader:
        recorded = [(t, reader.deserialize(raw, con.msgtype))
                    for con, t, raw in reader.messages()]
    # One estimate per replayed joint state, in order, none of the original ones.
    assert len(recorded) == len(states)
    assert [int(m.step) for _, m in recorded] == \
        [stamps.stamp_step(s.header.stamp, 2 * MS) for s in states]
    filtered = np.array([m.phi_hat_filtered for _, m in recorded])
    assert not (filtered == 999.0).any()
    # They are the new gains' estimates (v = 0.2), not the preset's.
    np.testing.assert_allclose(filtered, _offline_estimates(states, 0.2), rtol=1e-9, atol=1e-9)
    from ftc_core.gains import load_preset
    preset_v = load_preset('paper_experiment', 3).eso.v
    assert preset_v != 0.2
    assert not np.allclose(filtered, _offline_estimates(states, preset_v), rtol=1e-3, atol=1e-6)
    # The recorder ran on the replayed /clock: its log times are the bag's graph times.
    log_times = [t for t, _ in recorded]
    assert max(log_times) > 0.5 * 0.6 * NS and max(log_times) <= 300 * 2 * MS
