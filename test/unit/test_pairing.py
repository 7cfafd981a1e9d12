"""Stamp bookkeeping of the event-driven nodes (:mod:`wip_control.core.pairing`), without ROS.

Stamps are integer ns as on the wire; states and references are plain strings so that each
test can see which one was paired with which.
"""

from __future__ import annotations

import pytest

from wip_control.core.pairing import AnswerCache, Arrival, Pair, StampPairer

MS = 1_000_000  # ns


def test_answer_cache_classifies_new_repeat_and_past():
    cache: AnswerCache[bytes] = AnswerCache()
    assert cache.arrival(0) is Arrival.NEW  # nothing answered yet, even stamp 0
    cache.store(5 * MS, b'answer5')
    assert cache.arrival(6 * MS) is Arrival.NEW
    assert cache.arrival(5 * MS) is Arrival.REPEAT
    assert cache.arrival(5 * MS - 1) is Arrival.PAST  # one ns back is in the past
    assert cache.answer == b'answer5' and cache.stamp_ns == 5 * MS  # arrival() changes nothing
    cache.clear()
    assert cache.arrival(0) is Arrival.NEW and cache.answer is None


def test_state_then_reference_pairs_once():
    p: StampPairer[str, str, bytes] = StampPairer()
    got = p.offer_state(0, 's0')
    assert got.arrival is Arrival.NEW and got.pair is None
    assert p.waiting()
    assert p.offer_reference(0, 'r0') == Pair(0, 's0', 'r0')
    assert p.states == {} and p.refs == {}


def test_reference_before_its_state_is_kept_and_paired():
    p: StampPairer[str, str, bytes] = StampPairer()
    assert p.offer_reference(2 * MS, 'r2') is None
    assert p.offer_state(1 * MS, 's1').pair is None  # another stamp: no pair
    assert p.offer_state(2 * MS, 's2').pair == Pair(2 * MS, 's2', 'r2')
    assert list(p.states) == [1 * MS]


def test_repeated_state_returns_the_identical_cached_answer():
    p: StampPairer[str, str, bytes] = StampPairer()
    p.offer_state(0, 's0')
    pair = p.offer_reference(0, 'r0')
    assert pair is not None
    answer = b'torque0'
    p.answered(pair.stamp_ns, answer)
    got = p.offer_state(0, 's0 again')
    assert got.arrival is Arrival.REPEAT and got.pair is None
    assert got.answer is answer  # the very object published before, not a recomputation
    assert not p.waiting()


def test_reference_at_or_before_the_last_answer_is_dropped():
    p: StampPairer[str, str, bytes] = StampPairer()
    p.offer_state(3 * MS, 's3')
    p.answered(3 * MS, b'a3')
    assert p.offer_reference(3 * MS, 'r3 again') is None
    assert p.offer_reference(2 * MS, 'r2 late') is None
    assert p.refs == {}  # not kept either: it can never pair


def test_a_past_stamp_is_rejected_and_changes_nothing():
    """Time going back is not a new run: the pairer ignores the state (the node counts it)."""
    p: StampPairer[str, str, bytes] = StampPairer()
    p.offer_state(10 * MS, 's10')
    p.offer_state(11 * MS, 's11')
    p.offer_reference(12 * MS, 'r12')
    p.answered(10 * MS, b'a10')
    before = (dict(p.states), dict(p.refs))
    got = p.offer_state(0, 'impostor s0')
    assert got.arrival is Arrival.PAST and got.pair is None
    assert p.answered_ns == 10 * MS and p.latest_ns == 11 * MS
    assert (dict(p.states), dict(p.refs)) == before
    assert p.offer_reference(11 * MS, 'r11') == Pair(11 * MS, 's11', 'r11')


def test_an_explicit_restart_forgets_the_old_run():
    p: StampPairer[str, str, bytes] = StampPairer()
    p.offer_state(10 * MS, 's10')
    p.answered(10 * MS, b'a10')
    p.restart()
    got = p.offer_state(0, 'new run s0')
    assert got.arrival is Arrival.NEW
    assert p.offer_reference(0, 'r0') == Pair(0, 'new run s0', 'r0')


def test_answer_drops_older_unanswered_states():
    p: StampPairer[str, str, bytes] = StampPairer()
    for k in range(4):
        p.offer_state(k * MS, f's{k}')
    pair = p.offer_reference(2 * MS, 'r2')
    assert pair == Pair(2 * MS, 's2', 'r2')
    p.answered(2 * MS, b'a2')
    assert list(p.states) == [3 * MS]  # 0 and 1 are never answered (a realtime plant moved on)
    assert p.waiting()  # state 3 still waits


def test_pending_queues_are_bounded_oldest_first():
    p: StampPairer[str, str, bytes] = StampPairer(pending_max=3)
    for k in range(5):
        p.offer_state(k * MS, f's{k}')
        p.offer_reference((100 + k) * MS, f'r{k}')
    assert list(p.states) == [2 * MS, 3 * MS, 4 * MS]
    assert list(p.refs) == [102 * MS, 103 * MS, 104 * MS]
    with pytest.raises(ValueError, match='pending_max'):
        StampPairer(pending_max=0)
