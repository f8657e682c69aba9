"""The offline simulator: step order, determinism, closed-loop bounds, estimation, divergence."""
import math

import numpy as np
import pytest

from ftc_core import metrics
from ftc_core.gains import GainError
from ftc_core.run_record import JOINT_FIELDS, RunRecord
from ftc_core.scenario import ScenarioError, load_scenario
from ftc_core.simulator import SimulationRecord, build_components, simulate, simulate_many

F = 500.0 / 4800.0  # Hz, the frequency of Eq. 55


def experiment(duration=5.0, **changes):
    """The exp_single_fault preset (500 Hz, 2048-line encoders, model error), shortened, with the
    Eq. 55 faults moved to 2 s (the bias phase shifted so that it starts as at 10 s)."""
    d = dict(load_scenario('exp_single_fault').raw)
    d.update(duration=duration, controllers=['pftc_smc', 'aftc_smc', 'aftc_ssmc'], faults=[
        {'kind': 'loss_of_effectiveness', 'joint': 2, 'start': 2.0, 'profile': 'sine',
         'amplitude': 0.4, 'frequency': F},
        {'kind': 'bias', 'joint': 2, 'start': 2.0, 'profile': 'sine', 'amplitude': -60.0,
         'frequency': F, 'phase': 2 * math.pi * F * 8.0}])
    d.update(changes)
    return load_scenario(d)


@pytest.fixture(scope='module')
def runs():
    sc = experiment()
    return {law: simulate(sc, law) for law in sc.laws}


def test_record_shape_and_metadata(runs):
    rec = runs['aftc_ssmc']
    assert isinstance(rec, SimulationRecord) and isinstance(rec, RunRecord)
    assert rec.t.size == 2500 and rec.steps_planned == 2500 and not rec.diverged
    assert rec.dt == 0.002 and rec.fault_onset == 2.0 and rec.law == 'aftc_ssmc'
    assert rec.t[1] == 0.002 and rec.t[-1] == 2499 * 0.002
    assert rec.joint_names == ('joint_1', 'joint_2', 'joint_3')
    # row 0: at rest at the trajectory's start, zero estimate (no step before it)
    assert not rec.q[0].any() and not rec.dq[0].any() and not rec.phi_hat_filtered[0].any()
    # true_fault_torque = sat(tau_cmd) - tau_applied, zero before the onset
    before = rec.t < 2.0
    assert np.all(rec.true_fault_torque[before] == 0.0)
    assert np.all(rec.true_fault_torque[~before, 1] != 0.0)


def test_simulator_follows_the_step_order_of_the_graph():
    """simulate() equals a hand-written loop over the components in the architecture's order."""
    sc = experiment(duration=0.6)
    rec = simulate(sc, 'aftc_ssmc')
    drive, ctrl, obs = build_components(sc, 'aftc_ssmc')[:3]
    estimate = np.zeros(3)
    for k in range(sc.steps):
        sample = drive.sample()
        cmd = ctrl.command(k, k * sc.dt, sample.q_meas, sample.dq_meas, estimate)
        est = obs.update(k, k * sc.dt, sample.q_meas, sample.effort)
        drive.apply(cmd.tau)
        estimate = est.phi_hat_filtered
        assert np.array_equal(rec.q[k], sample.q) and np.array_equal(rec.tau_cmd[k], cmd.tau)
        assert np.array_equal(rec.phi_hat_filtered[k], est.phi_hat_filtered)
        assert np.array_equal(rec.tau_applied[k], drive.tau_applied)


def test_two_runs_are_bit_identical():
    sc = experiment(duration=1.0)
    a, b = simulate(sc, 'aftc_ssmc'), simulate(sc, 'aftc_ssmc')
    for name in JOINT_FIELDS + ('detected',):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    c = simulate(load_scenario('exp_single_fault').raw | {'duration': 1.0}, 'aftc_ssmc')
    assert np.array_equal(c.q, simulate(load_scenario('exp_single_fault').raw | {'duration': 1.0},
                                        'aftc_ssmc').q)


# Bounds on max |e_i| after the 1 s settle, about twice what the run gives (0.16 / 0.016 / 0.0075
# rad on joint 2 after the fault; PFTC-SMC has no compensation of the model error or the fault).
BOUNDS = {'pftc_smc': 0.3, 'aftc_smc': 0.03, 'aftc_ssmc': 0.015}


@pytest.mark.parametrize('law', list(BOUNDS))
def test_closed_loop_tracking_error_stays_bounded(runs, law):
    rec = runs[law]
    assert not rec.diverged
    kept = rec.t >= 1.0
    assert np.max(np.abs(rec.qd - rec.q)[kept]) < BOUNDS[law]
    if law != 'pftc_smc':   # the compensated laws track to ~1e-3 rad before the fault
        assert np.max(np.abs(rec.qd - rec.q)[kept & (rec.t < 2.0)]) < 2e-3


def test_aftc_ssmc_beats_aftc_smc_on_the_faulted_joint(runs):
    """Holds with a factor ~2 on this model (RMS 0.0048 vs 0.0102 rad on joint 2)."""
    smc = metrics.compute(runs['aftc_smc'])['joints']['joint_2']
    ssmc = metrics.compute(runs['aftc_ssmc'])['joints']['joint_2']
    assert ssmc['e_rms_after'] < 0.7 * smc['e_rms_after']
    assert ssmc['e_max_after'] < 0.7 * smc['e_max_after']


def test_eso_tracks_the_fault_torque_after_onset(runs):
    """With the model error the estimate also holds psi; relative RMS error ~0.18 here."""
    for law in ('aftc_smc', 'aftc_ssmc'):
        j2 = metrics.compute(runs[law])['joints']['joint_2']
        assert j2['fault_torque_rms'] > 30.0
        assert j2['est_err_rel'] < 0.3


def test_eso_estimates_a_constant_bias_within_5_percent_on_the_exact_model():
    sc = experiment(duration=3.0, encoder='ideal', model_error=None, faults=[
        {'kind': 'bias', 'joint': 2, 'start': 1.0, 'profile': 'constant', 'amplitude': 30.0}])
    rec = simulate(sc, 'aftc_ssmc')
    after = rec.t >= 1.5
    np.testing.assert_array_equal(rec.true_fault_torque[after, 1], -30.0)
    error = np.abs(rec.torque_estimate - rec.true_fault_torque)[after]
    assert np.max(error) < 0.05 * 30.0
    assert rec.detected[-1].tolist() == [False, True, False]


def test_a_diverging_run_is_reported_not_raised():
    sc = experiment(duration=3.0, divergence_bound=0.2, faults=[
        {'kind': 'total_failure', 'joint': 2, 'start': 0.5},
        {'kind': 'total_failure', 'joint': 3, 'start': 0.5}])
    rec = simulate(sc, 'aftc_ssmc')
    assert rec.diverged and 0.5 < rec.divergence_time < 3.0
    assert 'rad > 0.2 rad at t =' in rec.divergence_reason
    assert rec.t.size == round(rec.divergence_time / rec.dt) + 1 < rec.steps_planned
    assert rec.q.shape == (rec.t.size, 3)
    assert np.max(np.abs(rec.qd[-1] - rec.q[-1])) > 0.2
    assert np.all(np.abs(rec.qd[:-1] - rec.q[:-1]) <= 0.2)
    assert np.isnan(rec.tau_applied[-1]).all()   # the last step was not integrated
    metrics.compute(rec)                          # a truncated record is still a valid record


def test_a_non_finite_state_is_reported_as_diverged():
    """A friction 1e6 times the model's (faults that large are refused by the scenario's physical
    bounds) makes the plant's state non-finite within three steps; with the error bound out of
    the way the encoder cannot count an infinite position, and the run stops as diverged
    instead of raising."""
    sc = experiment(duration=0.2, model_error={'friction_scale': 1e6}, divergence_bound=1e300)
    rec = simulate(sc, 'aftc_smc')
    assert rec.diverged and rec.divergence_time == pytest.approx(0.004)
    assert rec.divergence_reason.startswith('non-finite state at t = 0.0060 s')
    assert np.isfinite(rec.q).all() and len(rec.q) == 3   # the rows kept are the finite ones


def test_simulation_gains_at_500_hz_are_refused():
    sc = load_scenario(dict(load_scenario('sim2_single_fault').raw, dt=0.002, duration=1.0))
    with pytest.raises(GainError, match=r'spectral radius 2\.3'):
        simulate(sc, 'aftc_smc')


def test_unknown_controller_for_the_scenario_is_refused():
    from ftc_core.scenario import ScenarioError
    with pytest.raises(ScenarioError, match="'pftc_smc' is not one of the laws"):
        simulate('exp_single_fault', 'pftc_smc')


# -- the batch of runs (simulate_many) -----------------------------------------------------------
MIXED_FAULTS = [
    [{'kind': 'bias', 'joint': 'joint_2', 'start': 0.5, 'profile': 'constant', 'amplitude': 60.0}],
    [{'kind': 'loss_of_effectiveness', 'joint': 'joint_1', 'start': 0.4, 'profile': 'ramp',
      'amplitude': 0.8, 'rise_time': 0.3}],
    [{'kind': 'lock_in_place', 'joint': 'joint_3', 'start': 0.5, 'duration': 0.3}],
    [{'kind': 'total_failure', 'joint': 'joint_2', 'start': 0.5}],
    [{'kind': 'bias', 'joint': 'joint_3', 'start': 0.3, 'profile': 'constant',
      'amplitude': 250.0}],
    'none',
]
COMPARED = ('q', 'dq', 'q_meas', 'qd', 'tau_cmd', 'tau_applied', 'phi_hat_filtered',
            'torque_estimate', 'detected', 'fault_class', 'excluded', 'true_fault_torque')


def mixed_runs():
    """Runs of every law under every fault kind (one diverging, one beyond capacity), one with
    ideal encoders and one with another initial observer error: one batch."""
    base = {k: v for k, v in load_scenario('exp_single_fault').raw.items() if k != 'variants'}
    base['duration'] = 1.4
    runs = []
    for i, faults in enumerate(MIXED_FAULTS):
        for law in ('pftc_smc', 'aftc_smc', 'aftc_ssmc'):
            run = dict(base, controllers=[law], faults=faults)
            if i == len(MIXED_FAULTS) - 1:
                run['encoder'] = 'ideal' if law == 'aftc_smc' else base['encoder']
                run['eso_initial_error'] = {'x1': [0.01, 0.0, -0.01], 'x2': [0.0, 0.1, 0.0]}
            runs.append(run)
    return runs


def test_every_run_of_a_mixed_batch_is_the_same_run_alone_bit_for_bit():
    runs = mixed_runs()
    together = simulate_many(runs)
    statuses = set()
    for run, rec in zip(runs, together):
        alone = simulate(run)
        assert isinstance(rec, SimulationRecord)
        assert (rec.diverged, rec.divergence_time, rec.divergence_reason, rec.t.size) == (
            alone.diverged, alone.divergence_time, alone.divergence_reason, alone.t.size)
        assert (rec.saturation_count, rec.position_limit_hit) == (alone.saturation_count,
                                                                   alone.position_limit_hit)
        for name in COMPARED:
            np.testing.assert_array_equal(getattr(rec, name), getattr(alone, name),
                                          err_msg=f'{run["faults"]} {run["controllers"]}: {name}')
        statuses.add(rec.diverged)
    assert statuses == {True, False}          # the batch held diverging and bounded runs


def test_a_run_that_cannot_start_is_its_exception_and_the_others_run():
    good = experiment(duration=0.2).raw
    bad = dict(good, gains='paper_simulation')           # unstable at 500 Hz
    out = simulate_many([good, bad, {'name': 'x'}, good], laws=['aftc_ssmc', 'aftc_smc', None,
                                                                 'aftc_smc'])
    assert isinstance(out[0], SimulationRecord) and isinstance(out[3], SimulationRecord)
    assert isinstance(out[1], GainError) and isinstance(out[2], ScenarioError)
    assert (out[0].law, out[3].law) == ('aftc_ssmc', 'aftc_smc')
    with pytest.raises(ValueError, match='one of each per run'):
        simulate_many([good, good], laws=['aftc_smc'])
