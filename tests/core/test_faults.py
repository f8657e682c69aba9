"""Fault kinds, profiles, combination, Eq. 6, validation, dict form and the paper's schedules."""
import math

import numpy as np
import pytest

from ftc_core.faults import (BIAS_LIMIT_FACTOR, MAX_FAULT_TIME, PAPER_FAULT_PRESETS, FaultSet,
                             FaultSpec, FaultSpecError, FaultTable, check_fault_bounds,
                             paper_faults)
from ftc_core.robot_model import load_robot

NAMES = ('joint_1', 'joint_2', 'joint_3')
EPS = 1e-9


def bias_at(spec, t):
    fs = FaultSet(NAMES)
    fs.add(spec)
    return fs.evaluate(t)[1][spec.joint]


def test_constant_profile_window_edges():
    spec = FaultSpec('bias', 0, start=2.0, duration=3.0, profile='constant', amplitude=5.0,
                     offset=1.0)
    assert bias_at(spec, 2.0 - EPS) == 0.0
    assert bias_at(spec, 2.0) == 6.0
    assert bias_at(spec, 5.0 - EPS) == 6.0
    assert bias_at(spec, 5.0) == 0.0  # window is [start, start + duration)


def test_step_profile_edges():
    spec = FaultSpec('bias', 1, start=1.0, profile='step', amplitude=4.0, offset=-2.0,
                     rise_time=0.5)
    assert bias_at(spec, 1.0 - EPS) == 0.0
    assert bias_at(spec, 1.0) == -2.0
    assert bias_at(spec, 1.5 - EPS) == -2.0
    assert bias_at(spec, 1.5) == 2.0
    assert bias_at(spec, 1e6) == 2.0  # duration = inf


def test_ramp_profile_edges():
    spec = FaultSpec('bias', 2, start=1.0, duration=10.0, profile='ramp', amplitude=10.0,
                     offset=1.0, rise_time=2.0)
    assert bias_at(spec, 1.0 - EPS) == 0.0
    assert bias_at(spec, 1.0) == 1.0
    assert bias_at(spec, 2.0) == pytest.approx(6.0)
    assert bias_at(spec, 3.0) == 11.0
    assert bias_at(spec, 11.0 - EPS) == 11.0
    assert bias_at(spec, 11.0) == 0.0


def test_sine_profile_uses_absolute_time():
    spec = FaultSpec('bias', 0, start=5.0, profile='sine', amplitude=2.0, offset=0.5,
                     frequency=0.25, phase=0.3)
    assert bias_at(spec, 5.0 - EPS) == 0.0
    for t in (5.0, 5.3, 7.7):
        assert bias_at(spec, t) == pytest.approx(0.5 + 2.0 * math.sin(2 * math.pi * 0.25 * t + 0.3))


def test_effectiveness_multiplies_and_biases_add():
    fs = FaultSet(NAMES)
    fs.add(FaultSpec('loss_of_effectiveness', 1, profile='constant', amplitude=0.5))
    fs.add(FaultSpec('loss_of_effectiveness', 1, profile='constant', amplitude=0.2))
    fs.add(FaultSpec('loss_of_effectiveness', 2, profile='constant', amplitude=-0.7))
    fs.add(FaultSpec('bias', 1, profile='constant', amplitude=3.0))
    fs.add(FaultSpec('bias', 1, profile='constant', amplitude=-1.0))
    rho, bias, locked = fs.evaluate(1.0)
    np.testing.assert_allclose(rho, [0.0, 1 - 0.5 * 0.8, -0.7])
    np.testing.assert_allclose(bias, [0.0, 2.0, 0.0])
    assert not locked.any()


def test_apply_is_eq6():
    fs = FaultSet(NAMES)
    fs.add(FaultSpec('loss_of_effectiveness', 1, start=5.0, profile='sine', amplitude=0.4,
                     frequency=0.5))
    fs.add(FaultSpec('bias', 0, start=5.0, profile='constant', amplitude=30.0))
    tau = np.array([10.0, -20.0, 5.0])
    np.testing.assert_array_equal(fs.apply(tau, 4.9), tau)
    t = 5.3
    rho2 = 0.4 * math.sin(math.pi * t)
    np.testing.assert_allclose(fs.apply(tau, t), [10.0 + 30.0, (1 - rho2) * -20.0, 5.0])
    rho, f, _ = fs.evaluate(t)
    np.testing.assert_allclose(fs.apply(tau, t), (np.eye(3) - np.diag(rho)) @ tau + f)


def test_total_failure_and_lock_in_place():
    fs = FaultSet(NAMES)
    fs.add(FaultSpec('total_failure', 0, start=1.0, duration=1.0))
    fs.add(FaultSpec('lock_in_place', 2, start=1.5))
    tau = np.array([7.0, 8.0, 9.0])
    rho, bias, locked = fs.evaluate(1.6)
    np.testing.assert_array_equal(rho, [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(locked, [False, False, True])
    np.testing.assert_array_equal(fs.apply(tau, 1.6), [0.0, 8.0, 9.0])  # lock: plant's job
    np.testing.assert_array_equal(fs.evaluate(2.0)[0], [0.0, 0.0, 0.0])
    assert sorted(fs.active(1.2)) == [1] and sorted(fs.active(2.5)) == [2]


def test_set_management_and_cache_invalidation():
    fs = FaultSet(NAMES)
    tau = np.ones(3)
    assert fs.onset is None
    np.testing.assert_array_equal(fs.apply(tau, 3.0), tau)
    a = fs.add(FaultSpec('bias', 0, start=2.0, profile='constant', amplitude=1.0))
    b = fs.add(FaultSpec('bias', 1, start=1.0, profile='constant', amplitude=2.0))
    assert a != b and fs.onset == 1.0
    np.testing.assert_array_equal(fs.apply(tau, 3.0), [2.0, 3.0, 1.0])
    fs.remove(a)
    np.testing.assert_array_equal(fs.apply(tau, 3.0), [1.0, 3.0, 1.0])
    assert list(fs.specs) == [b]
    with pytest.raises(KeyError):
        fs.remove(a)
    fs.clear()
    assert fs.specs == {} and fs.onset is None
    np.testing.assert_array_equal(fs.apply(tau, 3.0), tau)


def test_evaluate_returns_fresh_arrays():
    fs = FaultSet(NAMES)
    fs.add(FaultSpec('bias', 0, profile='constant', amplitude=1.0))
    fs.evaluate(1.0)[1][:] = 99.0
    np.testing.assert_array_equal(fs.evaluate(1.0)[1], [1.0, 0.0, 0.0])


@pytest.mark.parametrize('kwargs, message', [
    (dict(kind='stuck'), 'valid kinds: bias, loss_of_effectiveness'),
    (dict(profile='square'), 'valid profiles: constant, step, ramp, sine'),
    (dict(profile=None), 'valid profiles'),
    (dict(amplitude=math.nan), 'amplitude must be finite'),
    (dict(offset=math.inf), 'offset must be finite'),
    (dict(start=math.inf), 'start must be finite'),
    (dict(duration=math.nan), 'duration must be finite'),
    (dict(amplitude='3'), 'amplitude must be a number'),
    (dict(start=-1.0), 'start must be >= 0'),
    (dict(duration=-0.5), 'duration must be >= 0'),
    (dict(profile='ramp', rise_time=0.0), 'rise_time must be > 0'),
    (dict(profile='step', rise_time=-1.0), 'rise_time must be >= 0'),
    (dict(profile='sine', frequency=-1.0), 'frequency must be >= 0'),
    (dict(frequency=1.0), "profile 'constant' does not use frequency"),
    (dict(kind='loss_of_effectiveness', amplitude=1.2), '[1.2, 1.2]'),
    (dict(kind='loss_of_effectiveness', profile='sine', offset=0.7, amplitude=0.4,
          frequency=1.0), 'ranges over [0.3, 1.1]'),
    (dict(kind='loss_of_effectiveness', profile='ramp', offset=-0.5, amplitude=-0.6,
          rise_time=1.0), '[-1.1, -0.5]'),
    (dict(kind='lock_in_place'), 'lock_in_place takes no profile parameters, got profile'),
    (dict(kind='total_failure', profile=None, amplitude=1.0), 'got amplitude'),
    (dict(joint=-1), '0-based integer'),
    (dict(joint=True), '0-based integer'),
])
def test_invalid_specs(kwargs, message):
    args = dict(kind='bias', joint=0, profile='constant', amplitude=1.0) | kwargs
    with pytest.raises(FaultSpecError) as info:
        FaultSpec(**args)
    assert message in str(info.value)


TORQUE_LIMIT = load_robot().torque_limit    # 229.2, 229.2, 95 N m


@pytest.mark.parametrize('kwargs, message', [
    (dict(amplitude=1e9), 'amplitude, offset: |A| + |B| = 1e+09 N m of a bias on joint_1 exceeds '
                          '3 x its peak torque, 687.6 N m'),
    (dict(joint=2, amplitude=200.0, offset=-100.0), '|A| + |B| = 300 N m of a bias on joint_3'),
    (dict(amplitude=1e300), 'exceeds 3 x its peak torque'),
    (dict(profile='sine', amplitude=1.0, frequency=250.0),
     'frequency: 250 Hz is not below the Nyquist rate 250 Hz of the 0.002 s loop'),
    (dict(profile='sine', amplitude=1.0, frequency=1e12), 'not below the Nyquist rate'),
    (dict(profile='sine', amplitude=1.0, frequency=1.0, phase=7.0), 'phase: 7 rad is beyond'),
    (dict(start=1e300), 'start: 1e+300 s after the request exceeds the maximum of 86400 s'),
    (dict(duration=1e7), 'duration: 1e+07 s exceeds the maximum of 86400 s'),
    (dict(profile='ramp', rise_time=1e5), 'rise_time: 100000 s exceeds the maximum'),
])
def test_physically_absurd_faults_are_refused(kwargs, message):
    spec = FaultSpec(**(dict(kind='bias', joint=0, profile='constant', amplitude=1.0) | kwargs))
    with pytest.raises(FaultSpecError) as info:
        check_fault_bounds(spec, TORQUE_LIMIT, 0.002, NAMES)
    assert message in str(info.value)


def test_fault_bounds_edges_and_the_request_time():
    def bounded(now=0.0, **kwargs):
        spec = FaultSpec(**(dict(kind='bias', joint=1, profile='sine') | kwargs))
        return check_fault_bounds(spec, TORQUE_LIMIT, 0.002, NAMES, now) is spec

    limit = BIAS_LIMIT_FACTOR * TORQUE_LIMIT[1]
    assert bounded(amplitude=0.5 * limit, offset=-0.5 * limit + 1e-9, frequency=249.999)
    assert bounded(amplitude=1.0, phase=-2 * math.pi, start=MAX_FAULT_TIME, rise_time=0.0,
                   duration=math.inf)
    # the start is counted from the request: a graph running for two days can still inject
    assert bounded(now=2 * MAX_FAULT_TIME, start=3 * MAX_FAULT_TIME, amplitude=1.0)
    with pytest.raises(FaultSpecError, match='start: 86401 s after the request'):
        bounded(now=1.0, start=MAX_FAULT_TIME + 2.0, amplitude=1.0)
    # a slower loop has a lower Nyquist rate
    with pytest.raises(FaultSpecError, match='below the Nyquist rate 50 Hz of the 0.01 s loop'):
        check_fault_bounds(FaultSpec('bias', 0, profile='sine', amplitude=1.0, frequency=60.0),
                           TORQUE_LIMIT, 0.01)
    # kinds without a profile have only times to check; every paper schedule is within bounds
    assert bounded(kind='total_failure', profile=None, start=5.0)
    for name in PAPER_FAULT_PRESETS:
        for spec in paper_faults(name):
            check_fault_bounds(spec, TORQUE_LIMIT, 0.002, NAMES)


def test_valid_edge_specs():
    FaultSpec('loss_of_effectiveness', 0, profile='sine', amplitude=1.0, frequency=1.0)
    FaultSpec('loss_of_effectiveness', 0, profile='constant', amplitude=1.0)
    FaultSpec('loss_of_effectiveness', 0, profile='constant', offset=-2.0, amplitude=1.5)
    FaultSpec('bias', 0, profile='step', amplitude=1.0, rise_time=0.0)
    FaultSpec('lock_in_place', 0, start=1.0, duration=2.0)


def test_refused_spec_leaves_the_set_unchanged():
    fs = FaultSet(NAMES)
    first = fs.add(FaultSpec('bias', 0, profile='constant', amplitude=1.0))
    before = (fs.specs, fs.apply(np.ones(3), 1.0))
    with pytest.raises(FaultSpecError) as info:
        fs.add(FaultSpec('bias', 3, profile='constant', amplitude=1.0))
    assert '0 (joint_1), 1 (joint_2), 2 (joint_3)' in str(info.value)
    with pytest.raises(FaultSpecError):
        fs.add({'kind': 'bias', 'joint': 0})
    assert fs.specs == before[0]
    np.testing.assert_array_equal(fs.apply(np.ones(3), 1.0), before[1])
    assert fs.add(FaultSpec('bias', 1, profile='constant', amplitude=1.0)) == first + 1


def test_dict_round_trip_and_joint_forms():
    d = {'kind': 'loss_of_effectiveness', 'joint': 'joint_2', 'start': 5.0, 'duration': 2.0,
         'profile': 'sine', 'amplitude': 0.4, 'offset': 0.0, 'frequency': 0.5, 'phase': 0.0}
    spec = FaultSpec.from_dict(d, NAMES)
    assert spec.joint == 1 and spec.end == 7.0
    assert spec.to_dict(NAMES) == d
    assert FaultSpec.from_dict(spec.to_dict(), NAMES) == spec  # 1-based number form
    assert spec.to_dict()['joint'] == 2
    lock = FaultSpec.from_dict({'kind': 'lock_in_place', 'joint': 3, 'start': 1}, NAMES)
    assert lock.to_dict(NAMES) == {'kind': 'lock_in_place', 'joint': 'joint_3', 'start': 1.0}
    assert math.isinf(lock.duration)


@pytest.mark.parametrize('d, message', [
    ({'kind': 'bias', 'joint': 'joint_4', 'profile': 'constant'},
     'valid joints: joint_1, joint_2, joint_3 or their numbers 1..3'),
    ({'kind': 'bias', 'joint': 0, 'profile': 'constant'}, 'unknown joint 0'),
    ({'kind': 'bias', 'joint': 2.0, 'profile': 'constant'}, 'unknown joint 2.0'),
    ({'kind': 'bias', 'joint': '2', 'profile': 'constant'}, "unknown joint '2'"),
    ({'kind': 'bias', 'joint': True, 'profile': 'constant'}, 'unknown joint True'),
    ({'kind': 'bias', 'profile': 'constant'}, "'joint' is required"),
    ({'kind': 'bias', 'joint': 1, 'profile': 'constant', 'amp': 3}, 'unknown fault field(s) amp'),
    ({'kind': 'bias', 'joint': 1, 'profile': 'constant', 'start': '5'}, 'start must be a number'),
    (['bias'], 'must be a mapping'),
])
def test_from_dict_is_strict(d, message):
    with pytest.raises(FaultSpecError) as info:
        FaultSpec.from_dict(d, NAMES)
    assert message in str(info.value)


def preset_set(name):
    fs = FaultSet(NAMES)
    for spec in paper_faults(name):
        fs.add(spec)
    return fs


def paper_value(name, t):
    """(rho, f) of the paper's equations written out by hand."""
    s = math.sin
    pi = math.pi
    k = 500 * t  # experiment sample index
    if name in ('eq45', 'eq50'):
        return [0, 0.4 * s(pi * t), 0], [0, 60 * s(pi * t / 2), 0]
    if name.startswith('eq51'):
        return [0, {'c1': 0.1, 'c2': 0.5, 'c3': 0.9}[name[-2:]], 0], [0, 60 * s(pi * t / 2), 0]
    if name == 'eq52':
        return [0, 0.4 * s(pi * t), 0.7 * s(pi * t)], [60, 60 * s(pi * t / 2), 0]
    if name == 'eq55':
        return [0, 0.4 * s(pi * k / 2400), 0], [0, -60 * s(pi * k / 2400), 0]
    return [0, 0.4 * s(pi * k / 2400), -0.7], [30, -60 * s(pi * k / 2400), 0]


@pytest.mark.parametrize('name', PAPER_FAULT_PRESETS)
def test_paper_presets_match_the_equations(name):
    fs = preset_set(name)
    onset = 10.0 if name in ('eq55', 'eq56') else 5.0
    assert fs.onset == onset
    rho, f, locked = fs.evaluate(onset - 1e-6)
    assert not rho.any() and not f.any() and not locked.any()
    for t in (onset, onset + 0.37, onset + 1.5, onset + 12.9):
        rho, f, _ = fs.evaluate(t)
        rho_p, f_p = paper_value(name, t)
        np.testing.assert_allclose(rho, rho_p, atol=1e-12)
        np.testing.assert_allclose(f, f_p, atol=1e-9)


def test_eq55_in_sample_index():
    fs = preset_set('eq55')
    rho, f, _ = fs.evaluate(6000 / 500)  # k = 6000
    assert rho[1] == pytest.approx(0.4 * math.sin(math.pi * 6000 / 2400))
    assert f[1] == pytest.approx(-60 * math.sin(math.pi * 6000 / 2400))


def test_unknown_preset():
    with pytest.raises(KeyError, match='eq45'):
        paper_faults('eq99')


def test_ids_start_at_one_and_empty_profile_means_none():
    fs = FaultSet(NAMES)
    assert fs.add(FaultSpec('lock_in_place', 0, profile='')) == 1
    assert fs.specs[1].profile is None


MIXED_RUNS = [
    [FaultSpec('bias', 1, 0.5, profile='sine', amplitude=60.0, frequency=0.25),
     FaultSpec('loss_of_effectiveness', 1, 0.3, 0.9, profile='ramp', amplitude=0.6,
               offset=0.1, rise_time=0.4)],
    [],
    [FaultSpec('total_failure', 0, 0.2, 0.5), FaultSpec('loss_of_effectiveness', 0, 0.0,
                                                        profile='constant', amplitude=0.5),
     FaultSpec('bias', 2, 0.1, profile='step', amplitude=-8.0, offset=2.0, rise_time=0.3),
     FaultSpec('bias', 2, 0.6, profile='constant', amplitude=5.0)],
    [FaultSpec('lock_in_place', 1, 0.4, 0.3),
     FaultSpec('loss_of_effectiveness', 2, 0.0, profile='sine', amplitude=-0.7,
               frequency=0.5, phase=0.3)],
]


def test_a_fault_table_of_mixed_runs_equals_each_run_alone():
    """Each run of a batch is evaluated as its own one-run table and its FaultSet, bit for bit."""
    times = np.linspace(0.0, 1.5, 751)
    table = FaultTable(MIXED_RUNS, 3)
    gain, bias, acting = table.tabulate(times)
    assert gain.shape == bias.shape == (751, 4, 3) and table.F == 4
    for i, specs in enumerate(MIXED_RUNS):
        alone = FaultTable([specs], 3)
        g1, b1, a1 = alone.tabulate(times)
        np.testing.assert_array_equal(gain[:, i:i + 1], g1)
        np.testing.assert_array_equal(bias[:, i:i + 1], b1)
        assert not (a1 & ~acting).any()        # a run acting makes the batch act
        fs = FaultSet(('j1', 'j2', 'j3'))
        for spec in specs:
            fs.add(spec)
        for k in (0, 150, 260, 400, 700):
            rho, f, locked = fs.evaluate(times[k])
            np.testing.assert_array_equal(1.0 - rho, gain[k, i])
            np.testing.assert_array_equal(f, bias[k, i])
            np.testing.assert_array_equal(locked, table.locked(times[k])[i])
    np.testing.assert_array_equal(table.locked(0.5), [[False] * 3, [False] * 3, [False] * 3,
                                                      [False, True, False]])


def test_a_fault_table_keeps_the_slot_rules():
    """Biases add, losses multiply, a total failure zeroes the gain, at every time of a run."""
    table = FaultTable(MIXED_RUNS, 3)
    gain, bias, _ = table.tabulate([0.25, 0.8])
    assert gain[0, 2, 0] == 0.0 and gain[1, 2, 0] == 0.5      # failed in [0.2, 0.7), then a loss
    assert bias[0, 2, 2] == 2.0 and bias[1, 2, 2] == 2.0 - 8.0 + 5.0
    assert gain[0, 0, 1] == 1.0                               # the ramp starts at 0.3 s
    assert gain[1, 0, 1] == 1.0 - (0.1 + 0.6)                 # and has risen by 0.7 s
    assert gain[0, 0, 1] == 1.0 and bias[0, 0, 1] == 0.0      # the sine bias starts at 0.5 s
    assert bias[1, 0, 1] == 60.0 * np.sin(2.0 * np.pi * 0.25 * 0.8)


def test_a_fault_table_refuses_what_it_cannot_hold():
    with pytest.raises(FaultSpecError, match='at least one run'):
        FaultTable([], 3)
    with pytest.raises(FaultSpecError, match='run 0, fault 0: joint index 3'):
        FaultTable([[FaultSpec('bias', 3, profile='constant', amplitude=1.0)]], 3)
