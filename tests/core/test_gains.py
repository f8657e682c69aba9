import numpy as np
import pytest

from ftc_core.eso import ExtendedStateObserver, torque_equivalent
from ftc_core.gains import (ControllerGains, DetectionSettings, EsoGains, GainError, closed_loop_matrix,
                            closed_loop_stability, configuration_grid, load_preset,
                            mass_matrices_at, validate_closed_loop)

DT = 0.002


def test_paper_presets_load_with_paper_numbers():
    sim = load_preset('paper_simulation')
    assert sim.eso == EsoGains((8.0, 28.0, 7.0), (0.01,) * 3, 1.0)
    g = sim.controllers['aftc_ssmc']
    assert (g.c, g.alpha, g.kappa, g.k1, g.k2, g.k3, g.lam) == (
        (7.0,) * 3, (20.0,) * 3, (0.5,) * 3, (220.0,) * 3, (250.0,) * 3, (30.0,) * 3, (1.7,) * 3)
    assert sim.controllers['pftc_smc'].k3 == (0.0,) * 3
    exp = load_preset('paper_experiment')
    assert exp.eso == EsoGains((2.0, 3.0, 0.3), (0.01,) * 3, 0.05)
    g = exp.controllers['aftc_smc']
    assert (g.c, g.k1, g.k2, g.lam) == ((3.0,) * 3, (50.0, 110.0, 90.0), (50.0, 100.0, 90.0), (1.6,) * 3)
    g = exp.controllers['aftc_ssmc']
    assert (g.alpha, g.kappa, g.k3) == ((3.0,) * 3, (1.5,) * 3, (30.0,) * 3)


@pytest.mark.parametrize('kw,message', [
    (dict(alpha=(1.0, 1.0, 2.0)), r'not Hurwitz .*a1 a2 > a3'),
    (dict(alpha=(8.0, -28.0, 7.0)), r'not Hurwitz'),
    (dict(alpha=(8.0, 28.0)), r'three'),
    (dict(eps=(0.01, 1.0, 0.01)), r'eso\.eps\[joint 2\] = 1\.0: violates 0 < eps < 1'),
    (dict(eps=0.0), r'eso\.eps\[joint 1\].*0 < eps < 1'),
    (dict(v=0.0), r'eso\.v = 0\.0: violates 0 < v <= 1'),
    (dict(v=1.5), r'0 < v <= 1'),
    (dict(eps=(0.01, float('nan'), 0.01)), r'eps\[joint 2\] = nan: not finite'),
])
def test_bad_eso_sets_rejected(kw, message):
    good = dict(alpha=(8.0, 28.0, 7.0), eps=0.01, v=1.0)
    good.update(kw)
    with pytest.raises(GainError, match=message):
        EsoGains.create(3, **good)


@pytest.mark.parametrize('law,kw,message', [
    ('aftc_ssmc', dict(k3=0.4), r'aftc_ssmc\.k3\[joint 1\] = 0\.4: violates Theorem 2: k3 > kappa'),
    ('aftc_ssmc', dict(k3=(30.0, 30.0, 0.5)), r'k3\[joint 3\] = 0\.5: violates Theorem 2'),
    ('aftc_ssmc', dict(k1=(220.0, -1.0, 220.0)), r'k1\[joint 2\] = -1\.0: violates k1 >= 0'),
    ('aftc_ssmc', dict(c=float('nan')), r'c\[joint 1\] = nan: not finite'),
    ('aftc_ssmc', dict(k2=(250.0, 250.0)), r'k2 = .*need a scalar or 3 values'),
    ('aftc_ssmc', dict(lam=0.0), r'lam\[joint 1\] = 0\.0: violates lam > 0'),
    ('aftc_smc', dict(alpha=20.0), r'aftc_smc\.alpha\[joint 1\] = 20\.0: violates alpha = 0'),
    ('bang_bang', dict(), r'unknown law'),
])
def test_bad_controller_sets_rejected(law, kw, message):
    good = dict(c=7.0, k1=220.0, k2=250.0, lam=1.7)
    if law == 'aftc_ssmc':
        good.update(alpha=20.0, kappa=0.5, k3=30.0)
    good.update(kw)
    with pytest.raises(GainError, match=message):
        ControllerGains.create(3, law, **good)


def test_bad_preset_file_names_preset(tmp_path):
    path = tmp_path / 'g.yaml'
    path.write_text('bad:\n  eso: {alpha: [8, 28, 7], eps: 0.01, v: 1.0}\n'
                    '  detection: {lower: -1, upper: 1}\n'
                    '  controllers:\n    aftc_ssmc: {c: 7, alpha: 20, kappa: 40, k1: 1, k2: 1, k3: 30, lam: 1}\n')
    with pytest.raises(GainError, match=r'bad\.controllers\.aftc_ssmc\.k3\[joint 1\] = 30\.0.*Theorem 2'):
        load_preset('bad', path=path)
    with pytest.raises(GainError, match='no preset'):
        load_preset('missing', path=path)


def test_preset_without_a_section_is_refused_by_name(tmp_path):
    path = tmp_path / 'g.yaml'
    path.write_text('p:\n  eso: {alpha: [8, 28, 7], eps: 0.01, v: 1.0}\n  controllers: {}\n')
    with pytest.raises(GainError, match=r'p: missing section\(s\) detection'):
        load_preset('p', path=path)


def test_detection_band_must_be_ordered():
    with pytest.raises(GainError, match=r'detection\.upper\[joint 2\] = -3\.0: violates upper > lower'):
        DetectionSettings.create(3, lower=-2.0, upper=[1.0, -3.0, 1.0])


def test_closed_loop_matrix_matches_hand_built_smc_loop():
    """PFTC-SMC at M = m I, no filter: the (q, dq) block is the ZOH double integrator loop."""
    g = load_preset('paper_simulation')
    m = 0.8
    a = closed_loop_matrix(g.eso, g.controllers['pftc_smc'], m * np.eye(3), DT)
    k = 250.0 + 220.0 / 1.7
    fb = np.array([[-7 * k / m, -(7 + k / m)]])        # acc = -(c + K/m) dq - c K/m q
    plant = np.array([[1, DT], [0, 1]]) + np.array([[DT * DT / 2], [DT]]) @ fb
    np.testing.assert_allclose(a[np.ix_([0, 3], [0, 3])], plant, rtol=1e-9)
    expected = max(np.abs(np.linalg.eigvals(plant)))
    rep = closed_loop_stability(g.eso, g.controllers['pftc_smc'], [m * np.eye(3)], DT)
    assert rep.spectral_radius == pytest.approx(max(expected, 0.9861), abs=1e-3)


def test_discrete_loop_rejects_light_inertia_and_reports_worst():
    g = load_preset('paper_simulation')
    ctrl = g.controllers['aftc_ssmc']
    heavy = [np.diag([2.0, 1.5, 1.0])]
    rep = validate_closed_loop(g.eso, ctrl, heavy, DT)
    assert 0.999 < rep.spectral_radius < 1.0 and rep.margin > 0
    light = heavy + [np.diag([2.0, 0.1, 1.0])]
    with pytest.raises(GainError, match=r'spectral radius \d+\.\d+ >= 1 \(worst configuration 1, joint 2'):
        validate_closed_loop(g.eso, ctrl, light, DT)
    # the same gains at a 5x faster sample time are stable at the light inertia
    assert closed_loop_stability(g.eso, ctrl, light, DT / 5).spectral_radius < 1.0


def test_velocity_filter_pole_matches_hand_built_loop():
    """PFTC-SMC, dq_f,k = p dq_f,k-1 + (1 - p) dq_k: (q, dq, dq_f) loop built by hand."""
    g = load_preset('paper_simulation')
    m, k = 0.3, 250.0 + 220.0 / 1.7                      # unstable without the filter at 2 ms
    radii = []
    for p in (0.0, 0.5):
        fb = np.array([-7 * k / m, 0.0, -(7 + k / m)])   # acc = -c K/m q - (c + K/m) dq_f
        # new dq_f = p dq_f + (1 - p) dq, acc uses the new dq_f
        meas = np.array([[1, 0, 0], [0, 1 - p, p]])      # (q, dq_f_new) from (q, dq, dq_f)
        acc = fb[[0, 2]] @ meas
        a = np.vstack([np.array([1, DT, 0]) + DT * DT / 2 * acc, np.array([0, 1, 0]) + DT * acc,
                       meas[1]])
        expected = max(np.abs(np.linalg.eigvals(a)))
        rep = closed_loop_stability(g.eso, g.controllers['pftc_smc'], [m * np.eye(3)], DT,
                                    velocity_pole=p)
        assert rep.spectral_radius == pytest.approx(max(expected, 0.9861), abs=1e-3)
        radii.append(rep.spectral_radius)
    assert radii[0] > 1.0 > radii[1]


def test_real_robot_model_paper_experiment():
    robot_model = pytest.importorskip('ftc_core.robot_model')
    robot = robot_model.load_robot()
    g = load_preset('paper_experiment')
    qs = configuration_grid(robot.position_lower, robot.position_upper, points=3) + [np.zeros(3)]
    rep = closed_loop_stability(g.eso, g.controllers['aftc_ssmc'], mass_matrices_at(robot, qs), DT)
    assert np.isfinite(rep.spectral_radius) and len(rep.radii) == len(qs)
    # the observer and the law run on the real model: constant fault torque on joint 2 at rest
    eso = ExtendedStateObserver(g.eso.alpha, g.eso.eps, DT, 3)
    q = np.zeros(3)
    eso.reset(q)
    hold = robot.bias(q, np.zeros(3))                    # gravity-compensating torque
    fault = np.array([0.0, -5.0, 0.0])
    dq = np.zeros(3)
    for _ in range(150):
        phi_hat = eso.update(q, hold, robot)
        acc = robot.forward_dynamics(q, dq, hold + fault)
        q, dq = q + DT * dq + 0.5 * DT * DT * acc, dq + DT * acc
    # tau_ob estimates zeta = -f, i.e. +5 N m on joint 2 (Eq. 8 sign convention)
    np.testing.assert_allclose(torque_equivalent(robot, q, phi_hat), -fault, atol=0.5)


def test_configuration_grid():
    grid = configuration_grid([-1.0, 0.0], [1.0, 2.0], points=3)
    assert len(grid) == 9 and np.allclose(grid[0], [-1, 0]) and np.allclose(grid[-1], [1, 2])


def test_unreadable_or_malformed_presets_file_is_a_gain_error(tmp_path):
    with pytest.raises(GainError, match='cannot read the presets file'):
        load_preset('x', path=tmp_path / 'missing.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('a: [unclosed\n')
    with pytest.raises(GainError, match='not valid YAML'):
        load_preset('x', path=bad)
    bad.write_text('- a list\n')
    with pytest.raises(GainError, match='must map preset names'):
        load_preset('x', path=bad)
