"""Controller: the sampled-loop check, bumpless switching and the fallback without estimate."""
import numpy as np
import pytest

from ftc_core.control_laws import SlidingModeLaw
from ftc_core.controller import Controller
from ftc_core.gains import GainError, load_preset
from ftc_core.robot_model import load_robot
from ftc_core.scenario import load_scenario
from ftc_core.simulator import build_components
from ftc_core.trajectories import paper_experiment, paper_simulation


@pytest.fixture(scope='module')
def model():
    return load_robot()


@pytest.mark.parametrize('law,radius', [('aftc_ssmc', '2.51'), ('aftc_smc', '2.33'),
                                        ('pftc_smc', '2.33')])
def test_simulation_gains_are_refused_at_500_hz_naming_the_spectral_radius(model, law, radius):
    with pytest.raises(GainError, match=rf'unstable at dt = 0.002 s: spectral radius {radius}'):
        Controller(model, paper_simulation(), load_preset('paper_simulation'), law, 0.002)


def test_simulation_gains_are_accepted_at_the_section5_sample_time(model):
    ctrl = Controller(model, paper_simulation(), load_preset('paper_simulation'), 'aftc_ssmc',
                      0.0005)
    assert ctrl.law == 'aftc_ssmc'


def test_experiment_gains_are_accepted_at_500_hz(model):
    for law in ('aftc_smc', 'aftc_ssmc'):
        Controller(model, paper_experiment(), load_preset('paper_experiment'), law, 0.002)


def test_bumpless_switch_from_aftc_smc_to_aftc_ssmc(model):
    """Closed loop at 500 Hz (ideal sensing), a -40 N m bias on joint 2 at 1 s, switch to SSMC at
    1.05 s while the errors are large: without the bumpless offset the torque would jump by
    > 10 N m on joint 2; with it the jump at the switch stays below 0.5 N m on every joint."""
    sc = load_scenario({**load_scenario('exp_single_fault').raw, 'duration': 1.2, 'encoder': 'ideal',
                        'faults': [{'kind': 'bias', 'joint': 2, 'start': 1.0,
                                    'profile': 'constant', 'amplitude': -40.0}]})
    drive, ctrl, obs = build_components(sc, 'aftc_smc')[:3]
    est, taus, switch = np.zeros(3), [], 525
    for k in range(600):
        t = k * sc.dt
        s = drive.sample()
        if k == switch:
            raw_ssmc = SlidingModeLaw(ctrl.preset.controllers['aftc_ssmc'], sc.dt, 3)
            qd, dqd, qdd = ctrl.trajectory.evaluate(t)
            unbumped = raw_ssmc.compute(s.q_meas, s.dq_meas, qd, dqd, qdd, est, model)[0]
            ctrl.configure(ctrl.preset, 'aftc_ssmc')
        cmd = ctrl.command(k, t, s.q_meas, s.dq_meas, est)
        assert cmd.law == ('aftc_ssmc' if k >= switch else 'aftc_smc')
        est = obs.update(k, t, s.q_meas, s.effort).phi_hat_filtered
        drive.apply(cmd.tau)
        taus.append(cmd.tau)
    taus = np.array(taus)
    would_jump = np.abs(unbumped - taus[switch - 1])
    jump = np.abs(taus[switch] - taus[switch - 1])
    assert would_jump.max() > 10.0                      # the test is not vacuous
    assert np.all(jump < 0.5), jump
    # the offset decays: 10 time constants later the torque is the SSMC law's own
    assert np.all(np.abs(np.diff(taus[switch:], axis=0)) < 3.0)


def test_fallback_without_estimate_runs_uncompensated(model):
    preset = load_preset('paper_experiment')
    traj = paper_experiment()
    ctrl = Controller(model, traj, preset, 'aftc_ssmc', 0.002)
    ref = Controller(model, traj, preset, 'aftc_ssmc', 0.002)
    q, dq = np.array([0.01, -0.02, 0.03]), np.array([0.1, 0.0, -0.1])
    phi = np.array([1.0, -2.0, 0.5])
    with_est = ref.command(0, 0.0, q, dq, phi)
    without = ctrl.command(0, 0.0, q, dq, None)
    assert with_est.estimate_used and not without.estimate_used
    np.testing.assert_array_equal(without.state.tau_ob, np.zeros(3))
    # the difference is exactly the compensation tau_ob = -M(q) phi
    np.testing.assert_allclose(with_est.tau - without.tau, -model.mass_matrix(q) @ phi,
                               rtol=0, atol=1e-12)
    # the estimate coming back is bumpless too: at that sample the controller subtracts the
    # compensation it adds back (offset -tau_ob, decaying with 50 ms), so the torque is that of
    # the uncompensated law; then the compensation takes over
    again = ctrl.command(1, 0.002, q, dq, phi)
    ref1 = ref.command(1, 0.002, q, dq, phi)
    assert again.estimate_used
    np.testing.assert_allclose(again.tau, ref1.tau - ref1.state.tau_ob, rtol=0, atol=1e-9)
    for k in range(2, 200):
        later, ref_later = ctrl.command(k, k * 0.002, q, dq, phi), ref.command(k, k * 0.002, q, dq, phi)
    np.testing.assert_allclose(later.tau, ref_later.tau, rtol=0, atol=0.01 * np.abs(ref1.state.tau_ob).max())


def test_pftc_never_uses_the_estimate(model):
    ctrl = Controller(model, paper_experiment(), load_preset('paper_experiment'), 'pftc_smc', 0.002)
    cmd = ctrl.command(0, 0.0, np.zeros(3), np.zeros(3), np.array([5.0, 5.0, 5.0]))
    assert not cmd.estimate_used and not cmd.state.tau_ob.any()
