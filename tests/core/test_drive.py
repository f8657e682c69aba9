"""SimulatedDrive: what a sample reports, end stops, command checks and the watchdog."""
import numpy as np
import pytest

from ftc_core.drive import CommandWatchdog, SimulatedDrive, check_command
from ftc_core.encoder import Encoder
from ftc_core.faults import FaultSet, FaultSpec
from ftc_core.robot_model import load_robot

DT = 0.002


@pytest.fixture(scope='module')
def robot():
    return load_robot()


def make_drive(robot, faults=None, ideal=False, actuator_limits=True):
    dt = robot.drive_train
    encoder = Encoder(dt.encoder_lines, dt.gear_ratio, DT, ideal=ideal)
    return SimulatedDrive(robot, faults or FaultSet(robot.joint_names), encoder, DT,
                          actuator_limits=actuator_limits)


def test_sample_reports_step_time_encoder_and_the_saturated_effort(robot):
    faults = FaultSet(robot.joint_names)
    faults.add(FaultSpec('bias', 2, 0.0, profile='constant', amplitude=-4.0))
    drive = make_drive(robot, faults)
    s0 = drive.sample()
    assert s0.step == 0 and s0.t == 0.0 and not s0.effort.any() and not s0.tau_applied.any()
    limit = robot.torque_limit
    tau = np.array([3.0 * limit[0], 5.0, 1.0])
    drive.apply(tau)
    s1 = drive.sample()
    assert s1.step == 1 and s1.t == pytest.approx(DT)
    # effort: the command the drive applied over the period just ended, after saturation only
    np.testing.assert_array_equal(s1.effort, [limit[0], 5.0, 1.0])
    # tau_applied: after the faults (Eq. 6)
    np.testing.assert_allclose(s1.tau_applied, [limit[0], 5.0, -3.0])
    # the encoder position is within half a count of the truth
    res = 2 * np.pi / (4 * robot.drive_train.encoder_lines * robot.drive_train.gear_ratio)
    assert np.all(np.abs(s1.q_meas - s1.q) <= res / 2 + 1e-15)
    # the sample holds copies: changing the drive afterwards does not change it
    drive.apply(np.zeros(3))
    np.testing.assert_array_equal(s1.effort, [limit[0], 5.0, 1.0])


def test_lower_end_stop_clamps_position_and_velocity_and_is_reported(robot):
    drive = make_drive(robot, ideal=True)
    q0 = np.array([0.0, 0.0, robot.position_lower[2] + 0.01])
    drive.reset(q0)
    for _ in range(1000):
        drive.apply(robot.gravity(drive.plant.q) - np.array([0.0, 0.0, robot.torque_limit[2]]))
        if drive.at_limit[2]:
            break
    assert drive.at_limit[2] and drive.position_limit_hit[2]
    assert not drive.position_limit_hit[:2].any()
    assert drive.plant.q[2] == robot.position_lower[2]
    assert drive.plant.dq[2] >= 0.0           # no velocity into the stop
    assert drive.sample().q[2] == robot.position_lower[2]


def test_ideal_actuators_neither_saturate_nor_stop_at_the_limits(robot):
    """actuator_limits = False: the command beyond the torque limit is applied as it is and the
    joint driven through its lower position limit goes on."""
    drive = make_drive(robot, ideal=True, actuator_limits=False)
    limited = make_drive(robot, ideal=True)
    q0 = np.array([0.0, 0.0, robot.position_lower[2] + 0.01])
    for d in (drive, limited):
        d.reset(q0)
    push = np.array([0.0, 0.0, -3.0 * robot.torque_limit[2]])
    for _ in range(200):
        limited.apply(robot.gravity(limited.plant.q) + push)
        tau = robot.gravity(drive.plant.q) + push
        drive.apply(tau)
        np.testing.assert_array_equal(drive.sample().effort, tau)    # applied as commanded
    assert drive.effort[2] < -2.0 * robot.torque_limit[2]        # not saturated
    assert not drive.saturation_count.any() and limited.saturation_count[2] > 0
    assert drive.plant.q[2] < robot.position_lower[2] - 0.1      # no end stop
    assert not drive.position_limit_hit.any() and limited.position_limit_hit[2]
    assert limited.plant.q[2] == robot.position_lower[2]


@pytest.mark.parametrize('tau,reason', [
    ([1.0, 2.0], 'expected 3 efforts, got 2'),
    ([1.0, float('nan'), 3.0], 'non-finite effort'),
    ([1.0, 2.0, float('inf')], 'non-finite effort'),
])
def test_check_command_gives_the_reason(tau, reason):
    assert reason in check_command(tau, 3)


def test_check_command_accepts_a_valid_command():
    assert check_command(np.array([1.0, -2.0, 3.0]), 3) is None
    assert check_command([0.0, 0.0, 0.0], 3, step=4, current_step=4) is None


def test_watchdog_counts_engages_and_releases():
    dog = CommandWatchdog(4)
    assert [dog.cycle(False) for _ in range(3)] == [False, False, False]
    assert dog.missed_in_a_row == 3
    assert dog.cycle(False) is True and dog.cycle(False) is True   # engaged, stays engaged
    assert dog.missed_in_a_row == 5
    assert dog.cycle(True) is False and dog.missed_in_a_row == 0   # released by a valid command
    assert dog.cycle(False) is False                                # counting starts again


@pytest.mark.parametrize('limit', [0, -1, 2.5])
def test_watchdog_limit_must_be_a_positive_integer(limit):
    with pytest.raises(ValueError, match='watchdog limit'):
        CommandWatchdog(limit)
