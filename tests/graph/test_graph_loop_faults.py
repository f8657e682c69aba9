"""A loop fault is not an actuator fault: the graph in realtime mode on a loaded machine.

The test loads both cores with busy loops of its own (bounded in time, ended by PID), runs the
realtime graph without SCHED_FIFO, so that periods come late, commands are held and the brakes
may engage, and checks what the observer concludes:
- with no fault injected, no joint is ever detected (braked and lost periods are excluded from
  the estimate and from detection, docs/core_models.md);
- with a bias injected on joint_2 through the InjectFault service, joint_2 and only joint_2 is
  detected, after the fault's start.
Timing is not asserted; the test prints how degraded the loop was.
"""
import subprocess
import sys

import pytest
from ftc_interfaces.msg import FaultEstimate, FaultSpec
from ftc_interfaces.srv import InjectFault

RUN = 8.0           # s of graph time
FAULT_START = 4.0   # s
BUSY = ('import sys, time\n'
        'end = time.monotonic() + float(sys.argv[1])\n'
        'while time.monotonic() < end:\n'
        '    pass\n')


@pytest.fixture
def loaded_cores():
    """Two busy loops (one per core) for at most 120 s, ended when the test ends."""
    procs = [subprocess.Popen([sys.executable, '-c', BUSY, '120']) for _ in range(2)]
    yield
    for proc in procs:
        proc.kill()
        proc.wait()


def run_loaded(start_graph, fault=None):
    graph = start_graph(clock_mode='realtime', autostart=False, fifo=False,
                        params={'driver': {'duration': RUN}})
    graph.wait_ready(timeout=60)
    estimates = graph.collect(FaultEstimate, '/ftc/fault_estimate')
    if fault is not None:
        reply = graph.call_service(InjectFault, '/ftc_fault_injector/inject_fault',
                                   InjectFault.Request(fault=fault))
        assert reply.success, reply.message
    graph.begin()
    end = graph.wait_for_status(lambda s: s.finished, RUN + 60, f'the end of the {RUN} s run')
    steps = round(RUN / 0.002)
    suspended = sum(m.detection_suspended for m in estimates)
    print(f'\nloaded realtime {RUN} s: {end.late_cycles} of {steps} periods late, '
          f'{end.missed_cycles} braked, {end.rejected_commands} commands rejected; '
          f'{len(estimates)} estimates received, {suspended} with detection suspended')
    assert estimates, 'no fault estimate received'
    return end, estimates


@pytest.mark.timeout(150)
def test_a_degraded_loop_raises_no_actuator_fault(start_graph, loaded_cores):
    end, estimates = run_loaded(start_graph)
    assert end.step == round(RUN / 0.002)
    detected = [m for m in estimates if any(m.detected)]
    assert not detected, (f'false actuator fault at step {detected[0].step}: '
                          f'{list(detected[0].detected)}, torque {list(detected[0].torque_estimate)}')


@pytest.mark.timeout(150)
def test_a_real_fault_is_still_detected_on_its_joint_under_load(start_graph, loaded_cores):
    fault = FaultSpec(joint='joint_2', kind='bias', profile='constant', amplitude=40.0,
                      start=FAULT_START)
    _, estimates = run_loaded(start_graph, fault)
    last = max(estimates, key=lambda m: m.step)
    assert list(last.detected) == [False, True, False], list(last.detected)
    assert last.isolated_joint == 1
    assert FAULT_START < last.detection_time[1] < RUN
