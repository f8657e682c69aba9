"""The publication rule of the monitoring topics (ftc_core.publication)."""
import pytest

from ftc_core.diagnostic_levels import ERROR, OK, WARN
from ftc_core.publication import Publication, WorstSince, period_steps


def test_period_steps_rounds_to_whole_periods_and_zero_is_every_step():
    assert period_steps(0.02, 0.002) == 10 and period_steps(0.05, 0.002) == 25
    assert period_steps(0.003, 0.002) == 2 and period_steps(0.0, 0.002) == 1


def test_due_every_period_at_a_change_and_when_forced():
    rule = Publication(10)
    due = [k for k in range(35) if rule.due(k, key='a' if k < 13 else 'b', force=k == 34)]
    assert due == [0, 10, 13, 20, 30, 34]      # 13: the key changed; 34: forced


def test_a_key_back_to_an_earlier_value_is_a_change_too():
    rule = Publication(100)
    assert [k for k, key in enumerate('aabba') if rule.due(k, key)] == [0, 2, 4]


def test_a_period_below_one_step_is_refused():
    with pytest.raises(ValueError, match='0 steps'):
        Publication(0)


def test_worst_since_keeps_the_worst_and_publishes_at_once_only_when_worse():
    diag = WorstSince()
    assert diag.offer(OK, 'running')                       # nothing published yet
    diag.sent(OK)
    assert not diag.offer(OK, 'running', OK)
    assert diag.offer(WARN, 'brakes engaged', OK)          # worse than published: at once
    assert diag.window == (WARN, 'brakes engaged')
    diag.sent(WARN)
    assert not diag.offer(WARN, 'brakes engaged')          # as bad, not worse: at the period
    assert not diag.offer(OK, 'running')
    assert diag.window == (WARN, 'brakes engaged')         # the worst of the window is kept
    assert diag.offer(OK, 'running', ERROR)                # a status sent with it got worse
    diag.sent(OK)
    assert diag.window == (OK, '') and not diag.offer(OK, 'running')
    assert diag.window == (OK, 'running')
