"""``player`` / ``wip-play``: publish a bag's stored bytes with the recorded timing (rclpy node).

``wip-play BAG [--rate R] [--loop] [--topics T ...] [--start-offset S] [--clock]``

Every message is published as the raw CDR bytes stored in the bag (``Publisher.publish(bytes)``)
in log-time order at the recorded timing; with ``--clock`` the player publishes ``/clock``
before each new log time instead of a recorded one (the timing, topic filter, ``/clock``
stamps, progress and command line are pure: :mod:`wip_control.bag.playback`, unit-tested with
fed times). Publisher QoS per topic follows rosbag2's rule from the recorded offered QoS
(:func:`wip_control.ros.bag_qos.adapt_offer_to_recorded`), history depth ``--qos-depth``.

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
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from rosgraph_msgs.msg import Clock

from wip_control.bag import playback
from wip_control.bag.metadata import BagError
from wip_control.bag.playback import CLOCK_TOPIC
from wip_control.bag.reader import BagReader
from wip_control.bag.ready import read_ready_file, recording_with_publishers
from wip_control.ros import middleware, spin
from wip_control.ros.bag_qos import adapt_offer_to_recorded, import_message_type

RCLError = _rclpy.RCLError


class PlayerNode(Node):
    """Publishes the messages of an open :class:`BagReader`: ``topics`` (default all), with
    publishers of history depth ``qos_depth``, and ``/clock`` from the log times if ``clock``.
    """

    def __init__(self, reader: BagReader, *, topics: Sequence[str] | None = None,
                 qos_depth: int = 100, clock: bool = False) -> None:
        super().__init__('player')
        playback.check_qos_depth(qos_depth)
        self.reader = reader
        wanted, dropped = playback.select_topics(reader.topics, topics, clock=clock,
                                                 where=str(reader.path))
        if dropped:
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

    def _all_publishers(self) -> dict[str, Publisher]:
        pubs = dict(self.publishers_by_topic)
        if self.clock_publisher is not None:
            pubs[CLOCK_TOPIC] = self.clock_publisher
        return pubs

    def wait_for_subscribers(self, count: int, timeout: float) -> None:
        """Block until every publisher has ``count`` matched subscriptions (or raise)."""
        pubs = self._all_publishers()

        def short() -> list[str]:
            return [name for name, pub in pubs.items() if pub.get_subscription_count() < count]
        playback.wait_until(lambda: not short(), timeout,
                            lambda: f'{count} subscriber(s) on {short()}', self.context.ok)

    def wait_for_recorder(self, ready_file: str, timeout: float) -> None:
        """Block until the player and a recorder have matched each other on every topic: a
        sample sent before the publisher matched is never sent (volatile), one sent before the
        subscription matched waits for the next heartbeat. Publisher side:
        ``get_subscription_count()``; subscriber side: the recorder's ready file."""
        pubs = self._all_publishers()

        def matched() -> bool:
            wanted = playback.recorder_topics(read_ready_file(ready_file), pubs)
            return (recording_with_publishers(ready_file, wanted) is not None
                    and all(pubs[t].get_subscription_count() >= 1 for t in wanted))
        playback.wait_until(matched, timeout,
                            lambda: f'the recorder ({ready_file}) to match {sorted(pubs)}',
                            self.context.ok)

    def play(self, *, rate: float = 1.0, start_offset: float = 0.0, loop: bool = False,
             progress_period: float = 1.0, delay: float = 0.0) -> int:
        """Publish the bag; returns the number of messages published (all repetitions).

        ``rate`` is the speed factor (> 0), ``start_offset`` the seconds of bag time to skip,
        ``loop`` repeats until shutdown, ``progress_period`` the seconds between progress
        lines (<= 0: none), ``delay`` the seconds to wait before each pass (>= 0).
        """
        delay = playback.check_delay(delay)
        schedule = playback.Schedule.of_bag(self.reader.start_time_ns, self.reader.end_time_ns,
                                            rate, start_offset)
        progress = playback.Progress(schedule.span_s, rate, progress_period, time.monotonic())
        while self.context.ok():
            before = self.published
            if delay > 0.0 and not playback.pause(delay, self.context.ok):
                break
            self._play_once(schedule, progress)
            if not loop:
                break
            if self.context.ok():
                playback.check_loop_pass(self.published - before, self.topics, start_offset)
        progress.finish(self.published)
        return self.published

    def _play_once(self, schedule: playback.Schedule, progress: playback.Progress) -> None:
        publishers = self.publishers_by_topic
        clock_pub = self.clock_publisher
        clock = playback.ClockStamps()
        context = self.context
        t0 = time.monotonic()
        for message in self.reader.messages(self.topics, start_ns=schedule.start_ns):
            target = t0 + schedule.due(message.log_time_ns)
            elapsed_ns = schedule.elapsed_ns(message.log_time_ns)
            while True:  # sleep until the message's time, checking for shutdown
                now = time.monotonic()
                wait = playback.sleep_for(target, now)
                if not wait:
                    break
                if not context.ok():
                    return
                time.sleep(wait)
                progress.maybe_print(now, elapsed_ns, self.published)
            if not context.ok():
                return
            try:
                stamp = clock.stamp(message.log_time_ns) if clock_pub is not None else None
                if stamp is not None:
                    msg = Clock()
                    msg.clock.sec, msg.clock.nanosec = stamp
                    clock_pub.publish(msg)
                publishers[message.topic].publish(message.data)
                sent_at = time.monotonic()
                progress.sent(target, sent_at)
            except Exception:  # a signal may shut the context down between check and publish
                if context.ok():
                    raise
                return
            self.published += 1
            progress.maybe_print(sent_at, elapsed_ns, self.published)

    def wait_for_acks(self, timeout: float) -> bool:
        """Wait until reliable subscribers acknowledged everything (before exiting)."""
        ok = True
        for pub in self.publishers_by_topic.values():
            if not self.context.ok():
                return False
            ok &= pub.wait_for_all_acked(Duration(nanoseconds=int(timeout * 1e9)))
        return ok


def _open_checked(options: argparse.Namespace) -> BagReader:
    """The bag of ``options``, opened, with every numeric option checked against it
    (:class:`BagError` otherwise, the bag closed again)."""
    reader = BagReader(options.bag, skip_corrupt=options.skip_corrupt)
    try:
        playback.check_options(options, reader.start_time_ns, reader.end_time_ns)
    except BagError:
        reader.close()
        raise
    return reader


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``wip-play`` and ``player``."""
    argv = list(sys.argv if args is None else args)
    options = playback.build_parser(__doc__.splitlines()[0]).parse_args(
        remove_ros_args(argv)[1:])
    try:  # the bag and the options first: a mistake is said before any wait, not after it
        reader = _open_checked(options)
    except BagError as exc:
        print(f'wip-play: error: {exc}', file=sys.stderr)
        return 1
    for problem in reader.corruption:
        print(f'wip-play: warning: skipped {problem}', file=sys.stderr, flush=True)
    middleware.use_writer_profile()
    rclpy.init(args=argv)
    node = None
    try:
        node = PlayerNode(reader, topics=options.topics, qos_depth=options.qos_depth,
                          clock=options.clock)
        if options.wait_for_subscribers > 0:
            node.wait_for_subscribers(options.wait_for_subscribers, options.wait_timeout)
        if options.wait_for_recorder:
            node.wait_for_recorder(options.wait_for_recorder, options.wait_timeout)
        node.play(rate=options.rate, start_offset=options.start_offset, loop=options.loop,
                  delay=options.delay,
                  progress_period=options.progress_period)
        if not node.wait_for_acks(options.wait_timeout) and node.context.ok():
            node.get_logger().warning('not every reliable subscriber acknowledged the last '
                                      f'messages within {options.wait_timeout} s')
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (RCLError, InvalidHandle) as exc:  # publishing as a stop signal shut ROS down
        if not spin.stopped_by_signal(rclpy.ok(), exc):
            raise
    except BagError as exc:
        print(f'wip-play: error: {exc}', file=sys.stderr)
        return 1
    finally:
        spin.stop_quietly(0)  # a second SIGINT (group + launch) during the clean-up
        if node is not None:
            node.destroy_node()
        reader.close()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
