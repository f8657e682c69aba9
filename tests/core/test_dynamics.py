"""RobotDynamics: Eq. 1 terms, Eq. 44 friction, Eq. 8 bias, energies."""
import numpy as np
import pytest

from ftc_core.dynamics import RobotDynamics
from ftc_core.robot_model import ModelError, load_robot

G = 9.81


@pytest.fixture(scope='module')
def robot():
    return load_robot()


@pytest.fixture(scope='module')
def no_armature(robot):
    """The same arm with the rotor inertia removed, to isolate the armature."""
    model = robot.model.copy()
    model.armature = np.zeros(robot.n)
    return RobotDynamics(model, robot.drive_train)


def random_states(robot, count, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(robot.position_lower, robot.position_upper, (count, robot.n))
    dq = rng.uniform(-robot.velocity_limit, robot.velocity_limit, (count, robot.n))
    return rng, q, dq


def test_mass_matrix_symmetric_positive_definite(robot):
    _, qs, _ = random_states(robot, 200, 1)
    for q in qs:
        m = robot.mass_matrix(q)
        assert m.shape == (3, 3)
        np.testing.assert_array_equal(m, m.T)
        assert np.linalg.eigvalsh(m)[0] > 0.1      # well away from singular (min ~0.21)


def test_armature_on_the_diagonal_and_in_pinocchio_algorithms(robot, no_armature):
    """Pinocchio 4.1 crba, rnea and aba all include model.armature."""
    rng, qs, dqs = random_states(robot, 20, 2)
    arm = np.diag(robot.armature)
    assert np.all(robot.armature > 0.04)
    for q, dq in zip(qs, dqs):
        m0 = no_armature.mass_matrix(q)
        np.testing.assert_allclose(robot.mass_matrix(q) - m0, arm, atol=1e-12)
        ddq = rng.normal(size=3)
        np.testing.assert_allclose(robot.inverse_dynamics(q, dq, ddq)
                                   - no_armature.inverse_dynamics(q, dq, ddq), arm @ ddq,
                                   atol=1e-10)
        tau = rng.normal(scale=30, size=3)
        expected = np.linalg.solve(m0 + arm, tau - no_armature.bias(q, dq))
        np.testing.assert_allclose(robot.forward_dynamics(q, dq, tau), expected, atol=1e-9)
    np.testing.assert_allclose(robot.kinetic_energy(qs[0], dqs[0]) - no_armature.kinetic_energy(
        qs[0], dqs[0]), 0.5 * np.sum(robot.armature * dqs[0] ** 2), rtol=1e-12)


def test_eq1_forward_inverse_identity(robot):
    rng, qs, dqs = random_states(robot, 200, 3)
    dqs[::4, 1] = 0.0                               # sgn(0) = 0 on some joints
    for q, dq in zip(qs, dqs):
        tau = rng.uniform(-robot.torque_limit, robot.torque_limit)
        ddq = robot.forward_dynamics(q, dq, tau)
        np.testing.assert_allclose(robot.inverse_dynamics(q, dq, ddq), tau, rtol=0, atol=1e-9)
        ddq = rng.normal(scale=5.0, size=3)
        np.testing.assert_allclose(robot.forward_dynamics(q, dq, robot.inverse_dynamics(q, dq, ddq)),
                                   ddq, rtol=0, atol=1e-9)
        # Eq. 1 term by term: M ddq + C dq + G + F_f = tau, H = C dq + G + F_f (Eq. 8)
        h = robot.bias(q, dq)
        np.testing.assert_allclose(h, robot.coriolis(q, dq) + robot.gravity(q) + robot.friction(dq),
                                   atol=1e-10)
        np.testing.assert_allclose(robot.mass_matrix(q) @ ddq + h, robot.inverse_dynamics(q, dq, ddq),
                                   atol=1e-9)


def test_friction_eq44(robot):
    dq = np.array([2.0, -0.5, 0.0])
    np.testing.assert_allclose(robot.friction(dq), [0.2 + 0.6, -0.2 - 0.15, 0.0])
    np.testing.assert_array_equal(robot.friction(np.zeros(3)), np.zeros(3))
    frictionless = load_robot(ModelError(friction_scale=0.0))
    np.testing.assert_array_equal(frictionless.friction(dq), np.zeros(3))


def test_coriolis_properties(robot):
    """C(q, dq) dq: zero at rest, quadratic in dq, and dq^T C dq = 1/2 dq^T dM/dt dq (power)."""
    _, qs, dqs = random_states(robot, 20, 4)
    for q, dq in zip(qs, dqs):
        np.testing.assert_allclose(robot.coriolis(q, np.zeros(3)), 0.0, atol=1e-12)
        c = robot.coriolis(q, dq)
        np.testing.assert_allclose(robot.coriolis(q, 2.0 * dq), 4.0 * c, atol=1e-9)
        h = 1e-6
        m_dot = (robot.mass_matrix(q + h * dq) - robot.mass_matrix(q - h * dq)) / (2 * h)
        assert dq @ c == pytest.approx(0.5 * dq @ m_dot @ dq, rel=1e-6, abs=1e-8)


# Hand calculation of G(q) (Eq. 1). Joint 1 is vertical: no gravity torque. Joints 2, 3 turn
# about +y, so the holding torque is G_j = -g * sum_i m_i * (horizontal x-distance of COM_i in
# front of joint j). COMs in their link frames (robot_model.md): link_2 6.0 kg at (0, 0.175);
# link_3 8.5 kg at (x, z) = (0.109941, 0.067059); elbow a2 = 0.350 above the shoulder.
M2, X2, Z2 = 6.0, 0.0, 0.175
M3, X3, Z3 = 8.5, 0.109941, 0.067059
A2 = 0.350


def hand_gravity(q, payload=0.0, xp=0.43, zp=0.10):
    s2, c2 = np.sin(q[1]), np.cos(q[1])
    s23, c23 = np.sin(q[1] + q[2]), np.cos(q[1] + q[2])
    lever2 = X2 * c2 + Z2 * s2                      # link_2 COM in front of the shoulder
    elbow = A2 * s2                                 # elbow in front of the shoulder
    lever3 = X3 * c23 + Z3 * s23                    # link_3 COM in front of the elbow
    lever_p = xp * c23 + zp * s23                   # payload in front of the elbow
    g3 = -G * (M3 * lever3 + payload * lever_p)
    g2 = -G * (M2 * lever2 + M3 * (elbow + lever3) + payload * (elbow + lever_p))
    return np.array([0.0, g2, g3])


@pytest.mark.parametrize('q', [(0.0, 0.0, 0.0), (0.7, np.pi / 2, 0.0), (-0.4, 0.5, -1.2),
                               (2.0, -np.pi / 2, np.pi / 2), (0.0, np.pi / 6, np.pi / 6)])
def test_gravity_hand_calculation(robot, q):
    q = np.array(q)
    np.testing.assert_allclose(robot.gravity(q), hand_gravity(q), rtol=0, atol=1e-4)
    loaded = load_robot(ModelError(payload_mass=6.0))
    np.testing.assert_allclose(loaded.gravity(q), hand_gravity(q, payload=6.0), rtol=0, atol=1e-4)


def test_gravity_at_zero_pose_numbers(robot):
    """q = 0 written out: only link_3 (8.5 kg, 0.109941 m ahead of both axes) loads J2 and J3."""
    np.testing.assert_allclose(robot.gravity(np.zeros(3)), [0.0, -9.1674, -9.1674], atol=1e-4)


def test_energy_conservation_frictionless_unactuated():
    """RK4, dt = 1 ms, 3 s, tau = 0, friction off via the model: E = T + V is conserved."""
    arm = load_robot(ModelError(friction_scale=0.0))
    q, dq = np.array([0.3, 0.4, -0.5]), np.array([1.0, -0.8, 1.2])
    tau = np.zeros(3)
    fd = arm.forward_dynamics

    def energy(q, dq):
        return arm.kinetic_energy(q, dq) + arm.potential_energy(q)

    e0 = energy(q, dq)
    dt, steps = 1e-3, 3000
    drift = 0.0
    kinetic_max = 0.0
    for _ in range(steps):
        k1q, k1v = dq, fd(q, dq, tau)
        k2q, k2v = dq + 0.5 * dt * k1v, fd(q + 0.5 * dt * k1q, dq + 0.5 * dt * k1v, tau)
        k3q, k3v = dq + 0.5 * dt * k2v, fd(q + 0.5 * dt * k2q, dq + 0.5 * dt * k2v, tau)
        k4q, k4v = dq + dt * k3v, fd(q + dt * k3q, dq + dt * k3v, tau)
        q = q + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        dq = dq + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        drift = max(drift, abs(energy(q, dq) - e0))
        kinetic_max = max(kinetic_max, arm.kinetic_energy(q, dq))
    # a non-trivial motion: the arm swings through several J of exchange
    assert kinetic_max > 5.0
    # relative to the energy exchanged (max kinetic energy), not to E0, which holds the large
    # constant m g z of the links above the base frame
    assert drift / kinetic_max < 1e-7, (drift, kinetic_max)
    print(f"energy drift {drift:.3e} J, max kinetic {kinetic_max:.2f} J")


def test_returned_arrays_are_not_aliased(robot):
    q1, q2 = np.array([0.1, 0.2, 0.3]), np.array([-0.5, 1.0, -1.0])
    dq = np.array([0.5, -0.5, 1.0])
    for call in (lambda q: robot.mass_matrix(q), lambda q: robot.gravity(q),
                 lambda q: robot.bias(q, dq), lambda q: robot.coriolis(q, dq),
                 lambda q: robot.forward_dynamics(q, dq, np.ones(3)),
                 lambda q: robot.inverse_dynamics(q, dq, np.ones(3))):
        a = call(q1)
        kept = a.copy()
        call(q2)
        np.testing.assert_array_equal(a, kept)
    f = robot.friction(dq)
    f[:] = 0.0
    np.testing.assert_array_equal(robot.coulomb, [0.2, 0.2, 0.2])   # not through a view
