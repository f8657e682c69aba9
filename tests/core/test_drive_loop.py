"""DriveLoop: the driver's step protocol (admission, hold, late answers, watchdog, brakes) and
LoopHealth, on a real SimulatedDrive and an injected clock; no ROS, no wall time."""
import numpy as np
import pytest

from ftc_core.drive import SimulatedDrive
from ftc_core.drive_loop import (APPLY, CONTEST_STEPS, ERROR, OK, PENDING, REJECTED, REPEAT, WARN,
                                 DriveLoop, LoopHealth, start_refusal, unexpected_publishers)
from ftc_core.encoder import Encoder
from ftc_core.faults import FaultSet
from ftc_core.robot_model import load_robot

DT = 0.002
MS = 1_000_000   # ns


@pytest.fixture(scope='module')
def robot():
    return load_robot()


def make_loop(robot, mode='realtime', **kwargs):
    train = robot.drive_train
    drive = SimulatedDrive(robot, FaultSet(robot.joint_names),
                           Encoder(train.encoder_lines, train.gear_ratio, DT), DT)
    drive.reset(np.zeros(3))
    return DriveLoop(drive, mode, **kwargs)


def hold_pose(robot, loop):
    return robot.gravity(loop.drive.plant.q)


def test_realtime_in_time_late_and_held_periods(robot):
    loop = make_loop(robot, max_command_age=2)
    tau = hold_pose(robot, loop)
    assert loop.offer(tau, 0) == (PENDING, None)
    p = loop.tick()
    assert (p.step, p.command_step, p.late, p.braked, p.command_age) == (0, 0, False, False, 0)
    assert loop.step == 1
    # no answer to state 1 by its tick: the command of state 0 is held
    p = loop.tick()
    assert p.late and p.command_age == 2 - 1 and loop.late == 1
    # the answer to state 1 arrives during period 2: still applied (age 1), counted late
    assert loop.offer(tau + 1.0, 1)[0] == PENDING
    p = loop.tick()
    assert p.late and p.command_step == 1 and p.command_age == 1 and loop.late == 2
    np.testing.assert_array_equal(loop.drive.effort, tau + 1.0)
    # a copy of an answer already taken is ignored; an answer older than max_command_age, stale
    assert loop.offer(tau, 0) == (REPEAT, None)
    loop.tick()
    loop.tick()
    verdict, reason = loop.offer(tau, 2)
    assert verdict == REJECTED and reason.startswith('stale stamp: answers step 2') \
        and loop.rejected == 1


def test_max_command_age_zero_accepts_only_the_current_state(robot):
    loop = make_loop(robot, max_command_age=0)
    tau = hold_pose(robot, loop)
    loop.offer(tau, 0)
    loop.tick()
    loop.tick()                              # no answer to state 1 by its tick
    verdict, reason = loop.offer(tau, 1)     # it comes during period 2: stale
    assert verdict == REJECTED and reason == 'stale stamp: answers step 1, the current step is 2'


@pytest.mark.parametrize('tau, step, reason', [
    ([1.0, 2.0], 0, 'expected 3 efforts, got 2'),
    ([1.0, float('nan'), 0.0], 0, 'non-finite effort'),
    ([1.0, 2.0, 3.0], None, 'stamp is not on the control grid'),
    ([1.0, 2.0, 3.0], 5, 'stamp from the future: step 5, the current step is 0'),
])
def test_invalid_commands_are_rejected_and_counted(robot, tau, step, reason):
    loop = make_loop(robot)
    verdict, why = loop.offer(tau, step)
    assert verdict == REJECTED and why.startswith(reason) and loop.rejected == 1
    assert loop.last_rejection == why and loop.pending is None


def test_one_answer_per_step_a_second_commander_is_rejected(robot):
    for mode in ('realtime', 'lockstep'):
        loop = make_loop(robot, mode)
        tau = hold_pose(robot, loop)
        first = loop.offer(tau, 0)[0]
        if first == APPLY:
            loop.advance(tau)
        assert loop.offer(tau, 0) == (REPEAT, None)          # the same answer again: ignored
        assert loop.rejected == 0
        verdict, reason = loop.offer(tau + 5.0, 0)           # another answer to step 0
        assert verdict == REJECTED and 'second, different answer to step 0' in reason
        if mode == 'realtime':
            loop.tick()
        np.testing.assert_array_equal(loop.drive.effort, tau)   # the first answer was applied


def test_a_second_commander_answering_first_contests_the_loop_until_one_remains(robot):
    """Lockstep: a rogue publisher answers each state before the controller, with another
    torque. Its first answer drives one period; the controller's answer to the same step then
    contests the loop: nothing is applied (the watchdog brakes) while both answer, and the loop
    is the controller's again once only one commander answers."""
    loop = make_loop(robot, 'lockstep', lockstep_timeout_ns=500 * MS)
    loop.commanders = 2
    tau = hold_pose(robot, loop)
    rogue = tau + 50.0
    assert loop.offer(rogue, 0, 0) == (APPLY, None)
    loop.advance(rogue, 0)
    verdict, reason = loop.offer(tau, 0, 1 * MS)             # the controller's answer to step 0
    assert verdict == REJECTED and 'second, different answer' in reason
    assert loop.contested and loop.contests == 1
    assert loop.drive_status()[0] == ERROR and 'contested' in loop.drive_status()[1]
    for step in range(1, 30):                                 # both answer every state
        for answer in (rogue, tau):
            verdict, reason = loop.offer(answer, loop.step, step * MS)
            assert verdict == REJECTED, (step, reason)
        if step == 1:
            assert loop.watchdog_due(600 * MS)                # no command applied: braked
        p = loop.tick()
        assert p.braked
    assert loop.contests == 1 and loop.started
    # the rogue falls silent: CONTEST_STEPS steps with one answer each end the contest
    for _ in range(CONTEST_STEPS):
        assert loop.offer(tau, loop.step)[0] == REJECTED
        loop.tick()
    assert loop.offer(tau, loop.step) == (APPLY, None) and not loop.contested
    assert loop.advance(tau).released


def test_a_commander_running_the_lockstep_loop_far_ahead_is_seen_by_the_late_answers(robot):
    """Lockstep: a second commander answers ANSWERS_KEPT + 100 states before the controller's
    first answer (to state 3) comes: that answer is stale, and unbraked every earlier state was
    answered, by the other: the loop is contested. With one commander it is only stale."""
    from ftc_core.drive_loop import ANSWERS_KEPT
    for commanders, contested in ((2, True), (1, False)):
        loop = make_loop(robot, 'lockstep')
        loop.commanders = commanders
        tau = hold_pose(robot, loop)
        for _ in range(ANSWERS_KEPT + 100):
            assert loop.offer(tau, loop.step)[0] == APPLY
            loop.advance(tau)
        verdict, reason = loop.offer(tau + 1.0, 3)
        assert verdict == REJECTED and reason.startswith('stale') and loop.contested == contested


def test_a_contest_ends_when_one_commander_remains_and_needs_two(robot):
    loop = make_loop(robot)                                   # realtime
    tau = hold_pose(robot, loop)
    loop.offer(tau, 0)
    loop.tick()
    # one publisher answering a step twice (a controller restarted): rejected, no contest
    assert loop.offer(tau, 1)[0] == PENDING
    assert loop.offer(tau + 1.0, 1)[0] == REJECTED and not loop.contested
    loop.tick()
    loop.commanders = 2
    assert loop.offer(tau + 9.0, 2)[0] == PENDING             # the other's answer comes first
    assert loop.offer(tau, 2)[0] == REJECTED and loop.contested
    assert loop.pending is None                               # nothing of either is applied
    p = loop.tick()                                           # braked at once: the command
    assert p.braked and p.late and p.command_step == 1        # held may be the other's
    assert np.isnan(loop.drive.effort).all()
    loop.commanders = 1                                       # the graph shows one again
    assert not loop.contested and loop.offer(tau, 3)[0] == PENDING


def test_realtime_watchdog_brakes_then_the_first_command_releases(robot):
    loop = make_loop(robot, watchdog_cycles=3)
    tau = hold_pose(robot, loop)
    loop.offer(tau, 0)
    loop.tick()
    periods = [loop.tick() for _ in range(4)]
    assert [p.braked for p in periods] == [False, False, True, True]
    assert loop.missed == 2 and loop.late == 4 and loop.brakes
    assert np.isnan(loop.drive.effort).all()       # a braked period: no commanded torque acted
    q = loop.drive.plant.q.copy()
    loop.tick()
    np.testing.assert_array_equal(loop.drive.plant.q, q)   # held by the brakes
    assert loop.offer(tau, loop.step)[0] == PENDING
    p = loop.tick()
    assert p.released and not p.braked and not p.late and not loop.brakes
    np.testing.assert_array_equal(loop.drive.effort, tau)


def test_lockstep_applies_only_the_current_answer_and_brakes_on_timeout(robot):
    loop = make_loop(robot, 'lockstep', lockstep_timeout_ns=500 * MS)
    tau = hold_pose(robot, loop)
    assert not loop.watchdog_due(10_000 * MS)                # not started: no watchdog
    assert loop.offer(tau, 0, 0) == (APPLY, None)
    p = loop.advance(tau, now_ns=1 * MS)
    assert not p.late and loop.step == 1
    assert loop.offer(tau, 0, 2 * MS)[0] == REPEAT
    assert loop.offer(tau - 1.0, 0, 2 * MS)[0] == REJECTED
    assert not loop.watchdog_due(500 * MS)                   # 499 ms waited
    assert loop.watchdog_due(501 * MS)
    p = loop.tick()                                          # a braked period
    assert p.braked and p.late and loop.missed == 1
    assert loop.watchdog_due(503 * MS)                       # braked: a period every dt
    loop.tick()
    # braked, a valid answer to an old state: a controller answers again; hold for it
    verdict, reason = loop.offer(tau, 1, 600 * MS)
    assert verdict == REJECTED and 'stale' in reason and loop.holding_since_ns == 600 * MS
    assert not loop.watchdog_due(1099 * MS)
    assert loop.offer(tau, loop.step, 1050 * MS)[0] == APPLY
    p = loop.advance(tau, now_ns=1050 * MS)
    assert p.released and not loop.brakes and loop.holding_since_ns is None
    # holding that times out steps braked again
    loop.tick()
    loop.offer(tau, 1, 2000 * MS)
    assert not loop.watchdog_due(2499 * MS) and loop.watchdog_due(2500 * MS)


def test_the_run_finishes_at_final_step(robot):
    loop = make_loop(robot, final_step=2)
    tau = hold_pose(robot, loop)
    loop.offer(tau, 0)
    loop.tick()
    assert not loop.finished
    loop.tick()
    assert loop.finished and loop.offer(tau, 2) == (REJECTED, 'the run is finished')


def test_loop_health_levels(robot):
    loop = make_loop(robot, watchdog_cycles=5)
    health = LoopHealth(window=100, warn_share=0.01, error_share=0.10)
    assert health.level()[0] == OK
    tau = hold_pose(robot, loop)
    for _ in range(100):
        loop.offer(tau, loop.step)
        health.record(loop.tick(), 0.0005)
    assert health.level()[0] == OK and health.values()['late_share'] == 0.0
    assert health.values()['latency_p99'] == pytest.approx(0.0005)
    for _ in range(2):                       # 2 of 100 late: degraded
        health.record(loop.tick())
    level, text = health.level()
    assert level == WARN and text.startswith('loop degraded: 2.0 % of the last 100 periods late')
    for _ in range(10):                      # the watchdog trips: a loop fault
        health.record(loop.tick())
    level, text = health.level()
    assert level == ERROR and 'brakes engaged' in text and health.values()['braked_share'] > 0
    for _ in range(100):                     # a window of periods in time again
        loop.offer(tau, loop.step)
        health.record(loop.tick(), 0.0005)
    assert health.level()[0] == OK


def test_drive_status_names_the_condition_of_the_drive(robot):
    loop = make_loop(robot, watchdog_cycles=2)
    assert loop.drive_status(armed=False) == (OK, 'holding step 0 until ~/start')
    assert loop.drive_status() == (OK, 'waiting for the first command answering step 0')
    loop.offer(hold_pose(robot, loop), 0)
    loop.tick()
    assert loop.drive_status() == (OK, 'running (realtime)')
    loop.offer([1e4, 0.0, 0.0], 1)
    loop.tick()
    assert loop.drive_status() == (WARN, 'command saturated: joint_1')
    loop.tick()
    loop.tick()
    assert loop.drive_status() == (ERROR, 'brakes engaged: no valid command for 2 periods or more')
    assert loop.drive_status(failed='x') == (ERROR, 'plant stopped: x')


def test_unexpected_publishers_of_the_driver_inputs():
    assert unexpected_publishers(['/ftc_controller'], ['/ftc_fault_injector']) == ''
    assert unexpected_publishers(['/ftc_controller', '/rogue'], ['/ftc_fault_injector', '/x']) \
        == '2 commanders (/ftc_controller, /rogue); active faults from /x'


def test_a_run_starts_only_once_the_named_subscriptions_are_matched():
    matched = {'/joint_states': 2, '/clock': 1}
    assert start_refusal([], [], matched) == ''
    assert start_refusal(['/joint_states', '/clock'], [2, 1], matched) == ''
    assert start_refusal(['/joint_states', '/clock'], [3, 1], matched) == \
        'waiting for subscriptions to match: /joint_states 2 of 3'
    assert start_refusal(['/joint_states'], [1, 2], matched).startswith(
        'invalid request: 1 topics but 2 subscription counts')
    assert start_refusal(['/cmd'], [1], matched) == \
        'invalid request: the driver does not publish /cmd (its outputs: /clock, /joint_states)'


def test_recent_answers_keep_the_first_answer_of_the_last_answers_kept_steps():
    from ftc_core.drive_loop import ANSWERS_KEPT, RecentAnswers
    recent = RecentAnswers()
    for step in range(0, 3 * ANSWERS_KEPT, 3):            # steps with gaps, as in realtime
        recent.add(step, np.full(3, float(step)))
    newest = 3 * ANSWERS_KEPT - 3
    oldest = min(k for k in range(0, newest + 1, 3) if k > newest - ANSWERS_KEPT)
    np.testing.assert_array_equal(recent.get(oldest), oldest)
    assert recent.get(oldest - 3) is None                   # forgotten
    assert len(recent._by_step) == len(recent._order) <= ANSWERS_KEPT


def test_active_faults_are_taken_from_the_injector_alone_and_wait_for_unnamed_publishers():
    from ftc_core.drive_loop import REFUSE, TAKE, WAIT, active_faults_verdict
    unnamed = '_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_'
    assert active_faults_verdict(['/ftc_fault_injector']) == (TAKE, [])
    assert active_faults_verdict([]) == (TAKE, [])
    assert active_faults_verdict([unnamed]) == (WAIT, [unnamed])
    assert active_faults_verdict(['/ftc_fault_injector', unnamed, '/rogue']) == \
        (REFUSE, ['/rogue'])


def test_the_active_faults_gate_waits_for_unnamed_publishers_then_refuses_and_resubscribes():
    from ftc_core.drive_loop import FAULTS_WAIT_NS, REFUSE, TAKE, WAIT, ActiveFaultsGate
    unnamed = '_NODE_NAMESPACE_UNKNOWN_/_NODE_NAME_UNKNOWN_'
    gate = ActiveFaultsGate()
    assert gate.decide(['/ftc_fault_injector'], 0) == (None, None, [])   # nothing to decide
    assert gate.decide(['/ftc_fault_injector'], 0, 'm1') == (TAKE, 'm1', [])
    assert gate.decide(['/ftc_fault_injector', unnamed], 10, 'm2') == (WAIT, None, [unnamed])
    assert gate.decide(['/ftc_fault_injector', unnamed], 20, 'm3')[0] == WAIT   # newest kept
    assert gate.message == 'm3'
    # named in time: the newest is taken
    assert gate.decide(['/ftc_fault_injector'], 10 + FAULTS_WAIT_NS - 1) == (TAKE, 'm3', [])
    assert gate.refused == 0 and not gate.resubscribe(['/ftc_fault_injector'])
    # never named: refused once the wait, counted from the first look, has lasted FAULTS_WAIT_NS
    assert gate.decide([unnamed], 100, 'm4')[0] == WAIT
    assert gate.decide([unnamed], 100 + FAULTS_WAIT_NS - 1)[0] == WAIT
    assert gate.decide([unnamed], 100 + FAULTS_WAIT_NS) == (REFUSE, 'm4', [unnamed])
    assert gate.message is None and gate.refused == 1
    # a named other publisher: refused at once; resubscribe once the injector is alone again
    assert gate.decide(['/ftc_fault_injector', '/rogue'], 0, 'm5') == (REFUSE, 'm5', ['/rogue'])
    assert gate.refused == 2
    assert not gate.resubscribe(['/ftc_fault_injector', '/rogue'])
    assert gate.resubscribe(['/ftc_fault_injector'])
    assert not gate.resubscribe(['/ftc_fault_injector'])       # once


def test_commanders_are_recounted_on_a_second_answer_at_most_every_recount_period(robot):
    from ftc_core.drive_loop import RECOUNT_NS
    loop = make_loop(robot, 'lockstep')
    second = 'a second, different answer to step 3: the first answer to a step is applied'
    assert loop.recount_due(second, 0)                        # never counted yet
    loop.count_commanders(1, 1_000)
    assert not loop.recount_due(second, 1_000 + RECOUNT_NS)
    assert loop.recount_due(second, 1_000 + RECOUNT_NS + 1)
    assert not loop.recount_due('stale stamp: answers step 2', 1_000 + 10 * RECOUNT_NS)
    assert not loop.recount_due(None, 1_000 + 10 * RECOUNT_NS)
    loop.count_commanders(2, 2_000)                           # two known: nothing to learn
    assert not loop.recount_due(second, 2_000 + 10 * RECOUNT_NS)


def test_a_realtime_loop_behind_by_a_whole_period_skips_to_the_next_grid_point():
    from ftc_core.drive_loop import next_deadline
    assert next_deadline(1_000, 1_500, 1_000) == (2_000, 0, -500)      # in time
    assert next_deadline(1_000, 2_900, 1_000) == (2_000, 0, 900)       # late, not a period
    assert next_deadline(1_000, 4_500, 1_000) == (4_000, 2, 2_500)     # two deadlines skipped


def test_a_joint_that_reaches_an_end_stop_is_reported_once(robot):
    loop = make_loop(robot, 'lockstep')
    drive = loop.drive
    drive.reset(np.array([0.0, 0.0, robot.position_lower[2] + 0.01]))
    assert loop.newly_at_limit() == []
    push = np.array([0.0, 0.0, robot.torque_limit[2]])
    for k in range(1000):
        loop.offer(robot.gravity(drive.plant.q) - push, k)
        loop.advance(robot.gravity(drive.plant.q) - push)
        if drive.position_limit_hit[2]:
            break
    assert loop.newly_at_limit() == ['joint_3']
    loop.advance(robot.gravity(drive.plant.q) - push)
    assert drive.at_limit[2] and loop.newly_at_limit() == []      # still there: not again
