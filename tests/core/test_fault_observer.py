"""FaultObserver: the first sample gives a zero estimate; a constant bias fault is estimated."""
import numpy as np
import pytest

from ftc_core.drive import SimulatedDrive
from ftc_core.encoder import Encoder
from ftc_core.fault_observer import FaultObserver
from ftc_core.faults import FaultSet, FaultSpec
from ftc_core.gains import DetectionSettings, load_preset
from ftc_core.robot_model import load_robot

DT = 0.002


@pytest.fixture(scope='module')
def robot():
    return load_robot()


def observer(robot, band=5.0):
    preset = load_preset('paper_experiment')
    return FaultObserver(robot, preset.eso, DetectionSettings.create(robot.n, -band, band), DT)


def test_step_zero_gives_a_zero_estimate(robot):
    obs = observer(robot)
    q0 = np.array([0.3, -0.2, 0.5])
    est = obs.update(0, 0.0, q0, np.array([10.0, 20.0, 30.0]))
    assert est.step == 0 and est.t == 0.0
    for field in (est.phi_hat, est.phi_hat_filtered, est.torque_estimate):
        np.testing.assert_array_equal(field, np.zeros(3))
    assert not est.detected.any() and est.isolated_joint == -1
    assert np.isnan(est.detection_time).all()
    np.testing.assert_array_equal(obs.eso.x1_hat, q0)      # homed at the first sample


def test_an_initial_error_offsets_the_homing_until_the_next_reset(robot):
    obs = observer(robot)
    q0 = np.array([0.3, -0.2, 0.5])
    offset = np.array([[0.001, 0.0, -0.002], [0.1, 0.0, 0.0]])
    obs.reset(offset)
    est = obs.update(0, 0.0, q0, np.zeros(3))
    np.testing.assert_array_equal(est.torque_estimate, np.zeros(3))
    np.testing.assert_allclose(obs.eso.x1_hat, q0 + offset[0], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(obs.eso.x2_hat, offset[1])
    # the observer error is corrected by the ESO: the next estimate is no longer zero
    tau = robot.gravity(q0)
    assert np.abs(obs.update(1, DT, q0, tau).phi_hat).max() > 0.0
    obs.reset()
    obs.update(0, 0.0, q0, np.zeros(3))
    np.testing.assert_array_equal(obs.eso.x1_hat, q0)   # the default homing again


def test_constant_bias_is_estimated_and_detected(robot):
    """Exact model, ideal sensing, gravity-compensating torque, a -8 N m bias on joint 2 from
    0.5 s: torque_estimate -> zeta = -f = +8 N m on joint 2, 0 elsewhere (within 0.05 N m)."""
    faults = FaultSet(robot.joint_names)
    faults.add(FaultSpec('bias', 1, 0.5, profile='constant', amplitude=-8.0))
    dtr = robot.drive_train
    drive = SimulatedDrive(load_robot(), faults,
                           Encoder(dtr.encoder_lines, dtr.gear_ratio, DT, ideal=True), DT)
    drive.reset(np.zeros(3))
    obs = observer(robot)
    for k in range(1250):   # 2.5 s
        s = drive.sample()
        est = obs.update(k, k * DT, s.q_meas, s.effort)
        if k == 240:
            assert np.all(np.abs(est.torque_estimate) < 0.05) and not est.detected.any()
        # hold the arm against gravity plus a light damping (the bias makes it move)
        drive.apply(robot.gravity(s.q_meas) - 20.0 * s.dq_meas)
    np.testing.assert_allclose(est.torque_estimate, [0.0, 8.0, 0.0], atol=0.05)
    assert est.detected.tolist() == [False, True, False] and est.isolated_joint == 1
    assert 0.5 < est.detection_time[1] < 0.8
