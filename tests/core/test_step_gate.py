"""StepGate: which joint state the controller and the observer act on, including hostile stamps."""
import pytest

from ftc_core.step_gate import JUMP, NEW_RUN, NEXT, REANCHOR, REPEAT, STALE, StepGate

MS = 1_000_000


def test_the_driver_stepping_resending_and_losing_states():
    gate = StepGate(window=500)
    assert gate.admit(40, 0) == NEXT and gate.last == 40      # joined a running graph
    assert gate.admit(41, 2 * MS) == NEXT and gate.gap == 0
    assert gate.admit(41, 100 * MS) == REPEAT                   # resent while the driver waits
    assert gate.admit(45, 110 * MS) == NEXT and gate.gap == 3   # three states lost
    assert gate.admit(44, 111 * MS) == STALE and gate.last == 45


def test_a_forged_far_future_stamp_is_a_loop_fault_not_a_reference():
    gate = StepGate(window=500)
    gate.admit(6311, 0)
    assert gate.admit(10_000_000, 1 * MS) == JUMP and gate.jumps == 1
    assert gate.admit(6312, 2 * MS) == NEXT and gate.last == 6312


def test_a_forged_stamp_inside_the_window_costs_at_most_stale_limit_states():
    gate = StepGate(window=500, stale_limit=10)
    gate.admit(100, 0)
    assert gate.admit(400, 1 * MS) == NEXT                      # forged, inside the window
    verdicts = [gate.admit(101 + i, (2 + i) * MS) for i in range(10)]
    assert verdicts == [STALE] * 9 + [REANCHOR]
    assert gate.last == 110 and gate.gap == 1 and gate.reanchored == 1
    assert gate.admit(111, 20 * MS) == NEXT


def test_a_driver_waiting_on_its_state_also_reanchors():
    gate = StepGate(stale_limit=3)
    gate.admit(7, 0)
    gate.admit(300, 1 * MS)                                     # forged
    assert [gate.admit(8, t * 100 * MS) for t in (1, 2, 3)] == [STALE, STALE, REANCHOR]


def test_step_zero_is_a_new_run_only_once_the_run_went_silent():
    gate = StepGate(new_run_silence_ns=200 * MS, stale_limit=50)
    gate.admit(5000, 0)
    assert gate.admit(0, 10 * MS) == STALE                      # the run goes on: a rogue step 0
    gate.admit(5001, 12 * MS)
    assert gate.admit(0, 212 * MS) == NEW_RUN and gate.last == 0   # a restarted driver
    assert gate.admit(1, 214 * MS) == NEXT


@pytest.mark.parametrize('kwargs', [dict(window=0), dict(stale_limit=0),
                                    dict(new_run_silence_ns=-1)])
def test_bad_settings_are_refused(kwargs):
    with pytest.raises(ValueError):
        StepGate(**kwargs)


def test_describe_says_why_a_state_is_not_acted_on():
    gate = StepGate(window=10)
    gate.admit(5, 0)
    assert gate.describe(gate.admit(100, 1), 100) == (
        'far-future joint state of step 100 after step 5; ignored (a loop fault: not a step of '
        'this run)')
    assert gate.describe(gate.admit(3, 2), 3) == 'stale joint state of step 3 after step 5; ignored'
    assert gate.describe(gate.admit(6, 3), 6) is None
