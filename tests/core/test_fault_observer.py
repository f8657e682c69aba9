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


def bias_drive(robot):
    """Exact model, ideal sensing, a -8 N m bias on joint 2 from 0.5 s, at rest at q = 0."""
    faults = FaultSet(robot.joint_names)
    faults.add(FaultSpec('bias', 1, 0.5, profile='constant', amplitude=-8.0))
    dtr = robot.drive_train
    drive = SimulatedDrive(load_robot(), faults,
                           Encoder(dtr.encoder_lines, dtr.gear_ratio, DT, ideal=True), DT)
    drive.reset(np.zeros(3))
    return drive


def test_constant_bias_is_estimated_and_detected(robot):
    """Exact model, ideal sensing, gravity-compensating torque, a -8 N m bias on joint 2 from
    0.5 s: torque_estimate -> zeta = -f = +8 N m on joint 2, 0 elsewhere (within 0.05 N m)."""
    drive = bias_drive(robot)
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


def run_with_brake_window(brake_from, brake_steps, steps, settle_time=None, fault=None,
                          report_held_command=False):
    """exp_single_fault's plant, AFTC-SSMC, no fault (or `fault`), the brakes held over
    [brake_from, brake_from + brake_steps); returns the last Estimate and every estimate's
    suspended flag. report_held_command: feed the observer the command instead of the drive's
    NaN effort (what it saw before braked periods were flagged). The bands are 3 / 13 / 9 N m,
    tighter than the preset's (a calibration on the whole judged run), so that the rule is
    tested with little margin."""
    from ftc_core.simulator import build_components
    comp = build_components('exp_single_fault', 'aftc_ssmc')
    drive, ctrl = comp.drive, comp.controller
    drive.faults = FaultSet(drive.plant.dynamics.joint_names)
    if fault is not None:
        drive.faults.add(fault)
    preset = comp.scenario.gain_preset()
    kwargs = {} if settle_time is None else dict(settle_time=settle_time)
    bands = DetectionSettings.create(3, [-3.0, -13.0, -9.0], [3.0, 13.0, 9.0])
    obs = FaultObserver(comp.observer.model, preset.eso, bands, DT, **kwargs)
    phi, suspended, held = np.zeros(3), [], np.zeros(3)
    for k in range(steps):
        s = drive.sample()
        cmd = ctrl.command(k, k * DT, s.q_meas, s.dq_meas, phi)
        effort = held if report_held_command and np.isnan(s.effort).any() else s.effort
        est = obs.update(k, k * DT, s.q_meas, effort, s.dq_meas)
        phi = est.phi_hat_filtered
        suspended.append(est.suspended)
        drive.brakes = brake_from <= k < brake_from + brake_steps
        held = drive.plant.tau_saturated
        drive.apply(cmd.tau)
    return est, np.array(suspended)


def test_a_braked_period_is_a_loop_fault_not_an_actuator_fault():
    """0.5 s of brakes at t = 2 s: excluded and followed by the settle time, nothing is detected;
    fed as if the command had acted, or without the settle time, it raises false faults."""
    est, suspended = run_with_brake_window(1000, 250, 2500)
    assert not est.detected.any()
    first, last = np.flatnonzero(suspended)[[0, -1]]
    assert first == 1001 and last == 1250 + round(0.3 / DT)   # braked periods + settle time
    est, _ = run_with_brake_window(1000, 250, 2500, report_held_command=True)
    assert est.detected.any()
    est, _ = run_with_brake_window(1000, 250, 2500, settle_time=0.0)
    assert est.detected.any()


def test_a_fault_after_a_braked_period_is_still_detected_on_its_joint():
    fault = FaultSpec('bias', 1, 3.0, profile='constant', amplitude=-30.0)
    est, _ = run_with_brake_window(1000, 250, 2000, fault=fault)
    assert est.detected.tolist() == [False, True, False] and est.isolated_joint == 1
    assert 3.0 < est.detection_time[1] < 3.3


def test_a_lost_period_rehomes_the_eso_and_suspends_detection(robot):
    obs = observer(robot, band=0.5)
    q = np.array([0.1, 0.2, 0.3])
    tau = robot.gravity(q)
    for k in range(5):
        obs.update(k, k * DT, q, tau)
    phi = obs.eso.phi_hat
    q2, dq2 = q + 0.01, np.array([0.5, -0.5, 0.2])
    # steps 5..9 lost; state 10 arrives far from where the ESO predicts
    est = obs.update(10, 10 * DT, q2, tau, dq2, period_valid=False)
    np.testing.assert_array_equal(obs.eso.x1_hat, q2)
    np.testing.assert_array_equal(obs.eso.x2_hat, dq2)
    np.testing.assert_array_equal(obs.eso.phi_hat, phi)      # the estimate is kept
    assert est.suspended and obs.unobserved_periods == 1 and not est.detected.any()
    settle = obs.settle_steps
    assert obs.update(10 + settle, (10 + settle) * DT, q2, tau).suspended
    assert not obs.update(11 + settle, (11 + settle) * DT, q2, tau).suspended


def run_late_loop(seed, starve=0.0, fault=None, steps=4000):
    """The realtime drive loop (DriveLoop, max_command_age 2) on exp_single_fault's setting
    without its fault: every answer arrives 0-2 periods late at random, and with probability
    `starve` per step the controller then goes silent for 3-30 periods. Held and braked periods
    are reported to the observer as the driver node does (note_loop_fault). Returns the last
    Estimate and the loop."""
    from ftc_core.drive_loop import DriveLoop
    from ftc_core.simulator import build_components
    comp = build_components('exp_single_fault', 'aftc_ssmc')
    drive, ctrl, obs = comp.drive, comp.controller, comp.observer
    drive.faults = FaultSet(drive.plant.dynamics.joint_names)
    if fault is not None:
        drive.faults.add(fault)
    loop = DriveLoop(drive, 'realtime', watchdog_cycles=25, max_command_age=2)
    rng = np.random.default_rng(seed)
    in_flight, phi, silent_until = [], np.zeros(3), -1
    for k in range(steps):
        s = drive.sample()
        cmd = ctrl.command(k, k * DT, s.q_meas, s.dq_meas, phi)
        est = obs.update(k, k * DT, s.q_meas, s.effort, s.dq_meas)
        phi = est.phi_hat_filtered
        if rng.random() < starve:
            silent_until = k + int(rng.integers(3, 30))
        if k > silent_until:
            in_flight.append((k + int(rng.integers(0, 3)), cmd.tau, k))
        for item in [x for x in in_flight if x[0] <= k]:
            loop.offer(item[1], item[2])
            in_flight.remove(item)
        period = loop.tick()
        if period.held or period.braked:
            obs.note_loop_fault(period.step + 1)
    return est, loop


@pytest.mark.parametrize('starve', [0.0, 0.02])
def test_late_and_held_periods_raise_no_fault_and_a_real_one_is_detected(starve):
    est, loop = run_late_loop(seed=1, starve=starve)
    assert loop.late > 1000 and (loop.missed > 0) == (starve > 0)   # a degraded loop
    assert not est.detected.any()
    fault = FaultSpec('bias', 1, 4.0, profile='constant', amplitude=40.0)
    est, _ = run_late_loop(seed=1, starve=starve, fault=fault)
    assert est.detected.tolist() == [False, True, False] and est.isolated_joint == 1
    assert est.detection_time[1] > 4.0


def test_a_loop_that_stays_degraded_still_detects_a_persistent_fault(robot):
    """Held periods noted every 20 steps keep detection suspended; a -8 N m bias from 0.5 s is
    still detected once it has stayed outside the band for the suspended persistence (0.5 s)."""
    drive = bias_drive(robot)
    obs = observer(robot)
    for k in range(1000):   # 2 s
        if k % 20 == 0:
            obs.note_loop_fault(k)
        s = drive.sample()
        est = obs.update(k, k * DT, s.q_meas, s.effort)
        assert est.suspended or k < 1
        drive.apply(robot.gravity(s.q_meas) - 20.0 * s.dq_meas)
    assert est.detected.tolist() == [False, True, False]
    assert 0.5 + 0.5 <= est.detection_time[1] < 0.5 + 0.8
