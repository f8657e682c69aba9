"""Metrics on synthetic records with hand-computed answers; RunRecord storage."""
import json
import math

import numpy as np
import pytest

from ftc_core import metrics
from ftc_core.run_record import RunRecord

NAMES = ('joint_1', 'joint_2', 'joint_3')
A, C = 0.02, 0.005


def synthetic(onset=4.0):
    rec = RunRecord.empty(10000, NAMES, dt=1e-3, law='AFTC-SSMC', fault_onset=onset)
    t = rec.t = np.arange(10000) / 1000.0  # exact k / 1000 so the windows hold whole periods
    after = t >= 4.0
    rec.qd[:, 0] = A * np.sin(2 * np.pi * t)  # q = 0, so e = qd
    rec.qd[:, 1] = np.where(after, 2 * C, C)
    rec.true_fault_torque[after, 1] = 2.0
    rec.torque_estimate[after, 1] = 2.5
    rec.torque_estimate[after, 0] = -0.3
    rec.tau_cmd[:, 2] = 3.0 * np.sin(2 * np.pi * t)
    rec.tau_cmd[500, 2] = 1000.0  # start-up spike, skipped by settle = 1 s
    rec.detected[(t >= 4.1), 1] = True
    rec.detected[(t >= 2.0) & (t < 2.1), 0] = True
    rec.detected[(t >= 4.5), 0] = True
    return rec


def test_tracking_and_synchronisation():
    m = metrics.compute(synthetic(), settle=1.0)
    j1, j2, j3 = (m['joints'][n] for n in NAMES)
    assert j1['e_rms_before'] == pytest.approx(A / math.sqrt(2), rel=1e-12)
    assert j1['e_rms_after'] == pytest.approx(A / math.sqrt(2), rel=1e-12)
    assert j1['e_max_before'] == pytest.approx(A)
    assert j2['e_rms_before'] == pytest.approx(C) and j2['e_max_after'] == pytest.approx(2 * C)
    assert j3['e_rms_before'] == 0.0
    # eps_1 = e_1 - e_2 peaks at |-A - C| before and |-A - 2C| after; eps_3 = e_3 - e_1
    assert j1['sync_max_before'] == pytest.approx(A + C)
    assert j1['sync_max_after'] == pytest.approx(A + 2 * C)
    assert j2['sync_max_after'] == pytest.approx(2 * C)
    assert j3['sync_max_before'] == pytest.approx(A)


def test_estimation_detection_and_torque():
    m = metrics.compute(synthetic(), settle=1.0)
    j1, j2, j3 = (m['joints'][n] for n in NAMES)
    assert j2['est_err_rms'] == pytest.approx(0.5) and j2['est_err_max'] == pytest.approx(0.5)
    assert j2['fault_torque_rms'] == pytest.approx(2.0)
    assert j2['est_err_rel'] == pytest.approx(0.25)
    assert j1['est_err_rms'] == pytest.approx(0.3) and j1['est_err_rel'] is None
    assert j2['detection_delay'] == pytest.approx(0.1)
    assert j1['detection_delay'] == pytest.approx(0.5) and j1['false_alarm'] is True
    assert j3['detection_delay'] is None and j2['false_alarm'] is False
    assert m['isolated_joint'] == 'joint_2'
    assert j3['tau_rms'] == pytest.approx(3.0 / math.sqrt(2), rel=1e-12)
    assert j3['tau_peak'] == pytest.approx(3.0)
    json.dumps(m)  # plain JSON-able


def test_settle_zero_keeps_the_start_up_spike():
    m = metrics.compute(synthetic(), settle=0.0)
    assert m['joints']['joint_3']['tau_peak'] == 1000.0
    assert metrics.compute(synthetic())['settle'] == metrics.DEFAULT_SETTLE


def test_run_without_fault_is_all_before():
    rec = synthetic(onset=None)
    m = metrics.compute(rec, settle=1.0)
    j1 = m['joints']['joint_1']
    assert m['fault_onset'] is None and m['isolated_joint'] is None
    assert j1['e_rms_before'] == pytest.approx(A / math.sqrt(2), rel=1e-12)
    assert j1['e_rms_after'] is None and j1['est_err_rms'] is None
    assert j1['detection_delay'] is None and j1['false_alarm'] is True
    assert m['joints']['joint_2']['e_max_before'] == pytest.approx(2 * C)


def test_format_table():
    text = metrics.format_table(metrics.compute(synthetic()))
    lines = text.splitlines()
    assert 'AFTC-SSMC' in lines[0] and 'isolated joint: joint_2' in lines[0]
    assert lines[1].split()[-3:] == list(NAMES)
    row = next(line for line in lines if line.startswith('detection delay'))
    assert row.split()[-3:] == ['0.5', '0.1', '-']
    assert 'yes' in next(line for line in lines if line.startswith('false alarm'))


def test_rows_name_every_per_joint_metric_with_a_unit():
    joint = metrics.compute(synthetic())['joints']['joint_1']
    assert [key for key, _, _ in metrics.ROWS] == list(joint)
    assert all(label and unit for _, label, unit in metrics.ROWS)


def test_record_save_load_round_trip(tmp_path):
    rec = synthetic()
    rec.q_meas[:] = np.random.default_rng(1).normal(size=rec.q_meas.shape)
    path = tmp_path / 'run.npz'
    rec.save(path)
    back = RunRecord.load(path)
    assert back.joint_names == NAMES and back.dt == 1e-3 and back.fault_onset == 4.0
    assert back.law == 'AFTC-SSMC' and back.detected.dtype == bool
    with np.load(path) as data:    # the file keeps the law under its key so far
        assert json.loads(str(data['meta']))['controller'] == 'AFTC-SSMC'
    for name in ('t', 'q_meas', 'qd', 'detected', 'torque_estimate'):
        np.testing.assert_array_equal(getattr(back, name), getattr(rec, name))
    none_onset = synthetic(onset=None)
    none_onset.save(tmp_path / 'nf.npz')
    assert RunRecord.load(tmp_path / 'nf.npz').fault_onset is None


def test_record_shape_validation():
    rec = synthetic()
    with pytest.raises(ValueError, match=r'q must have shape \(10000, 3\)'):
        RunRecord(**{**rec.__dict__, 'q': np.zeros((10000, 2))})


def test_per_fault_metrics_count_from_each_fault_s_own_onset():
    """Two faults: a bias on joint 2 from 4 s (detected 4.1 s) and a lock of joint 1 from 4.4 s
    (its flag rises at 4.5 s, classified stuck at 4.55 s, excluded from 4.552 s); a third, a bias
    on joint 2 from 4.2 s, comes after joint 2's detection: no delay or isolation of its own."""
    from ftc_core.classification import CLASSES
    from ftc_core.faults import FaultSpec
    rec = synthetic()
    t = rec.t
    rec.faults = (FaultSpec('bias', 1, 4.0, profile='constant', amplitude=3.0),
                  FaultSpec('lock_in_place', 0, 4.4),
                  FaultSpec('bias', 1, 4.2, profile='constant', amplitude=1.0))
    rec.fault_class = np.zeros(rec.t.shape + (3,), dtype=int)
    rec.fault_class[t >= 4.3, 1] = CLASSES.index('multiplicative')
    rec.fault_class[t >= 4.55, 0] = CLASSES.index('stuck')
    rec.excluded = np.zeros(rec.t.shape + (3,), dtype=bool)
    rec.excluded[t >= 4.552, 0] = True
    m = metrics.compute(rec, settle=1.0)
    bias, lock, late = m['faults']
    assert late['detection_delay'] is None and late['isolated'] is None
    assert bias['detection_delay'] == pytest.approx(0.1) and bias['isolated'] is True
    assert bias['fault_class'] == 'multiplicative' and bias['class_correct'] is False
    assert bias['classification_delay'] == pytest.approx(0.3)
    assert bias['reconfiguration_delay'] is None
    # from its own onset 4.4 s, not from the first fault's 4 s; joint 1's flag (set 2.0-2.1 s)
    # rises at 4.5 s, the first to rise after 4.4 s (joint 2's was already set)
    assert lock['detection_delay'] == pytest.approx(0.1)
    assert lock['isolated'] is True
    assert lock['fault_class'] == 'stuck' and lock['class_correct'] is True
    assert lock['classification_delay'] == pytest.approx(0.15)
    assert lock['reconfiguration_delay'] == pytest.approx(0.152)
    e = rec.qd - rec.q
    after = t >= 4.0
    assert m['e_rms_after_healthy'] == pytest.approx(np.sqrt(np.mean(e[after, 2] ** 2)))
    assert m['e_rms_after_faulty'] == pytest.approx(np.sqrt(np.mean(e[after][:, [0, 1]] ** 2)))
    assert m['reconfigured_joints'] == ['joint_1']
    json.dumps(m)
