"""The sampled-loop check (controller.check_gains) remembers, per process, the gain sets that
passed (switching is cheap, and a campaign's cases check each set once)."""
import dataclasses

import pytest

from ftc_core import controller as controller_module
from ftc_core.controller import Controller
from ftc_core.gains import GainError, load_preset
from ftc_core.robot_model import load_robot
from ftc_core.trajectories import paper_experiment

DT = 0.002


@pytest.fixture(scope='module')
def model():
    return load_robot()


def test_passed_set_is_checked_once(model, monkeypatch):
    monkeypatch.setattr(controller_module, '_PASSED', set())   # as in a new process
    preset = load_preset('paper_experiment')
    ctrl = Controller(model, paper_experiment(), preset, 'aftc_ssmc', DT)
    calls = []
    real = controller_module.validate_closed_loop
    monkeypatch.setattr(controller_module, 'validate_closed_loop',
                        lambda *a, **kw: calls.append(a[1].law) or real(*a, **kw))
    ctrl.check(preset, 'aftc_ssmc')                  # passed in __init__: not run again
    assert calls == []
    ctrl.configure(preset, 'aftc_smc')
    ctrl.configure(preset, 'aftc_ssmc')
    ctrl.configure(dataclasses.replace(preset), 'aftc_smc')    # equal gains, another object
    assert calls == ['aftc_smc']
    Controller(model, paper_experiment(), preset, 'aftc_smc', DT)   # another controller
    assert calls == ['aftc_smc']


def test_refused_set_is_refused_every_time_and_changes_nothing(model):
    preset = load_preset('paper_experiment')
    ctrl = Controller(model, paper_experiment(), preset, 'aftc_ssmc', DT)
    bad = load_preset('paper_simulation')
    for _ in range(2):
        with pytest.raises(GainError, match='sampled closed loop unstable'):
            ctrl.configure(bad, 'aftc_smc')
    assert ctrl.preset is preset and ctrl.law == 'aftc_ssmc'


def test_changed_gains_are_checked_again(model):
    preset = load_preset('paper_experiment')
    ctrl = Controller(model, paper_experiment(), preset, 'aftc_smc', DT)
    gains = dataclasses.replace(preset.controllers['aftc_smc'], k2=(5000.0,) * 3)
    unstable = dataclasses.replace(preset, controllers={**preset.controllers, 'aftc_smc': gains})
    with pytest.raises(GainError, match='sampled closed loop unstable'):
        ctrl.check(unstable, 'aftc_smc')
