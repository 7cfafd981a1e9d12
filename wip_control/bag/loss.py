"""Message-loss counters for the recorder (pure).

Two independent signals, both cheap enough for every message:

- :class:`SequenceGapCounter`: the DDS publication sequence number of each received sample
  (``publication_sequence_number`` in the rmw message info) increases by one per message of a
  publisher. A jump of ``k > 1`` means ``k - 1`` samples of that publisher never reached the
  recorder (reader queue overflow, best-effort drop). The number is per *publisher*, and the
  message info does not say which publisher sent a sample, so the count is exact only while the
  topic has one publisher; the caller says when that holds.
- :class:`StampGapCounter`: every stamped ``std_msgs/Float64MultiArray`` of the stack
  (:func:`is_stamped_array`) carries in ``data[0]`` the stamp (simulation time, s) of the plant
  state it was computed from. With a fixed control period ``Tc``, consecutive stamps differ by
  ``Tc``; a difference of ``m * Tc`` (``m >= 2``) means ``m - 1`` steps are missing from the
  stream, wherever they were lost (upstream node, DDS, recorder). ``Tc`` is estimated online as
  the smallest increment.

:func:`float64_array_first` reads ``data[0]`` from the CDR bytes of a ``Float64MultiArray``
with the one walker of those bytes (:mod:`wip_control.wire.cdr`); :class:`Float64ArrayFirst`
caches the header of the last message per topic so the common case is one byte comparison.

:func:`message_stamp_ns` reads the stamp of any per-step message of the stack (``header.stamp``,
``/clock``, ``data[0]``); :func:`tail_loss_ms` compares the newest stamps that reached a bag with
the newest state published, per topic: what a killed recorder lost.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
import math
import struct

from wip_control.wire import cdr
from wip_control.wire.layouts import ARRAY_LAYOUTS

FLOAT_ARRAY = 'std_msgs/msg/Float64MultiArray'
# The stack's arrays whose data[0] is the step's stamp, by their name in any namespace. Other
# Float64MultiArray topics (`recorder -a` takes e.g. the bare `effort_controller/commands`)
# carry no stamp: their data[0] is not one.
STAMPED_ARRAYS = frozenset(ARRAY_LAYOUTS)


def is_stamped_array(topic: str, msg_type: str) -> bool:
    """Whether ``data[0]`` of ``topic`` (type ``msg_type``) is the stamp of a stack step."""
    return msg_type == FLOAT_ARRAY and topic.rsplit('/', 1)[-1] in STAMPED_ARRAYS


@dataclass
class SequenceGapCounter:
    """Counts samples missing between consecutive publication sequence numbers."""

    last: int | None = None
    lost: int = 0  # samples known to be missing
    resets: int = 0  # sequence went backwards (publisher restarted, or another publisher)

    def update(self, sequence: int) -> int:
        """Feed the next sequence number; returns how many samples are missing before it."""
        last, self.last = self.last, sequence
        if last is None:
            return 0
        if sequence > last + 1:
            missing = sequence - last - 1
            return missing
        if sequence <= last:
            self.resets += 1
        return 0

    def count(self, missing: int) -> None:
        """Add ``missing`` samples to :attr:`lost` (the caller confirmed a single publisher)."""
        self.lost += missing


@dataclass
class StampGapCounter:
    """Counts missing steps in a stream of stamps that advance by a fixed period.

    With period ``P`` estimated as the smallest increment seen, the stamps from the first one
    span ``round(span / P)`` periods; every period not covered by a received step is a missing
    step. Gaps seen before ``P`` is known are counted as soon as a smaller increment reveals it.
    A stamp below the previous one (a restart) starts a new stream.

    Parameters
    ----------
    tolerance
        Fraction of a period by which a span may exceed a whole number of periods and still
        count as that number (0.25: 2.2 periods are 2).
    """

    tolerance: float = 0.25
    last: float | None = None
    period: float | None = None  # smallest positive increment seen [s]
    missing: int = 0  # steps missing from the stream
    repeated: int = 0  # stamps equal to the previous one
    restarts: int = 0  # stamps below the previous one
    _first: float = 0.0
    _steps: int = 0
    _base: int = 0  # missing steps counted before the current stream

    def update(self, stamp: float) -> int:
        """Feed the next stamp [s]; returns how many more steps are now known to be missing."""
        if math.isnan(stamp):
            return 0
        last, self.last = self.last, stamp
        if last is None or stamp < last:
            if last is not None:
                self.restarts += 1
            self._first, self._steps, self._base = stamp, 0, self.missing
            return 0
        step = stamp - last
        if step == 0.0:
            self.repeated += 1
            return 0
        self._steps += 1
        if self.period is None or step < self.period * (1.0 - self.tolerance):
            self.period = step if self.period is None else min(self.period, step)
        periods = int((stamp - self._first) / self.period + self.tolerance)
        total = self._base + max(0, periods - self._steps)
        gap = total - self.missing
        if gap <= 0:
            return 0
        self.missing = total
        return gap


class Float64ArrayFirst:
    """Reads ``data[0]`` of ``std_msgs/Float64MultiArray`` CDR bytes, one cache per stream.

    The bytes are walked by :class:`wip_control.wire.cdr.HeaderCache`: while the header repeats
    (one publisher's stream) a message costs one bytes comparison.
    """

    def __init__(self) -> None:
        self._headers = cdr.HeaderCache()

    def __call__(self, buffer: bytes) -> float | None:
        """``data[0]``, or ``None`` for an empty array or bytes that are not an array."""
        try:
            header = self._headers.header(buffer)
        except cdr.CdrError:
            return None
        return cdr.first_value(buffer, header) if header.count else None


def float64_array_first(buffer: bytes) -> float | None:
    """``data[0]`` of one ``Float64MultiArray`` (no caching; see :class:`Float64ArrayFirst`)."""
    try:
        header = cdr.parse_header(buffer)
    except cdr.CdrError:
        return None
    return cdr.first_value(buffer, header) if header.count else None


#: Types whose serialized form starts with a ``builtin_interfaces/Time`` (a std_msgs/Header
#: first, or rosgraph_msgs/Clock): their stamp is the 8 bytes after the CDR encapsulation.
TIME_FIRST_TYPES = frozenset({'sensor_msgs/msg/JointState', 'nav_msgs/msg/Odometry',
                              'rosgraph_msgs/msg/Clock', 'diagnostic_msgs/msg/DiagnosticArray'})


def time_first_ns(data: bytes) -> int:
    """ns of the ``builtin_interfaces/Time`` at the start of CDR ``data`` (a header stamp or a
    ``/clock`` value); negative times clamp to 0."""
    sec, nanosec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
    return max(0, sec * 1_000_000_000 + nanosec)


def message_stamp_ns(topic: str, msg_type: str, data: bytes) -> int | None:
    """The stamp [ns] of one message of the stack on ``topic``: ``header.stamp`` or the
    ``/clock`` value for :data:`TIME_FIRST_TYPES`, ``data[0]`` (s) for a stamped array
    (:func:`is_stamped_array`); ``None`` otherwise."""
    if msg_type in TIME_FIRST_TYPES:
        return time_first_ns(data)
    if is_stamped_array(topic, msg_type):
        first = float64_array_first(data)
        return None if first is None or not math.isfinite(first) else round(first * 1e9)
    return None


def newest_stamps_ns(messages: Iterable[tuple[str, str, bytes]]) -> dict[str, int]:
    """Newest stamp [ns] per topic of ``(topic, type, data)`` items (unstamped types left out)."""
    newest: dict[str, int] = {}
    for topic, msg_type, data in messages:
        stamp = message_stamp_ns(topic, msg_type, data)
        if stamp is not None and stamp > newest.get(topic, -1):
            newest[topic] = stamp
    return newest


def tail_loss_ms(published_ns: int, on_disk_ns: Mapping[str, int],
                 topics: Iterable[str]) -> dict[str, float]:
    """Per topic, how much log time [ms] a killed recorder lost at the end.

    Parameters
    ----------
    published_ns
        Stamp [ns] of the newest state the plant had published when the recorder died.
    on_disk_ns
        Newest stamp [ns] per topic in the recovered bag (:func:`newest_stamps_ns`).
    topics
        The per-step topics to report; a topic with nothing on disk loses everything
        (``published_ns`` ms).
    """
    return {t: (published_ns - on_disk_ns.get(t, 0)) / 1e6 for t in topics}
