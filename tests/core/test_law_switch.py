"""LawSwitch: how the controller node resolves a requested switch of law and preset, and its
answers (accepted, refused, no change)."""
from ftc_core.law_switch import (LAW_PARAMETER, PRESET_PARAMETER, LawSwitch, Selection,
                                 refusal)

RUNNING = Selection('aftc_ssmc', 'paper_experiment')


def test_a_new_law_alone_keeps_the_running_preset():
    switch = LawSwitch.requested(RUNNING, [(LAW_PARAMETER, 'aftc_smc')])
    assert switch.after == Selection('aftc_smc', 'paper_experiment')
    assert switch.changed and not switch.preset_changed


def test_a_new_preset_alone_keeps_the_running_law_and_is_loaded():
    switch = LawSwitch.requested(RUNNING, [(PRESET_PARAMETER, 'paper_simulation')])
    assert switch.after == Selection('aftc_ssmc', 'paper_simulation')
    assert switch.changed and switch.preset_changed


def test_both_at_once_and_other_parameters_ignored():
    switch = LawSwitch.requested(RUNNING, [('use_sim_time', True), (LAW_PARAMETER, 'pftc_smc'),
                                           (PRESET_PARAMETER, 'other')])
    assert switch.after == Selection('pftc_smc', 'other') and switch.preset_changed


def test_the_running_selection_again_is_no_change():
    switch = LawSwitch.requested(RUNNING, [(LAW_PARAMETER, 'aftc_ssmc'),
                                           (PRESET_PARAMETER, 'paper_experiment')])
    assert not switch.changed and not switch.preset_changed
    assert not LawSwitch.requested(RUNNING, [('dt', 0.001)]).changed


def test_an_accepted_switch_says_from_what_to_what_after_which_step_over_what_time():
    switch = LawSwitch.requested(RUNNING, [(LAW_PARAMETER, 'aftc_smc')])
    assert switch.accepted(799, 0.05) == (
        'switched from aftc_ssmc (paper_experiment) to aftc_smc (paper_experiment) after step '
        '799, bumpless over 0.05 s')
    assert 'after step None' in switch.accepted(None, 0.05)   # before the first command


def test_an_unknown_law_is_refused_naming_the_law_parameter():
    switch = LawSwitch.requested(RUNNING, [(LAW_PARAMETER, 'bang_bang')])
    assert switch.refusal(0.002, "unknown controller 'bang_bang'") == (
        "parameter controller = 'bang_bang' refused (bang_bang of preset paper_experiment at "
        "dt = 0.002 s): unknown controller 'bang_bang'")


def test_gains_that_fail_are_refused_naming_the_preset_parameter():
    selection = Selection('aftc_ssmc', 'paper_simulation')
    assert refusal(selection, 0.002, 'sampled closed loop unstable') == (
        "parameter preset = 'paper_simulation' refused (aftc_ssmc of preset paper_simulation "
        'at dt = 0.002 s): sampled closed loop unstable')
    switch = LawSwitch(RUNNING, selection)
    assert switch.refusal(0.002, 'sampled closed loop unstable') == refusal(
        selection, 0.002, 'sampled closed loop unstable')
