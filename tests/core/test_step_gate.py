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


def test_estimate_buffer_lockstep_waits_for_the_estimate_of_the_step_before():
    from ftc_core.step_gate import WAIT, EstimateBuffer
    buf = EstimateBuffer(wait=True, max_age=10)
    assert buf.choose(1) is WAIT                      # the estimate of step 0 is still to come
    assert buf.add(0, 'e0') and not buf.add(0, 'e0')  # a resend is not kept twice
    assert buf.choose(1) == 'e0' and buf.choose(2) is WAIT
    buf.add(3, 'e3')                                  # 1 and 2 skipped: 1 will not come
    assert buf.choose(2) == 'e0' and buf.choose(4) == 'e3'
    buf.available = False                             # the observer is gone: do not wait
    assert buf.choose(5) is None
    buf.add(1, 'e1')                                  # an older step: the observer started over
    assert buf.newest == 1 and buf.choose(3) is None and buf.choose(2) == 'e1'


def test_estimate_buffer_realtime_takes_the_newest_up_to_max_age():
    from ftc_core.step_gate import EstimateBuffer
    buf = EstimateBuffer(wait=False, max_age=3, kept=4)
    assert buf.choose(1) is None
    for k in range(6):
        buf.add(k, f'e{k}')
    assert buf.choose(6) == 'e5' and buf.choose(4) == 'e3'    # never an estimate of step k or later
    assert buf.choose(8) == 'e5' and buf.choose(9) is None    # 4 steps old: too old
    assert buf.choose(2) is None                              # e1 fell out of the 4 kept
    with pytest.raises(ValueError):
        EstimateBuffer(wait=False, max_age=0)


def test_estimate_buffer_says_why_a_state_has_no_estimate():
    from ftc_core.step_gate import EstimateBuffer
    buf = EstimateBuffer(wait=False, max_age=3)
    assert buf.choose(1) is None and buf.why_none(1) == 'no fault estimate yet'
    buf.add(2, 'e2')
    assert buf.choose(7) is None
    assert buf.why_none(7) == ('newest fault estimate is of step 2, 5 steps before state 7 '
                               '(max_estimate_age 3)')


def test_estimate_buffer_notes_when_the_estimate_goes_missing_and_comes_back():
    from ftc_core.step_gate import EstimateBuffer
    buf = EstimateBuffer(wait=True, max_age=3)
    assert not buf.note(1, True) and buf.available and buf.fallback_steps == 0
    assert buf.note(2, False) and not buf.available      # lost: the buffer says why
    assert buf.why == 'no fault estimate yet' and buf.fallback_steps == 1
    assert not buf.note(3, False) and buf.fallback_steps == 2
    assert buf.note(4, True) and buf.available           # back
    assert buf.note(9, False, why='no estimate of step 8 within 0.5 s')   # a timed-out wait's
    assert buf.why == 'no estimate of step 8 within 0.5 s' and buf.fallback_steps == 3
    buf.reset()                                          # a new run: available again
    assert buf.available and buf.fallback_steps == 3
