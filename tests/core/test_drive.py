"""SimulatedDrive: what a sample reports, end stops, command checks and the watchdog."""
import numpy as np
import pytest

from ftc_core.drive import BatchDrive, CommandWatchdog, SimulatedDrive, check_command
from ftc_core.dynamics import BatchDynamics
from ftc_core.encoder import BatchEncoder, Encoder
from ftc_core.faults import FaultSet, FaultSpec, FaultTable
from ftc_core.plant import BatchPlant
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


def test_a_batch_of_mixed_drives_equals_each_drive_alone(robot):
    """Four runs (faults, actuator limits or ideal actuators, encoder filters, brakes, a run
    pushed into its end stop, a run given a NaN command) in one BatchDrive: each run reports
    what its own SimulatedDrive reports, bit for bit; the NaN run does not stop the others."""
    runs = [[FaultSpec('bias', 1, 0.1, profile='sine', amplitude=40.0, frequency=0.5)],
            [FaultSpec('lock_in_place', 2, 0.05, 0.1)],
            [],
            [FaultSpec('loss_of_effectiveness', 0, 0.0, profile='constant', amplitude=0.3)]]
    limited = np.array([True, True, False, True])
    cutoff = np.array([[0.0], [50.0], [0.0], [20.0]])
    N, n = len(runs), robot.n
    train = robot.drive_train
    inf = np.full(n, np.inf)
    limits = np.where(limited[:, None], robot.torque_limit, inf)
    lower = np.where(limited[:, None], robot.position_lower, -inf)
    upper = np.where(limited[:, None], robot.position_upper, inf)
    plant = BatchPlant(BatchDynamics(robot), FaultTable(runs, n), DT, 1, limits)
    encoder = BatchEncoder(train.encoder_lines, train.gear_ratio, DT, cutoff, N=N)
    batch = BatchDrive(plant, encoder, lower, upper)
    q0 = np.array([[0.0, 0.0, robot.position_lower[2] + 0.01], [0.1, 0.2, 0.0],
                   [0.0, 0.3, 0.0], [-0.2, 0.1, 0.2]])
    batch.reset(q0)
    alone = []
    for i in range(N):
        faults = FaultSet(robot.joint_names)
        for spec in runs[i]:
            faults.add(spec)
        drive = SimulatedDrive(robot, faults, Encoder(train.encoder_lines, train.gear_ratio, DT,
                                                      cutoff_hz=float(cutoff[i, 0])),
                               DT, actuator_limits=bool(limited[i]))
        drive.reset(q0[i])
        alone.append(drive)
    push = np.array([0.0, 0.0, -robot.torque_limit[2]])
    for k in range(120):
        s = batch.sample()
        tau = np.array([robot.gravity(q) for q in s.q]) + 300.0 * (q0 - s.q_meas)
        tau[0] += push                                     # run 0 into joint 3's lower stop
        tau[3] = np.nan if k == 80 else tau[3]             # run 3 diverges at step 80
        batch.brakes = [False, False, 30 <= k < 50, False]
        batch.apply(tau)
        if k == 40:     # a braked period reports no effort, in the braked run only
            assert np.isnan(batch.effort[2]).all() and np.isfinite(batch.effort[[0, 1, 3]]).all()
        for i, drive in enumerate(alone):
            if i == 3 and k > 80:
                continue
            one = drive.sample()
            for field in ('q_meas', 'dq_meas', 'effort', 'q', 'dq', 'tau_applied'):
                np.testing.assert_array_equal(getattr(s, field)[i], getattr(one, field))
            assert one.step == s.step and one.t == s.t
            drive.brakes = bool(batch.brakes[i])
            if i == 3 and k == 80:
                with pytest.raises(ValueError, match='not finite'):
                    drive.apply(tau[i])
                continue
            drive.apply(tau[i])
            np.testing.assert_array_equal(drive.saturated, batch.saturated[i])
            np.testing.assert_array_equal(drive.at_limit, batch.at_limit[i])
    np.testing.assert_array_equal(batch.finite, [True, True, True, False])
    np.testing.assert_array_equal(batch.position_limit_hit[:3],
                                  [d.position_limit_hit for d in alone[:3]])
    assert batch.position_limit_hit[0, 2] and not batch.position_limit_hit[1:].any()
    np.testing.assert_array_equal(batch.saturation_count[:3],
                                  [d.saturation_count for d in alone[:3]])
