"""The recorder's per-topic bookkeeping and its reports (pure, no rclpy).

:class:`TopicRecord` holds the counters of one recorded topic: messages written, matched
publishers, QoS state, and the two loss signals of :mod:`wip_control.bag.loss` (DDS sequence
gaps, attributable only while the topic has one publisher; missing steps in the stamps of the
stack's ``Float64MultiArray`` topics). :func:`topic_stats`, :func:`ready_document`,
:func:`bag_summary` and :func:`report_lines` turn a set of records into what the recorder
publishes in ``/diagnostics``, writes to its ready file and prints at exit.
"""

from __future__ import annotations

from bisect import bisect_right
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
import signal
from typing import Any

from wip_control.bag.loss import (
    Float64ArrayFirst,
    is_stamped_array,
    SequenceGapCounter,
    StampGapCounter,
    time_first_ns,
)
from wip_control.bag.metadata import BagError
from wip_control.bag.msgdefs import message_definition, type_description_hash

CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'


@dataclass
class TopicRecord:
    """Counters of one recorded topic.

    ``publishers`` is refreshed by the recorder's graph check; :meth:`received` is called once
    per message written (the recorder's hot path: keep it short).
    """

    name: str
    type: str
    reliable: bool = True
    channel_id: int | None = None
    count: int = 0
    publishers: int = 0
    unmatched_checks: int = 0
    downgraded: bool = False
    sequence: SequenceGapCounter = field(default_factory=SequenceGapCounter)
    unattributed_gaps: int = 0
    stamps: StampGapCounter | None = None
    first: Float64ArrayFirst | None = None
    reported: tuple[int, int, int] = (0, 0, 0)  # loss counters at the last log line

    def __post_init__(self) -> None:
        if self.stamps is None and is_stamped_array(self.name, self.type):
            self.stamps = StampGapCounter()
            self.first = Float64ArrayFirst()

    @property
    def is_clock(self) -> bool:
        """Whether this is the ``/clock`` topic (its messages set the recorder's sim time)."""
        return self.name == '/clock' and self.type == CLOCK_TYPE

    def received(self, data: bytes, sequence: int) -> None:
        """Count one message: its CDR bytes and publication sequence number (0: unknown)."""
        self.count += 1
        if sequence:
            missing = self.sequence.update(sequence)
            if missing:
                # Attributable only with one publisher (count refreshed by the graph check).
                if self.publishers == 1:
                    self.sequence.count(missing)
                else:
                    self.unattributed_gaps += missing
        if self.stamps is not None:
            first = self.first(data)  # type: ignore[misc]
            if first is not None:
                self.stamps.update(first)

    def unmatched(self, total: int, matched: int, checks: int) -> bool:
        """Feed one graph check (``total`` publishers, ``matched`` by the subscription);
        True once ``checks`` checks in a row saw publishers the subscription does not match."""
        if total <= matched:
            self.unmatched_checks = 0
            return False
        self.unmatched_checks += 1
        return self.unmatched_checks >= checks

    def loss(self) -> tuple[int, int, int]:
        """``(dds_lost, dds_gaps_unattributed, stamp_gaps)`` so far."""
        return (self.sequence.lost, self.unattributed_gaps,
                self.stamps.missing if self.stamps is not None else 0)

    def loss_report(self) -> str | None:
        """A log line if the loss counters grew since the last report (then marked reported)."""
        now = self.loss()
        if now == self.reported:
            return None
        lost, unattributed, stamp_gaps = (n - r for n, r in zip(now, self.reported, strict=True))
        self.reported = now
        return (f'{self.name}: +{lost} messages lost before the recorder (DDS sequence gaps), '
                f'+{unattributed} unattributed gaps ({self.publishers} publishers), '
                f'+{stamp_gaps} missing stamp steps; totals {now}')

    def stats(self) -> dict[str, object]:
        """The counters as shown in ``/diagnostics`` and the exit report."""
        return {
            'topic': self.name, 'type': self.type, 'count': self.count,
            'publishers': self.publishers, 'reliable': self.reliable,
            'dds_lost': self.sequence.lost, 'dds_gaps_unattributed': self.unattributed_gaps,
            'stamp_gaps': self.stamps.missing if self.stamps is not None else None,
            'stamp_repeats': self.stamps.repeated if self.stamps is not None else None,
        }


def topic_stats(records: Iterable[TopicRecord]) -> list[dict[str, object]]:
    """:meth:`TopicRecord.stats` of each record."""
    return [r.stats() for r in records]


def ready_document(state: str, pid: int, bag: Path, records: Iterable[TopicRecord],
                   pending: Sequence[str], messages: int, *, error: str = '',
                   on_disk: Mapping[str, int] | None = None) -> dict[str, Any]:
    """The ready file's document (format in :mod:`wip_control.bag.ready`).

    ``error`` (state ``'failed'``) says why the recorder stopped writing; ``on_disk`` is the
    per-topic count of messages flushed before that.
    """
    document: dict[str, Any] = {
        'state': state,
        'pid': pid,
        'bag': str(bag),
        'topics': {r.name: {'type': r.type, 'publishers': r.publishers, 'count': r.count}
                   for r in records},
        'pending': list(pending),
        'messages': messages,
    }
    if error:
        document['error'] = error
        document['on_disk'] = dict(on_disk or {})
    return document


def failure_text(bag: Path, error: str, on_disk: Mapping[str, int]) -> str:
    """What the recorder says once a write failed (diagnostics, log, exit report)."""
    return (f'recording stopped, the record is incomplete: {error}; '
            f'{sum(on_disk.values())} messages flushed before it are on disk; recover with: '
            f'wip-bag recover {bag} --out DIR (a directory on a disk with free space)')


@dataclass(frozen=True)
class Status:
    """One ``/diagnostics`` status of the recorder, without ROS types.

    ``what`` is appended to the node's name (``'<node>: bag'``, ``'<node>: /wip/odom'``).
    """

    warn: bool
    what: str
    message: str
    values: dict[str, str]
    error: bool = False


def statuses(bag: Path, messages: int, stats: Sequence[dict[str, object]],
             pending: Sequence[str], failure: str = '') -> list[Status]:
    """The bag status (totals; WARN on any loss or a pending topic; ERROR with ``failure``, the
    text of :func:`failure_text`, once writing failed), then one per topic (WARN on loss, or
    when recorded best effort)."""
    lost = sum(int(s['dds_lost']) for s in stats)  # type: ignore[call-overload]
    gaps = sum(int(s['stamp_gaps'] or 0) for s in stats)  # type: ignore[call-overload]
    message = f'{messages} messages to {bag.name}; dds_lost {lost}, stamp_gaps {gaps}'
    values = {'bag': str(bag), 'messages': str(messages), 'dds_lost': str(lost),
              'stamp_gaps': str(gaps), 'pending_topics': ','.join(pending)}
    if failure:
        message, values['error'] = failure, failure
    out = [Status(warn=bool(lost or gaps or pending or failure), what='bag', message=message,
                  values=values, error=bool(failure))]
    for s in stats:
        out.append(Status(
            warn=bool(s['dds_lost'] or s['stamp_gaps'] or not s['reliable']),
            what=str(s['topic']), message=f'{s["count"]} messages',
            values={k: str(v) for k, v in s.items() if k != 'topic'}))
    return out


def report_lines(bag: Path, messages: int, stats: Sequence[dict[str, object]],
                 pending: Sequence[str], failure: str = '') -> list[str]:
    """Exit report: a total line (and the failure, if writing failed), then one line per
    topic."""
    width = max((len(str(s['topic'])) for s in stats), default=5)
    lines = [f'recorder: {messages} messages in {bag}']
    if failure:
        lines.append(f'recorder: ERROR: {failure}')
    for s in stats:
        gaps = '' if s['stamp_gaps'] is None else f'  stamp_gaps {s["stamp_gaps"]}'
        unattributed = (f'  dds_gaps_unattributed {s["dds_gaps_unattributed"]}'
                        if s['dds_gaps_unattributed'] else '')
        lines.append(f'  {s["topic"]:<{width}}  {s["count"]:>8}  dds_lost {s["dds_lost"]}'
                     f'{gaps}{unattributed}{"" if s["reliable"] else "  (best effort)"}')
    if pending:
        lines.append(f'  never recorded (type unknown): {", ".join(pending)}')
    return lines


class ReceiveClock:
    """The ROS (sim) time at which a message arrived, from the ``/clock`` arrivals.

    The recorder takes messages in batches, topic by topic, so "the newest ``/clock`` taken"
    can be far ahead of a message that waited in its queue. Each ``/clock`` message is fed
    with its DDS reception timestamp (system clock, ns); a message's log time is the value of
    the newest ``/clock`` received at or before the message itself. Times are ns.

    Parameters
    ----------
    history : int
        ``/clock`` arrivals kept (4096: 4 s of a 1 kHz clock; older messages get the oldest).
    """

    def __init__(self, history: int = 4096) -> None:
        if history < 1:
            raise ValueError(f'history must be >= 1, got {history}')
        self.history = history
        self.latest = 0  # newest /clock value [ns] (0 before the first)
        self._received: list[int] = []
        self._sim: list[int] = []
        self._trimmed = False

    def tick(self, received_ns: int, sim_ns: int) -> None:
        """One ``/clock`` message: its reception time and value."""
        self.latest = sim_ns
        if not received_ns:
            return
        received, sim = self._received, self._sim
        if received and received_ns < received[-1]:  # out of order (never expected)
            index = bisect_right(received, received_ns)
            received.insert(index, received_ns)
            sim.insert(index, sim_ns)
        else:
            received.append(received_ns)
            sim.append(sim_ns)
        if len(received) > 2 * self.history:
            del received[:self.history], sim[:self.history]
            self._trimmed = True

    def at(self, received_ns: int) -> int:
        """Sim time [ns] of a message received at ``received_ns`` (0: unknown -> newest)."""
        received = self._received
        if not received_ns or not received or received_ns >= received[-1]:
            return self.latest
        index = bisect_right(received, received_ns) - 1
        if index < 0:
            return self._sim[0] if self._trimmed else 0
        return self._sim[index]


class Deadlines:
    """Due times of the recording loop's periodic jobs (monotonic seconds).

    Parameters
    ----------
    periods : dict of str to float
        Period of each job, s.
    now : float
        Start time; each job is first due one period later.
    """

    def __init__(self, periods: dict[str, float], now: float) -> None:
        self.periods = dict(periods)
        self.next = {name: now + period for name, period in self.periods.items()}

    def timeout(self, now: float) -> float:
        """Seconds until the next job is due (0 if one is due already)."""
        return max(0.0, min(self.next.values()) - now)

    def due(self, now: float) -> list[str]:
        """Jobs due at ``now``, in declaration order; each is rescheduled one period on."""
        names = [name for name, t in self.next.items() if now >= t]
        for name in names:
            self.next[name] = now + self.periods[name]
        return names


@dataclass(frozen=True)
class ChannelSchema:
    """How to describe a topic's channel: type hash, schema text and encoding, and problems."""

    type_hash: str
    definition: str | None  # None: the installed definition; '': none found
    encoding: str
    warnings: tuple[str, ...] = ()
    errors: tuple[str, ...] = ()


def channel_schema(name: str, msg_type: str, publisher_hashes: Iterable[str]) -> ChannelSchema:
    """The schema of a new channel; a type not installed here is still recorded (as rosbag2
    does): with the publishers' type hash, and an empty schema if no definition is found."""
    warnings, errors = [], []
    try:
        type_hash = type_description_hash(msg_type)
    except BagError as exc:
        hashes = set(publisher_hashes)
        type_hash = hashes.pop() if len(hashes) == 1 else ''
        warnings.append(f'{name}: {exc}; type hash {type_hash!r} from the publishers')
    definition, encoding = None, 'ros2msg'
    try:
        message_definition(msg_type)
    except BagError as exc:
        definition, encoding = '', ''
        errors.append(f'{name}: {exc}; recording with an empty schema')
    return ChannelSchema(type_hash, definition, encoding, tuple(warnings), tuple(errors))


def clock_ns(data: bytes) -> int:
    """ns of a serialized ``rosgraph_msgs/Clock`` (``builtin_interfaces/Time clock``)."""
    return time_first_ns(data)


class StopFlag:
    """Set by SIGINT/SIGTERM; the recording loop checks it at least every ~10 ms."""

    def __init__(self) -> None:
        self.is_set = False
        self.signal_name = ''

    def handle(self, signum: int, _frame: object) -> None:
        """Signal handler: request a clean stop."""
        self.is_set = True
        self.signal_name = signal.Signals(signum).name
