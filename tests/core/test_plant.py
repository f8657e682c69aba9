"""The simulated plant: RK4 accuracy, torque saturation, actuator faults (Eq. 6), lock-in-place."""
import numpy as np
import pytest

from ftc_core.dynamics import BatchDynamics
from ftc_core.faults import FaultSet, FaultSpec, FaultTable
from ftc_core.plant import BatchPlant, Plant
from ftc_core.robot_model import load_robot

DT = 0.002


@pytest.fixture(scope='module')
def robot():
    return load_robot()


def pd_gravity(robot, q, dq, t):
    """A stiff PD law with gravity compensation tracking a sine, evaluated once per period."""
    qd = 0.3 * np.sin(2.0 * t) * np.ones(robot.n)
    dqd = 0.6 * np.cos(2.0 * t) * np.ones(robot.n)
    return robot.gravity(q) + 400.0 * (qd - q) + 40.0 * (dqd - dq)


def run(robot, substeps, seconds, faults=None):
    plant = Plant(robot, faults or FaultSet(robot.joint_names), DT, substeps=substeps)
    plant.reset(np.zeros(robot.n))
    qs = []
    for _ in range(round(seconds / DT)):
        plant.step(pd_gravity(robot, plant.q, plant.dq, plant.t))
        qs.append(plant.q.copy())
    return np.array(qs), plant


def test_one_rk4_step_per_period_matches_a_fine_reference(robot):
    coarse, _ = run(robot, 1, 2.0)
    fine, _ = run(robot, 64, 2.0)
    # Below half an encoder count (6.4e-6 rad on joints 1-2). The Coulomb friction's sign change
    # makes the convergence first order, so more sub-steps buy little (about 2e-6 rad here).
    assert np.max(np.abs(coarse - fine)) < 3e-6


def test_time_advances_on_the_exact_period_grid(robot):
    _, plant = run(robot, 3, 1.0)
    assert plant.t == 500 * DT


def test_commands_beyond_the_torque_limits_are_saturated_and_counted(robot):
    plant = Plant(robot, FaultSet(robot.joint_names), DT)
    plant.reset(np.zeros(robot.n))
    limit = robot.torque_limit
    applied = plant.step(np.array([2.0 * limit[0], 0.5 * limit[1], -3.0 * limit[2]]))
    np.testing.assert_array_equal(applied, [limit[0], 0.5 * limit[1], -limit[2]])
    np.testing.assert_array_equal(plant.saturation_count, [1, 0, 1])


def test_applied_torque_follows_eq6(robot):
    faults = FaultSet(robot.joint_names)
    faults.add(FaultSpec('loss_of_effectiveness', 1, start=0.0, profile='constant',
                         amplitude=0.25))
    faults.add(FaultSpec('bias', 2, start=0.0, profile='constant', amplitude=-7.0))
    plant = Plant(robot, faults, DT)
    plant.reset(np.zeros(robot.n))
    tau = np.array([10.0, 20.0, 30.0])
    np.testing.assert_allclose(plant.step(tau), [10.0, 0.75 * 20.0, 30.0 - 7.0])


def test_a_time_varying_fault_is_evaluated_inside_the_period(robot):
    """A bias that switches on mid-period acts on the second half of it only."""
    def final_velocity(start):
        faults = FaultSet(robot.joint_names)
        faults.add(FaultSpec('bias', 0, start=start, profile='constant', amplitude=50.0))
        plant = Plant(robot, faults, DT, substeps=8)
        plant.reset(np.zeros(robot.n))
        plant.step(robot.gravity(np.zeros(robot.n)))
        return plant.dq[0]

    m11 = robot.mass_matrix(np.zeros(robot.n))[0, 0]
    assert final_velocity(0.0) == pytest.approx(50.0 / m11 * DT, rel=0.05)
    assert final_velocity(DT / 2) == pytest.approx(0.5 * final_velocity(0.0), rel=0.05)


def test_lock_in_place_holds_the_joint_where_the_lock_began(robot):
    faults = FaultSet(robot.joint_names)
    faults.add(FaultSpec('lock_in_place', 1, start=0.5, duration=0.5))
    qs, plant = run(robot, 1, 1.5, faults)
    k_lock = round(0.5 / DT)  # row k holds the state after period k
    held = qs[k_lock:k_lock + 250, 1]
    assert np.all(held == qs[k_lock - 1, 1])
    assert np.ptp(qs[k_lock:k_lock + 250, 0]) > 0.05  # the others keep moving
    assert not np.all(qs[-50:, 1] == qs[k_lock - 1, 1])  # released after the window
    assert not plant.locked.any()


def test_total_failure_leaves_the_joint_to_gravity(robot):
    q0 = np.array([0.0, 0.3, 0.0])
    faults = FaultSet(robot.joint_names)
    faults.add(FaultSpec('total_failure', 1, start=0.0))
    plant = Plant(robot, faults, DT)
    plant.reset(q0)
    hold = robot.gravity(q0)
    applied = plant.step(hold)
    assert applied[1] == 0.0 and applied[2] == hold[2]
    for _ in range(50):
        plant.step(robot.gravity(plant.q))
    assert plant.q[1] > q0[1] + 0.01  # the upper arm falls forward under its weight


def test_a_locked_joint_reports_the_torque_that_holds_it(robot):
    """At rest, with joint 2's actuator giving nothing, the lock carries joint 2's weight."""
    q0 = np.array([0.2, 0.4, -0.3])
    faults = FaultSet(robot.joint_names)
    faults.add(FaultSpec('lock_in_place', 1, start=0.0))
    plant = Plant(robot, faults, DT)
    plant.reset(q0)
    tau = robot.gravity(q0)
    tau[1] = 0.0
    applied = plant.step(tau)
    np.testing.assert_allclose(applied, robot.gravity(q0), atol=1e-9)
    assert plant.q[1] == q0[1] and plant.dq[1] == 0.0


def test_brakes_hold_every_joint_and_release(robot):
    plant = Plant(robot, FaultSet(robot.joint_names), DT)
    plant.reset(np.zeros(robot.n), dq0=np.array([0.5, -0.5, 0.5]))
    plant.brakes = True
    q_held = plant.q.copy()
    for _ in range(10):
        applied = plant.step(np.zeros(robot.n))
    np.testing.assert_array_equal(plant.q, q_held)
    np.testing.assert_allclose(applied, robot.gravity(q_held), atol=1e-9)
    plant.brakes = False
    plant.step(np.zeros(robot.n))
    assert not np.array_equal(plant.q, q_held)  # unpowered, the arm sags once released


def _mixed_runs():
    """Four runs that differ in faults (a lock, a total failure, sines, ramps), torque limits
    (one ideal), start pose and brakes."""
    sine = dict(profile='sine', amplitude=60.0, frequency=0.25)
    return [
        [FaultSpec('bias', 1, 0.1, **sine),
         FaultSpec('loss_of_effectiveness', 1, 0.05, profile='ramp', amplitude=0.5,
                   rise_time=0.2)],
        [],
        [FaultSpec('total_failure', 0, 0.1, 0.2),
         FaultSpec('bias', 2, 0.0, profile='step', amplitude=-8.0, rise_time=0.15)],
        [FaultSpec('lock_in_place', 1, 0.12, 0.2),
         FaultSpec('bias', 0, 0.0, profile='constant', amplitude=5.0)],
    ]


def _run_batch(robot, runs, limits, q0, braked, substeps, steps):
    """Step a BatchPlant of the runs under a PD law (per-run constant feed-forward)."""
    plant = BatchPlant(BatchDynamics(robot), FaultTable(runs, robot.n), DT, substeps, limits)
    plant.reset(q0)
    feed = np.array([robot.gravity(q) for q in q0])
    qs, applied = [], []
    for k in range(steps):
        t = plant.t
        qd = 0.3 * np.sin(2.0 * t) * np.ones_like(plant.q)
        plant.brakes[:] = braked[:, 0] & (40 <= k < 70)
        applied.append(plant.step(feed + 400.0 * (qd - plant.q) + 40.0 * (-plant.dq)))
        qs.append(np.stack([plant.q, plant.dq, plant.locked.astype(float),
                            plant.saturation_count.astype(float)]))
    return np.array(qs), np.array(applied)


@pytest.mark.parametrize('substeps', [1, 3])
def test_a_batch_of_mixed_runs_equals_each_run_alone(robot, substeps):
    """Each member of a batch (N = 4) follows the trajectory it follows alone (N = 1), bit for
    bit: the masks of locks, brakes and saturation keep the runs apart."""
    runs = _mixed_runs()
    limits = np.array([robot.torque_limit, robot.torque_limit, 0.5 * robot.torque_limit,
                       np.full(robot.n, np.inf)])
    q0 = np.array([[0.0, 0.0, 0.0], [0.1, 0.2, -0.1], [0.0, 0.3, 0.0], [-0.2, 0.1, 0.2]])
    braked = np.array([[False], [True], [False], [False]])
    batch, applied = _run_batch(robot, runs, limits, q0, braked, substeps, 200)
    # rows: step; q, dq, locked, saturation_count; run; joint
    assert batch[100, 2, 3, 1] and not batch[100, 2, 3, [0, 2]].any()   # run 3: joint 2 locked
    assert batch[50, 2, 1].all() and not batch[50, 2, [0, 2]].any()   # run 1 braked, alone
    assert batch[-1, 3, 2].any() and not batch[-1, 3, 3].any()    # run 2 saturated, 3 is ideal
    for i in range(len(runs)):
        alone, applied_alone = _run_batch(robot, runs[i:i + 1], limits[i:i + 1], q0[i:i + 1],
                                          braked[i:i + 1], substeps, 200)
        np.testing.assert_array_equal(batch[:, :, i:i + 1], alone)
        np.testing.assert_array_equal(applied[:, i:i + 1], applied_alone)


def test_the_one_run_plant_is_the_batch_of_one(robot):
    """Plant (arrays (n,), an editable FaultSet) gives what a one-run BatchPlant gives."""
    runs = _mixed_runs()[3:]
    faults = FaultSet(robot.joint_names)
    for spec in runs[0]:
        faults.add(spec)
    q0 = np.array([[-0.2, 0.1, 0.2]])
    batch, applied = _run_batch(robot, runs, robot.torque_limit, q0, np.array([[False]]), 1, 150)
    plant = Plant(robot, faults, DT)
    plant.reset(q0[0])
    feed = robot.gravity(q0[0])
    for k in range(150):
        qd = 0.3 * np.sin(2.0 * plant.t) * np.ones(robot.n)
        tau = plant.step(feed + 400.0 * (qd - plant.q) + 40.0 * (-plant.dq))
        np.testing.assert_array_equal(tau, applied[k, 0])
        np.testing.assert_array_equal(plant.q, batch[k, 0, 0])
        np.testing.assert_array_equal(plant.locked, batch[k, 2, 0].astype(bool))
