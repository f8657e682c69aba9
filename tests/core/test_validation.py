"""One error hierarchy for bad input (ftc_core.validation): the scenario, campaign, gain and
fault-specification errors are InputErrors, and the shared checks name the source, the key and the condition."""
import math

import numpy as np
import pytest

from ftc_core.campaign import CampaignError, load_campaign
from ftc_core.faults import FaultSpec, FaultSpecError
from ftc_core.gains import EsoGains, GainError
from ftc_core.scenario import ScenarioError, load_scenario
from ftc_core.validation import Checks, InputError, per_joint, read_yaml_input, require_per_joint


class _Error(InputError):
    pass


def test_every_input_error_is_an_input_error_and_a_value_error():
    for error in (ScenarioError, CampaignError, GainError, FaultSpecError):
        assert issubclass(error, InputError) and issubclass(error, ValueError)
    # one except clause catches all of them, as raised by the real parsers
    for bad in (lambda: load_scenario({'name': 'x'}),
                lambda: load_campaign({'name': 'x'}),
                lambda: EsoGains.create(3, alpha=(1, 1, 5), eps=0.01, v=0.5),
                lambda: FaultSpec.from_dict({'kind': 'bias'}, ['joint_1'])):
        with pytest.raises(InputError):
            bad()


@pytest.mark.parametrize('value, kwargs, message', [
    (True, {}, "f.yaml: dt: must be a number, got True"),
    ('1', {}, "f.yaml: dt: must be a number, got '1'"),
    (math.nan, {}, 'f.yaml: dt: must be finite, got nan'),
    (1.5, dict(integer=True), 'f.yaml: dt: must be an integer, got 1.5'),
    (0.0, dict(low=0.0, low_open=True), 'f.yaml: dt: must be > 0.0, got 0.0'),
    (-1, dict(low=0), 'f.yaml: dt: must be >= 0, got -1'),
])
def test_number_names_source_key_and_condition(value, kwargs, message):
    with pytest.raises(_Error) as err:
        Checks(_Error, 'f.yaml').number(value, 'dt', **kwargs)
    assert str(err.value) == message


def test_checks_accept_good_input():
    ck = Checks(_Error, 'f.yaml')
    assert ck.number(2, 'n', low=1, integer=True) == 2 and isinstance(ck.number(2, 'x'), float)
    assert ck.text('  a ', 'k') == 'a' and ck.word('a_b-1', 'k') == 'a_b-1'
    assert ck.flag(False, 'k') is False
    assert ck.mapping({'q': 1}, 'k', ('q', 'dq')) == {'q': 1}
    assert ck.vector([0, 1, 2], 'k').tolist() == [0.0, 1.0, 2.0]
    ck.choices(['a', 'b'], ('a', 'b', 'c'), 'k')


@pytest.mark.parametrize('call, message', [
    (lambda ck: ck.word('a b', 'name'), "name: must be a word of letters, digits, _ and -"),
    (lambda ck: ck.flag('no', 'limits'), "limits: must be true or false, got 'no'"),
    (lambda ck: ck.mapping({'x': 1}, 'eso', ('eps',)), 'eso: unknown key(s) x; valid: eps'),
    (lambda ck: ck.mapping([1], 'eso', ('eps',)), 'eso: must be a mapping with keys from eps'),
    (lambda ck: ck.vector([1, 2], 'q'), 'q: must be a list of 3 numbers (one per joint)'),
    (lambda ck: ck.vector([1, 2, None], 'q'), 'q[2]: must be a number, got None'),
    (lambda ck: ck.choices(['d'], ('a', 'b'), 'kind'), "kind: unknown value 'd'; valid: a, b"),
    (lambda ck: ck.choices(['a', 'a'], ('a',), 'kind'), 'kind: a value is listed twice'),
    (lambda ck: ck.text('', 'description'), 'description: must be a non-empty string'),
])
def test_each_check_names_the_key_and_the_condition(call, message):
    with pytest.raises(_Error) as err:
        call(Checks(_Error, 'f.yaml'))
    assert str(err.value).startswith('f.yaml: ') and message in str(err.value)


def test_per_joint_values_name_the_joint():
    assert per_joint(2, 3, 'k1', _Error) == (2.0, 2.0, 2.0)
    with pytest.raises(_Error, match=r'^k1\[joint 2\] = inf: not finite$'):
        per_joint([1, math.inf, 1], 3, 'k1', _Error)
    with pytest.raises(_Error, match=r'need a scalar or 3 values'):
        per_joint([1, 2], 3, 'k1', _Error)
    with pytest.raises(_Error, match=r'^c\[joint 3\] = -1.0: violates c > 0$'):
        require_per_joint((1.0, 2.0, -1.0), lambda x: x > 0, 'c', 'c > 0', _Error)
    require_per_joint(np.ones(3), lambda x: x > 0, 'c', 'c > 0', _Error)


def test_a_yaml_input_is_a_file_or_a_preset_and_its_errors_name_it(tmp_path):
    (tmp_path / 'p1.yaml').write_text('a: 1\n')
    (tmp_path / 'bad.yaml').write_text('a: [1\n')
    assert read_yaml_input('p1', tmp_path, 'thing', _Error) == ({'a': 1}, tmp_path / 'p1.yaml')
    assert read_yaml_input(tmp_path / 'p1.yaml', tmp_path / 'x', 'thing', _Error)[0] == {'a': 1}
    with pytest.raises(_Error, match=r"^no thing 'p2': neither a file nor a preset; "
                                     r"presets: bad, p1$"):
        read_yaml_input('p2', tmp_path, 'thing', _Error)
    with pytest.raises(_Error, match=r'bad\.yaml: not valid YAML'):
        read_yaml_input('bad', tmp_path, 'thing', _Error)
    with pytest.raises(_Error, match=r'gone\.yaml: cannot read: No such file'):
        read_yaml_input(tmp_path / 'gone.yaml', tmp_path, 'thing', _Error)
