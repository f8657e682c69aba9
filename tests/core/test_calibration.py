"""ftc_core.calibration: the held-apart split of the detection-band calibration and the band."""
import pytest

from ftc_core import calibration
from ftc_core.scenario import load_scenario


def _key(mapping):
    """What makes a run different: everything but its name and description."""
    return repr(sorted((k, repr(v)) for k, v in mapping.items()
                       if k not in ('name', 'description')))


@pytest.mark.parametrize('name', ['exp_single_fault', 'sim2_single_fault'])
def test_calibration_and_test_runs_are_disjoint_and_never_the_judged_scenario(name):
    sp = calibration.split(name, n_calibration=4, n_test=3)
    assert len(sp.calibration) == 4 and len(sp.test) == 3
    judged = load_scenario(name)
    keys = [_key(m) for m in sp.calibration + sp.test]
    assert len(set(keys)) == 7                                   # all different runs
    judged_key = _key({**{k: v for k, v in judged.raw.items() if k != 'variants'},
                       'faults': None})
    assert judged_key not in keys[:4]                            # calibration != judged run
    for m in sp.calibration:
        assert load_scenario(m).faults == ()                     # calibration: fault-free
    for m in sp.test:
        sc = load_scenario(m)
        assert sc.faults == judged.faults                        # test: the scenario's faults
        assert (sc.dt, sc.duration, sc.encoder, sc.actuator_limits) == (
            judged.dt, judged.duration, judged.encoder, judged.actuator_limits)


def test_the_experiment_draws_model_errors_the_simulation_start_offsets():
    exp = calibration.split('exp_single_fault', n_calibration=3, n_test=3)
    base = load_scenario('exp_single_fault').model_error
    for m in exp.calibration + exp.test:
        me = load_scenario(m).model_error
        assert me != base
        assert abs(me.payload_mass - base.payload_mass) <= calibration.PAYLOAD_SPREAD
        assert abs(me.mass_scale / base.mass_scale - 1) <= calibration.MASS_SPREAD
        assert abs(me.friction_scale / base.friction_scale - 1) <= calibration.FRICTION_SPREAD
    sim = calibration.split('sim2_single_fault', n_calibration=3, n_test=3)
    for m in sim.calibration + sim.test:
        sc = load_scenario(m)
        assert sc.model_error.is_nominal                          # the paper's exact model
        assert max(abs(x) for x in sc.initial_q) <= calibration.START_SPREAD
        assert any(x != 0.0 for x in sc.initial_q)


def test_the_split_is_fixed_by_the_seed_and_the_test_runs_do_not_depend_on_the_scenario():
    a = calibration.split('exp_single_fault', 3, 2)
    assert a == calibration.split('exp_single_fault', 3, 2)
    assert a.calibration != calibration.split('exp_single_fault', 3, 2, seed=15).calibration
    # the multiple-fault experiment shares the setting: its test runs draw the same model errors
    # as the single-fault ones, none of them a calibration draw
    multi = calibration.split('exp_multiple_faults', 3, 2)
    errors = lambda runs: [m['model_error'] for m in runs]  # noqa: E731
    assert errors(multi.test) == errors(a.test)
    assert not set(map(repr, errors(multi.test))) & set(map(repr, errors(a.calibration)))


def test_band_rounds_up_to_the_step_with_a_floor():
    assert calibration.band(0.0) == calibration.STEP
    assert calibration.band(0.004) == 0.5
    assert calibration.band(8.401) == 13.0        # 1.5 x 8.401 = 12.6 -> 13.0
    assert calibration.band(2.0) == 3.0           # exactly on the grid stays
    for bad in (-1.0, float('nan'), float('inf')):
        with pytest.raises(ValueError, match='maximum .torque estimate. must be finite and >= 0'):
            calibration.band(bad)


@pytest.mark.parametrize('kwargs,message', [
    (dict(n_calibration=0), 'n_calibration must be an integer >= 1, got 0'),
    (dict(n_test=2.5), 'n_test must be an integer >= 1, got 2.5'),
])
def test_bad_counts_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        calibration.split('exp_single_fault', **kwargs)
