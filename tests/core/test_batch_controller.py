"""BatchController: a batch of mixed runs (laws, presets, estimate availability, faults
classified on different joints and steps, a switch of law in one run) gives each run what the
N = 1 Controller gives it alone on the same inputs."""
import numpy as np
import pytest

from ftc_core.classification import CLASSES, NONE, STUCK, TOTAL_FAILURE
from ftc_core.controller import BatchController, Controller
from ftc_core.dynamics import BatchDynamics
from ftc_core.gains import load_preset
from ftc_core.robot_model import load_robot
from ftc_core.trajectories import SineTrajectory, trajectory

DT = 0.002
STEPS = 60
LAWS = ('aftc_ssmc', 'aftc_smc', 'pftc_smc', 'aftc_ssmc', 'aftc_ssmc')


def classes_of(run, k):
    """The classification run `run` gets at step k (strings per joint)."""
    c = [NONE] * 3
    if run == 0 and 10 <= k < 40:
        c[1] = STUCK                      # taken out at 10, released at 40
    if run == 1 and k >= 15:
        c[0] = TOTAL_FAILURE
    if run == 3 and k >= 20:
        c[:] = STUCK, TOTAL_FAILURE, TOTAL_FAILURE   # the last joint stays in the law
    if run == 4 and k >= 25:
        c[1] = STUCK
    return c


@pytest.fixture(scope='module')
def robot():
    return load_robot()


def test_a_mixed_batch_equals_each_run_alone(robot):
    preset = load_preset('paper_experiment')
    traj = trajectory('paper_experiment')
    count = len(LAWS)
    batch = BatchController(robot, BatchDynamics(robot), traj, [preset] * count, LAWS, DT)
    alone = [Controller(robot, traj, preset, law, DT) for law in LAWS]
    rng = np.random.default_rng(5)
    code = {kind: i for i, kind in enumerate(CLASSES)}
    for k in range(STEPS):
        t = k * DT
        if k == 30:                       # run 3 switches law (bumpless), the others do not
            batch.configure(preset, 'aftc_smc', runs=[3])
            alone[3].configure(preset, 'aftc_smc')
        qd = traj.evaluate(t)[0]
        q = qd + rng.normal(0, 2e-3, (count, 3))
        dq = rng.normal(0, 0.05, (count, 3))
        phi = rng.normal(0, 1.0, (count, 3))
        # run 2 loses its estimate from step 5 to 12, run 4 from 33 to 37
        available = np.array([True, True, not 5 <= k < 12, True, not 33 <= k < 37])
        classes = [classes_of(r, k) for r in range(count)]
        cmd = batch.command(k, t, q, dq, phi, available,
                            np.array([[code[c] for c in row] for row in classes]))
        for r in range(count):
            one = alone[r].command(k, t, q[r], dq[r], phi[r] if available[r] else None,
                                   classes[r])
            np.testing.assert_allclose(cmd.tau[r], one.tau, rtol=1e-12, atol=1e-12)
            assert cmd.law[r] == one.law and bool(cmd.estimate_used[r]) == one.estimate_used
            assert cmd.excluded[r].tolist() == one.excluded.tolist()
            np.testing.assert_array_equal(cmd.reconfiguration_time[r], one.reconfiguration_time)
            assert [CLASSES[i] if one.excluded[j] else '' for j, i in
                    enumerate(cmd.reconfiguration_reason[r])] == list(one.reconfiguration_reason)
            for name in ('e', 'de', 'xi', 'xi_integral', 's', 'tau_ob'):
                np.testing.assert_allclose(getattr(cmd.state, name)[r], getattr(one.state, name),
                                           rtol=1e-12, atol=1e-12)
    # the scenario did what it says: reconfigured, released, the last joint kept, switched
    assert cmd.excluded.tolist() == [[False] * 3, [True, False, False], [False] * 3,
                                     [True, True, False], [False, True, False]]
    assert batch.laws == ('aftc_ssmc', 'aftc_smc', 'pftc_smc', 'aftc_smc', 'aftc_ssmc')


def test_the_batch_checks_each_distinct_gain_set_once(robot, monkeypatch):
    from ftc_core import controller as controller_module
    monkeypatch.setattr(controller_module, '_PASSED', set())   # as in a new process
    calls = []
    real = controller_module.validate_closed_loop
    monkeypatch.setattr(controller_module, 'validate_closed_loop',
                        lambda *a, **kw: calls.append(a[1].law) or real(*a, **kw))
    preset = load_preset('paper_experiment')
    BatchController(robot, BatchDynamics(robot), trajectory('paper_experiment'), [preset] * 4,
                    ['aftc_ssmc', 'aftc_smc', 'aftc_ssmc', 'aftc_smc'], DT)
    assert calls == ['aftc_ssmc', 'aftc_smc']
    # another controller of the process, on the same model, does not check them again
    BatchController(robot, BatchDynamics(robot), trajectory('paper_experiment'), [preset] * 2,
                    ['aftc_smc', 'aftc_ssmc'], DT)
    assert calls == ['aftc_ssmc', 'aftc_smc']


def test_bad_batch_input_is_refused(robot):
    preset = load_preset('paper_experiment')
    with pytest.raises(ValueError, match='one preset per law'):
        BatchController(robot, BatchDynamics(robot), trajectory('paper_experiment'), [preset],
                        ['aftc_ssmc', 'aftc_smc'], DT)


def test_per_run_trajectories_equal_each_run_alone(robot):
    preset = load_preset('paper_experiment')
    amplitude = np.array([[0.5, 0.3, 0.2], [0.2, -0.3, 0.4], [0.1, 0.1, -0.2]])
    omega = np.array([[0.5, 1.0, 1.0], [1.5, 0.8, 1.2], [2.0, 2.0, 0.5]])
    batch = BatchController(robot, BatchDynamics(robot), SineTrajectory(amplitude, omega),
                            [preset] * 3, ['aftc_ssmc'] * 3, DT)
    alone = [Controller(robot, SineTrajectory(a, w), preset, 'aftc_ssmc', DT)
             for a, w in zip(amplitude, omega)]
    rng = np.random.default_rng(6)
    for k in range(20):
        q, dq = rng.normal(0, 0.1, (3, 3)), rng.normal(0, 0.1, (3, 3))
        phi = rng.normal(0, 1.0, (3, 3))
        cmd = batch.command(k, k * DT, q, dq, phi)
        assert cmd.qd.shape == (3, 3)
        for r in range(3):
            one = alone[r].command(k, k * DT, q[r], dq[r], phi[r])
            np.testing.assert_allclose(cmd.qd[r], one.qd, rtol=1e-15, atol=1e-15)
            np.testing.assert_allclose(cmd.tau[r], one.tau, rtol=1e-12, atol=1e-12)
