"""FARA-AT2 model: URDF content, drive train, loader and ModelError (docs/robot_model.md)."""
import pathlib
import re
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest
import yaml

import fara_description
import ftc_core
from ftc_core.robot_model import DriveTrain, ModelError, load_robot


@pytest.fixture(scope='module')
def nominal():
    return load_robot()


# -- the inertials are the documented shapes ---------------------------------------------------
def _box(m, dx, dy, dz):
    return np.diag([m * (dy**2 + dz**2), m * (dx**2 + dz**2), m * (dx**2 + dy**2)]) / 12.0


def _cyl(m, r, length, axis):
    radial, axial = m * (3 * r * r + length**2) / 12.0, m * r * r / 2.0
    return np.diag([axial if a == axis else radial for a in 'xyz'])


# (mass kg, centre xyz in the link frame, inertia about the centre): the table of robot_model.md.
SHAPES = {
    'link_1': [(6.0, (0, 0, -0.10), _cyl(6.0, 0.11, 0.30, 'z')),         # turret casting
               (3.0, (0.10, 0, 0), _box(3.0, 0.20, 0.18, 0.20)),         # shoulder housing
               (2.5, (0.15, -0.17, 0), _cyl(2.5, 0.045, 0.18, 'y'))],    # J2 motor + reducer
    'link_2': [(6.0, (0, 0, 0.175), _box(6.0, 0.10, 0.14, 0.45))],       # upper-arm casting
    'link_3': [(2.0, (0, 0, 0.05), _box(2.0, 0.16, 0.14, 0.18)),         # elbow housing
               (1.8, (0, 0.14, 0), _cyl(1.8, 0.04, 0.14, 'y')),          # J3 motor + reducer
               (1.0, (-0.10, 0, 0.10), _cyl(1.0, 0.035, 0.12, 'x')),     # J4 motor (blocked)
               (1.6, (0.175, 0, 0.10), _cyl(1.6, 0.045, 0.25, 'x')),     # forearm tube
               (1.8, (0.35, 0, 0.10), _box(1.8, 0.12, 0.10, 0.12)),      # wrist, J5/J6 motors
               (0.3, (0.415, 0, 0.10), _cyl(0.3, 0.04, 0.03, 'x'))],     # tool flange
}


@pytest.mark.parametrize('link', sorted(SHAPES))
def test_urdf_inertials_are_the_documented_shapes(nominal, link):
    parts = SHAPES[link]
    mass = sum(p[0] for p in parts)
    com = sum(p[0] * np.array(p[1], float) for p in parts) / mass
    inertia = np.zeros((3, 3))
    for m, c, i_c in parts:  # parallel-axis theorem to the link COM
        r = np.array(c, float) - com
        inertia += i_c + m * (r @ r * np.eye(3) - np.outer(r, r))
    body = nominal.model.inertias[nominal.model.getJointId('joint_' + link[-1])]
    assert body.mass == pytest.approx(mass, abs=1e-12)
    np.testing.assert_allclose(body.lever, com, atol=1e-6)          # URDF rounds to 1e-6
    np.testing.assert_allclose(body.inertia, inertia, atol=1e-6)
    assert np.all(np.linalg.eigvalsh(body.inertia) > 0)


def test_kinematics_and_zero_configuration(nominal):
    """DH of the Faraman AS2 and the q = 0 pose: upper arm vertical, forearm horizontal (+x)."""
    model, data = nominal.model, nominal.data
    assert nominal.joint_names == ('joint_1', 'joint_2', 'joint_3')
    pin.framesForwardKinematics(model, data, np.zeros(3))
    pos = {name: data.oMf[model.getFrameId(name)].translation for name in
           ('link_2', 'link_3', 'flange')}
    np.testing.assert_allclose(pos['link_2'], [0.150, 0, 0.475], atol=1e-12)          # a1, d1
    np.testing.assert_allclose(pos['link_3'], [0.150, 0, 0.475 + 0.350], atol=1e-12)  # a2
    np.testing.assert_allclose(pos['flange'], [0.150 + 0.350 + 0.080, 0, 0.825 + 0.100],
                               atol=1e-12)                                # d4 + d6, a3
    # q2 > 0 tilts the upper arm forward, q3 > 0 lowers the forearm, q1 > 0 turns left.
    pin.framesForwardKinematics(model, data, np.array([0.0, 0.1, 0.0]))
    assert data.oMf[model.getFrameId('link_3')].translation[0] > 0.150
    pin.framesForwardKinematics(model, data, np.array([0.0, 0.0, 0.1]))
    assert data.oMf[model.getFrameId('flange')].translation[2] < 0.925
    pin.framesForwardKinematics(model, data, np.array([0.1, 0.0, 0.0]))
    assert data.oMf[model.getFrameId('flange')].translation[1] > 0.0


def test_zero_pose_is_a_sensible_start(nominal):
    """Eq. 53 starts at q = 0 and swings +-pi/6: inside the limits, moderate holding torques."""
    assert np.all(nominal.position_lower < -np.pi / 6) and np.all(nominal.position_upper > np.pi / 6)
    for q in (np.zeros(3), np.full(3, np.pi / 6), np.full(3, -np.pi / 6)):
        ratio = np.abs(nominal.gravity(q)) / nominal.torque_limit
        assert np.all(ratio < 0.25), ratio
    g0 = np.abs(nominal.gravity(np.zeros(3)))
    assert g0[0] == 0.0 and 0.02 < g0[2] / nominal.torque_limit[2] < 0.2


# -- drive train: one copy of every number -----------------------------------------------------
def _raw_files():
    root = ET.parse(fara_description.urdf_path()).getroot()
    with open(fara_description.drive_train_path(), encoding='utf-8') as f:
        cfg = yaml.safe_load(f)
    return root, cfg


def test_package_paths():
    for p in (fara_description.urdf_path(), fara_description.drive_train_path()):
        assert isinstance(p, pathlib.Path) and p.is_file()
    assert fara_description.urdf_path().name == 'fara_at2.urdf'
    assert fara_description.drive_train_path().name == 'drive_train.yaml'


def test_effort_limit_equals_peak_torque_times_gear_ratio():
    """Read the two files directly (not through the loader)."""
    root, cfg = _raw_files()
    ratio = {t.find('joint').get('name'): float(t.findtext('actuator/mechanicalReduction'))
             for t in root.iter('transmission')}
    assert ratio == {'joint_1': 120.0, 'joint_2': 120.0, 'joint_3': 100.0}   # paper Sec. 6.1
    for t in root.iter('transmission'):
        assert t.findtext('type') == 'transmission_interface/SimpleTransmission'
    for joint in root.iter('joint'):
        if joint.get('type') != 'revolute':
            continue
        name = joint.get('name')
        peak = cfg['motors'][cfg['joints'][name]['motor']]['peak_torque']
        assert float(joint.find('limit').get('effort')) == pytest.approx(peak * ratio[name],
                                                                         rel=1e-12)
    assert {j['encoder'] for j in cfg['joints'].values()} == {'incremental_2048'}
    assert cfg['encoders']['incremental_2048']['lines'] == 2048


def test_no_drive_train_number_written_twice():
    """Gear ratios only in the URDF, armature nowhere, motor data only in the YAML."""
    root, cfg = _raw_files()
    text = fara_description.drive_train_path().read_text()
    yaml_only = re.sub(r'#.*', '', text)
    assert 'ratio' not in yaml_only and 'armature' not in yaml_only and 'reduction' not in yaml_only
    assert 'armature' not in fara_description.urdf_path().read_text()
    assert set(cfg['joints']) == {'joint_1', 'joint_2', 'joint_3'}


def test_drive_train_and_armature(nominal):
    dt = nominal.drive_train
    assert isinstance(dt, DriveTrain) and dt.joint_names == nominal.joint_names
    np.testing.assert_array_equal(dt.gear_ratio, [120, 120, 100])
    np.testing.assert_array_equal(dt.encoder_lines, [2048, 2048, 2048])
    np.testing.assert_allclose(dt.peak_torque, [1.91, 1.91, 0.95])
    np.testing.assert_allclose(dt.rated_torque, [0.64, 0.64, 0.32])
    np.testing.assert_allclose(dt.rotor_inertia, [0.14e-4, 0.14e-4, 0.05e-4])
    # armature = ratio^2 x rotor inertia, computed by the loader
    np.testing.assert_allclose(nominal.armature, [0.2016, 0.2016, 0.05], rtol=1e-12)
    np.testing.assert_allclose(nominal.model.armature, nominal.armature)
    np.testing.assert_allclose(nominal.torque_limit, [229.2, 229.2, 95.0], rtol=1e-12)
    np.testing.assert_allclose(dt.joint_rated_torque, [76.8, 76.8, 32.0], rtol=1e-12)
    with pytest.raises(ValueError):
        dt.gear_ratio[0] = 1.0        # read-only


def test_loader_rejects_effort_limit_not_matching_drive_train(tmp_path):
    text = fara_description.drive_train_path().read_text()
    bad = tmp_path / 'drive_train.yaml'
    bad.write_text(text.replace('peak_torque: 0.95', 'peak_torque: 0.90'))
    with pytest.raises(ValueError, match='effort limits'):
        load_robot(drive_train_file=bad)
    bad.write_text(text.replace('joint_3: {motor: csmp_100w, encoder: incremental_2048}', ''))
    with pytest.raises(ValueError, match='joints'):
        load_robot(drive_train_file=bad)


def test_friction_comes_from_the_urdf(nominal):
    """Eq. 44 coefficients, one copy: the URDF <dynamics> tags read by Pinocchio."""
    np.testing.assert_array_equal(nominal.coulomb, [0.2, 0.2, 0.2])
    np.testing.assert_array_equal(nominal.viscous, [0.3, 0.3, 0.3])
    np.testing.assert_array_equal(nominal.coulomb, nominal.model.friction)
    np.testing.assert_array_equal(nominal.viscous, nominal.model.damping)


def test_limits(nominal):
    np.testing.assert_allclose(nominal.position_lower, np.deg2rad([-170, -90, -135]), atol=1e-6)
    np.testing.assert_allclose(nominal.position_upper, np.deg2rad([170, 110, 80]), atol=1e-6)
    # 5000 rpm typical maximum motor speed through the gearbox
    np.testing.assert_allclose(nominal.velocity_limit, 5000 * 2 * np.pi / 60 / np.array([120, 120, 100]),
                               atol=1e-6)


# -- ModelError (Eq. 2) ----------------------------------------------------------------------
def test_model_error_defaults_and_validation():
    e = ModelError()
    assert e.is_nominal and e.payload_mass == 0.0 and e.payload_com is None
    assert not ModelError(friction_scale=0.5).is_nominal
    assert ModelError(payload_com=[0.1, 0, 0.2]).payload_com == (0.1, 0.0, 0.2)
    for kwargs, word in [({'payload_mass': -1.0}, 'payload_mass'),
                         ({'payload_mass': float('nan')}, 'payload_mass'),
                         ({'mass_scale': 0.0}, 'mass_scale'),
                         ({'mass_scale': 'big'}, 'mass_scale'),
                         ({'friction_scale': -0.1}, 'friction_scale'),
                         ({'payload_com': (0.1, 0.2)}, 'payload_com'),
                         ({'payload_com': (0.1, 0.2, float('inf'))}, 'payload_com'),
                         ({'payload_com': 'abc'}, 'payload_com')]:
        with pytest.raises(ValueError, match=word):
            ModelError(**kwargs)
    with pytest.raises(TypeError):
        load_robot({'payload_mass': 1.0})
    with pytest.raises(AttributeError):
        e.mass_scale = 2.0          # frozen


def test_model_error_changes_mass_and_friction_nominal_untouched(nominal):
    q = np.array([0.2, 0.4, -0.3])
    m_before, g_before = nominal.mass_matrix(q), nominal.gravity(q)
    masses = [nominal.model.inertias[i].mass for i in (1, 2, 3)]

    scaled = load_robot(ModelError(mass_scale=1.2, friction_scale=1.5))
    for i, m in zip((1, 2, 3), masses):
        assert scaled.model.inertias[i].mass == pytest.approx(1.2 * m)
        np.testing.assert_allclose(scaled.model.inertias[i].inertia,
                                   1.2 * nominal.model.inertias[i].inertia)
        np.testing.assert_allclose(scaled.model.inertias[i].lever, nominal.model.inertias[i].lever)
    # links scale, rotors do not: M - armature scales by 1.2; gravity scales by 1.2
    np.testing.assert_allclose(scaled.mass_matrix(q) - np.diag(scaled.armature),
                               1.2 * (m_before - np.diag(nominal.armature)), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(scaled.gravity(q), 1.2 * g_before, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(scaled.coulomb, 0.3)
    np.testing.assert_allclose(scaled.viscous, 0.45)
    np.testing.assert_allclose(scaled.friction(np.array([1.0, -1.0, 0.0])), [0.75, -0.75, 0.0])

    payload = load_robot(ModelError(payload_mass=6.0))
    assert payload.model.inertias[3].mass == pytest.approx(masses[2] + 6.0)
    assert [payload.model.inertias[i].mass for i in (1, 2)] == masses[:2]
    # default payload point = tool flange (0.43, 0, 0.10) in link_3: hand calculation at q = 0
    g0 = payload.gravity(np.zeros(3)) - nominal.gravity(np.zeros(3))
    np.testing.assert_allclose(g0, [0.0, -6.0 * 9.81 * 0.43, -6.0 * 9.81 * 0.43], rtol=1e-12,
                               atol=1e-12)
    off = load_robot(ModelError(payload_mass=2.0, payload_com=(0.2, 0.0, 0.0)))
    np.testing.assert_allclose(off.gravity(np.zeros(3)) - nominal.gravity(np.zeros(3)),
                               [0.0, -2.0 * 9.81 * 0.2, -2.0 * 9.81 * 0.2], rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(payload.coulomb, nominal.coulomb)
    np.testing.assert_array_equal(payload.armature, nominal.armature)

    # the nominal model is untouched, also when loaded again after the errored ones
    np.testing.assert_array_equal(nominal.mass_matrix(q), m_before)
    np.testing.assert_array_equal(nominal.gravity(q), g_before)
    again = load_robot()
    np.testing.assert_array_equal(again.mass_matrix(q), m_before)
    np.testing.assert_array_equal(again.coulomb, [0.2, 0.2, 0.2])


def test_core_does_not_import_rclpy():
    for path in pathlib.Path(ftc_core.__file__).parent.rglob('*.py'):
        assert not re.search(r'^\s*(import|from)\s+rclpy', path.read_text(), re.M), path
