"""``recorder``: record topics into a rosbag2-compatible MCAP bag (rclpy node).

Subscribes with ``raw=True`` (the stored bytes are exactly what DDS delivered) to the topics of
parameter ``topics`` (default: every topic of :data:`wip_control.wire.layouts.TOPIC_TYPES`
resolved in
the node namespace, default ``/wip``, plus ``/clock``, ``/diagnostics``, ``/parameter_events``).
Types of the stack topics are known from ``layouts``; any other topic is subscribed once the
graph shows its type. Subscriptions are reliable, volatile, keep-last ``queue_depth`` (>= 100);
a topic whose publishers all offer best effort is re-subscribed best effort (as rosbag2 adapts).

Per message: ``log_time`` = receive time on the ROS clock: the DDS reception timestamp (system
clock) or, with ``use_sim_time``, the latest ``/clock`` the recorder has received;
``publish_time`` = the DDS source timestamp (what rosbag2 Jazzy stores as ``send_timestamp``);
``sequence`` = the publication sequence number (mod 2**32). The channel of a topic is created on
its first message, with the offered QoS of the publishers matched at that moment.

Loss detection (published in ``/diagnostics`` and printed at exit):

- ``dds_lost``: gaps in publication sequence numbers while a topic has one publisher (samples the
  recorder's reader never got: queue overflow, best-effort drops). With several publishers on a
  topic the gaps cannot be attributed and are reported as ``dds_gaps_unattributed``.
- ``stamp_gaps``: missing steps in the stamps (``data[0]``) of the stack's Float64MultiArray
  topics, i.e. steps lost anywhere upstream. Publisher-side send counts are not available.

Why no executor for the recorded topics: in this rclpy build ``EventsExecutor`` cannot deliver
message info (source timestamp, sequence number) and the default executor costs 110-270 us per
callback. The recorder therefore waits on its subscriptions with an rcl wait set and drains
each ready one with ``take_message`` (20k small msgs/s without loss at about half a core here;
see ``bench/bench_recorder.py``). Those subscriptions live on a hidden companion node
``_<name>_io``; the ``recorder`` node itself (parameters, ``/diagnostics``, sim-time clock) is
serviced by an ``EventsExecutor`` every ~10 ms. Loss is logged once per diagnostics period,
never per message: rclpy's logger inspects the call stack (~1 ms per call, even throttled).

Readiness: parameter ``ready_file`` (see :mod:`wip_control.bag.ready`).
Shutdown: on SIGINT/SIGTERM the recorder takes what its subscriptions still hold, then closes
the bag cleanly (summary, statistics, ``metadata.yaml``) and prints the per-topic counts.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
import os
from pathlib import Path
import signal
import socket
import struct
import subprocess
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
import rclpy
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.experimental import EventsExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription
import yaml

from wip_control.bag.loss import Float64ArrayFirst, SequenceGapCounter, StampGapCounter
from wip_control.bag.metadata import BagError
from wip_control.bag.metadata import QosProfile as BagQos
from wip_control.bag.msgdefs import message_definition, type_description_hash
from wip_control.bag.ready import write_ready_file
from wip_control.bag.recover import RUN_METADATA_RECORD
from wip_control.bag.writer import BagWriter, package_version
from wip_control.ros.bag_qos import adapt_request_to_offers, import_message_type, qos_to_bag
from wip_control.wire import layouts

CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
FLOAT_ARRAY_TYPE = 'std_msgs/msg/Float64MultiArray'
HOUSEKEEPING_PERIOD = 0.01  # s between services of the recorder node (params, clock, diag)
DRAIN_BATCH = 500  # messages taken from one subscription before looking at the others
MISMATCH_CHECKS = 3  # graph checks with unmatched publishers before re-subscribing


@dataclass(frozen=True)
class RecorderConfig:
    """Recorder settings (one ROS parameter each).

    Attributes
    ----------
    output
        Bag directory to create ('' -> ``runs/recording_<local time>``). Must not exist.
    topics
        Absolute or relative (resolved in the node namespace) topic names; empty -> defaults.
    flush_period
        Seconds between flushes to disk, in (0, 0.1]: a SIGKILL loses at most this much.
    queue_depth
        Subscription history depth, >= 100.
    run_parameters_file
        YAML file of the run's parameters to embed in the bag ('' -> none).
    ready_file
        JSON file written once subscribed (see :mod:`wip_control.bag.ready`); '' -> none.
    graph_period
        Seconds between graph checks (pending topic types, matched publishers, QoS).
    diagnostics_period
        Seconds between ``/diagnostics`` messages.
    """

    output: str = ''
    topics: tuple[str, ...] = ()
    flush_period: float = 0.05
    queue_depth: int = 1000
    run_parameters_file: str = ''
    ready_file: str = ''
    graph_period: float = 0.2
    diagnostics_period: float = 1.0

    def __post_init__(self) -> None:
        if not 0.0 < self.flush_period <= 0.1:
            raise ValueError(f'flush_period must be in (0, 0.1] s, got {self.flush_period}')
        if self.queue_depth < 100:
            raise ValueError(f'queue_depth must be >= 100, got {self.queue_depth}')
        if self.graph_period <= 0.0:
            raise ValueError(f'graph_period must be > 0 s, got {self.graph_period}')
        if self.diagnostics_period <= 0.0:
            raise ValueError(f'diagnostics_period must be > 0 s, got {self.diagnostics_period}')
        for topic in self.topics:
            if not topic or ' ' in topic:
                raise ValueError(f'topics: invalid topic name {topic!r}')


_DESCRIPTIONS = {
    'output': 'bag directory to create (empty: runs/recording_<time>)',
    'topics': 'topics to record (empty list not allowed; default: the stack topics)',
    'flush_period': 'seconds between flushes to disk (a SIGKILL loses at most this much)',
    'queue_depth': 'subscription queue depth',
    'run_parameters_file': 'YAML file of run parameters stored in the bag',
    'ready_file': 'JSON file written when subscribed (see wip_control.bag.ready)',
    'graph_period': 'seconds between graph checks',
    'diagnostics_period': 'seconds between /diagnostics messages',
}


def default_topics(namespace: str) -> tuple[str, ...]:
    """The stack topics of ``layouts.TOPIC_TYPES`` resolved in ``namespace``."""
    return tuple(layouts.resolve(t, namespace) for t in layouts.TOPIC_TYPES)


def known_types(namespace: str) -> dict[str, str]:
    """Absolute topic name -> type for the stack topics in ``namespace``."""
    return {layouts.resolve(t, namespace): ty for t, ty in layouts.TOPIC_TYPES.items()}


def git_commit(directory: Path) -> str:
    """``<sha>`` (``-dirty`` if tracked files changed) of the checkout holding ``directory``."""
    try:
        sha = subprocess.run(['git', '-C', str(directory), 'rev-parse', 'HEAD'],
                             capture_output=True, text=True, timeout=5, check=False)
        if sha.returncode != 0:
            reason = (sha.stderr.strip().splitlines() or ['not a git checkout'])[-1]
            return f'unknown ({reason})'
        status = subprocess.run(['git', '-C', str(directory), 'status', '--porcelain',
                                 '--untracked-files=no'],
                                capture_output=True, text=True, timeout=5, check=False)
        dirty = '-dirty' if status.returncode == 0 and status.stdout.strip() else ''
        return sha.stdout.strip() + dirty
    except (OSError, subprocess.SubprocessError) as exc:
        return f'unknown ({exc.__class__.__name__}: {exc})'


@dataclass
class _Topic:
    """State of one recorded topic."""

    name: str
    type: str
    msg_class: type
    subscription: Subscription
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
    is_clock: bool = False
    reported: tuple[int, int, int] = (0, 0, 0)  # loss counters at the last log line


class RecorderNode(Node):
    """The ``recorder`` node; :meth:`record` runs it until shutdown, :meth:`close` finishes."""

    def __init__(self, *, namespace: str = layouts.DEFAULT_NAMESPACE, **kwargs: object) -> None:
        super().__init__('recorder', namespace=namespace, **kwargs)  # type: ignore[arg-type]
        self.config = self._declare_config()
        ns = self.get_namespace()
        self._known = known_types(ns)
        self._use_sim_time = bool(self.get_parameter('use_sim_time').value)
        self._io = rclpy.create_node(f'_{self.get_name()}_io', namespace=ns,
                                     context=self.context, use_global_arguments=False,
                                     start_parameter_services=False, enable_rosout=False)
        self._topics: dict[str, _Topic] = {}
        self._pending: dict[str, None] = {}  # requested topics of unknown type (ordered set)
        self._clock_only: Subscription | None = None
        self._sim_ns = 0
        self._wait_set: object | None = None
        self._messages = 0
        self._flushed_at = 0
        self._closed = False
        self._diag = self.create_publisher(DiagnosticArray, layouts.DIAGNOSTICS, 10)
        self.bag_path = self._output_path()
        self._custom = self._run_metadata()
        self._writer = BagWriter(self.bag_path, custom_data=self._custom)
        try:
            self._writer.add_metadata(RUN_METADATA_RECORD, self._custom)
            requested = self.config.topics or default_topics(ns)
            for topic in requested:
                name = self.resolve_topic_name(topic)
                msg_type = self._known.get(name)
                if msg_type is None:
                    self._pending[name] = None
                else:
                    self._subscribe(name, msg_type, reliable=True)
            if self._use_sim_time and '/clock' not in self._topics:
                self._clock_only = self._io.create_subscription(
                    import_message_type(CLOCK_TYPE), '/clock', _ignore,
                    self._qos(reliable=False), raw=True)
            self._check_graph()
        except BaseException:
            self._writer.abandon()
            raise
        self._rebuild_wait_set()
        self._write_ready('recording')
        self.get_logger().info(
            f'recording {len(self._topics)} topics to {self.bag_path} '
            f'(flush every {self.config.flush_period} s, queue {self.config.queue_depth}, '
            f'{"sim" if self._use_sim_time else "system"} time)'
            + (f'; waiting for the type of {list(self._pending)}' if self._pending else ''))

    # -- configuration -----------------------------------------------------------------------
    def _declare_config(self) -> RecorderConfig:
        defaults = RecorderConfig()
        ns_topics = list(default_topics(self.get_namespace()))
        values = {}
        for name, value in asdict(defaults).items():
            descriptor = ParameterDescriptor(description=_DESCRIPTIONS[name], read_only=True)
            if name == 'flush_period':
                descriptor.floating_point_range = [
                    FloatingPointRange(from_value=0.001, to_value=0.1)]
            elif name == 'queue_depth':
                descriptor.integer_range = [IntegerRange(from_value=100, to_value=1_000_000)]
            if name == 'topics':
                value = ns_topics
            values[name] = self.declare_parameter(name, value, descriptor).value
        values['topics'] = tuple(values['topics'])
        try:
            return RecorderConfig(**values)
        except ValueError as exc:
            raise BagError(f'recorder: bad parameter: {exc}') from None

    def _output_path(self) -> Path:
        if self.config.output:
            return Path(self.config.output).resolve()
        stamp = time.strftime('%Y%m%d_%H%M%S')
        return (Path.cwd() / 'runs' / f'recording_{stamp}').resolve()

    def _run_metadata(self) -> dict[str, str]:
        data = {
            'wip_control.version': package_version(),
            'wip_control.git_commit': git_commit(Path(__file__).resolve().parent),
            'wip_control.recorder': yaml.safe_dump(
                {k: list(v) if isinstance(v, tuple) else v
                 for k, v in asdict(self.config).items()} | {
                    'use_sim_time': self._use_sim_time,
                    'namespace': self.get_namespace()}, sort_keys=True),
            'wip_control.host': socket.gethostname(),
            'wip_control.started_at': time.strftime('%Y-%m-%dT%H:%M:%S%z'),
            'wip_control.run_parameters_file': '',
            'wip_control.run_parameters': '',
        }
        if self.config.run_parameters_file:
            path = Path(self.config.run_parameters_file).resolve()
            try:
                text = path.read_text(encoding='utf-8')
            except OSError as exc:
                raise BagError(f'run_parameters_file: cannot read {path}: {exc}') from None
            try:
                yaml.safe_load(text)
            except yaml.YAMLError as exc:
                raise BagError(f'run_parameters_file: {path} is not valid YAML: {exc}') from None
            data['wip_control.run_parameters_file'] = str(path)
            data['wip_control.run_parameters'] = text
        return data

    # -- subscriptions -----------------------------------------------------------------------
    def _qos(self, *, reliable: bool) -> QoSProfile:
        # Reliable so no sample is dropped on the way; volatile so any publisher matches (it
        # misses only history a transient-local publisher would replay); deep, to ride out
        # stalls of this process (1000 samples = 1 s of a 1 kHz topic).
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=self.config.queue_depth,
            reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.VOLATILE)

    def _subscribe(self, name: str, msg_type: str, *, reliable: bool,
                   qos: QoSProfile | None = None) -> _Topic:
        msg_class = import_message_type(msg_type)
        profile = qos if qos is not None else self._qos(reliable=reliable)
        subscription = self._io.create_subscription(msg_class, name, _ignore, profile, raw=True)
        old = self._topics.get(name)
        if old is not None:  # re-subscription with other QoS: keep counters and channel
            self._io.destroy_subscription(old.subscription)
            old.subscription = subscription
            old.reliable = profile.reliability == ReliabilityPolicy.RELIABLE
            return old
        topic = _Topic(name, msg_type, msg_class, subscription,
                       reliable=profile.reliability == ReliabilityPolicy.RELIABLE,
                       is_clock=(name == '/clock' and msg_type == CLOCK_TYPE))
        if msg_type == FLOAT_ARRAY_TYPE:
            topic.stamps = StampGapCounter()
            topic.first = Float64ArrayFirst()
        self._topics[name] = topic
        return topic

    def _rebuild_wait_set(self) -> None:
        subs = [t.subscription for t in self._topics.values()]
        if self._clock_only is not None:
            subs.append(self._clock_only)
        self._wait_set = _rclpy.WaitSet(len(subs), 0, 0, 0, 0, 0, self.context.handle)
        self._wait_subs = subs
        # /clock first, so messages taken in the same wake get the newest sim time.
        self._order = sorted(self._topics.values(), key=lambda t: not t.is_clock)

    def _open_channel(self, topic: _Topic) -> int:
        """Create the channel on the first message, with the publishers' offered QoS.

        A type whose ``.msg``/``.json`` is not installed here is still recorded (as rosbag2
        does): with the publishers' type hash, and an empty schema if no definition is found.
        """
        infos = self.get_publishers_info_by_topic(topic.name)
        offered = [qos_to_bag(info.qos_profile) for info in infos]
        try:
            type_hash = type_description_hash(topic.type)
        except BagError as exc:
            hashes = {str(info.topic_type_hash) for info in infos}
            type_hash = hashes.pop() if len(hashes) == 1 else ''
            self.get_logger().warning(f'{topic.name}: {exc}; type hash {type_hash!r} from the '
                                      f'publishers')
        definition, encoding = None, 'ros2msg'
        try:
            message_definition(topic.type)
        except BagError as exc:
            definition, encoding = '', ''
            self.get_logger().error(f'{topic.name}: {exc}; recording with an empty schema')
        channel = self._writer.add_topic(topic.name, topic.type, offered_qos=offered,
                                         type_hash=type_hash, definition=definition,
                                         definition_encoding=encoding)
        topic.channel_id = channel
        return channel

    # -- the loop ----------------------------------------------------------------------------
    def record(self, executor: EventsExecutor, stop: StopFlag) -> None:
        """Record until ``stop`` is set (SIGINT/SIGTERM) or the context shuts down.

        Then drains what the subscriptions still hold; call :meth:`close` afterwards.
        """
        period = self.config.flush_period
        now = time.monotonic()
        next_flush = now + period
        next_house = now + HOUSEKEEPING_PERIOD
        next_graph = now + self.config.graph_period
        next_diag = now + self.config.diagnostics_period
        context = self.context
        while context.ok() and not stop.is_set:
            timeout = min(next_flush, next_house, next_graph, next_diag) - time.monotonic()
            self._wait(max(0.0, timeout))
            if not context.ok():
                return
            self._drain()
            now = time.monotonic()
            if now >= next_flush:
                if self._messages != self._flushed_at:
                    self._writer.flush()
                    self._flushed_at = self._messages
                next_flush = now + period
            if now >= next_house:
                executor.spin_once(timeout_sec=0.0)
                next_house = now + HOUSEKEEPING_PERIOD
            if now >= next_graph:
                if self._check_graph():
                    self._rebuild_wait_set()
                next_graph = now + self.config.graph_period
            if now >= next_diag:
                self._diag.publish(self._diagnostics())
                self._report_loss()
                next_diag = now + self.config.diagnostics_period
        if context.ok():
            self._drain_all()

    def _drain_all(self) -> None:
        """Take everything the subscriptions hold now (at shutdown, before closing)."""
        while True:
            before = self._messages
            self._drain()
            if self._messages == before:
                return

    def _wait(self, timeout: float) -> None:
        if not self._wait_subs:  # nothing subscribed yet (all types pending): rcl rejects
            time.sleep(timeout)  # an empty wait set
            return
        wait_set = self._wait_set
        wait_set.clear_entities()  # type: ignore[attr-defined]
        for sub in self._wait_subs:
            wait_set.add_subscription(sub.handle)  # type: ignore[attr-defined]
        wait_set.wait(int(timeout * 1e9))  # type: ignore[attr-defined]

    def _drain(self) -> None:
        if self._clock_only is not None:
            self._take_clock_only()
        for topic in self._order:
            self._take(topic)

    def _take_clock_only(self) -> None:
        handle = self._clock_only.handle  # type: ignore[union-attr]
        with handle:
            while True:
                taken = handle.take_message(self._clock_only.msg_type, True)  # type: ignore
                if taken is None:
                    return
                self._sim_ns = _clock_ns(taken[0])

    def _take(self, topic: _Topic) -> None:
        handle = topic.subscription.handle
        take = handle.take_message
        msg_class = topic.msg_class
        writer = self._writer
        sim = self._use_sim_time
        taken_here = 0
        with handle:
            while taken_here < DRAIN_BATCH:
                taken = take(msg_class, True)
                if taken is None:
                    break
                data, info = taken
                taken_here += 1
                if topic.is_clock:
                    self._sim_ns = _clock_ns(data)
                log_ns = self._sim_ns if sim else (info['received_timestamp'] or time.time_ns())
                channel = topic.channel_id
                if channel is None:
                    channel = self._open_channel(topic)
                sequence = info['publication_sequence_number'] or 0
                writer.write(channel, data, log_ns, info['source_timestamp'] or 0, sequence)
                topic.count += 1
                if sequence:
                    missing = topic.sequence.update(sequence)
                    if missing:
                        self._count_sequence_gap(topic, missing)
                if topic.stamps is not None:
                    first = topic.first(data)  # type: ignore[misc]
                    if first is not None:
                        topic.stamps.update(first)
        self._messages += taken_here

    def _count_sequence_gap(self, topic: _Topic, missing: int) -> None:
        # Attributable only with one publisher (count refreshed by the graph check). No
        # logging here: rclpy's logger inspects the call stack (~1 ms per call, even when
        # throttled); _report_loss() logs increases from the periodic tick instead.
        if topic.publishers == 1:
            topic.sequence.count(missing)
        else:
            topic.unattributed_gaps += missing

    def _report_loss(self) -> None:
        """Log, once per diagnostics period, topics whose loss counters grew."""
        for topic in self._topics.values():
            now = (topic.sequence.lost, topic.unattributed_gaps,
                   topic.stamps.missing if topic.stamps is not None else 0)
            if now != topic.reported:
                lost, unattributed, stamp_gaps = (n - r for n, r in zip(now, topic.reported,
                                                                        strict=True))
                topic.reported = now
                self.get_logger().warning(
                    f'{topic.name}: +{lost} messages lost before the recorder (DDS sequence '
                    f'gaps), +{unattributed} unattributed gaps ({topic.publishers} publishers), '
                    f'+{stamp_gaps} missing stamp steps; totals {now}')

    # -- graph -------------------------------------------------------------------------------
    def _check_graph(self) -> bool:
        """Subscribe to pending topics, adapt QoS, refresh publisher counts.

        Returns whether the set of subscriptions changed.
        """
        changed = False
        if self._pending:
            graph = dict(self.get_topic_names_and_types())
            for name in list(self._pending):
                types = graph.get(name)
                if not types:
                    continue
                if len(types) > 1:
                    self.get_logger().error(f'{name}: several types {types}; not recorded',
                                            once=True)
                    continue
                offers = [qos_to_bag(i.qos_profile)
                          for i in self.get_publishers_info_by_topic(name)]
                try:
                    self._subscribe(name, types[0], reliable=True,
                                    qos=adapt_request_to_offers(offers, self.config.queue_depth))
                except BagError as exc:
                    self.get_logger().error(f'{name}: cannot record: {exc}', once=True)
                    continue
                del self._pending[name]
                changed = True
                self.get_logger().info(f'{name}: discovered type {types[0]}, recording')
        counts_changed = False
        for topic in list(self._topics.values()):
            matched = topic.subscription.get_publisher_count()
            if matched != topic.publishers:
                topic.publishers = matched
                counts_changed = True
            if topic.reliable and not topic.downgraded:
                changed |= self._maybe_downgrade(topic, matched)
        if counts_changed or changed:
            self._write_ready('recording')
        return changed

    def _maybe_downgrade(self, topic: _Topic, matched: int) -> bool:
        if self.count_publishers(topic.name) <= matched:
            topic.unmatched_checks = 0
            return False
        topic.unmatched_checks += 1
        if topic.unmatched_checks < MISMATCH_CHECKS:
            return False
        offers: list[BagQos] = [qos_to_bag(i.qos_profile)
                                for i in self.get_publishers_info_by_topic(topic.name)]
        if all(o.reliability != 'best_effort' for o in offers):
            return False
        self.get_logger().warning(
            f'{topic.name}: a publisher offers best_effort, which a reliable subscription cannot '
            f'match; recording it best effort (messages may be lost)')
        self._subscribe(topic.name, topic.type, reliable=False,
                        qos=adapt_request_to_offers(offers, self.config.queue_depth))
        topic.downgraded = True
        return True

    # -- reporting ---------------------------------------------------------------------------
    def _write_ready(self, state: str) -> None:
        if not self.config.ready_file:
            return
        write_ready_file(self.config.ready_file, {
            'state': state,
            'pid': os.getpid(),
            'bag': str(self.bag_path),
            'topics': {t.name: {'type': t.type, 'publishers': t.publishers, 'count': t.count}
                       for t in self._topics.values()},
            'pending': list(self._pending),
            'messages': self._messages,
        })

    def topic_stats(self) -> list[dict[str, object]]:
        """Per-topic counters (what ``/diagnostics`` and the exit report show)."""
        stats = []
        for t in self._topics.values():
            stats.append({
                'topic': t.name, 'type': t.type, 'count': t.count, 'publishers': t.publishers,
                'reliable': t.reliable, 'dds_lost': t.sequence.lost,
                'dds_gaps_unattributed': t.unattributed_gaps,
                'stamp_gaps': t.stamps.missing if t.stamps is not None else None,
                'stamp_repeats': t.stamps.repeated if t.stamps is not None else None,
            })
        return stats

    def _diagnostics(self) -> DiagnosticArray:
        array = DiagnosticArray()
        array.header.stamp = self.get_clock().now().to_msg()
        stats = self.topic_stats()
        lost = sum(int(s['dds_lost']) for s in stats)  # type: ignore[call-overload]
        gaps = sum(int(s['stamp_gaps'] or 0) for s in stats)  # type: ignore[call-overload]
        summary = DiagnosticStatus(
            level=(DiagnosticStatus.WARN if (lost or gaps or self._pending)
                   else DiagnosticStatus.OK),
            name=f'{self.get_fully_qualified_name()}: bag', hardware_id='wip_control',
            message=(f'{self._messages} messages to {self.bag_path.name}; dds_lost {lost}, '
                     f'stamp_gaps {gaps}'),
            values=[KeyValue(key='bag', value=str(self.bag_path)),
                    KeyValue(key='messages', value=str(self._messages)),
                    KeyValue(key='dds_lost', value=str(lost)),
                    KeyValue(key='stamp_gaps', value=str(gaps)),
                    KeyValue(key='pending_topics', value=','.join(self._pending))])
        array.status.append(summary)
        for s in stats:
            bad = bool(s['dds_lost'] or s['stamp_gaps'] or not s['reliable'])
            array.status.append(DiagnosticStatus(
                level=DiagnosticStatus.WARN if bad else DiagnosticStatus.OK,
                name=f'{self.get_fully_qualified_name()}: {s["topic"]}',
                hardware_id='wip_control', message=f'{s["count"]} messages',
                values=[KeyValue(key=k, value=str(v)) for k, v in s.items() if k != 'topic']))
        return array

    def report_lines(self) -> list[str]:
        """Exit report: one line per topic."""
        stats = self.topic_stats()
        width = max((len(str(s['topic'])) for s in stats), default=5)
        lines = [f'recorder: {self._messages} messages in {self.bag_path}']
        for s in stats:
            gaps = '' if s['stamp_gaps'] is None else f'  stamp_gaps {s["stamp_gaps"]}'
            unattributed = (f'  dds_gaps_unattributed {s["dds_gaps_unattributed"]}'
                            if s['dds_gaps_unattributed'] else '')
            lines.append(f'  {s["topic"]:<{width}}  {s["count"]:>8}  dds_lost {s["dds_lost"]}'
                         f'{gaps}{unattributed}{"" if s["reliable"] else "  (best effort)"}')
        if self._pending:
            lines.append(f'  never recorded (type unknown): {", ".join(self._pending)}')
        return lines

    def close(self) -> None:
        """Close the bag (summary, metadata.yaml), update the ready file, print the report."""
        if self._closed:
            return
        self._closed = True
        self._report_loss()
        self._writer.close()
        self._write_ready('closed')
        print('\n'.join(self.report_lines()), flush=True)

    def destroy_node(self) -> None:
        """Close the bag if still open, then destroy both nodes."""
        self.close()
        self._io.destroy_node()
        super().destroy_node()


def _ignore(_msg: object) -> None:  # subscriptions are drained by take_message, never called
    raise AssertionError('recorder subscriptions are not run by an executor')


def _clock_ns(data: bytes) -> int:
    """ns of a serialized ``rosgraph_msgs/Clock`` (``builtin_interfaces/Time clock``)."""
    sec, nanosec = struct.unpack_from('<iI' if data[1] == 1 else '>iI', data, 4)
    return max(0, sec * 1_000_000_000 + nanosec)


class StopFlag:
    """Set by SIGINT/SIGTERM; the recording loop checks it at least every ~10 ms."""

    def __init__(self) -> None:
        self.is_set = False
        self.signal_name = ''

    def handle(self, signum: int, _frame: object) -> None:
        """Signal handler: request a clean stop."""
        self.is_set = True
        self.signal_name = signal.Signals(signum).name


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``recorder`` (``ros2 run wip_control recorder``).

    SIGINT and SIGTERM are handled here rather than by rclpy (which would shut the context
    down at once): the recorder first takes what its subscriptions still hold, then closes the
    bag and the ROS context.
    """
    stop = StopFlag()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    previous = {sig: signal.signal(sig, stop.handle) for sig in (signal.SIGINT, signal.SIGTERM)}
    node = None
    try:
        node = RecorderNode()
        executor = EventsExecutor(context=node.context)
        executor.add_node(node)
        node.record(executor, stop)
        if stop.is_set:
            node.get_logger().info(f'{stop.signal_name}: closing the bag')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (BagError, ParameterException, NameValidationException) as exc:
        print(f'recorder: error: {exc}', file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0


if __name__ == '__main__':
    sys.exit(main())
