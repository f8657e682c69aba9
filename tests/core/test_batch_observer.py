"""The observer side over a batch of runs: each batched component on a batch of mixed runs
(different per-run parameters, inputs and faults) equals each member run alone at N = 1."""
import numpy as np
import pytest

from ftc_core.classification import CLASSES, BatchClassifier, FaultClassifier
from ftc_core.detection import BatchDetector, FaultDetector
from ftc_core.drive import SimulatedDrive
from ftc_core.dynamics import BatchDynamics
from ftc_core.encoder import Encoder
from ftc_core.fault_observer import BatchFaultObserver, FaultObserver
from ftc_core.faults import FaultSet, FaultSpec
from ftc_core.gains import DetectionSettings, EsoGains
from ftc_core.eso import BatchEso, BatchLowPassFilter, ExtendedStateObserver, LowPassFilter, \
    torque_equivalent
from ftc_core.robot_model import load_robot

DT = 0.002
STEPS = 400
ALPHAS = [(8.0, 28.0, 7.0), (2.0, 3.0, 0.3), (8.0, 28.0, 7.0), (6.0, 11.0, 6.0)]
EPS = [(0.01, 0.01, 0.01), (0.01, 0.02, 0.05), (0.1, 0.001, 0.01), (0.005, 0.005, 0.005)]
V = [0.05, 0.2, 1.0, 0.05]
N = len(V)


@pytest.fixture(scope='module')
def robot():
    return load_robot()


def inputs(k):
    """Per run (N, 3): a measured q and a torque that differ between the runs (run 3 with a
    -8 N m bias on joint 2 from step 150)."""
    t = k * DT
    i = np.arange(N).reshape(-1, 1)
    q = 0.3 * np.sin((1.0 + 0.2 * i) * t + np.array([0.0, 0.5, 1.0])) + 0.05 * i
    tau = 10.0 * np.cos((1.0 + 0.3 * i) * t + np.array([0.2, 0.1, 0.0]))
    if k >= 150:
        tau[3, 1] -= 8.0
    return q, tau


def test_a_mixed_batch_of_esos_and_filters_equals_each_run_alone(robot):
    dyn = BatchDynamics(robot)
    eso, filt = BatchEso(ALPHAS, EPS, DT, 3, N), BatchLowPassFilter(V, 3, N)
    alone = [(ExtendedStateObserver(ALPHAS[i], EPS[i], DT, 3), LowPassFilter(V[i], 3))
             for i in range(N)]
    q0, _ = inputs(0)
    eso.reset(q0)
    for i, (e, _) in enumerate(alone):
        e.reset(q0[i])
    worst = 0.0
    for k in range(1, STEPS):
        q, tau = inputs(k)
        phi = eso.update(q, tau, dyn)
        phi_f = filt.update(phi)
        z = torque_equivalent(dyn, q, phi_f)
        for i, (e, f) in enumerate(alone):
            phi_i = e.update(q[i], tau[i], robot)
            phi_f_i = f.update(phi_i)
            np.testing.assert_array_equal(phi[i], phi_i)       # one implementation, same bits
            np.testing.assert_array_equal(phi_f[i], phi_f_i)
            z_i = torque_equivalent(robot, q[i], phi_f_i)
            worst = max(worst, float(np.max(np.abs(z[i] - z_i) / (1.0 + np.abs(z_i)))))
    assert worst < 1e-12        # M a through RNEA against crba M times a
    assert len({tuple(row) for row in phi.tolist()}) == N    # the runs are not copies


def test_the_n1_eso_and_filter_step_is_eq10_and_eq54_written_out(robot):
    """One step of ExtendedStateObserver and LowPassFilter against the pole-matched recurrence
    of eso.py and Eq. 54 on Python floats, joint by joint."""
    eso, filt = ExtendedStateObserver(ALPHAS[1], EPS[1], DT, 3), LowPassFilter(V[1], 3)
    q0, q1, tau = np.array([0.1, -0.2, 0.3]), np.array([0.1003, -0.2001, 0.2998]), \
        np.array([5.0, -20.0, 3.0])
    eso.reset(q0, np.array([0.1, -0.05, -0.1]))
    eso.state = eso.state + np.array([[0.0] * 3, [0.0] * 3, [1.0, -2.0, 0.5]])
    x1, x2, phi = eso.state.tolist()
    f_hat = robot.forward_dynamics(q0, np.array(x2), tau).tolist()
    got = eso.update(q1, tau, robot)
    y = filt.update(got)
    for j in range(3):
        g1, g2, g3 = eso.gain[:, j]
        acc = f_hat[j] + phi[j]
        p1 = x1[j] + DT * x2[j] + 0.5 * DT * DT * acc
        r = q1[j] - p1
        assert eso.x1_hat[j] == p1 + g1 * r
        assert eso.x2_hat[j] == x2[j] + DT * acc + g2 * r
        assert got[j] == phi[j] + g3 * r
        assert y[j] == (1.0 - V[1]) * 0.0 + V[1] * got[j]
    np.testing.assert_array_equal(eso.q_prev, q1)


def test_rehome_resets_only_the_chosen_runs_and_keeps_their_estimate(robot):
    dyn = BatchDynamics(robot)
    eso = BatchEso(ALPHAS, EPS, DT, 3, N)
    q, tau = inputs(0)
    eso.reset(q)
    for k in range(1, 50):
        q, tau = inputs(k)
        eso.update(q, tau, dyn)
    before = eso.state.copy()
    runs = np.array([False, True, False, True])
    dq = np.full((N, 3), 0.25)
    eso.rehome(runs, q + 1.0, dq)
    np.testing.assert_array_equal(eso.state[:, ~runs], before[:, ~runs])
    np.testing.assert_array_equal(eso.x1[runs], q[runs] + 1.0)
    np.testing.assert_array_equal(eso.x2[runs], dq[runs])
    np.testing.assert_array_equal(eso.phi, before[2])
    np.testing.assert_array_equal(eso.q_prev[runs], q[runs] + 1.0)


def test_bad_batch_arguments_are_refused_with_the_thing_named():
    with pytest.raises(ValueError, match='batch'):
        BatchEso(ALPHAS[0], 0.01, DT, 3, 0)
    with pytest.raises(ValueError, match='filter coefficient v'):
        BatchLowPassFilter([0.05, 0.0], 3, 2)
    with pytest.raises(ValueError, match='filter coefficient v'):
        BatchLowPassFilter([0.05, 0.1, 0.2], 3, 2)
    with pytest.raises(ValueError, match=r'eps must broadcast to \(2, 3\)'):
        BatchEso(ALPHAS[0], [[0.01] * 3] * 3, DT, 3, 2)
    with pytest.raises(ValueError, match='upper must broadcast'):
        BatchDetector(-1.0, [1.0, 2.0], 3, 2)
    with pytest.raises(ValueError, match='persistence must be an integer'):
        BatchDetector(-1.0, 1.0, 3, 2, [5, 0])
    with pytest.raises(ValueError, match='torque_limit must broadcast'):
        BatchClassifier(-1.0, 1.0, DT, 3, 2, torque_limit=[1.0, 2.0])
    with pytest.raises(ValueError, match='torque_limit must be > 0'):
        BatchClassifier(-1.0, 1.0, DT, 3, 2, torque_limit=[1.0, 0.0, 2.0])
    with pytest.raises(ValueError, match=r'detection: need one or 2'):
        BatchFaultObserver(BatchDynamics(load_robot()), EsoGains.create(3, ALPHAS[0], 0.01, 0.05),
                           [DetectionSettings.create(3, -1.0, 1.0)] * 3, DT, 2)


def test_a_mixed_batch_of_detectors_equals_each_run_alone():
    rng = np.random.default_rng(7)
    lower = -np.array([[1.0, 2.0, 1.0], [3.0, 3.0, 3.0], [0.5, 4.0, 2.0], [1.0, 1.0, 1.0]])
    upper = -0.5 * lower
    persistence = [1, 3, 5, 2]
    batch = BatchDetector(lower, upper, 3, N, np.reshape(persistence, (N, 1)))
    alone = [FaultDetector(lower[i], upper[i], persistence[i]) for i in range(N)]
    for k in range(300):
        x = rng.normal(0.0, 1.5, (N, 3))
        x[1, 2] = np.nan if k % 7 == 0 else x[1, 2]
        hold = np.array([False, k % 11 < 3, False, 40 <= k < 60])
        got = batch.update(k * DT, x, hold=hold)
        for i, det in enumerate(alone):
            want = det.hold() if hold[i] else det.update(k * DT, x[i])
            np.testing.assert_array_equal(got[i], want)
            np.testing.assert_array_equal(batch.run[i], det.run)
            np.testing.assert_array_equal(batch.detection_time[i], det.detection_time)
            assert batch.isolated[i] == det.isolated
    assert len(set(batch.isolated.tolist())) > 1     # the runs detected differently


def classifier_inputs(k):
    """Per run (N, 3) at step k: q, the command u, the estimate z, the detection flags and
    period_valid. Run 0: joint 1 locked (q still, z outside) from step 2700; run 1: a bias on
    joint 2 (z offset) from 2600 over a swept command, with an unobserved period at 2800;
    run 2: a loss of effectiveness on joint 1 (z a gain on u) from 300 (a detection before
    any healthy fit), braked (NaN effort) at 3000; run 3: healthy, never detected."""
    t = k * DT
    i = np.arange(N).reshape(-1, 1)
    u = 20.0 * np.sin((2.0 + 0.5 * i) * t + np.array([0.0, 1.0, 2.0])) + 3.0 * i
    q = 0.3 * np.sin((1.0 + 0.1 * i) * t + np.array([0.0, 0.5, 1.0]))
    z = 0.5 + 0.1 * u                                       # the healthy line z = a0 + b0 u
    detected = np.zeros((N, 3), dtype=bool)
    valid = np.ones(N, dtype=bool)
    if k >= 2700:
        q[0, 0], z[0, 0] = 0.2, 40.0
        detected[0, 0] = k >= 2720
    if k >= 2600:
        z[1, 1] += 15.0
        detected[1, 1] = k >= 2620
    valid[1] = k != 2800
    if k >= 300:
        z[2, 0] += 0.6 * u[2, 0] + 10.0 * np.sign(u[2, 0])
        detected[2, 0] = k >= 310
    if k == 3000:
        u[2] = np.nan
    return q, u, z, detected, valid


def test_a_mixed_batch_of_classifiers_equals_each_run_alone():
    band = np.array([[5.0] * 3, [6.0, 4.0, 5.0], [5.0] * 3, [8.0] * 3])
    limit = np.array([[60.0, 60.0, 30.0], [60.0, 60.0, 30.0], [45.0, 45.0, 20.0],
                      [60.0, 60.0, 30.0]])
    batch = BatchClassifier(-band, band, DT, 3, N, torque_limit=limit)
    alone = [FaultClassifier(-band[i], band[i], DT, torque_limit=limit[i]) for i in range(N)]
    for k in range(3600):
        q, u, z, detected, valid = classifier_inputs(k)
        codes = batch.update(k * DT, q, u, z, detected, valid)
        for i, clf in enumerate(alone):
            got = clf.update(k * DT, q[i], u[i], z[i], detected[i], bool(valid[i]))
            assert [CLASSES[c] for c in codes[i]] == list(got.kind)
            np.testing.assert_array_equal(batch.time[i], got.time)
            np.testing.assert_array_equal(batch.margin[i], got.margin)
    decided = {CLASSES[c] for c in codes.ravel()} - {'none'}
    assert len(decided) >= 2, decided          # the runs were classified differently


def recorded_runs(robot, steps=900):
    """(q_meas, dq_meas, effort) (N, steps, 3) of four runs of the arm held at rest against
    gravity with light damping (ideal sensing): a -8 N m bias on joint 2 from 0.5 s, a +12 N m
    bias on joint 1 from 0.3 s, no fault, a loss of effectiveness of 0.6 on joint 3 from 0.4 s."""
    faults = [FaultSpec('bias', 1, 0.5, profile='constant', amplitude=-8.0),
              FaultSpec('bias', 0, 0.3, profile='constant', amplitude=12.0), None,
              FaultSpec('loss_of_effectiveness', 2, 0.4, profile='constant', amplitude=0.6)]
    dtr = robot.drive_train
    out = np.empty((3, N, steps, 3))
    for i, fault in enumerate(faults):
        fs = FaultSet(robot.joint_names)
        if fault is not None:
            fs.add(fault)
        drive = SimulatedDrive(load_robot(), fs,
                               Encoder(dtr.encoder_lines, dtr.gear_ratio, DT, ideal=True), DT)
        drive.reset(np.array([0.1 * i, 0.2, -0.1]))
        for k in range(steps):
            smp = drive.sample()
            out[:, i, k] = smp.q_meas, smp.dq_meas, smp.effort
            drive.apply(robot.gravity(smp.q_meas) - 20.0 * smp.dq_meas)
    return out


def test_a_mixed_batch_of_fault_observers_equals_each_run_alone(robot):
    """Per-run gains and bands, two bias faults and a loss, an unobserved gap (run 1), a braked
    window (run 2, NaN efforts) and a loop fault (run 3): every field of every run equals that
    run's FaultObserver alone (the same code at N = 1: bit for bit)."""
    q, dq, effort = recorded_runs(robot)
    effort[2, 600:620] = np.nan
    valid = np.ones((q.shape[1], N), dtype=bool)
    valid[400:403, 1] = False
    eso = [EsoGains.create(3, ALPHAS[i], EPS[i], V[i]) for i in range(N)]
    bands = [DetectionSettings.create(3, -b, b, p) for b, p in
             ((5.0, 5), (np.array([6.0, 4.0, 5.0]), 3), (3.0, 5), (4.0, 8))]
    batch = BatchFaultObserver(BatchDynamics(robot), eso, bands, DT, N)
    alone = [FaultObserver(robot, eso[i], bands[i], DT) for i in range(N)]
    error = np.array([[0.001, 0.0, -0.002], [0.1, 0.0, 0.0]])
    batch.reset(np.stack([error * i for i in range(N)], axis=1))
    for i, obs in enumerate(alone):
        obs.reset(error * i)
    for k in range(q.shape[1]):
        if k == 500:
            batch.note_loop_fault(k, np.array([False, False, False, True]))
            alone[3].note_loop_fault(k)
        got = batch.update(k, k * DT, q[:, k], effort[:, k], dq[:, k], valid[k])
        for i, obs in enumerate(alone):
            want = obs.update(k, k * DT, q[i, k], effort[i, k], dq[i, k], bool(valid[k, i]))
            for name in ('phi_hat', 'phi_hat_filtered', 'torque_estimate', 'detected',
                         'detection_time', 'class_time', 'class_margin'):
                np.testing.assert_array_equal(getattr(got, name)[i], getattr(want, name))
            assert got.isolated_joint[i] == want.isolated_joint
            assert got.suspended[i] == want.suspended
            assert [CLASSES[c] for c in got.fault_class[i]] == list(want.fault_class)
    assert batch.unobserved_periods.tolist() == [obs.unobserved_periods for obs in alone] \
        == [0, 3, 20, 0]
    assert batch.loop_faults.tolist() == [0, 0, 0, 1]
    # each fault on its joint; run 3's joint 1 is the peaking of its initial ESO error (Fig. 2b)
    assert got.detected.tolist() == [[False, True, False], [True, False, False],
                                     [False, False, False], [True, False, True]]
    assert got.detection_time[3, 0] < 0.1 < 0.4 < got.detection_time[3, 2]
