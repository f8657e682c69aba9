"""Bad input to the running graph: a clear error, the loop keeps stepping, nothing recorded is lost.

- Torque commands the test publishes on /joint_torque_command (NaN, Inf, wrong length, unknown
  joint): counted in DriverStatus.rejected_commands, named in the driver's /diagnostics
  (last_rejection) and log, the loop steps on, and the recorder's bag holds every /joint_states
  step the driver published.
- Fault requests the injector must refuse, and SetController requests the controller must
  refuse (unknown law, unknown preset, a preset whose sampled closed loop is unstable at 2 ms):
  success false with the reason, nothing changed, the loop steps on. These share one graph.
- Start-up: a node given a parameter set it cannot run with, or a malformed parameter file,
  exits 2 with one line, no traceback. A start request naming more subscriptions than the driver
  has matched, or a topic it does not publish, is refused with the reason and the run stays held.

Theorem 2 (k3 > kappa) cannot be violated through the graph: the controller takes gain presets by
name from ftc_core/presets/gains.yaml only (no preset-file parameter, no gain overrides), and both
presets there satisfy it; its refusal is covered by tests/core/test_gains.py. The run-time
refusal tested here is the other gain check of the same path, the sampled closed loop
(Controller.check): paper_simulation is unstable at dt = 2 ms on this arm.
"""
import copy
import math
import re
import signal
import threading

import pytest
import yaml
from sensor_msgs.msg import JointState

from refusals import assert_fault_refused, keeps_stepping
from fara_bringup.harness import by_step
from ftc_core.gains import PRESETS_FILE
from ftc_interfaces.msg import ActiveFaults, ControllerState, DriverStatus, FaultSpec
from ftc_interfaces.srv import InjectFault, ListFaults, SetController, StartRun
from ftc_ros_common import diagnostics, qos
from ftc_ros_common.stamps import period_ns, step_stamp

NAMES = ['joint_1', 'joint_2', 'joint_3']
DT_NS = period_ns(0.002)
DRIVER_DIAG = 'fara_sim_driver: drive'
LOOP_DIAG = 'fara_sim_driver: loop'



# -- torque commands, with the recorder ---------------------------------------------------------

BAD_COMMANDS = [   # (case, names, effort, the driver's reason)
    ('nan', NAMES, [0.0, math.nan, 0.0], 'non-finite effort'),
    ('inf', NAMES, [math.inf, 0.0, 0.0], 'non-finite effort'),
    ('wrong length', NAMES, [1.0, 2.0], 'expected 3 efforts, got 2'),
    ('unknown joint', ['joint_1', 'joint_2', 'joint_9'], [0.0, 0.0, 0.0],
     "unknown joint name(s) ['joint_9']"),
]


@pytest.mark.timeout(90)
def test_invalid_torque_commands_are_rejected_and_nothing_recorded_is_lost(start_graph,
                                                                           tmp_path):
    bag = tmp_path / 'bag'
    graph = start_graph(clock_mode='lockstep', autostart=False,
                        nodes=('driver', 'observer', 'controller', 'injector', 'recorder'),
                        # topic_regex: the recorder refuses -p topics:=[...] (its empty default
                        # is typed BYTE_ARRAY by rclpy)
                        params={'recorder': {'output': str(bag), 'topic_regex': '/joint_states'}})
    graph.wait_ready(timeout=60)
    recorder = graph.processes['recorder']
    graph.wait_recording(['/joint_states'], timeout=20)   # the recorder's ~/flush answer
    bad = graph.publisher(JointState, '/joint_torque_command')
    graph.begin()
    keeps_stepping(graph, 'the start')
    for case, names, effort, reason in BAD_COMMANDS:
        before = graph.status
        msg = JointState(name=names, effort=effort)
        msg.header.stamp = step_stamp(before.step, DT_NS)
        bad.publish(msg)
        counted = graph.wait_for_status(
            lambda s: s.rejected_commands > before.rejected_commands, 10,
            f'the {case} command counted as rejected')
        assert counted.rejected_commands == before.rejected_commands + 1, case
        keeps_stepping(graph, f'the {case} command')
        status = graph.wait_for_diagnostic(
            DRIVER_DIAG, lambda st: reason in diagnostics.values(st).get('last_rejection', ''),
            timeout=15)
        values = diagnostics.values(status)
        assert values['rejected_commands'] == str(counted.rejected_commands), values
    assert graph.status.rejected_commands == len(BAD_COMMANDS)

    # Stop the driver (the source of every step), then let the recorder take every message.
    driver = graph.processes['driver']
    assert driver.stop() == 0
    # The run summary is the driver's own output at its end (what the benchmarks read): the
    # number of steps it published, which no message carries once it has stopped.
    summary = driver.wait_for_line(r'run summary \(lockstep\): \d+ steps', 5)
    last = int(re.search(r'(\d+) steps', summary).group(1))
    graph.wait_for_diagnostic(
        'ftc_recorder: bag', lambda st: int(dict((v.key, v.value) for v in st.values)
                                            ['messages']) >= last + 1, timeout=15)
    assert recorder.stop() == 0
    assert (bag / 'metadata.yaml').is_file(), 'the recorder did not finalise the bag'

    from rosbags.highlevel import AnyReader
    with AnyReader([bag]) as reader:
        states = [reader.deserialize(raw, con.msgtype)
                  for con, _t, raw in reader.messages()
                  if con.topic == '/joint_states']
    steps = by_step(states)
    resent = len(states) - len(steps)
    print(f'\n{len(BAD_COMMANDS)} bad commands rejected; driver published steps 0..{last}; bag: '
          f'{len(states)} /joint_states, {len(steps)} distinct steps ({resent} resent copies)')
    assert sorted(steps) == list(range(last + 1)), 'a step is missing from the bag'


# -- requests refused by the running graph (one graph for the module) ---------------------------

@pytest.fixture(scope='module')
def graph(start_module_graph):
    graph = start_module_graph(clock_mode='lockstep')
    graph.wait_ready(timeout=60)
    return graph


def fault(**fields):
    spec = dict(joint='joint_2', kind='bias', profile='constant', amplitude=5.0, start=0.0,
                duration=1.0)
    spec.update(fields)
    return FaultSpec(**spec)


@pytest.mark.timeout(60)
@pytest.mark.parametrize('request_fault, needle', [
    (fault(joint='joint_7'), 'joint_7'),
    (fault(kind='loss_of_effectiveness', amplitude=1.5), '[-1, 1]'),
    (fault(amplitude=math.nan), 'amplitude must be finite'),
    (fault(duration=-1.0), 'duration must be >= 0'),
    (fault(kind='short_circuit'), "unknown fault kind 'short_circuit'"),
], ids=['unknown joint', 'rho out of range', 'nan amplitude', 'negative duration',
        'unknown kind'])
def test_invalid_fault_request_is_refused_with_a_message(graph, request_fault, needle):
    assert_fault_refused(graph, request_fault, needle)


@pytest.mark.timeout(60)
@pytest.mark.parametrize('law, preset, needle', [
    ('bang_bang', '', "unknown controller 'bang_bang'"),
    ('aftc_smc', 'no_such_preset', "no preset 'no_such_preset'"),
    ('aftc_ssmc', 'paper_simulation', 'sampled closed loop unstable at dt = 0.002 s'),
], ids=['unknown law', 'unknown preset', 'unstable gain set'])
def test_refused_controller_switch_changes_nothing(graph, law, preset, needle):
    response = graph.call_service(SetController, '/ftc_controller/set_controller',
                                  SetController.Request(law=law, preset=preset))
    print(f'\nrefused: {response.message}')
    assert not response.success
    assert needle in response.message, response.message
    k = graph.status.step
    state = graph.wait_for_message(ControllerState, '/ftc/controller_state',
                                   lambda m: m.step > k + 10, timeout=10)
    assert state.law == 'aftc_ssmc'
    keeps_stepping(graph, 'the refused switch')


# -- start-up --------------------------------------------------------------------------------------

def config_line(process, key):
    """The one line a node that refuses its parameters prints before exit code 2: its
    documented output (docs/architecture.md, "Node conventions"), which the tests read."""
    lines = process.output().splitlines()
    assert not [ln for ln in lines if 'Traceback' in ln], process.output()
    errors = [ln for ln in lines if re.match(rf'{key}: (configuration error|invalid ROS '
                                             r'arguments or parameter file): ', ln)]
    assert len(errors) == 1, process.output()
    return errors[0]


@pytest.mark.timeout(60)
@pytest.mark.parametrize('key, params, needle', [
    ('ftc_controller', {'controller': {'preset': 'paper_simulation'}},
     'sampled closed loop unstable'),
    ('ftc_controller', {'controller': {'preset': 'no_such_preset'}}, "no preset 'no_such_preset'"),
    ('ftc_controller', {'controller': {'controller': 'bang_bang'}}, 'bang_bang'),
    ('ftc_observer', {'observer': {'eso.alpha': [1.0, 1.0, 2.0]}}, 'Hurwitz'),
    ('fara_sim_driver', {'driver': {'lockstep_watchdog_timeout': -1.0}},
     'lockstep_watchdog_timeout: must be finite and > 0 s'),
    ('fara_sim_driver', {'driver': {'clock_period': -0.01}},
     'clock_period: must be finite and >= 0 s'),
], ids=['unstable preset', 'unknown preset', 'unknown law', 'non-Hurwitz ESO override',
        'negative watchdog timeout', 'negative clock period'])
def test_node_refusing_its_parameters_exits_2_with_one_line(start_graph, key, params, needle):
    node = next(iter(params))
    graph = start_graph(nodes=(node,), params=params)
    graph.expected_exit_codes[node] = 2
    process = graph.processes[node]
    assert process.popen.wait(30) == 2, process.output()
    line = config_line(process, key)
    print(f'\n{line}')
    assert needle in line


MALFORMED = {
    'yaml syntax': 'fara_sim_driver:\n  ros__parameters:\n    dt: [0.002\n',
    'not a node mapping': '- just\n- a list\n',
}


@pytest.mark.timeout(60)
@pytest.mark.parametrize('case', sorted(MALFORMED))
def test_malformed_parameter_file_exits_2_with_one_line(start_graph, tmp_path, case):
    path = tmp_path / 'fara_sim_driver.yaml'
    path.write_text(MALFORMED[case])
    graph = start_graph(nodes=('driver',), params_files={'driver': str(path)})
    graph.expected_exit_codes['driver'] = 2
    process = graph.processes['driver']
    assert process.popen.wait(30) == 2, process.output()
    line = config_line(process, 'fara_sim_driver')
    print(f'\n{line}')
    assert 'invalid ROS arguments or parameter file' in line


@pytest.mark.timeout(60)
def test_unknown_parameter_in_a_file_exits_2_naming_it(start_graph, tmp_path):
    path = tmp_path / 'ftc_controller.yaml'
    path.write_text('ftc_controller:\n  ros__parameters:\n    contoller: aftc_smc\n')
    graph = start_graph(nodes=('controller',), params_files={'controller': str(path)})
    graph.expected_exit_codes['controller'] = 2
    process = graph.processes['controller']
    assert process.popen.wait(30) == 2, process.output()
    line = config_line(process, 'ftc_controller')
    print(f'\n{line}')
    assert 'unknown parameter(s) contoller' in line


def theorem2_violating_presets(tmp_path):
    """The project's presets plus one whose AFTC-SSMC gains have k3 <= kappa (Theorem 2)."""
    presets = yaml.safe_load(PRESETS_FILE.read_text())
    bad = copy.deepcopy(presets['paper_experiment'])
    bad['controllers']['aftc_ssmc']['kappa'] = 40.0      # k3 = 30
    presets['theorem2_violated'] = bad
    path = tmp_path / 'gains.yaml'
    path.write_text(yaml.safe_dump(presets))
    return path


@pytest.mark.timeout(60)
def test_gain_set_violating_theorem_2_is_refused_at_start_up(start_graph, tmp_path):
    path = theorem2_violating_presets(tmp_path)
    graph = start_graph(nodes=('controller',), params={'controller': {
        'presets_file': str(path), 'preset': 'theorem2_violated', 'controller': 'aftc_ssmc'}})
    graph.expected_exit_codes['controller'] = 2
    process = graph.processes['controller']
    assert process.popen.wait(30) == 2, process.output()
    line = config_line(process, 'ftc_controller')
    print(f'\n{line}')
    assert 'Theorem 2: k3 > kappa' in line


@pytest.mark.timeout(90)
def test_gain_set_violating_theorem_2_is_refused_at_run_time(start_graph, tmp_path):
    path = theorem2_violating_presets(tmp_path)
    graph = start_graph(clock_mode='lockstep', params={'controller': {'presets_file': str(path)}})
    graph.wait_ready(timeout=60)
    response = graph.call_service(SetController, '/ftc_controller/set_controller',
                                  SetController.Request(law='aftc_ssmc',
                                                        preset='theorem2_violated'))
    print(f'\nrefused: {response.message}')
    assert not response.success
    assert 'Theorem 2: k3 > kappa' in response.message
    keeps_stepping(graph, 'the refused gain set')


# -- well-formed but hostile joint states --------------------------------------------------------

@pytest.mark.timeout(90)
@pytest.mark.parametrize('offset', [10_000_000, 300])
def test_a_forged_joint_state_stamp_does_not_take_over_or_freeze_the_loop(start_graph, offset):
    """A /joint_states message stamped far ahead (a loop fault, ignored) or inside the gate's
    window (taken, then given up once 10 real states came: in lockstep the driver's resends and,
    after its 1 s watchdog, its braked steps) must not stop the loop: the driver keeps stepping
    with its brakes released and the controller answers the real steps."""
    graph = start_graph(clock_mode='lockstep', autostart=False)
    graph.wait_ready(timeout=60)
    forger = graph.publisher(JointState, '/joint_states', subscribers=2)
    graph.begin()
    keeps_stepping(graph, 'the start')
    before = graph.status
    forged = JointState(name=NAMES, position=[0.0] * 3, velocity=[0.0] * 3, effort=[0.0] * 3)
    forged.header.stamp = step_stamp(before.step + offset, DT_NS)
    forger.publish(forged)
    keeps_stepping(graph, f'a state forged at step {before.step + offset}', steps=1000)
    after = graph.status
    assert not after.brakes_engaged
    braked = after.missed_cycles - before.missed_cycles
    if offset > 500:     # beyond the gate's window: ignored, nothing happens
        assert braked == 0, f'{braked} braked periods after a far-future state'
    else:                # taken, until 10 real states (resent, or braked steps) give it up
        assert braked <= 50, f'{braked} braked periods after a forged state'
    state = graph.wait_for_message(ControllerState, '/ftc/controller_state',
                                   lambda m: m.step > after.step, timeout=10)
    print(f'\nforged step +{offset}: {braked} braked periods; controller at step {state.step}')


def test_a_start_waits_for_the_subscriptions_it_names(start_graph):
    graph = start_graph(clock_mode='lockstep', autostart=False)
    graph.wait_ready(timeout=60)
    seen = graph.probe.count_subscribers('/joint_states')

    def start(topics, subscriptions):
        return graph.call_service(StartRun, '/fara_sim_driver/start', StartRun.Request(
            topics=topics, subscriptions=subscriptions))
    response = start(['/joint_states'], [seen + 1])
    assert not response.started
    assert re.fullmatch(rf'waiting for subscriptions to match: /joint_states \d+ of {seen + 1}',
                        response.message), response.message
    response = start(['/joint_torque_command'], [1])
    assert not response.started and response.message.startswith(
        'invalid request: the driver does not publish /joint_torque_command'), response.message
    held = graph.wait_for_status(lambda s: True, 10, 'a status while held')
    assert held.step == 0 and not held.started
    graph.begin()
    keeps_stepping(graph, 'the start')


@pytest.mark.timeout(90)
@pytest.mark.parametrize('clock_mode', ['lockstep'])   # realtime: tests/core/test_drive_loop.py
def test_a_second_commander_answering_first_does_not_drive_the_arm(start_graph, clock_mode):
    """A second publisher on /joint_torque_command answers every state before the controller
    does, with 500 N m on each joint. The driver cannot tell whose answers are whose (rclpy gives
    no publisher identity per message), so two commanders answering the same steps contest the
    loop: it applies none (the brakes engage by the watchdog), reports it on /diagnostics, and is
    the controller's again once the other publisher is gone. The rogue drives at most the few
    periods before the contest is seen: no end stop is hit."""
    graph = start_graph(clock_mode=clock_mode, autostart=False)
    graph.wait_ready(timeout=60)
    rogue = graph.publisher(JointState, '/joint_torque_command')
    answered = []
    gone, destroyed = threading.Event(), threading.Event()

    def answer_first(state):
        if gone.is_set():
            # the probe's executor runs this: destroying the publisher from the test's thread
            # could race a publish here, and the exception would end the probe's executor
            if not destroyed.is_set():
                graph.destroy_in_probe(rogue)
                destroyed.set()
            return
        msg = JointState(name=NAMES, effort=[500.0, 500.0, 500.0])
        msg.header.stamp = state.header.stamp
        rogue.publish(msg)
        answered.append(state.header.stamp)
    graph.probe.create_subscription(JointState, '/joint_states', answer_first, qos.CONTROL)
    graph.begin()
    status = graph.wait_for_diagnostic(LOOP_DIAG, lambda st: 'contested' in st.message,
                                       timeout=15)
    assert status.level == diagnostics.ERROR, status.message
    assert diagnostics.values(status)['command_publishers'] == '2'
    k = graph.status.step
    braked = graph.wait_for_status(lambda s: s.brakes_engaged and s.step >= k + 100, 20,
                                   '100 braked steps while contested')
    assert not any(braked.position_limit_hit), braked.position_limit_hit
    assert len(answered) > 100
    gone.set()
    assert destroyed.wait(10), 'the rogue publisher was not destroyed'
    released = graph.wait_for_status(lambda s: not s.brakes_engaged, 20,
                                     'the brakes released once the rogue is gone')
    keeps_stepping(graph, 'the rogue left')
    after = graph.status
    assert not any(after.position_limit_hit)
    if clock_mode == 'lockstep':   # (realtime: a loaded machine may brake it for lateness)
        assert not after.brakes_engaged
        assert after.rejected_commands == released.rejected_commands, 'still rejecting'
    loop = graph.wait_for_diagnostic(LOOP_DIAG, lambda st: 'contested' not in st.message,
                                     timeout=10)
    # (a rogue that misses 50 states in a row ends a contest; its next answer begins another)
    contests = int(diagnostics.values(loop)['contests'])
    assert contests >= 1
    print(f'\n{clock_mode}: contest seen at step {k} ({contests} contests); released at step '
          f'{released.step}; {after.rejected_commands} commands rejected')


@pytest.mark.timeout(90)
def test_a_flood_of_commands_does_not_delay_the_watchdog(start_graph):
    """The controller stops; a publisher floods /joint_torque_command with stale commands as
    fast as it can. The lockstep watchdog runs on its own thread: it brakes about 1 s after the
    last answer (the driver logs the wall time it waited), not seconds later, and the flood's
    messages the driver took are counted as rejected."""
    graph = start_graph(clock_mode='lockstep', autostart=False)
    graph.wait_ready(timeout=60)
    flood = graph.publisher(JointState, '/joint_torque_command')
    graph.begin()
    keeps_stepping(graph, 'the start')
    before = graph.status.rejected_commands
    stop = threading.Event()
    sent = [0]

    def flooding():
        msg = JointState(name=NAMES, effort=[1.0, 1.0, 1.0])
        msg.header.stamp = step_stamp(0, DT_NS)
        while not stop.is_set():
            flood.publish(msg)
            sent[0] += 1
    thread = threading.Thread(target=flooding, daemon=True)
    thread.start()
    try:
        graph.processes['controller'].send(signal.SIGINT)
        # The driver's error line is the one output that says how long its watchdog waited
        # (wall time; DriverStatus has steps and counters only).
        line = graph.processes['driver'].wait_for_line(
            r'no valid command for step \d+ within \d+ ms of wall time: brakes engaged', 30)
    finally:
        stop.set()
        thread.join(5)
    waited = int(re.search(r'within (\d+) ms', line).group(1))
    graph.expected_exit_codes['controller'] = 0
    status = graph.wait_for_message(DriverStatus, '/sim/driver_status',
                                    lambda s: s.rejected_commands > before, timeout=10)
    print(f'\nflood of {sent[0]} commands: watchdog after {waited} ms (limit 1000 ms); '
          f'{status.rejected_commands - before} rejected')
    assert waited < 1500, line


def test_active_faults_come_from_the_injector_only(start_graph):
    """A latched /ftc/active_faults message from another node (a total failure of joint 2) is
    refused while that node publishes there: the driver keeps the injector's faults (none),
    reports it, and takes the injector's list again once the other publisher is gone."""
    graph = start_graph(clock_mode='lockstep', autostart=False)
    graph.wait_ready(timeout=60)
    graph.begin()
    rogue = graph.publisher(ActiveFaults, '/ftc/active_faults', qos.LATCHED)
    rogue.publish(ActiveFaults(faults=[FaultSpec(id=7, joint='joint_2', kind='total_failure')]))
    # (the rogue's message, and any the injector sends while the rogue is there, are refused)
    status = graph.wait_for_diagnostic(
        DRIVER_DIAG, lambda st: int(diagnostics.values(st)['active_faults_refused']) >= 1, 10)
    assert diagnostics.values(status)['active_faults'] == '0'
    loop = graph.wait_for_diagnostic(LOOP_DIAG, lambda st: 'active faults from' in st.message,
                                     10)
    assert loop.level == diagnostics.WARN, loop.message
    assert graph.call_service(ListFaults, '/ftc_fault_injector/list_faults',
                              ListFaults.Request()).faults == []
    graph.destroy_in_probe(rogue)
    # the injector alone again: the loop diagnostic no longer names another publisher
    graph.wait_for_diagnostic(LOOP_DIAG, lambda st: 'active faults from' not in st.message, 10)
    response = graph.call_service(InjectFault, '/ftc_fault_injector/inject_fault',
                                  InjectFault.Request(fault=FaultSpec(
                                      joint='joint_1', kind='bias', profile='constant', amplitude=1.0)))
    assert response.success, response.message
    graph.wait_for_diagnostic(DRIVER_DIAG,
                              lambda st: diagnostics.values(st)['active_faults'] == '1', 10)
