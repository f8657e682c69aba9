"""The recorder (ftc_recorder): rosbag2 MCAP bags that rosbags and mcap(+mcap_ros2) read back.

Unit tests of the bag package ftc_bag (no DDS) and process tests: the recorder node and a
throwaway publisher (recorder_publisher.py) in separate processes on a private ROS domain,
stopped with SIGTERM / SIGINT (counts and values compared) and with SIGKILL (recover); and the
recorder's ~/flush service through fara_bringup.graph.Graph (its counts against the bag read while
the recorder runs and after it stops).
"""
import fcntl
import io
import json
import math
import os
import random
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest
import yaml

from ftc_bag.layout import BagError
from ftc_bag.metadata import decode_run_metadata, run_metadata
from ftc_bag.qos import qos_dict, subscription_qos
from ftc_bag.recovery import recover
from ftc_bag.topics import TopicFilter
from ftc_bag.type_registry import TypeCatalog
from ftc_bag.writing import BagWriter
from ftc_ros_common import diagnostics

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent
CONFIG = REPO / 'ros2_ws/src/ftc_recorder/config/ftc_recorder.yaml'
PUBLISHER = HERE / 'recorder_publisher.py'
DT_NS = 2_000_000
START_STEP = 1000
CONTROL_QOS = qos_dict('keep_last', 50, 'reliable', 'volatile')


# ---------------------------------------------------------------------------------------------
# Reading a bag back, two ways

def read_rosbags(bag):
    """{topic: [(log_time, msg), ...]} and the connections, through rosbags' AnyReader."""
    from rosbags.highlevel import AnyReader
    out = {}
    with AnyReader([Path(bag)]) as reader:
        connections = {c.topic: c for c in reader.connections}
        for con, timestamp, raw in reader.messages():
            out.setdefault(con.topic, []).append((timestamp, reader.deserialize(raw, con.msgtype)))
    return out, connections


def read_mcap(bag):
    """{topic: [(log_time, msg)]}, summary, metadata records, header via mcap + mcap_ros2."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    path = Path(bag) / f'{Path(bag).name}_0.mcap'
    out = {}
    with open(path, 'rb') as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        summary = reader.get_summary()
        records = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        for _schema, channel, message, decoded in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append((message.log_time, decoded))
    return out, summary, records, header


def validate_crcs(bag):
    from mcap.stream_reader import StreamReader
    path = Path(bag) / f'{Path(bag).name}_0.mcap'
    with open(path, 'rb') as f:
        return sum(1 for _ in StreamReader(f, validate_crcs=True).records)


def metadata_yaml(bag):
    return yaml.safe_load((Path(bag) / 'metadata.yaml').read_text())['rosbag2_bagfile_information']


# ---------------------------------------------------------------------------------------------
# ftc_bag, no DDS

def js_bytes(k):
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    msg = JointState(name=['a', 'b', 'c'], position=[float(k), 1.0, 2.0], velocity=[0.0] * 3,
                     effort=[1.0, 2.0, 3.0])
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * DT_NS, 1_000_000_000)
    return serialize_message(msg)


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def write_bag(path, count, chunk_every=100, preset='none'):
    """A bag of `count` JointState messages, a chunk closed every `chunk_every` messages."""
    clock = FakeClock()
    writer = BagWriter(path, storage_preset=preset, chunk_interval=1.0, clock=clock)
    writer.open()
    writer.add_metadata('ftc_run', run_metadata({'scenario': 'unit', 'gains': {'k': [1, 2]}}))
    cid = writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [CONTROL_QOS])
    for k in range(count):
        if k and k % chunk_every == 0:
            clock.t += 1.0          # the next write closes the chunk (time-based)
        writer.write(cid, k * DT_NS, js_bytes(k))
    return writer


def test_refuses_existing_bag(tmp_path):
    (tmp_path / 'bag').mkdir()
    with pytest.raises(BagError, match='already exists'):
        BagWriter(tmp_path / 'bag').open()


def test_metadata_yaml_exists_from_the_start_and_counts_at_the_end(tmp_path):
    writer = write_bag(tmp_path / 'bag', 250)
    assert metadata_yaml(tmp_path / 'bag')['message_count'] == 0
    writer.close()
    info = metadata_yaml(tmp_path / 'bag')
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['relative_file_paths'] == ['bag_0.mcap']
    assert info['message_count'] == 250
    assert info['topics_with_message_count'][0]['message_count'] == 250
    assert info['custom_data'] == {}
    assert info['duration']['nanoseconds'] == 249 * DT_NS


@pytest.mark.parametrize('preset', ['none', 'zstd_fast'])
def test_clean_bag_reads_with_rosbags_and_mcap(tmp_path, preset):
    write_bag(tmp_path / 'bag', 250, preset=preset).close()
    msgs, connections = read_rosbags(tmp_path / 'bag')
    assert [int(m.position[0]) for _, m in msgs['/joint_states']] == list(range(250))
    con = connections['/joint_states']
    assert con.msgtype == 'sensor_msgs/msg/JointState' and con.msgcount == 250
    assert con.ext.offered_qos_profiles[0].depth == 50
    decoded, summary, records, header = read_mcap(tmp_path / 'bag')
    assert header.profile == 'ros2'
    assert [int(m.position[0]) for _, m in decoded['/joint_states']] == list(range(250))
    assert summary.statistics.message_count == 250
    assert len(summary.chunk_indexes) == 3          # closed by time at 100 and 200
    schema = next(iter(summary.schemas.values()))
    assert schema.encoding == 'ros2msg' and schema.name == 'sensor_msgs/msg/JointState'
    assert '\n' + '=' * 80 + '\nMSG: std_msgs/Header\n' in schema.data.decode()
    channel = next(iter(summary.channels.values()))
    assert channel.message_encoding == 'cdr'
    assert yaml.safe_load(channel.metadata['offered_qos_profiles'])[0]['reliability'] == 'reliable'
    assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
    assert yaml.safe_load(records['rosbag2']['serialized_metadata'])['message_count'] == 250
    assert json.loads(records['ftc_run']['gains']) == {'k': [1, 2]}
    assert validate_crcs(tmp_path / 'bag') > 250


def test_recover_keeps_every_closed_chunk_wherever_the_file_is_cut(tmp_path):
    writer = write_bag(tmp_path / 'whole', 450)
    writer.flush()                                   # 5 chunks on disk: 0-99, ..., 400-449
    data = writer.mcap_path.read_bytes()             # no summary, no footer: a killed run
    chunks = [(ci.chunk_start_offset + ci.chunk_length, ci.message_end_time // DT_NS + 1)
              for ci in writer._writer._chunk_indexes]   # (end offset, messages up to it)
    ends = sorted(end for end, _ in chunks)
    assert len(chunks) == 5
    for cut in [len(data), len(data) - 1, ends[2] + 5, ends[2], ends[0] - 3, 200]:
        bag = tmp_path / f'cut{cut}'
        bag.mkdir()
        (bag / f'cut{cut}_0.mcap').write_bytes(data[:cut])
        with pytest.raises(Exception):               # an unfinished file: rosbags refuses it
            read_rosbags(bag)
        report = recover(bag)
        kept = max([count for end, count in chunks if end <= cut], default=0)
        assert report.messages == kept and not report.complete
        msgs, _ = read_rosbags(bag)
        assert [int(m.position[0]) for _, m in msgs.get('/joint_states', [])] == list(range(kept))
        assert metadata_yaml(bag)['message_count'] == kept
        if kept:
            _decoded, summary, records, _ = read_mcap(bag)
            assert summary.statistics.message_count == kept
            assert records['ftc_run']['scenario'] == 'unit'
    writer.close()
    assert recover(tmp_path / 'whole').complete      # a whole bag: only metadata.yaml rebuilt


def test_subscription_qos_follows_the_publishers():
    latched = qos_dict('keep_last', 1, 'reliable', 'transient_local')
    best = qos_dict('keep_last', 1, 'best_effort', 'volatile')
    assert subscription_qos([CONTROL_QOS]) == ('reliable', 'volatile')
    assert subscription_qos([latched]) == ('reliable', 'transient_local')
    assert subscription_qos([latched, CONTROL_QOS]) == ('reliable', 'volatile')
    assert subscription_qos([CONTROL_QOS, best]) == ('best_effort', 'volatile')


def test_topic_filter():
    everything = TopicFilter()
    assert everything.wants('/joint_states') and not everything.wants('/a/_hidden')
    listed = TopicFilter(topics=('joint_states',), regex='/ftc/.*', exclude='/ftc/controller_state')
    assert listed.wants('/joint_states') and listed.wants('/ftc/fault_estimate')
    assert not listed.wants('/ftc/controller_state') and not listed.wants('/clock')


def test_run_metadata():
    record = run_metadata('{"scenario": "exp", "gains": {"c": 2.0}}', start=5, topics=['/a'])
    assert record == {'start': '5', 'topics': '["/a"]', 'scenario': 'exp',
                      'gains': '{"c": 2.0}'}
    assert decode_run_metadata(record)['gains'] == {'c': 2.0}
    with pytest.raises(ValueError, match='JSON object'):
        run_metadata('[1, 2]')
    with pytest.raises(ValueError, match='not valid JSON'):
        run_metadata('{scenario')


def test_catalog_knows_the_project_types():
    catalog = TypeCatalog()
    text, digest = catalog.definition('ftc_interfaces/msg/ActiveFaults')
    assert 'MSG: ftc_interfaces/FaultSpec' in text and digest.startswith('RIHS01_')
    with pytest.raises(KeyError):
        catalog.definition('no_such_pkg/msg/Nothing')


# ---------------------------------------------------------------------------------------------
# Processes: recorder node + throwaway publisher on a private domain

@pytest.fixture
def ros_env():
    """Environment with a private ROS domain in 150-230 (flock as fara_bringup.domain does)."""
    lock_dir = Path(tempfile.gettempdir()) / 'fara_ftc_domains'
    lock_dir.mkdir(exist_ok=True)
    ids = list(range(150, 231))
    random.shuffle(ids)
    for domain in ids:
        handle = open(lock_dir / f'{domain}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        env = dict(os.environ, ROS_DOMAIN_ID=str(domain),
                   ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
        yield env
        handle.close()
        return
    pytest.skip('no free ROS domain in 150-230')


class Process:
    def __init__(self, argv, env, log):
        self.log = Path(log)
        self._out = open(self.log, 'w')
        self.popen = subprocess.Popen(argv, env=env, stdin=subprocess.DEVNULL, stdout=self._out,
                                      stderr=subprocess.STDOUT, start_new_session=True)

    def text(self):
        return self.log.read_text()

    def wait_for(self, needle, timeout):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if needle in self.text():
                return
            if self.popen.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f'{needle!r} not seen in {self.log}:\n{self.text()[-2000:]}')

    def stop(self, sig=signal.SIGTERM, timeout=15):
        if self.popen.poll() is None:
            self.popen.send_signal(sig)
        try:
            return self.popen.wait(timeout)
        finally:
            if self.popen.poll() is None:
                self.popen.kill()
                self.popen.wait()
            self._out.close()


def start_recorder(tmp_path, env, bag, *params):
    argv = [sys.executable, '-m', 'ftc_recorder.recorder_node', '--ros-args', '--params-file',
            str(CONFIG), '-p', f'output:={bag}']
    for p in params:
        argv += ['-p', p]
    return Process(argv, env, tmp_path / f'{Path(bag).name}_recorder.log')


def start_publisher(tmp_path, env, *args):
    return Process([sys.executable, str(PUBLISHER), *map(str, args)], env,
                   tmp_path / 'publisher.log')


def publisher_summary(publisher):
    lines = [ln for ln in publisher.text().splitlines() if ln.startswith('{')]
    assert lines, publisher.text()
    return json.loads(lines[-1])


RUN_METADATA = {'scenario': 'exp_single_fault', 'controller': 'aftc_ssmc',
                'gains': {'preset': 'paper_experiment'}, 'clock_mode': 'lockstep',
                'version': '0.1.0'}


def check_full_bag(bag, n, burst, summary):
    """Counts and values of every topic the publisher wrote, through both readers."""
    expected = {'/test/joint_states_500hz': n, '/test/fault_estimate': n,
                '/test/joint_states_burst': burst, '/test/active_faults': 1, '/clock': n + 1}
    msgs, connections = read_rosbags(bag)
    decoded, mcap_summary, records, header = read_mcap(bag)
    info = metadata_yaml(bag)
    yaml_counts = {t['topic_metadata']['name']: t['message_count']
                   for t in info['topics_with_message_count']}
    counts_by_channel = mcap_summary.statistics.channel_message_counts
    mcap_counts = {c.topic: counts_by_channel.get(cid, 0)
                   for cid, c in mcap_summary.channels.items()}
    for topic, count in expected.items():
        assert len(msgs[topic]) == count, (topic, len(msgs[topic]), count)
        assert len(decoded[topic]) == count, topic
        assert yaml_counts[topic] == count and mcap_counts[topic] == count, topic
    assert info['message_count'] == sum(yaml_counts.values())
    assert info['message_count'] == mcap_summary.statistics.message_count

    # values, through rosbags and through mcap_ros2
    for reader in (msgs, decoded):
        states = sorted(reader['/test/joint_states_500hz'], key=lambda x: x[1].position[0])
        assert [int(m.position[0]) for _, m in states] == list(range(n))
        for k, (_, m) in enumerate(states):
            assert m.header.stamp.sec * 10**9 + m.header.stamp.nanosec == (START_STEP + k) * DT_NS
            assert list(m.name) == ['joint_1', 'joint_2', 'joint_3']
            assert list(m.effort) == [1.0, -2.0, k * 1e-3]
        estimates = sorted(reader['/test/fault_estimate'], key=lambda x: x[1].step)
        assert [m.step for _, m in estimates] == [START_STEP + k for k in range(n)]
        last = estimates[-1][1]
        assert list(last.detected) == [False, True, False] and last.isolated_joint == 1
        assert math.isnan(last.detection_time[0]) and last.detection_time[1] == 1.5
        assert sorted(int(m.position[0]) for _, m in reader['/test/joint_states_burst']) \
            == list(range(burst))
        (_, latched), = reader['/test/active_faults']
        assert latched.faults[0].id == 7 and latched.faults[0].amplitude == 3.5

    # log_time is graph time: the /clock the publisher drove, not the wall clock
    first, last = START_STEP * DT_NS, (START_STEP + n - 1) * DT_NS
    times = [t for t, _ in msgs['/test/joint_states_500hz']]
    assert all(first <= t <= last for t in times)
    lags = sorted(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec - t
                  for t, m in msgs['/test/joint_states_500hz'])
    assert abs(lags[len(lags) // 2]) <= 2 * DT_NS

    # format: rosbag2's MCAP layout
    assert header.profile == 'ros2'
    for cid, channel in mcap_summary.channels.items():
        schema = mcap_summary.schemas[channel.schema_id]
        assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
        assert 'offered_qos_profiles' in channel.metadata
        assert channel.metadata['topic_type_hash'] == connections[channel.topic].digest
    qos_of = {c.topic: yaml.safe_load(c.metadata['offered_qos_profiles'])[0]
              for c in mcap_summary.channels.values()}
    # DDS discovery carries no history and depth (rmw reports 'unknown', 0), as in rosbag2
    assert qos_of['/test/joint_states_500hz']['reliability'] == 'reliable'
    assert qos_of['/test/joint_states_500hz']['durability'] == 'volatile'
    assert qos_of['/test/active_faults']['durability'] == 'transient_local'
    assert set(records) >= {'rosbag2', 'ftc_run', 'ftc_recording'}
    rosbag2 = yaml.safe_load(records['rosbag2']['serialized_metadata'])
    assert rosbag2['message_count'] == info['message_count']
    run = decode_run_metadata(records['ftc_run'])
    assert {k: run[k] for k in RUN_METADATA} == RUN_METADATA
    assert run['recorder_start_wall_ns'] > 0 and run['use_sim_time'] is True
    assert info['custom_data']['scenario'] == 'exp_single_fault'
    assert validate_crcs(bag) > 0


@pytest.mark.timeout(150)
@pytest.mark.parametrize('sig', [signal.SIGTERM, signal.SIGINT], ids=['SIGTERM', 'SIGINT'])
def test_every_message_recorded_and_finalised_on_signal(start_graph, tmp_path, sig):
    from fara_bringup.domain import graph_environment
    n = 1000 if sig == signal.SIGTERM else 300
    bag = tmp_path / 'bag'
    graph = start_graph(nodes=('recorder',), params={'recorder': {
        'output': str(bag), 'topic_regex': '/test/.*|/clock',
        'metadata': json.dumps(RUN_METADATA)}})
    graph.wait_ready(timeout=60)
    publisher = start_publisher(tmp_path, graph_environment(graph.domain.id), '--count', n,
                                '--burst-count', n, '--start-step', START_STEP)
    try:
        assert publisher.popen.wait(90) == 0, publisher.text()
    finally:
        publisher.stop()
    summary = publisher_summary(publisher)
    assert summary['acked'], summary
    # Acked = in the recorder's reader queues: wait until its diagnostics count every message
    # written (n each of states and estimates, n + 1 clocks, the burst, the active faults); the
    # open chunk is still open when the signal comes.
    total = 3 * n + 1 + n + 1
    graph.wait_for_diagnostic('ftc_recorder: bag',
                              lambda st: int(diagnostics.values(st)['messages']) >= total, timeout=20)
    recorder = graph.processes['recorder']
    recorder.send(sig)
    assert recorder.popen.wait(15) == 0, recorder.output()
    assert (bag / 'metadata.yaml').is_file(), 'the recorder did not finalise the bag'
    check_full_bag(bag, n, n, summary)
    print(f"\nburst of {n} at {summary['burst_rate']:.0f} msg/s recorded completely")


@pytest.mark.timeout(150)
def test_sigkill_leaves_every_closed_chunk_recoverable(tmp_path, ros_env):
    n = 2500                                          # 5 s at 500 Hz
    bag = tmp_path / 'bag'
    recorder = start_recorder(tmp_path, ros_env, bag)
    publisher = None
    try:
        recorder.wait_for('recording to', 30)
        publisher = start_publisher(tmp_path, ros_env, '--count', n, '--burst-count', 0,
                                    '--start-step', START_STEP)
        publisher.wait_for('matched', 60)
        time.sleep(3.0)
        killed_at = time.time()
        recorder.stop(signal.SIGKILL)
        assert publisher.popen.wait(60) == 0, publisher.text()
        summary = publisher_summary(publisher)
    finally:
        recorder.stop(signal.SIGKILL)
        if publisher is not None:
            publisher.stop(signal.SIGTERM)
    assert (bag / 'metadata.yaml').is_file()          # there from the start
    report = recover(bag)
    assert not report.complete and report.messages > 0
    msgs, _ = read_rosbags(bag)
    decoded, mcap_summary, records, _ = read_mcap(bag)
    positions = sorted(int(m.position[0]) for _, m in msgs['/test/joint_states_500hz'])
    assert positions == list(range(len(positions)))   # a prefix: nothing missing inside
    published_before_kill = (killed_at - summary['start_wall']) / (DT_NS * 1e-9)
    older_than_1s = published_before_kill - 1.0 / (DT_NS * 1e-9)
    print(f'\nkilled after ~{published_before_kill:.0f} steps; recovered {len(positions)} '
          f'(required >= {older_than_1s - 150:.0f}); {report.chunks} chunks, '
          f'{report.dropped_bytes} bytes dropped')
    assert len(positions) >= older_than_1s - 150      # 0.3 s of slack for the recorder's lag
    assert len(decoded['/test/joint_states_500hz']) == len(positions)
    assert metadata_yaml(bag)['message_count'] == mcap_summary.statistics.message_count
    assert 'ftc_run' in records
    shutil.rmtree(bag)


@pytest.mark.timeout(60)
@pytest.mark.parametrize('param, needle', [
    (None, 'output:'),
    ("metadata:='{not json'", 'metadata:'),
    ('storage_preset:=fastest', 'storage_preset:'),
    ('chunk_interval:=0.0', 'chunk_interval:'),
    ("topics:=['bad name!']", "topics: 'bad name!' is not a topic name"),
    ('take_period:=0.0', 'take_period: must be > 0 s'),
    ('take_period:=1.0', 'take_period: 1.0 s of a topic at up to 2000 messages/s'),
])
def test_bad_configuration_exits_2(tmp_path, ros_env, param, needle):
    bag = tmp_path / 'bag'
    if param is None:
        bag.mkdir()                                   # an existing bag is never overwritten
    params = [param] if param else []
    recorder = start_recorder(tmp_path, ros_env, bag, *params)
    assert recorder.popen.wait(30) == 2, recorder.text()
    recorder.stop()
    assert f'configuration error: {needle}' in recorder.text(), recorder.text()
    assert param is None or not bag.exists()


# ---------------------------------------------------------------------------------------------
# ~/flush (ftc_interfaces/FlushRecording), through fara_bringup.graph.Graph

TEST_TOPICS = ('/test/joint_states_500hz', '/test/fault_estimate', '/test/joint_states_burst',
               '/test/active_faults')


def read_unfinished_mcap(bag):
    """{topic: [Message]} of every complete record of a bag that is still being written (no
    summary or footer yet), through mcap's StreamReader, chunk CRCs checked."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader
    data = (Path(bag) / f'{Path(bag).name}_0.mcap').read_bytes()
    channels, out = {}, {}
    try:
        for record in StreamReader(io.BytesIO(data), validate_crcs=True).records:
            if isinstance(record, Channel):
                channels[record.id] = record.topic
                out.setdefault(record.topic, [])
            elif isinstance(record, Message):
                out[channels[record.channel_id]].append(record)
    except EndOfFile:
        pass                       # the end of what is written so far
    return out


@pytest.mark.timeout(150)
def test_flush_answers_with_what_a_reader_of_the_bag_then_finds(start_graph, tmp_path):
    from fara_bringup.domain import graph_environment
    from fara_bringup.harness import wait_until
    n = 1000
    bag = tmp_path / 'bag'
    # Chunks closed by time only once a minute: what the file holds below is the flush's doing.
    graph = start_graph(nodes=('recorder',), params={'recorder': {
        'output': str(bag), 'topic_regex': '/test/.*', 'chunk_interval': 60.0}})
    graph.wait_ready(timeout=60)
    with pytest.raises(TimeoutError, match=r'/test/nobody \(not recorded\)'):
        graph.wait_recording(('/test/nobody',), timeout=1.0)
    env = dict(graph_environment(graph.domain.id), PYTHONUNBUFFERED='1')
    publisher = start_publisher(tmp_path, env, '--count', n, '--burst-count', n,
                                '--start-step', START_STEP)
    try:
        # The publisher starts once every topic is matched (then 0.5 s), so this comes first.
        before = graph.wait_recording(TEST_TOPICS, timeout=60)
        assert {t: before.publishers[t] for t in TEST_TOPICS} == dict.fromkeys(TEST_TOPICS, 1)
        assert publisher.popen.wait(90) == 0, publisher.text()
    finally:
        publisher.stop()
    summary = publisher_summary(publisher)
    assert summary['acked'], summary
    # Acked = in the recorder's reader queues, maybe not taken yet: the flush writes them first.
    flushed = graph.flush_recorder()
    expected = {'/test/joint_states_500hz': n, '/test/fault_estimate': n,
                '/test/joint_states_burst': n, '/test/active_faults': 1}
    assert flushed.messages == expected
    assert flushed.message_count == sum(expected.values())
    assert flushed.last_stamp_ns == {'/test/joint_states_500hz': (START_STEP + n - 1) * DT_NS,
                                     '/test/fault_estimate': (START_STEP + n - 1) * DT_NS,
                                     '/test/joint_states_burst': (START_STEP + n) * DT_NS,
                                     '/test/active_faults': START_STEP * DT_NS}

    # The file as it is now, the recorder still running, holds exactly those messages.
    live = read_unfinished_mcap(bag)
    assert {t: len(messages) for t, messages in live.items()} == expected
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    assert sorted(int(deserialize_message(m.data, JointState).position[0])
                  for m in live['/test/joint_states_burst']) == list(range(n))

    # The publisher has gone: its topics stay recorded, with no publisher matched.
    def unmatched():
        recording = graph.flush_recorder()
        return recording if not any(recording.publishers.values()) else None
    after = wait_until(unmatched, 20, 'the recorder to see the publisher gone')
    assert after.publishers == dict.fromkeys(TEST_TOPICS, 0)
    assert after.messages == expected

    # A burst from the test process, acknowledged (= in the recorder's reader queue) while the
    # recorder still writes its backlog: the flush right after counts every message.
    from rclpy.duration import Duration
    burst = graph.publisher(JointState, '/test/probe_burst')   # once the recorder subscribed
    for k in range(n):
        burst.publish(JointState(position=[float(k)]))
    assert burst.wait_for_all_acked(Duration(seconds=10.0))
    expected['/test/probe_burst'] = n
    assert graph.flush_recorder().messages == expected

    # And the finished bag holds the same.
    assert graph.processes['recorder'].stop() == 0
    msgs, _connections = read_rosbags(bag)
    assert {t: len(m) for t, m in msgs.items()} == expected
    assert {t['topic_metadata']['name']: t['message_count']
            for t in metadata_yaml(bag)['topics_with_message_count']} == expected
