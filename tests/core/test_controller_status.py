"""ControllerReport: the controller node's diagnostics (levels, texts, key/values) for every
state, and the key whose change publishes them at once."""
import dataclasses
import math

import numpy as np

from ftc_core.control_laws import LawState
from ftc_core.controller import Command
from ftc_core.controller_status import ControllerReport
from ftc_core.diagnostic_levels import OK, WARN

NAMES = ('joint_1', 'joint_2', 'joint_3')
NAN = math.nan


def command(step=7, law='aftc_ssmc', used=True, reasons=('', '', ''), times=(NAN, NAN, NAN)):
    z = np.zeros(3)
    state = LawState(z, z, z, z, z, z, z, used)
    return Command(step, step * 0.002, z, law, used, state, z, z,
                   np.array([bool(r) for r in reasons]), np.array(times), tuple(reasons))


def report(cmd=None, law='aftc_ssmc', available=True, why=None, reconfiguration=True, **kw):
    return ControllerReport(law, 'paper_experiment', cmd, available, why, kw.get('fallback', 0),
                            kw.get('wait', True), reconfiguration, NAMES)


def test_before_the_first_joint_state_it_waits_ok_at_step_minus_one():
    level, message, values = report().law_status()
    assert (level, message) == (OK, 'aftc_ssmc: waiting for /joint_states')
    assert values == dict(law='aftc_ssmc', preset='paper_experiment', step=-1,
                          estimate_used=False, estimate_available=True, fallback_steps=0,
                          wait_for_estimate=True)


def test_pftc_smc_compensates_nothing_by_design_ok_even_without_estimates():
    st = report(command(law='pftc_smc', used=False), law='pftc_smc', available=False)
    assert st.law_status()[:2] == (OK, 'pftc_smc: no fault compensation (by design)')


def test_a_compensating_law_with_its_estimate_is_ok():
    level, message, values = report(command(step=12)).law_status()
    assert (level, message) == (OK, 'aftc_ssmc: fault estimate used')
    assert values['step'] == 12 and values['estimate_used'] is True


def test_a_compensating_law_without_estimates_warns_with_why():
    st = report(command(used=False), available=False, why='no fault estimate yet', fallback=3)
    level, message, values = st.law_status()
    assert (level, message) == (WARN, 'aftc_ssmc running without compensation: no fault '
                                      'estimate yet')
    assert values['fallback_steps'] == 3 and values['estimate_available'] is False
    assert report(command(used=False), available=False).law_status().message.endswith(
        ': no fault estimate')     # why not known


def test_all_joints_in_the_law_or_reconfiguration_off_is_ok():
    for cmd in (None, command()):
        assert report(cmd).reconfiguration_status() == (
            OK, 'all joints in the law', dict(reconfiguration=True, excluded=''))
        assert report(cmd, reconfiguration=False).reconfiguration_status() == (
            OK, 'off: the law never excludes a joint', dict(reconfiguration=False, excluded=''))


def test_a_joint_out_of_the_law_warns_with_when_why_and_its_policy():
    cmd = command(reasons=('', 'stuck', 'total_failure'), times=(NAN, 1.2345, 2.0))
    level, message, values = report(cmd).reconfiguration_status()
    assert level == WARN
    assert message == ('joint_2 out of the law since t = 1.234 s (stuck, hold policy); '
                       'joint_3 out of the law since t = 2.000 s (total_failure, own policy)')
    assert values == {'reconfiguration': True, 'excluded': 'joint_2,joint_3',
                      'joint_2.time': 1.2345, 'joint_2.reason': 'stuck',
                      'joint_2.policy': 'hold', 'joint_3.time': 2.0,
                      'joint_3.reason': 'total_failure', 'joint_3.policy': 'own'}


def test_the_key_changes_with_law_preset_estimates_and_reconfiguration_not_with_the_step():
    base = report(command(step=5))
    assert report(command(step=6)).key == base.key
    assert dataclasses.replace(base, fallback_steps=9, why='late').key == base.key
    changed = [dataclasses.replace(base, law='aftc_smc'),
               dataclasses.replace(base, preset='other'),
               dataclasses.replace(base, estimate_available=False),
               dataclasses.replace(base, command=command(used=False)),
               dataclasses.replace(base, command=command(reasons=('', 'stuck', ''))),
               dataclasses.replace(base, command=None)]
    assert all(r.key != base.key for r in changed)
