"""EstimateWait: when the controller answers a state (lockstep: once the estimate of k-1 is here)."""
import pytest

from ftc_core.estimate_wait import Answer, EstimateWait
from ftc_core.step_gate import EstimateBuffer

MS = 1_000_000


def lockstep(timeout=0.5):
    buf = EstimateBuffer(wait=True, max_age=10)
    return buf, EstimateWait(buf, timeout, initial='zero')


def test_step_zero_is_answered_at_once_with_the_initial_estimate():
    buf, wait = lockstep()
    assert wait.state(0, 's0', 0) == Answer(0, 's0', 'zero')
    assert wait.pending is None and wait.since_ns is None


def test_an_estimate_already_there_is_used_at_once():
    buf, wait = lockstep()
    buf.add(0, 'e0')
    assert wait.state(1, 's1', 0) == Answer(1, 's1', 'e0')
    assert wait.pending is None and wait.since_ns is None


def test_a_state_waits_until_the_estimate_of_the_step_before_arrives():
    buf, wait = lockstep()
    buf.add(0, 'e0')
    assert wait.state(1, 's1', 0) is not None
    assert wait.state(2, 's2', 2 * MS) is None                   # the estimate of 1 is to come
    assert wait.pending == (2, 's2') and wait.since_ns == 2 * MS
    assert wait.estimate(0, 'e0') is None                        # a resend: nothing to answer
    assert wait.estimate(1, 'e1') == Answer(2, 's2', 'e1')
    assert wait.pending is None and wait.since_ns is None and buf.newest == 1


def test_an_estimate_older_than_the_step_before_does_not_answer_a_newer_estimate_does():
    buf, wait = lockstep()
    assert wait.state(3, 's3', 0) is None
    assert wait.estimate(1, 'e1') is None and wait.pending == (3, 's3')
    assert wait.estimate(5, 'e5') == Answer(3, 's3', 'e1')      # 2 will not come: newest before 3


def test_the_wait_times_out_after_timeout_and_says_why():
    buf, wait = lockstep(timeout=0.5)
    assert wait.state(1, 's1', 10 * MS) is None
    assert wait.check(509 * MS) is None
    assert wait.check(510 * MS) == Answer(1, 's1', None,
                                          'no fault estimate of step 0 within 0.5 s')
    assert wait.pending is None and wait.since_ns is None
    assert wait.check(2000 * MS) is None                         # nothing waits any more
    assert wait.estimate(0, 'e0') is None                        # too late: nothing to answer


def test_a_resend_of_the_waiting_state_is_recognised():
    buf, wait = lockstep()
    assert not wait.waits_on(1)
    wait.state(1, 's1', 0)
    assert wait.waits_on(1) and not wait.waits_on(2) and not wait.waits_on(0)


def test_a_newer_state_replaces_the_waiting_one_but_keeps_the_wait_start():
    buf, wait = lockstep(timeout=0.5)
    assert wait.state(1, 's1', 0) is None
    assert wait.state(2, 's2', 300 * MS) is None
    assert wait.pending == (2, 's2') and wait.since_ns == 0
    wait.drop()                                                  # a newer state, not usable
    assert wait.pending is None and wait.since_ns == 0
    assert wait.state(3, 's3', 400 * MS) is None
    assert wait.check(499 * MS) is None
    assert wait.check(500 * MS) == Answer(3, 's3', None,
                                          'no fault estimate of step 2 within 0.5 s')


def test_a_new_run_starts_over_at_step_zero():
    buf, wait = lockstep(timeout=0.5)
    buf.add(6, 'e6')
    assert wait.state(8, 's8', 0) is None
    wait.drop()                                                  # step 0 of a new run
    buf.reset()
    assert wait.state(0, 'n0', 300 * MS) == Answer(0, 'n0', 'zero')
    assert wait.since_ns is None
    assert wait.state(1, 'n1', 400 * MS) is None and wait.since_ns == 400 * MS
    assert wait.check(800 * MS) is None                          # a fresh wait, not the old one


def test_realtime_and_a_gone_observer_never_wait():
    buf = EstimateBuffer(wait=False, max_age=10)
    wait = EstimateWait(buf, 0.5, initial='zero')
    assert wait.state(1, 's1', 0) == Answer(1, 's1', None)
    buf, wait = lockstep()
    buf.available = False                                        # running uncompensated
    assert wait.state(1, 's1', 0) == Answer(1, 's1', None)
    assert wait.pending is None


@pytest.mark.parametrize('timeout', [0.0, -1.0])
def test_a_timeout_not_above_zero_is_refused(timeout):
    with pytest.raises(ValueError):
        EstimateWait(EstimateBuffer(wait=True, max_age=10), timeout, initial=None)
