"""Stamp bookkeeping of the event-driven nodes: answer caching, late stamps and stamp pairing.

Every node downstream of the plant answers each plant state (stamp ``t_ns``, integer
nanoseconds of sim time) exactly once. Three rules, shared by the trajectory generator, the
reference model and the controllers, live here so that they are tested without ROS:

* **repeat**: a stamp equal to the last answered one is a republished state (the lockstep
  plant republishes after a miss): the identical cached answer goes out again, nothing is
  recomputed, so a lost message never changes the arithmetic;
* **past**: an earlier stamp is rejected (:attr:`Arrival.PAST`): time never goes back within a
  run, and a stamp is not a reset (any process on the domain can publish one). A new run is a
  new process, or the explicit :meth:`StampPairer.restart` (a reset of the vehicle);
* **new**: a later stamp is computed.

:class:`StampPairer` adds what a controller needs: it pairs each state with the reference
sample of the same stamp, whichever arrives first, keeping at most :data:`PENDING_MAX`
unpaired entries of each.
"""

from __future__ import annotations

from collections import OrderedDict
import enum
from typing import Generic, NamedTuple, TypeVar

PENDING_MAX = 64  # unanswered states / early references kept for pairing

A = TypeVar('A')  # a cached answer (e.g. the published bytes)
S = TypeVar('S')  # a state (e.g. a Measurement)
R = TypeVar('R')  # a reference sample (e.g. the decoded array)


class Arrival(enum.Enum):
    """What an arriving stamp is, relative to the last answered stamp."""

    NEW = 'new'  # later than the last answer (or nothing answered yet): compute
    REPEAT = 'repeat'  # the stamp of the last answer: send the cached answer again
    PAST = 'past'  # earlier than the last answer: rejected (never a restart)


class AnswerCache(Generic[A]):
    """The last answer of a node and its stamp; classifies arriving stamps.

    Attributes
    ----------
    stamp_ns : int or None
        Stamp (ns) of the last answer; ``None`` before the first.
    answer : A or None
        The last answer, sent again for a repeated stamp.
    """

    def __init__(self) -> None:
        self.stamp_ns: int | None = None
        self.answer: A | None = None

    def arrival(self, t_ns: int) -> Arrival:
        """Classify stamp ``t_ns`` (ns) against the last answer (does not change the cache)."""
        if self.stamp_ns is None or t_ns > self.stamp_ns:
            return Arrival.NEW
        return Arrival.REPEAT if t_ns == self.stamp_ns else Arrival.PAST

    def store(self, t_ns: int, answer: A) -> None:
        """Remember ``answer`` as the answer to stamp ``t_ns`` (ns)."""
        self.stamp_ns = t_ns
        self.answer = answer

    def clear(self) -> None:
        """Forget the last answer (after a restart)."""
        self.stamp_ns = None
        self.answer = None


class Pair(NamedTuple, Generic[S, R]):
    """A state and the reference of the same stamp: one answer is due."""

    stamp_ns: int
    state: S
    reference: R


class StateArrival(NamedTuple, Generic[S, R, A]):
    """Result of :meth:`StampPairer.offer_state`.

    ``arrival`` says what the node must do first: on ``REPEAT`` publish ``answer`` (the cached
    answer) and stop; on ``PAST`` reject the state (the pairer ignored it). Then, if ``pair``
    is not ``None``, compute and publish the answer to it.
    """

    arrival: Arrival
    pair: Pair[S, R] | None
    answer: A | None


class StampPairer(Generic[S, R, A]):
    """Pairs states with reference samples by stamp (integer ns); caches the last answer.

    Parameters
    ----------
    pending_max : int
        Unpaired states and unpaired (early) references kept each; the oldest go first.

    Attributes
    ----------
    states : OrderedDict[int, S]
        Unanswered states by stamp, oldest first.
    refs : OrderedDict[int, R]
        References that arrived before their state, by stamp, oldest first.
    answers : AnswerCache
        The last answer and its stamp.
    latest_ns : int or None
        Stamp of the newest (non-repeated) state received; ``None`` before the first.
    """

    def __init__(self, pending_max: int = PENDING_MAX) -> None:
        if pending_max < 1:
            raise ValueError(f'pending_max must be >= 1, got {pending_max}')
        self.pending_max = pending_max
        self.states: OrderedDict[int, S] = OrderedDict()
        self.refs: OrderedDict[int, R] = OrderedDict()
        self.answers: AnswerCache[A] = AnswerCache()
        self.latest_ns: int | None = None

    @property
    def answered_ns(self) -> int | None:
        """Stamp (ns) of the last answer, ``None`` before the first."""
        return self.answers.stamp_ns

    def waiting(self) -> bool:
        """Whether the newest state received has no answer yet (also before the first answer)."""
        answered = self.answers.stamp_ns
        return answered is None or (self.latest_ns is not None and self.latest_ns > answered)

    def offer_state(self, t_ns: int, state: S) -> StateArrival[S, R, A]:
        """A state stamped ``t_ns`` (ns) arrived: repeat, reject (past) or pair it."""
        arrival = self.answers.arrival(t_ns)
        if arrival is Arrival.REPEAT:
            return StateArrival(arrival, None, self.answers.answer)
        if arrival is Arrival.PAST:
            return StateArrival(arrival, None, None)
        self.latest_ns = t_ns
        ref = self.refs.pop(t_ns, None)
        if ref is not None:
            return StateArrival(arrival, Pair(t_ns, state, ref), None)
        self.states[t_ns] = state
        if len(self.states) > self.pending_max:
            self.states.popitem(last=False)
        return StateArrival(arrival, None, None)

    def offer_reference(self, t_ns: int, ref: R) -> Pair[S, R] | None:
        """A reference stamped ``t_ns`` (ns) arrived: the pair it completes, if any.

        A reference at or before the last answer is dropped (its answer is out already).
        """
        answered = self.answers.stamp_ns
        if answered is not None and t_ns <= answered:
            return None
        state = self.states.pop(t_ns, None)
        if state is None:
            self.refs[t_ns] = ref
            if len(self.refs) > self.pending_max:
                self.refs.popitem(last=False)
            return None
        return Pair(t_ns, state, ref)

    def answered(self, t_ns: int, answer: A) -> None:
        """The answer to stamp ``t_ns`` (ns) went out: cache it, drop older unanswered states.

        Older states were never answered (a realtime plant moved on): they never will be.
        """
        self.answers.store(t_ns, answer)
        for old in [k for k in self.states if k < t_ns]:
            del self.states[old]

    def restart(self) -> None:
        """Forget the pending states, references and the last answer (a new run)."""
        self.states.clear()
        self.refs.clear()
        self.answers.clear()
