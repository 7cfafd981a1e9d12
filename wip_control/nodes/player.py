"""``player`` / ``wip-play``: publish a bag's stored bytes with the recorded timing (rclpy node).

``wip-play BAG [--rate R] [--loop] [--topics T ...] [--start-offset S] [--clock]``

Every message is published as the raw CDR bytes stored in the bag (``Publisher.publish(bytes)``)
in log-time order; message ``k`` is sent at wall time ``t0 + (log_time_k - t_start) / rate``,
where ``t_start`` is the bag start plus ``--start-offset``. With ``--clock`` the player
publishes ``/clock`` (``rosgraph_msgs/Clock``) with each message's log time just before the
message (and does not replay a recorded ``/clock``), so nodes with ``use_sim_time`` follow the
bag's time. Publisher QoS per topic follows rosbag2's rule from the recorded offered QoS (see
:func:`wip_control.ros.bag_qos.adapt_offer_to_recorded`), with history depth ``--qos-depth``.

Start-up: DDS discovery is not symmetric in time. ``--wait-for-subscribers N`` waits until
every publisher has matched ``N`` subscriptions, but a subscription may match the publisher
later; a reliable sample sent in between is repaired only at the next writer heartbeat (3 s in
Fast DDS) and holds back every later sample of that topic, which then arrive in a burst. To
replay into a wip_control recorder, ``--wait-for-recorder READY_FILE`` waits on both sides:
until the recorder's ready file shows a matched publisher on every played topic and every
publisher has matched a subscription.

Progress goes to stderr once per ``--progress-period`` seconds; SIGINT/SIGTERM stop playback
cleanly (exit status 0); a bag that cannot be read or played exits with status 1.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
import sys
import time

import rclpy
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock

from wip_control.bag.metadata import BagError
from wip_control.bag.reader import BagReader
from wip_control.bag.ready import read_ready_file, recording_with_publishers
from wip_control.ros.bag_qos import adapt_offer_to_recorded, import_message_type

CLOCK_TOPIC = '/clock'
SLEEP_SLICE = 0.05  # s: longest sleep between shutdown checks


class PlayerNode(Node):
    """Publishes the messages of an open :class:`BagReader`.

    Parameters
    ----------
    reader
        The bag.
    topics
        Topics to play (default all).
    qos_depth
        History depth of the publishers.
    clock
        Publish ``/clock`` from the log times.
    """

    def __init__(self, reader: BagReader, *, topics: Sequence[str] | None = None,
                 qos_depth: int = 100, clock: bool = False) -> None:
        super().__init__('player')
        if qos_depth < 1:
            raise BagError(f'--qos-depth must be >= 1, got {qos_depth}')
        self.reader = reader
        wanted = list(topics) if topics else sorted(reader.topics)
        missing = [t for t in wanted if t not in reader.topics]
        if missing:
            raise BagError(f'{reader.path}: no topic {missing}; topics are '
                           f'{sorted(reader.topics)}')
        if clock and CLOCK_TOPIC in wanted:
            wanted.remove(CLOCK_TOPIC)
            self.get_logger().info('--clock: the recorded /clock is not replayed')
        self.publishers_by_topic: dict[str, Publisher] = {}
        for name in wanted:
            info = reader.topics[name]
            try:
                msg_class = import_message_type(info.type)
            except BagError as exc:
                raise BagError(f'{name}: {exc}') from None
            qos, note = adapt_offer_to_recorded(info.offered_qos_profiles, qos_depth)
            self.publishers_by_topic[name] = self.create_publisher(msg_class, name, qos)
            self.get_logger().info(f'{name} [{info.type}]: {info.message_count} msgs, QoS {note}')
        self.clock_publisher: Publisher | None = None
        if clock:
            # Reliable keep-last 1: matches best-effort and reliable /clock subscribers alike.
            self.clock_publisher = self.create_publisher(
                Clock, CLOCK_TOPIC, QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE))
        self.topics = wanted
        self.published = 0

    def wait_for_subscribers(self, count: int, timeout: float) -> None:
        """Block until every publisher has ``count`` matched subscriptions (or raise)."""
        deadline = time.monotonic() + timeout
        publishers = list(self.publishers_by_topic.items())
        if self.clock_publisher is not None:
            publishers.append((CLOCK_TOPIC, self.clock_publisher))
        while self.context.ok():
            short = [name for name, pub in publishers if pub.get_subscription_count() < count]
            if not short:
                return
            if time.monotonic() >= deadline:
                raise BagError(f'timed out after {timeout} s waiting for {count} subscriber(s) '
                               f'on {short}')
            time.sleep(0.02)

    def wait_for_recorder(self, ready_file: str, timeout: float) -> None:
        """Block until the player and a recorder have matched each other on every topic.

        Both directions are needed: a sample sent before the publisher matched the recorder's
        subscription is never sent to it (volatile), one sent before the subscription matched
        the publisher is dropped and repaired only at the next heartbeat. The publisher side is
        ``get_subscription_count()``; the subscriber side is the recorder's ready file.
        """
        pubs = dict(self.publishers_by_topic)
        if self.clock_publisher is not None:
            pubs[CLOCK_TOPIC] = self.clock_publisher
        deadline = time.monotonic() + timeout
        while self.context.ok():
            document = read_ready_file(ready_file)
            recorded = document.get('topics', {}) if document is not None else {}
            # /clock only counts if the recorder records it (it may just follow it).
            wanted = [t for t in pubs if t != CLOCK_TOPIC or t in recorded]
            if (recording_with_publishers(ready_file, wanted) is not None
                    and all(pubs[t].get_subscription_count() >= 1 for t in wanted)):
                return
            if time.monotonic() >= deadline:
                raise BagError(f'timed out after {timeout} s waiting for the recorder '
                               f'({ready_file}) to match {sorted(pubs)}')
            time.sleep(0.02)

    def play(self, *, rate: float = 1.0, start_offset: float = 0.0, loop: bool = False,
             progress_period: float = 1.0) -> int:
        """Publish the bag; returns the number of messages published (all repetitions).

        Parameters
        ----------
        rate
            Speed factor (> 0).
        start_offset
            Seconds of bag time to skip.
        loop
            Repeat until shutdown.
        progress_period
            Seconds between progress lines (<= 0: none).
        """
        if not rate > 0.0:
            raise BagError(f'--rate must be > 0, got {rate}')
        if start_offset < 0.0:
            raise BagError(f'--start-offset must be >= 0 s, got {start_offset}')
        start_ns = self.reader.start_time_ns + round(start_offset * 1e9)
        end_ns = self.reader.end_time_ns
        span = max(0.0, (end_ns - start_ns) * 1e-9)
        progress = _Progress(span, rate, progress_period)
        while self.context.ok():
            before = self.published
            self._play_once(start_ns, rate, progress)
            if not loop:
                break
            if self.published == before and self.context.ok():
                raise BagError(f'--loop: no message of {self.topics} at or after the start '
                               f'offset {start_offset} s')
        progress.finish(self.published)
        return self.published

    def _play_once(self, start_ns: int, rate: float, progress: _Progress) -> None:
        publishers = self.publishers_by_topic
        clock_pub = self.clock_publisher
        context = self.context
        last_clock = -1
        t0 = time.monotonic()
        for message in self.reader.messages(self.topics, start_ns=start_ns):
            target = t0 + (message.log_time_ns - start_ns) * 1e-9 / rate
            while True:  # sleep until the message's time, checking for shutdown
                now = time.monotonic()
                if now >= target:
                    break
                if not context.ok():
                    return
                time.sleep(min(target - now, SLEEP_SLICE))
                progress.maybe_print(now, message.log_time_ns - start_ns, self.published)
            if not context.ok():
                return
            try:
                if clock_pub is not None and message.log_time_ns != last_clock:
                    last_clock = message.log_time_ns
                    stamp = Clock()
                    stamp.clock.sec, stamp.clock.nanosec = divmod(last_clock, 1_000_000_000)
                    clock_pub.publish(stamp)
                publishers[message.topic].publish(message.data)
            except Exception:  # a signal may shut the context down between check and publish
                if context.ok():
                    raise
                return
            self.published += 1
            progress.maybe_print(time.monotonic(), message.log_time_ns - start_ns,
                                 self.published)

    def wait_for_acks(self, timeout: float) -> bool:
        """Wait until reliable subscribers acknowledged everything (before exiting)."""
        ok = True
        for pub in self.publishers_by_topic.values():
            if not self.context.ok():
                return False
            ok &= pub.wait_for_all_acked(Duration(nanoseconds=int(timeout * 1e9)))
        return ok


class _Progress:
    """Progress lines on stderr ('\\r'-updated on a terminal)."""

    def __init__(self, span_s: float, rate: float, period: float) -> None:
        self.span = span_s
        self.rate = rate
        self.period = period
        self.next = time.monotonic() + period if period > 0 else float('inf')
        self.tty = sys.stderr.isatty()

    def maybe_print(self, now: float, elapsed_ns: int, published: int) -> None:
        if now < self.next:
            return
        self.next = now + self.period
        elapsed = elapsed_ns * 1e-9
        share = 100.0 * elapsed / self.span if self.span > 0 else 100.0
        line = (f'[player] {elapsed:9.3f} / {self.span:.3f} s bag time ({share:5.1f} %), '
                f'{published} msgs, rate {self.rate:g}')
        sys.stderr.write(('\r' + line) if self.tty else line + '\n')
        sys.stderr.flush()

    def finish(self, published: int) -> None:
        if self.tty:
            sys.stderr.write('\n')
        sys.stderr.write(f'[player] done: {published} messages published\n')
        sys.stderr.flush()


def build_parser() -> argparse.ArgumentParser:
    """Argument parser of ``wip-play`` (ROS arguments are removed before parsing)."""
    parser = argparse.ArgumentParser(prog='wip-play', description=__doc__.splitlines()[0])
    parser.add_argument('bag', help='bag directory (or .mcap file)')
    parser.add_argument('--rate', type=float, default=1.0, help='playback speed factor (>0)')
    parser.add_argument('--loop', action='store_true', help='repeat until interrupted')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC', help='only these topics')
    parser.add_argument('--start-offset', type=float, default=0.0, metavar='S',
                        help='skip the first S seconds of the bag')
    parser.add_argument('--clock', action='store_true',
                        help="publish /clock from the messages' log times")
    parser.add_argument('--qos-depth', type=int, default=100,
                        help='publisher history depth (rosbag2 uses 10)')
    parser.add_argument('--wait-for-subscribers', type=int, default=0, metavar='N',
                        help='before playing, wait until every topic has N matched '
                             'subscriptions (publisher side)')
    parser.add_argument('--wait-for-recorder', metavar='READY_FILE',
                        help='before playing, wait until the player and the wip_control '
                             'recorder with this ready file matched each other on every played '
                             'topic (see wip_control.bag.ready)')
    parser.add_argument('--wait-timeout', type=float, default=10.0, metavar='S',
                        help='timeout of --wait-for-subscribers and of the final ack wait')
    parser.add_argument('--progress-period', type=float, default=1.0, metavar='S',
                        help='seconds between progress lines (0: none)')
    return parser


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``wip-play`` and ``player``."""
    argv = list(sys.argv if args is None else args)
    options = build_parser().parse_args(remove_ros_args(argv)[1:])
    rclpy.init(args=argv)
    node = None
    reader = None
    try:
        reader = BagReader(options.bag)
        node = PlayerNode(reader, topics=options.topics, qos_depth=options.qos_depth,
                          clock=options.clock)
        if options.wait_for_subscribers > 0:
            node.wait_for_subscribers(options.wait_for_subscribers, options.wait_timeout)
        if options.wait_for_recorder:
            node.wait_for_recorder(options.wait_for_recorder, options.wait_timeout)
        node.play(rate=options.rate, start_offset=options.start_offset, loop=options.loop,
                  progress_period=options.progress_period)
        if not node.wait_for_acks(options.wait_timeout) and node.context.ok():
            node.get_logger().warning('not every reliable subscriber acknowledged the last '
                                      f'messages within {options.wait_timeout} s')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BagError as exc:
        print(f'wip-play: error: {exc}', file=sys.stderr)
        return 1
    finally:
        if node is not None:
            node.destroy_node()
        if reader is not None:
            reader.close()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
