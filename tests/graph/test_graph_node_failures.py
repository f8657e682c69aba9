"""Node failures in the running graph (lockstep): a killed controller trips the driver's
watchdog and a restarted one resumes; a killed observer leaves the controller running without
compensation, also when the driver braked first; SIGINT to the launcher ends every process; the
recorder's bag survives a SIGINT (finalised) and a SIGKILL (recovered).

A SIGKILLed node's DDS participant stays known to its peers for about 20 s and its Fast DDS
shared-memory files stay in /dev/shm; every test runs on a domain of its own, so no later test
meets them.

A node SIGKILLed while it holds the lock of its Fast DDS shared-memory port stalls each peer's
next publish to it for about 2 s, and a peer's shutdown as well (an injector stopped after the
recorder was killed needed more than the 3 s grace, and ended by SIGTERM); so the graphs of which
a node is killed here run on UDPv4 only (UDP_ONLY), as docs/architecture.md advises.
"""
import os
import re
import signal
import sys
import time
from pathlib import Path

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticStatus

from fara_bringup.domain import graph_environment
from fara_bringup.harness import by_step, child_pids, pid_running, wait_until
from fara_bringup.processes import ManagedProcess
from ftc_interfaces.msg import ControllerState, DriverStatus
from ftc_bag.recovery import recover
from ftc_ros_common import diagnostics

REPO = Path(__file__).resolve().parents[2]
# s, lockstep_watchdog_timeout of the driver in the controller test: 0.2 s tripped the brakes
# with every node alive on this machine under load (load average 6), so 0.5 s
WATCHDOG = 0.5
# s a loaded machine may add (timer delivery, the probe: measured 0.00-0.05 s), and Fast DDS: after
# a peer's SIGKILL the driver's next publish can block 2-3 s (rarely on UDPv4 too), and the
# watchdog timer waits behind it on the same executor (docs/architecture.md, "Killing nodes")
WATCHDOG_SLACK = 4.0
UDP_ONLY = {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}   # no shared-memory lock a kill can leave
DRIVER_DIAG = 'fara_sim_driver: drive'
CONTROLLER_DIAG = 'ftc_controller: control law'


def status_after(graph, predicate, timeout, what):
    """A DriverStatus satisfying `predicate`, received from now on (also while a node is down,
    when Graph.wait_for_status refuses to wait)."""
    return graph.wait_for_message(DriverStatus, '/sim/driver_status', predicate, timeout)


def read_bag(bag):
    from rosbags.highlevel import AnyReader
    out = {}
    with AnyReader([Path(bag)]) as reader:
        for con, _t, raw in reader.messages():
            out.setdefault(con.topic, []).append(reader.deserialize(raw, con.msgtype))
    return out


def kill_in_a_running_graph(start_graph, key, params):
    """A lockstep graph on UDP only, run past step 200 with the brakes off, then its node `key`
    SIGKILLed; returns the graph and the monotonic time of the kill."""
    graph = start_graph(clock_mode='lockstep', env=UDP_ONLY, params=params)
    graph.wait_ready(timeout=60)
    graph.wait_for_status(lambda s: s.step >= 200 and not s.brakes_engaged, 20,
                          'step 200, brakes off')
    killed_at = time.monotonic()
    graph.processes[key].send(signal.SIGKILL)
    graph.expected_exit_codes[key] = -signal.SIGKILL
    return graph, killed_at


@pytest.mark.timeout(90)
def test_killed_controller_engages_the_brakes_and_a_restarted_one_resumes(start_graph):
    graph, killed_at = kill_in_a_running_graph(
        start_graph, 'controller', {'driver': {'lockstep_watchdog_timeout': WATCHDOG}})
    braked = wait_until(lambda: graph.status.brakes_engaged and graph.status, WATCHDOG + 5,
                        'the brakes')
    reaction = time.monotonic() - killed_at
    print(f'\nbrakes engaged {reaction * 1e3:.0f} ms after the SIGKILL (watchdog {WATCHDOG} s), '
          f'at step {braked.step}')
    assert WATCHDOG * 0.75 <= reaction <= WATCHDOG + WATCHDOG_SLACK
    diag = graph.wait_for_diagnostic(DRIVER_DIAG, lambda st: st.level == DiagnosticStatus.ERROR,
                                     timeout=5)
    assert 'brakes engaged' in diag.message, diag.message

    driver = graph.processes['driver']
    restart = len(driver.lines)     # the log from here on (brakes may have engaged and been
    graph.start_node('controller')  # released at start-up on a loaded machine)
    graph.expected_exit_codes['controller'] = 0     # the restarted one
    released = graph.wait_for_status(lambda s: not s.brakes_engaged, 30,
                                     'the brakes released by the restarted controller')
    # While braked the driver steps every dt of wall time, so the new controller's first
    # answers come after their tick and are rejected as stale; the first of them makes the
    # driver hold the current step, and the answer to it releases the brakes.
    missed, rejected = released.missed_cycles, released.rejected_commands
    # Which step the driver held for the restarted controller is in its log only (DriverStatus
    # has no hold flag): the log line is the output that reports it.
    release = driver.wait_for_line(r'valid command for step \d+: brakes released', 5,
                                   since=restart)
    released_at = int(re.search(r'step (\d+):', release).group(1))
    holds = [int(h) for h in re.findall(r'holding step (\d+) for its answer',
                                        '\n'.join(driver.lines[restart:]))]
    if rejected > braked.rejected_commands:
        assert holds and holds[-1] == released_at, (holds, release)
    resumed = graph.wait_for_status(lambda s: s.step >= released.step + 300, 20,
                                    '300 steps after the restart')
    # (answers the new controller queued for braked steps may still arrive, stale, after the
    # release: they are rejected, which is right; what must not happen is another missed step)
    assert resumed.missed_cycles == missed and not resumed.brakes_engaged
    print(f'restarted controller released the brakes at step {released.step} after '
          f'{missed} braked steps ({rejected} stale answers rejected before, '
          f'{resumed.rejected_commands - rejected} after); 300 steps on, none missed')
    graph.wait_for_diagnostic(DRIVER_DIAG, lambda st: st.level == DiagnosticStatus.OK,
                              timeout=10)


@pytest.mark.timeout(90)
def test_killed_observer_leaves_the_controller_running_without_compensation(start_graph):
    graph = start_graph(clock_mode='lockstep', env=UDP_ONLY)
    graph.wait_ready(timeout=60)
    # (on a loaded machine an estimate can miss its estimate_timeout now and then: wait for a
    # step that used one)
    state = graph.wait_for_message(ControllerState, '/ftc/controller_state',
                                   lambda m: m.step >= 200 and m.estimate_used, timeout=20)
    graph.processes['observer'].send(signal.SIGKILL)
    graph.expected_exit_codes['observer'] = -signal.SIGKILL
    fallback = graph.wait_for_message(ControllerState, '/ftc/controller_state',
                                      lambda m: m.step > state.step and not m.estimate_used,
                                      timeout=10)
    diag = graph.wait_for_diagnostic(CONTROLLER_DIAG,
                                     lambda st: st.level == DiagnosticStatus.WARN, timeout=10)
    assert 'without compensation' in diag.message, diag.message
    later = status_after(graph, lambda s: s.step >= fallback.step + 500, 20,
                         '500 steps after the fallback')
    assert not later.brakes_engaged
    still = graph.wait_for_message(ControllerState, '/ftc/controller_state',
                                   lambda m: m.step > later.step, timeout=10)
    assert not still.estimate_used
    print(f'\nfallback from step {fallback.step}; diagnostics: {diag.message!r}; loop at step '
          f'{later.step}, brakes off')


@pytest.mark.timeout(90)
def test_a_controller_waiting_for_a_killed_observer_releases_the_brakes_it_caused(start_graph):
    # The controller waits longer for the estimate than the driver for the command: the driver
    # brakes first and steps every dt; the newer states must not restart the controller's wait.
    estimate_timeout = 4 * WATCHDOG
    graph, killed_at = kill_in_a_running_graph(start_graph, 'observer', {
        'driver': {'lockstep_watchdog_timeout': WATCHDOG},
        'controller': {'estimate_timeout': estimate_timeout}})
    braked = status_after(graph, lambda s: s.brakes_engaged, WATCHDOG + WATCHDOG_SLACK + 5,
                          'the brakes')
    released = status_after(graph, lambda s: not s.brakes_engaged,
                            estimate_timeout + WATCHDOG_SLACK + 10, 'the brakes released')
    after = time.monotonic() - killed_at
    state = graph.wait_for_message(ControllerState, '/ftc/controller_state',
                                   lambda m: m.step >= released.step, timeout=10)
    assert not state.estimate_used
    resumed = status_after(graph, lambda s: s.step >= released.step + 300, 20,
                           '300 steps after the release')
    assert resumed.missed_cycles == released.missed_cycles and not resumed.brakes_engaged
    assert after >= estimate_timeout
    print(f'\nbrakes engaged at step {braked.step}, released at step {released.step}, '
          f'{after:.2f} s after the kill (estimate_timeout {estimate_timeout} s); the controller '
          'runs without compensation')


@pytest.mark.timeout(60)
def test_sigint_to_the_launcher_ends_every_process_within_5_s(free_domain):
    domain = free_domain()
    argv = [sys.executable, str(REPO / 'scripts/launch_graph.py'), '--clock', 'lockstep',
            '--duration', '0', '--domain', str(domain)]
    launcher = ManagedProcess('launcher', argv, graph_environment(domain))
    children = []
    try:
        # the launcher's console lines are its output to the user (it has no other)
        launcher.wait_for_line(r'graph ready, loop closed', 60)
        children = child_pids(launcher.pid)
        assert len(children) == 4, f'children of the launcher: {children}'
        launcher.send(signal.SIGINT)
        sent = time.monotonic()
        launcher.popen.wait(10)
        wait_until(lambda: not any(pid_running(pid) for pid in children), 5, 'the children')
        elapsed = time.monotonic() - sent
        line = launcher.wait_for_line(r'all nodes stopped in', 1)   # its children's exit codes
        print(f'\n{len(children)} children {children} gone {elapsed:.2f} s after SIGINT; {line}')
        assert elapsed <= 5.0
        assert launcher.returncode == 0, launcher.output()
        assert re.search(r"exit codes \{'driver': 0, 'observer': 0, 'controller': 0, "
                         r"'injector': 0\}", line), line
    finally:
        launcher.stop()
        for pid in children:            # only if the launcher failed to stop them
            if pid_running(pid):
                os.kill(pid, signal.SIGKILL)


RECORDED = ('/joint_states', '/joint_torque_command', '/sim/driver_status',
            '/ftc/fault_estimate', '/clock')


def recording_graph(start_graph, bag, env=None, **recorder):
    """A lockstep graph with the recorder, started once it records the loop's topics."""
    graph = start_graph(clock_mode='lockstep', autostart=False, env=env or {},
                        nodes=('driver', 'observer', 'controller', 'injector', 'recorder'),
                        params={'recorder': dict(output=str(bag), **recorder)})
    graph.wait_ready(timeout=60)
    graph.wait_recording(RECORDED, timeout=20)   # the recorder's ~/flush answer
    graph.begin()
    return graph


@pytest.mark.timeout(90)
def test_recorder_stopped_by_sigint_finalises_the_bag(start_graph, tmp_path):
    bag = tmp_path / 'bag'
    # On UDP only, as the kill tests: a node that leaves mid-run, even by SIGINT, leaves its
    # shared-memory port as a killed one does (node_main ends by os._exit, its participant not
    # deleted), and twice in CI the driver's next publish then blocked past node_main's 2 s
    # stop timeout at the graph's stop ("executor still busy", exit 1).
    graph = recording_graph(start_graph, bag, env=UDP_ONLY)
    graph.wait_for_status(lambda s: s.step >= 1000, 30, 'step 1000')
    recorder = graph.processes['recorder']
    recorder.send(signal.SIGINT)
    assert recorder.popen.wait(10) == 0, recorder.output()
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    counts = {t['topic_metadata']['name']: t['message_count']
              for t in info['topics_with_message_count']}
    messages = read_bag(bag)
    assert {topic: len(msgs) for topic, msgs in messages.items()} == \
        {topic: n for topic, n in counts.items() if n}
    assert info['message_count'] == sum(counts.values())
    # SIGINT at step 1000, mid-run: every step from the recorder's start (about 0..1000) on the
    # loop topics; /clock every 25th step and /sim/driver_status every 50th (the defaults)
    least = {'/clock': 20, '/sim/driver_status': 10}
    for topic in RECORDED:
        assert counts.get(topic, 0) >= least.get(topic, 500), (topic, counts)
    steps = sorted(by_step(messages['/joint_states']))
    assert steps == list(range(steps[0], steps[-1] + 1)), 'a /joint_states step is missing'
    print(f'\nbag finalised: {info["message_count"]} messages on {len(counts)} topics; '
          f'/joint_states steps {steps[0]}..{steps[-1]}')


@pytest.mark.timeout(90)
def test_killed_recorder_leaves_a_bag_that_reads_after_recover(start_graph, tmp_path):
    bag = tmp_path / 'bag'
    graph = recording_graph(start_graph, bag, env=UDP_ONLY, chunk_interval=0.5)
    recorder = graph.processes['recorder']

    def chunks(status):
        return int(diagnostics.values(status)['chunks'])
    graph.wait_for_status(lambda s: s.step >= 1000, 30, 'step 1000')
    closed = chunks(graph.wait_for_diagnostic('ftc_recorder: bag', timeout=5))
    # a chunk closed from now on holds the steps up to 1000 at least
    graph.wait_for_diagnostic('ftc_recorder: bag', lambda st: chunks(st) > closed, timeout=10)
    recorder.send(signal.SIGKILL)
    graph.expected_exit_codes['recorder'] = -signal.SIGKILL
    recorder.popen.wait(5)
    report = recover(bag)
    assert not report.complete and report.messages > 0
    messages = read_bag(bag)
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == sum(len(m) for m in messages.values()) == report.messages
    steps = sorted(by_step(messages['/joint_states']))
    assert steps[0] == 0 and steps[-1] >= 1000
    assert steps == list(range(steps[0], steps[-1] + 1)), 'a step is missing inside the bag'
    print(f'\nrecovered {report.messages} messages in {report.chunks} chunks; /joint_states '
          f'steps {steps[0]}..{steps[-1]}')
