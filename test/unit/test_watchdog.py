"""Input watchdogs (:mod:`wip_control.core.watchdog`), fed wall/sim times as floats, no ROS.

The scenarios are those of the ROS safety tests (a killed plant, a missing reference, a plant
that ended its run, a slow lockstep answer), decided here tick by tick.
"""

from __future__ import annotations

from wip_control.core.watchdog import (
    CommandWatchdog,
    Freshness,
    InputWatchdog,
    WatchAction,
)

TIMEOUT = 0.5  # s
MS = 1_000_000  # ns


def watchdog() -> InputWatchdog:
    return InputWatchdog(TIMEOUT, 'joint_states', 'reference_model', now=0.0)


def test_nothing_received_is_not_stale():
    w = watchdog()
    assert w.check(100.0, None, None, 0).action is WatchAction.NONE


def test_stale_state_is_counted_once_then_reported_while_stale():
    w = watchdog()
    w.state_arrived(1.0)
    assert w.answered(1.0) is None
    assert w.check(1.0 + TIMEOUT, 5 * MS, 5 * MS, 0).action is WatchAction.NONE  # not >
    first = w.check(1.6, 5 * MS, 5 * MS, 0)
    assert first.action is WatchAction.STALE and first.stale == 'joint_states'
    assert first.newly_stale and first.stamp_ns == 5 * MS
    again = w.check(1.7, 5 * MS, 5 * MS, 0)
    assert again.action is WatchAction.STALE and not again.newly_stale
    assert w.stale == 'joint_states'
    assert w.answered(2.0) == 'joint_states' and w.stale is None  # fresh again, reported once
    assert w.answered(2.1) is None


def test_finished_run_with_every_state_answered_is_not_stale():
    w = watchdog()
    w.state_arrived(1.0)
    w.answered(1.0)
    assert w.set_run_finished(True) and not w.set_run_finished(True)
    assert w.check(10.0, 5 * MS, 5 * MS, 0).action is WatchAction.NONE
    # a state still unanswered at the end is watched as before
    d = w.check(10.0, 6 * MS, 5 * MS, 2)
    assert d.action is WatchAction.STALE and d.stale == 'reference_model'


def test_lockstep_wait_for_the_newest_state_only_warns():
    w = watchdog()
    w.state_arrived(1.0)
    w.answered(1.0)
    w.state_arrived(1.1)  # state 6 ms arrives, its reference is slow
    assert w.check(1.5, 6 * MS, 5 * MS, 1).action is WatchAction.NONE
    d = w.check(1.6, 6 * MS, 5 * MS, 1)
    assert d.action is WatchAction.WAIT and d.stamp_ns == 6 * MS
    assert abs(d.waited - 0.6) < 1e-12  # since the last answer at 1.0 s
    assert w.stale is None  # a wait is not a stale input


def test_missing_reference_while_states_pile_up_is_stale():
    w = watchdog()
    w.state_arrived(1.0)  # nothing ever answered (the reference node is missing)
    d = w.check(0.6, 7 * MS, None, 2)
    assert d.action is WatchAction.STALE and d.stale == 'reference_model' and d.newly_stale


def test_command_watchdog_staleness_transitions():
    c = CommandWatchdog(timeout=0.5)
    assert c.current() == (0.0, 0.0)
    assert c.check(0.0) is Freshness.UNCHANGED and c.stale  # stale from the start, no change
    assert c.receive((0.3, 0.1), t=0.1) is True
    assert c.receive((0.4, 0.1), t=0.2) is False
    assert c.current() == (0.4, 0.1)
    assert c.check(0.7) is Freshness.BECAME_FRESH and not c.stale  # 0.5 s old: not > timeout
    assert c.check(0.70001) is Freshness.BECAME_STALE and c.stale
    assert c.check(0.8) is Freshness.UNCHANGED
    c.receive((0.0, 0.0), t=0.9)
    assert c.check(0.9) is Freshness.BECAME_FRESH
    c.timeout = 0.05  # a run-time change applies at the next check
    assert c.check(1.0) is Freshness.BECAME_STALE


def test_a_wait_with_the_plant_silent_turns_the_state_stale():
    """Issue 14, a dropped link: the state arrived, its reference never will, and no state
    (not even the lockstep republication) follows: after ``silence`` the state is stale."""
    w = InputWatchdog(TIMEOUT, 'joint_states', 'reference_model', now=0.0, silence=2.0)
    w.state_arrived(1.0)
    w.answered(1.0)
    w.state_arrived(1.1)  # state 6 ms, its reference is lost
    assert w.check(2.0, 6 * MS, 5 * MS, 1).action is WatchAction.WAIT
    w.state_arrived(2.1)  # a lockstep plant republishes the waiting state: alive
    assert w.check(4.0, 6 * MS, 5 * MS, 1).action is WatchAction.WAIT  # 1.9 s of silence
    d = w.check(4.2, 6 * MS, 5 * MS, 1)  # 2.1 s without any state
    assert d.action is WatchAction.STALE and d.stale == 'joint_states' and d.newly_stale
    assert w.answered(4.3) == 'joint_states'  # the reference came after all: fresh again


def test_wait_silence_defaults_above_the_default_lockstep_timeout():
    from wip_control.core.config import PlantConfig
    from wip_control.core.watchdog import WAIT_SILENCE
    assert watchdog().silence == WAIT_SILENCE > PlantConfig().lockstep_timeout
