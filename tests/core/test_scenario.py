"""Scenario files: the presets load, and every kind of mistake is refused naming file and key."""
import math

import numpy as np
import pytest

from ftc_core.faults import paper_faults
from ftc_core.robot_model import ModelError
from ftc_core.scenario import ScenarioError, load_scenario, scenario_names

PRESETS = ('sim1_eps_sweep', 'sim2_single_fault', 'sim3_loe_sweep', 'sim4_multiple_faults',
           'exp_single_fault', 'exp_multiple_faults')


def base(**changes):
    d = dict(name='t', description='test', paper='none', duration=1.0, trajectory='paper_experiment',
             gains='paper_experiment', controllers=['aftc_smc', 'aftc_ssmc'])
    d.update(changes)
    return d


def test_every_paper_preset_is_shipped_and_loads():
    assert set(PRESETS) <= set(scenario_names())
    for name in PRESETS:
        sc = load_scenario(name)
        assert sc.name == name and sc.steps == round(sc.duration / sc.dt)
        assert sc.runs()


def test_section5_presets_are_exact_ideal_and_faster_than_500hz():
    for name in PRESETS[:4]:
        sc = load_scenario(name)
        assert sc.encoder.ideal and sc.model_error.is_nominal and sc.dt == 0.0005
        assert not sc.actuator_limits          # the paper's setting: ideal actuators
        assert sc.duration == 20.0 and sc.fault_onset == 5.0
    for name in PRESETS[4:]:
        sc = load_scenario(name)
        assert not sc.encoder.ideal and sc.dt == 0.002 and not sc.model_error.is_nominal
        assert sc.actuator_limits              # the experiment: our arm's torque and end stops
        assert sc.duration >= 30.0 and sc.fault_onset == 10.0


def test_defaults():
    sc = load_scenario(base())
    assert sc.dt == 0.002 and sc.substeps == 1 and sc.encoder.ideal
    assert sc.faults == () and sc.faults_label == 'none' and sc.fault_onset is None
    assert sc.model_error == ModelError() and sc.initial_q is None and sc.initial_dq is None
    assert sc.variants == () and sc.runs() == [('aftc_smc', None), ('aftc_ssmc', None)]
    assert sc.actuator_limits and sc.eso_initial_error is None


def test_actuator_limits_key_and_its_variant_override():
    sc = load_scenario(base(actuator_limits=False,
                            variants=[{'label': 'ours', 'actuator_limits': True}]))
    assert sc.actuator_limits is False and sc.resolve('ours').actuator_limits is True
    c3 = load_scenario('sim3_loe_sweep').resolve('C3 rho2 = 0.9 our limits')
    assert c3.actuator_limits and c3.faults == tuple(paper_faults('eq51_c3'))


def test_eso_initial_error_key_merges_in_variants():
    sc = load_scenario(base(eso_initial_error={'x1': [0.001, 0.0, -0.001]},
                            variants=[{'label': 'v', 'eso_initial_error': {'x2': [0.1, 0.2, 0.3]}}]))
    np.testing.assert_array_equal(sc.eso_initial_error, [[0.001, 0.0, -0.001], [0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(sc.resolve('v').eso_initial_error,
                                  [[0.001, 0.0, -0.001], [0.1, 0.2, 0.3]])
    off = load_scenario('sim1_eps_sweep').resolve('eps = 0.001 x1 off 1 mrad')
    np.testing.assert_array_equal(off.eso_initial_error[0], [0.001] * 3)
    assert off.gain_preset().eso.eps == (0.001,) * 3


def test_paper_preset_faults_and_custom_faults():
    assert load_scenario(base(faults='eq55')).faults == tuple(paper_faults('eq55'))
    sc = load_scenario(base(faults=[{'kind': 'bias', 'joint': 'joint_2', 'start': 0.5,
                                     'profile': 'constant', 'amplitude': 3.0}]))
    assert sc.faults[0].joint == 1 and sc.faults[0].amplitude == 3.0 and sc.fault_onset == 0.5
    assert math.isinf(sc.faults[0].duration) and sc.faults_label == 'custom'


def test_variants_merge_mappings_and_replace_the_rest():
    sc = load_scenario('sim1_eps_sweep')
    assert sc.variant_labels[:3] == ('eps = 0.1', 'eps = 0.01', 'eps = 0.001')
    v = sc.resolve('eps = 0.001')
    assert v.variant == 'eps = 0.001'
    eso = v.gain_preset().eso
    assert eso.eps == (0.001,) * 3 and eso.alpha == (8.0, 28.0, 7.0)   # alpha kept
    assert sc.resolve(0).gain_preset().eso.eps == (0.1,) * 3
    c3 = load_scenario('sim3_loe_sweep').resolve('C3 rho2 = 0.9')
    assert c3.faults == tuple(paper_faults('eq51_c3'))
    me = load_scenario(base(model_error={'payload_mass': 1.0, 'mass_scale': 1.1},
                            variants=[{'label': 'x', 'model_error': {'mass_scale': 1.2}}])).resolve('x')
    assert me.model_error == ModelError(payload_mass=1.0, mass_scale=1.2)


def test_initial_state():
    sc = load_scenario(base(initial_state={'q': [0.1, 0.2, 0.3]}))
    np.testing.assert_array_equal(sc.initial_q, [0.1, 0.2, 0.3])
    assert sc.initial_dq is None


@pytest.mark.parametrize('changes,message', [
    (dict(colour='red'), r'<mapping>: unknown key\(s\) colour'),
    (dict(duration=-1.0), r'duration: must be > 0.0'),
    (dict(duration='long'), r'duration: must be a number'),
    (dict(dt=0.0), r'dt: must be > 0.0'),
    (dict(duration=0.001, dt=0.002), r'duration: .*shorter than one period'),
    (dict(trajectory='circle'), r'trajectory: unknown trajectory preset .circle.'),
    (dict(gains='fast'), r"gains: no preset 'fast'"),
    (dict(controllers=['pid']), r"controllers: unknown controller 'pid'"),
    (dict(controllers=[]), r'controllers: must be a non-empty list'),
    (dict(controllers=['aftc_smc', 'aftc_smc']), r'controllers: listed twice'),
    (dict(encoder='optical'), r'encoder: must be a mapping'),
    (dict(encoder={'lines': 1024}), r'encoder: unknown key\(s\) lines'),
    (dict(encoder={'velocity_cutoff_hz': -5.0}), r'encoder.velocity_cutoff_hz: must be >= 0'),
    (dict(model_error={'mass_scale': 0.0}), r'model_error: ModelError.mass_scale must be > 0'),
    (dict(model_error={'inertia': 2.0}), r'model_error: unknown key\(s\) inertia'),
    (dict(faults='eq99'), r"faults: unknown fault preset 'eq99'"),
    (dict(faults=[{'kind': 'bias', 'joint': 7}]), r'faults\[0\]: unknown joint 7'),
    (dict(faults=[{'kind': 'bias', 'joint': 2, 'colour': 1}]), r'faults\[0\]: unknown fault field'),
    (dict(faults=3), r'faults: must be a fault preset name or a list'),
    (dict(eso={'eps': 2.0}), r'eso.eps\[joint 1\] = 2.0: violates 0 < eps < 1'),
    (dict(eso={'gain': 2.0}), r'eso: unknown key\(s\) gain'),
    (dict(initial_state={'q': [0.0, 0.0]}), r'initial_state.q: must be a list of 3 numbers'),
    (dict(actuator_limits='no'), r"actuator_limits: must be true or false, got 'no'"),
    (dict(actuator_limits=0), r'actuator_limits: must be true or false, got 0'),
    (dict(variants=[{'label': 'a', 'actuator_limits': None}]),
     r"variants\['a'\].actuator_limits: must be true or false, got None"),
    (dict(eso_initial_error={'x3': [0, 0, 0]}), r'eso_initial_error: unknown key\(s\) x3'),
    (dict(eso_initial_error={'x1': [0.1]}), r'eso_initial_error.x1: must be a list of 3 numbers'),
    (dict(eso_initial_error={'x2': [0, 'a', 0]}), r'eso_initial_error.x2\[1\]: must be a number'),
    (dict(substeps=1.5), r'substeps: must be an integer'),
    (dict(substeps=0), r'substeps: must be >= 1'),
    (dict(divergence_bound=0.0), r'divergence_bound: must be > 0.0'),
    (dict(duration=1e300), r'duration: 1e\+300 s exceeds the maximum of 86400 s'),
    (dict(encoder={'velocity_cutoff_hz': 300.0}),
     r'encoder.velocity_cutoff_hz: 300 Hz is not below the Nyquist rate 250 Hz'),
    (dict(initial_state={'q': [0.0, 2.0, 0.0]}),
     r'initial_state.q\[1\]: 2 rad is outside the position limits \[-1.5708, 1.91986\] rad of '
     r'joint_2'),
    (dict(initial_state={'dq': [0.0, 0.0, 1e9]}), r'initial_state.dq\[2\]: .* velocity limits'),
    (dict(faults=[{'kind': 'bias', 'joint': 2, 'profile': 'constant', 'amplitude': 1e9}]),
     r'faults\[0\]: amplitude, offset: \|A\| \+ \|B\| = 1e\+09 N m of a bias on joint_2 exceeds'),
    (dict(faults=[{'kind': 'bias', 'joint': 1, 'profile': 'sine', 'amplitude': 1.0,
                   'frequency': 1e12}]), r'faults\[0\]: frequency: 1e\+12 Hz is not below'),
    (dict(faults=[{'kind': 'total_failure', 'joint': 3, 'start': 1e300}]),
     r'faults\[0\]: start: 1e\+300 s after the request exceeds'),
    (dict(dt=0.0005, variants=[{'label': 'slow', 'dt': 0.01, 'faults': [
        {'kind': 'bias', 'joint': 1, 'profile': 'sine', 'amplitude': 1.0, 'frequency': 60.0}]}]),
     r"variants\['slow'\].faults\[0\]: frequency: 60 Hz is not below the Nyquist rate 50 Hz"),
    (dict(name='two words'), r'name: must be a word'),
    (dict(variants=[{'eso': {'eps': 0.1}}]), r'variants\[0\]: needs a label'),
    (dict(variants=[{'label': 'a'}]), r'variants\[0\]: overrides nothing'),
    (dict(variants=[{'label': 'a', 'gains': 'paper_simulation'}]),
     r'variants\[0\]: unknown key\(s\) gains'),
    (dict(variants=[{'label': 'a', 'dt': 0.001}, {'label': 'a', 'dt': 0.0005}]),
     r"variants\[1\].label: 'a' is used twice"),
    (dict(variants=[{'label': 'a', 'eso': {'eps': 5.0}}]), r'eso.eps\[joint 1\] = 5.0'),
    (dict(variants=[{'label': 'a', 'duration': -2.0}]), r"variants\['a'\].duration: must be > 0"),
])
def test_bad_scenarios_are_refused_with_the_key(changes, message):
    with pytest.raises(ScenarioError, match=message):
        load_scenario(base(**changes))


def test_missing_keys_are_listed():
    d = base()
    del d['gains'], d['paper']
    with pytest.raises(ScenarioError, match=r'missing required key\(s\) paper, gains'):
        load_scenario(d)


def test_file_errors_name_the_file(tmp_path):
    path = tmp_path / 'bad.yaml'
    path.write_text('name: bad\ndescription: x\npaper: x\nduration: 1\ntrajectory: paper_experiment\n'
                    'gains: paper_experiment\ncontrollers: [aftc_smc]\nfaults: eq77\n')
    with pytest.raises(ScenarioError, match=rf'{path}: faults: unknown fault preset'):
        load_scenario(path)
    path.write_text('name: [unclosed\n')
    with pytest.raises(ScenarioError, match=rf'{path}: not valid YAML'):
        load_scenario(path)
    path.write_text('- a list\n')
    with pytest.raises(ScenarioError, match=rf'{path}: a scenario must be a YAML mapping'):
        load_scenario(path)
    with pytest.raises(ScenarioError, match=r"no scenario 'nonexistent_preset'"):
        load_scenario('nonexistent_preset')


def test_unknown_variant_is_refused():
    sc = load_scenario('sim1_eps_sweep')
    with pytest.raises(ScenarioError, match=r"no variant 'eps = 1'.*labels"):
        sc.resolve('eps = 1')
    with pytest.raises(ScenarioError, match=r'no variant #6'):
        sc.resolve(6)
