"""ftc_core.drive additions the driver node uses: stamp check, joint order, fault swap, per-period
saturation / end-stop flags and the run's timing statistics."""
import math

import numpy as np
import pytest

from ftc_core.drive import (CommandWatchdog, LoopTiming, SimulatedDrive, check_command,
                            command_order)
from ftc_core.encoder import Encoder
from ftc_core.faults import FaultSet, FaultSpec
from ftc_core.robot_model import load_robot

DT = 0.002


@pytest.fixture(scope='module')
def robot():
    return load_robot()


def make_drive(robot, faults=None):
    dtr = robot.drive_train
    enc = Encoder(dtr.encoder_lines, dtr.gear_ratio, DT)
    drive = SimulatedDrive(robot, faults or FaultSet(robot.joint_names), enc, DT)
    drive.reset(np.zeros(robot.n))
    return drive


def test_check_command_stamp_against_current_step():
    tau = [1.0, 2.0, 3.0]
    assert check_command(tau, 3) is None
    assert check_command(tau, 3, step=7, current_step=7) is None
    assert 'stale' in check_command(tau, 3, step=6, current_step=7)
    assert 'future' in check_command(tau, 3, step=8, current_step=7)
    assert 'grid' in check_command(tau, 3, step=None, current_step=7)
    # shape and finiteness are checked first
    assert 'expected 3' in check_command([1.0, 2.0], 3, step=7, current_step=7)
    assert 'non-finite' in check_command([1.0, math.nan, 3.0], 3, step=7, current_step=7)


def test_command_order():
    names = ('joint_1', 'joint_2', 'joint_3')
    assert command_order(names, names) == (None, None)
    assert command_order([], names) == (None, None)
    order, reason = command_order(['joint_3', 'joint_1', 'joint_2'], names)
    assert reason is None
    effort = np.array([30.0, 10.0, 20.0])
    assert effort[order].tolist() == [10.0, 20.0, 30.0]
    assert 'unknown' in command_order(['joint_1', 'joint_2', 'elbow'], names)[1]
    assert 'permutation' in command_order(['joint_1', 'joint_1', 'joint_2'], names)[1]
    assert 'permutation' in command_order(['joint_1', 'joint_2'], names)[1]
    assert command_order(['joint_1', 'joint_2'], names)[0] is None


def test_fault_swap_changes_the_applied_torque(robot):
    drive = make_drive(robot)
    tau = robot.gravity(np.zeros(robot.n))
    drive.apply(tau)
    assert np.allclose(drive.tau_applied, tau)
    faults = FaultSet(robot.joint_names)
    faults.add(FaultSpec('bias', 1, 0.0, profile='constant', amplitude=10.0))
    drive.faults = faults
    assert drive.faults is faults and drive.plant.faults is faults
    drive.apply(tau)
    assert drive.tau_applied[1] == pytest.approx(tau[1] + 10.0)
    with pytest.raises(ValueError):
        drive.faults = FaultSet(('a', 'b'))


def test_saturation_and_end_stop_flags(robot):
    drive = make_drive(robot)
    limit = robot.torque_limit
    drive.apply(np.array([2.0 * limit[0], 0.0, -2.0 * limit[2]]))
    assert drive.saturated.tolist() == [True, False, True]
    assert drive.saturation_count.tolist() == [1, 0, 1]
    drive.apply(np.zeros(robot.n))
    assert not drive.saturated.any()
    # drive joint_1 into its upper end stop with the full torque
    for _ in range(3000):
        drive.apply(np.array([limit[0], 0.0, 0.0]) + robot.gravity(drive.plant.q))
        if drive.at_limit[0]:
            break
    assert drive.at_limit[0] and drive.position_limit_hit[0]
    assert drive.plant.q[0] == robot.position_upper[0]
    drive.apply(np.array([-limit[0], 0.0, 0.0]) + robot.gravity(drive.plant.q))
    assert not drive.at_limit[0] and drive.position_limit_hit[0]   # latched
    drive.reset(np.zeros(robot.n))
    assert not drive.at_limit.any() and not drive.position_limit_hit.any()


def test_watchdog_with_brakes_holds_the_arm(robot):
    drive = make_drive(robot)
    dog = CommandWatchdog(3)
    held = [dog.cycle(False) for _ in range(3)]
    assert held == [False, False, True]
    drive.brakes = True
    q0 = drive.plant.q.copy()
    drive.apply(np.zeros(robot.n))   # no gravity compensation, but braked
    assert np.array_equal(drive.plant.q, q0)
    assert dog.cycle(True) is False


def test_loop_timing_summary():
    timing = LoopTiming(DT)
    s = timing.summary()
    assert s['ticks'] == 0 and math.isnan(s['in_time_share']) and math.isnan(s['latency_p50'])
    for i in range(100):
        timing.tick(None if i == 0 else DT + (0.001 if i == 50 else 0.0), in_time=i % 10 != 0)
        timing.latency(0.0005)
    s = timing.summary()
    assert s['ticks'] == 100 and s['in_time_share'] == pytest.approx(0.9)
    assert s['period_p50'] == pytest.approx(DT)
    assert s['period_max'] == pytest.approx(DT + 0.001)
    assert s['latency_p99'] == pytest.approx(0.0005)
