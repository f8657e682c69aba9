"""BatchSlidingModeLaw: a batch of mixed runs (laws, gains, rings, inputs, integrals) equals
each run alone at N = 1 and the N = 1 SlidingModeLaw, over several steps."""
import dataclasses

import numpy as np
import pytest

from ftc_core.control_laws import BatchSlidingModeLaw, SlidingModeLaw, ring_index
from ftc_core.dynamics import BatchDynamics
from ftc_core.gains import load_preset
from ftc_core.robot_model import load_robot

DT = 0.002
TOL = dict(rtol=1e-12, atol=1e-12)


@pytest.fixture(scope='module')
def robot():
    return load_robot()


def mixed_runs():
    """Per run: gains, excluded, locked (five runs of every law, gain and ring kind)."""
    pre = load_preset('paper_experiment').controllers
    ssmc = pre['aftc_ssmc']
    weighted = dataclasses.replace(ssmc, psi=(1.2, 0.7, 0.9), gamma=(0.8, 1.1, 1.3),
                                   k1=(200.0, 150.0, 90.0))
    no, out2, out1 = [False] * 3, [False, True, False], [True, False, False]
    return [(ssmc, no, no), (pre['aftc_smc'], no, no), (pre['pftc_smc'], out1, out1),
            (weighted, out2, out2), (weighted, out1, no)]


def inputs(rng, count):
    return [rng.normal(0, s, (count, 3)) for s in (0.3, 0.5, 0.3, 0.5, 2.0, 3.0)]


def test_a_mixed_batch_equals_each_run_alone(robot):
    runs = mixed_runs()
    count = len(runs)
    batch_dyn, single_dyn = BatchDynamics(robot), BatchDynamics(robot)
    batch = BatchSlidingModeLaw([g for g, _, _ in runs], DT, 3, [x for _, x, _ in runs],
                                [lk for _, _, lk in runs])
    alone = [BatchSlidingModeLaw([g], DT, 3, [x], [lk]) for g, x, lk in runs]
    single = [SlidingModeLaw(g, DT, 3, x, lk) for g, x, lk in runs]
    start = np.random.default_rng(1).normal(0, 0.05, (count, 3))
    batch.reset(start)
    for r, law in enumerate(alone + single):
        law.reset(start[r % count])
    rng = np.random.default_rng(2)
    for _ in range(4):
        q, dq, qd, dqd, qdd, phi = inputs(rng, count)
        tau, st = batch.compute(q, dq, qd, dqd, qdd, phi, batch_dyn)
        assert tau.shape == (count, 3) and st.xi.shape == (count, 3)
        assert st.estimate_used.tolist() == [True, True, False, True, True]
        for r in range(count):
            args = (q[r:r + 1], dq[r:r + 1], qd[r:r + 1], dqd[r:r + 1], qdd[r:r + 1],
                    phi[r:r + 1])
            tau_r, st_r = alone[r].compute(*args, single_dyn)
            np.testing.assert_allclose(tau[r], tau_r[0], **TOL)
            for name in ('e', 'de', 'sync_error', 'xi', 'xi_integral', 's', 'tau_ob'):
                np.testing.assert_allclose(getattr(st, name)[r], getattr(st_r, name)[0], **TOL)
            tau_1, st_1 = single[r].compute(*(a[0] for a in args), robot)
            np.testing.assert_allclose(tau[r], tau_1, **TOL)
            np.testing.assert_allclose(st.tau_ob[r], st_1.tau_ob, **TOL)
            assert st_1.estimate_used == bool(st.estimate_used[r])
        # the run with joint 1 excluded and locked (PFTC-SMC): its eps and xi are 0 there
        assert st.sync_error[2, 0] == 0.0 and st.xi[2, 0] == 0.0
    assert not st.tau_ob[2].any()                          # PFTC-SMC: no compensation


def test_set_gains_and_set_ring_change_only_their_runs(robot):
    runs = mixed_runs()
    dyn = BatchDynamics(robot)
    batch = BatchSlidingModeLaw([g for g, _, _ in runs], DT, 3)
    q, dq, qd, dqd, qdd, phi = inputs(np.random.default_rng(3), len(runs))
    before, _ = batch.compute(q, dq, qd, dqd, qdd, phi, dyn)
    batch.reset()
    batch.set_gains([1], [runs[0][0]])
    batch.set_ring([4], [[True, False, False]], [[True, False, False]])
    after, _ = batch.compute(q, dq, qd, dqd, qdd, phi, dyn)
    np.testing.assert_array_equal(after[[0, 2, 3]], before[[0, 2, 3]])
    assert batch.laws[1] == 'aftc_ssmc' and not np.allclose(after[[1, 4]], before[[1, 4]])
    ref = BatchSlidingModeLaw([runs[0][0], runs[4][0]], DT, 3,
                              [[False] * 3, [True, False, False]], [[False] * 3, [True, False, False]])
    want, _ = ref.compute(*(a[[1, 4]] for a in (q, dq, qd, dqd, qdd, phi)), dyn)
    np.testing.assert_allclose(after[[1, 4]], want, **TOL)


def test_ring_index_runs_over_the_joints_left():
    nxt, prev = ring_index([[False, False, False], [False, True, False], [True, True, False]])
    assert nxt.tolist() == [[1, 2, 0], [2, 1, 0], [0, 1, 2]]
    assert prev.tolist() == [[2, 0, 1], [2, 1, 0], [0, 1, 2]]


def test_bad_batch_input_is_refused():
    gains = load_preset('paper_experiment').controllers['aftc_ssmc']
    with pytest.raises(ValueError, match='at least one run'):
        BatchSlidingModeLaw([], DT, 3)
    with pytest.raises(ValueError, match='a locked joint must be excluded'):
        BatchSlidingModeLaw([gains, gains], DT, 3, locked=[[False] * 3, [True, False, False]])
    with pytest.raises(ValueError, match='unknown law'):
        BatchSlidingModeLaw([dataclasses.replace(gains, law='pid')], DT, 3)
