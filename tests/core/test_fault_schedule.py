"""Core additions for the fault injector: schedules from presets or YAML files, the start of a
fault requested in the past, one-line summaries and the kind/profile descriptions."""
import math

import pytest

from ftc_core.faults import (KIND_DESCRIPTIONS, KINDS, PAPER_FAULT_PRESETS,
                             PROFILE_DESCRIPTIONS, PROFILE_PARAMETERS, PROFILES, FaultSpec,
                             FaultSpecError, load_fault_schedule, paper_faults)

NAMES = ('joint_1', 'joint_2', 'joint_3')


def test_descriptions_cover_every_kind_and_profile():
    assert set(KIND_DESCRIPTIONS) == set(KINDS)
    assert set(PROFILE_DESCRIPTIONS) == set(PROFILES)
    assert 'N m' in KIND_DESCRIPTIONS['bias']
    assert 'Hz' in PROFILE_DESCRIPTIONS['sine'] and 'rad' in PROFILE_DESCRIPTIONS['sine']
    assert set(PROFILE_PARAMETERS) == set(PROFILES)
    assert PROFILE_PARAMETERS['sine'] == ('amplitude', 'offset', 'frequency', 'phase')
    assert PROFILE_PARAMETERS['constant'] == ('amplitude', 'offset')
    # the parameters a profile does not list are refused when set
    for profile, used in PROFILE_PARAMETERS.items():
        for name in ('frequency', 'phase', 'rise_time'):
            kwargs = {'rise_time': 1.0} if profile == 'ramp' else {}
            kwargs[name] = 0.5
            if name in used:
                FaultSpec('bias', 0, profile=profile, **kwargs)
            else:
                with pytest.raises(FaultSpecError, match='does not use'):
                    FaultSpec('bias', 0, profile=profile, **kwargs)


def test_empty_schedule_and_presets():
    assert load_fault_schedule('', NAMES) == []
    for name in PAPER_FAULT_PRESETS:
        assert load_fault_schedule(name, NAMES) == paper_faults(name)


def test_schedule_file(tmp_path):
    path = tmp_path / 'faults.yaml'
    path.write_text('- {kind: bias, joint: joint_2, start: 1.5, duration: 2.0, profile: constant,'
                    ' amplitude: 10.0}\n'
                    '- {kind: lock_in_place, joint: 3}\n')
    assert load_fault_schedule(str(path), NAMES) == [
        FaultSpec('bias', 1, start=1.5, duration=2.0, profile='constant', amplitude=10.0),
        FaultSpec('lock_in_place', 2)]
    path.write_text('[]\n')
    assert load_fault_schedule(str(path), NAMES) == []


@pytest.mark.parametrize('text, message', [
    ('- {kind: bias, joint: joint_9, profile: constant}\n', 'fault 1: unknown joint'),
    ('- {kind: lock_in_place, joint: 1}\n- {kind: bias, joint: 1, profile: wobble}\n',
     'fault 2: unknown profile'),
    ('{kind: bias, joint: 1}\n', 'expected a YAML list'),
    ('', 'expected a YAML list'),
    ('- [unclosed\n', 'cannot be read'),
])
def test_invalid_schedule_file(tmp_path, text, message):
    path = tmp_path / 'faults.yaml'
    path.write_text(text)
    with pytest.raises(FaultSpecError, match=message):
        load_fault_schedule(str(path), NAMES)


def test_unknown_schedule_names_the_presets():
    with pytest.raises(FaultSpecError, match='neither a preset .*eq45.* nor a file'):
        load_fault_schedule('eq99', NAMES)
    with pytest.raises(FaultSpecError, match='needs more than 2 joints'):
        load_fault_schedule('eq52', NAMES[:2])


def test_starting_from_moves_a_past_start_to_now_and_keeps_the_duration():
    spec = FaultSpec('bias', 0, start=1.0, duration=2.0, profile='ramp', amplitude=4.0,
                     rise_time=0.5)
    moved = spec.starting_from(10.0)
    assert moved.start == 10.0 and moved.duration == 2.0 and moved.rise_time == 0.5
    assert spec.starting_from(0.5) is spec  # a future start is kept
    assert spec.starting_from(1.0) is spec


def test_describe():
    sine = FaultSpec('bias', 1, start=5.0, profile='sine', amplitude=60.0, frequency=0.25)
    assert sine.describe(NAMES) == ('bias on joint_2: sine A=60 N m, B=0 N m, F=0.25 Hz, '
                                    'P=0 rad; from 5 s until cleared')
    loe = FaultSpec('loss_of_effectiveness', 2, start=1.0, duration=2.5, profile='step',
                    amplitude=0.5, rise_time=0.1)
    assert loe.describe(NAMES) == ('loss_of_effectiveness on joint_3: step A=0.5, B=0, T=0.1 s;'
                                   ' from 1 s for 2.5 s (until 3.5 s)')
    assert FaultSpec('total_failure', 0).describe() == 'total_failure on joint 1; from 0 s until' \
                                                       ' cleared'
    assert math.isinf(FaultSpec('total_failure', 0).duration)
