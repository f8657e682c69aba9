"""The graph in lockstep and the offline simulator, given the same scenario, follow the same
trajectory (issue: the node graph, "Proof"): the same core components, the same step order;
and so does the composed graph, every node in one process (issue: performance, "the same
results as the separate processes")."""
import dataclasses

import numpy as np
import pytest
from sensor_msgs.msg import JointState

from fara_bringup.harness import wait_until
from fara_bringup.scenario_params import graph_parameters
from ftc_core.scenario import load_scenario
from ftc_core.simulator import simulate
from ftc_ros_common.stamps import period_ns, stamp_step

DURATION = 3.0


def short_experiment(tmp_path):
    """exp_single_fault (Eq. 55 model, gains, encoders, model error), 3 s, faults from 1 s."""
    base = load_scenario('exp_single_fault')
    faults = tuple(dataclasses.replace(f, start=1.0) for f in base.faults)
    return dataclasses.replace(base, duration=DURATION, faults=faults, faults_label='custom')


@pytest.mark.parametrize('law, composed', [('aftc_smc', False), ('aftc_ssmc', False),
                                           ('aftc_ssmc', True)],
                         ids=['aftc_smc', 'aftc_ssmc', 'aftc_ssmc-composed'])
def test_lockstep_graph_reproduces_the_offline_simulator(start_graph, tmp_path, law, composed):
    scenario = short_experiment(tmp_path)
    params = graph_parameters(scenario, law, workdir=tmp_path)
    params['driver']['duration'] = DURATION
    graph = start_graph(clock_mode='lockstep', params=params, autostart=False, composed=composed)
    if composed:
        assert list(graph.processes) == ['container']
    graph.wait_ready(timeout=60)
    true_states = graph.collect(JointState, '/sim/true_joint_states')
    graph.begin()
    graph.wait_for_status(lambda s: s.finished, timeout=120, what='the end of the 3 s run')
    dt_ns = period_ns(scenario.dt)
    steps = round(DURATION / scenario.dt)
    # The probe's executor takes its subscriptions in turn, so the status can overtake a backlog
    # of true states: wait until the final one is in (each topic arrives in order).
    wait_until(lambda: any(stamp_step(m.header.stamp, dt_ns) == steps for m in list(true_states)),
               30, 'the final true state at the probe')

    by_step = {}
    for msg in true_states:
        by_step.setdefault(stamp_step(msg.header.stamp, dt_ns), msg)  # resends repeat step 0
    assert sorted(by_step) == list(range(steps + 1)), 'a step is missing from the graph run'
    q_graph = np.array([by_step[k].position for k in range(steps)])

    record = simulate(scenario, law)
    assert not record.diverged
    assert record.q.shape == q_graph.shape
    np.testing.assert_allclose(q_graph, record.q, rtol=0, atol=1e-9)
    # and the run is a real one: the arm moved and the fault acted
    assert np.ptp(record.q[:, 1]) > 0.1
    assert np.any(record.true_fault_torque[round(1.0 / scenario.dt):, 1] != 0.0)
