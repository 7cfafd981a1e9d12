"""The base of every wip_control node: parameters, diagnostics, throttled logs, periodic tasks."""

from __future__ import annotations

from collections.abc import Callable, Sequence
import math
import time
from typing import Any, TypeVar

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.parameter import Parameter

from wip_control.core.counters import COUNTERS, MESSAGES_REJECTED
from wip_control.core.gates import JointStateGate
from wip_control.ros.diagnostics import diagnostic_array, OK, period_from_environment, WARN
from wip_control.ros.errors import InputError, StartupError
from wip_control.ros.params import NodeParameters
from wip_control.ros.qos import DIAGNOSTICS_QOS
from wip_control.ros.scheduler import Periodic
from wip_control.wire.layouts import DEFAULT_NAMESPACE
from wip_sim.kinematics import Measurement
from wip_sim.simulator import ns_to_s

UNWATCHED_TOPICS = ('/diagnostics', '/rosout', '/parameter_events')
In = TypeVar('In')
Out = TypeVar('Out')


class StackNode(Node):
    """Base of every wip_control node.

    Parameters
    ----------
    name : str
        Default node name (remappable with ``__node:=``).
    config_cls : type
        The node's config dataclass (:mod:`wip_control.core.config`); its fields become parameters.
    writable : tuple of str
        Dotted names or prefixes (ending in ``.``) of parameters that may change at run time;
        every other parameter is read-only.
    extra : sequence of ParamSpec
        Node parameters that are not part of the config dataclass (e.g. ``autostart``).
    sim_time : bool
        Default of ``use_sim_time`` (True for every node but the plant).
    """

    hardware_id = 'wip_control'

    def __init__(self, name: str, config_cls: type, *, writable: tuple[str, ...] = (),
                 extra: Sequence[Any] = (), sim_time: bool = True, **kwargs: Any) -> None:
        kwargs.setdefault('namespace', DEFAULT_NAMESPACE)
        super().__init__(name, **kwargs)
        self.finished = False
        self.exit_code = 0
        self.counters = {k: 0 for k in COUNTERS}
        self._periodic: list[Periodic] = []
        self._throttle: dict[str, tuple[float, int]] = {}
        self._last_diag: tuple[Any, ...] | None = None
        self._single_source: list[Any] = []  # subscriptions expecting exactly one publisher
        self._others_seen: dict[str, int] = {}
        if 'use_sim_time' not in self._parameter_overrides:
            self.set_parameters([Parameter('use_sim_time', value=sim_time)])
        self.params = NodeParameters(self, config_cls, writable=writable, extra=extra,
                                     on_change=self.on_config_change)
        self.cfg = self.params.config
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        try:
            period = period_from_environment()
        except ValueError as exc:
            raise StartupError(f'{self.get_fully_qualified_name()}: {exc}') from None
        self.every(period, lambda late: self.publish_diagnostics())
        # Readiness and publisher matches are re-checked often: a start waits on them.
        self.every(0.1, lambda late: self.diagnostics_changed())

    # -- hooks for subclasses --
    def on_config_change(self, cfg: Any, changed: list[str]) -> None:
        """Apply a validated configuration change (names of the changed parameters)."""
        self.cfg = cfg

    def status(self) -> tuple[int, str, dict[str, Any]]:
        """``(level, message, extra values)`` of the node's diagnostics."""
        return OK, 'running', {}

    def ready(self) -> bool:
        """Whether the node has what it needs for a deterministic first step."""
        return True

    # -- helpers --
    def every(self, period: float, callback: Callable[[float], None],
              sim: bool = False) -> Periodic:
        """Run ``callback(lateness)`` every ``period`` s of wall (default) or sim time."""
        clock = self._sim_seconds if sim else time.monotonic
        task = Periodic(period, callback, clock)
        self._periodic.append(task)
        return task

    def clock_ns(self) -> int:
        """This node's ROS clock (sim time when ``use_sim_time``) in integer ns.

        The reading ``get_clock().now().nanoseconds`` gives, taken from the clock's handle
        without building a :class:`rclpy.time.Time` on the way (a few us less per message:
        every gate compares a stamp with it).
        """
        handle = self.get_clock().handle
        with handle:
            return handle.get_now().nanoseconds

    def _sim_seconds(self) -> float:
        return ns_to_s(self.clock_ns())

    def reject(self, topic: str, reason: str) -> None:
        """Count a rejected message and log it (first time, then at most every 5 s)."""
        self.counters[MESSAGES_REJECTED] += 1
        self.warn_throttled(f'reject:{topic}', f'rejected a message on {topic}: {reason}')

    def decode_or_reject(self, decode: Callable[[In], Out], data: In, topic: str) -> Out | None:
        """``decode(data)``, or ``None`` when it raises :class:`InputError`.

        The opening of every subscription callback: a message that does not decode (wrong
        shape, labels, names, non-finite values) is counted and logged by :meth:`reject`, never
        raised. ``data`` is the raw bytes (``raw=True`` subscriptions) or the message.
        """
        try:
            return decode(data)
        except InputError as exc:
            self.reject(topic, str(exc))
            return None

    def admit_state(self, gate: JointStateGate, t_ns: int, meas: Measurement,
                    topic: str) -> bool:
        """Whether a decoded ``joint_states`` passes the time and plausibility gates
        (:class:`~wip_control.core.gates.JointStateGate`, against this node's ROS clock);
        a rejected one is counted and logged by :meth:`reject`."""
        reason = gate.admit(t_ns, meas, self.clock_ns())
        if reason is not None:
            self.reject(topic, reason)
            return False
        return True

    def single_source(self, subscription: Any) -> Any:
        """Expect one publisher on ``subscription``'s topic: any other is reported (WARN on
        ``/diagnostics``, ``other_publishers <topic>``, a log line naming the publishing
        nodes). rclpy here gives no publisher GID per message (``take_message`` returns only
        timestamps and sequence numbers), so messages cannot be attributed: the stamp and
        plausibility gates are what keeps another publisher's messages out."""
        self._single_source.append(subscription)
        return subscription

    def other_publishers(self) -> dict[str, int]:
        """``{topic: number of publishers beyond the expected one}`` of the single sources."""
        out = {}
        for sub in self._single_source:
            n = sub.get_publisher_count()
            if n > 1:
                out[sub.topic_name] = n - 1
        if out != self._others_seen:
            for topic, n in out.items():
                if self._others_seen.get(topic) != n:
                    names = sorted(f'{i.node_namespace.rstrip("/")}/{i.node_name}'
                                   for i in self.get_publishers_info_by_topic(topic))
                    self.get_logger().warning(f'{n + 1} publishers on {topic} (one expected): '
                                              f'{", ".join(names)}')
            self._others_seen = out
        return out

    def _status(self) -> tuple[int, str, dict[str, Any]]:
        """:meth:`status`, raised to WARN while a single-source topic has other publishers."""
        level, message, values = self.status()
        others = self.other_publishers()
        if others:
            level = max(level, WARN)
            message += '; ' + ', '.join(f'{n} other publisher(s) on {t}'
                                        for t, n in others.items())
            values = {**values, **{f'other_publishers {t}': n for t, n in others.items()}}
        return level, message, values

    def warn_throttled(self, key: str, text: str, period: float = 5.0) -> None:
        now = time.monotonic()
        last, suppressed = self._throttle.get(key, (-math.inf, 0))
        if now - last >= period:
            more = f' ({suppressed} more since the last report)' if suppressed else ''
            self.get_logger().warning(text + more)
            self._throttle[key] = (now, 0)
        else:
            self._throttle[key] = (last, suppressed + 1)

    def matched_subscribers(self) -> dict[str, int]:
        """Per stack topic this node publishes: subscriptions matched on the publisher side.

        Reported in the diagnostics as ``subscribers <topic>`` so that a start can wait until
        every publisher has matched every subscriber (a reliable sample written before the
        writer has matched a reader is never sent to it).
        """
        return {p.topic_name: p.get_subscription_count() for p in self.publishers
                if p.topic_name not in UNWATCHED_TOPICS}

    def publish_diagnostics(self) -> None:
        level, message, values = self._status()
        ready = self.ready()
        matched = self.matched_subscribers()
        out: dict[str, Any] = {'ready': ready, **self.counters, **values,
                               **{f'subscribers {t}': n for t, n in matched.items()}}
        self._last_diag = (level, message, ready, tuple(sorted(matched.items())))
        self.diag_pub.publish(diagnostic_array(self.get_clock().now().to_msg(),
                                               self.get_fully_qualified_name(),
                                               self.hardware_id, level, message, out))

    def diagnostics_changed(self) -> None:
        """Publish diagnostics now if level, message, readiness or publisher matches changed."""
        level, message, _ = self._status()
        state = (level, message, self.ready(), tuple(sorted(self.matched_subscribers().items())))
        if self._last_diag != state:
            self.publish_diagnostics()

    def poll_tasks(self) -> None:
        for task in self._periodic:
            if task.enabled:
                task.poll()

    def next_wall_due(self) -> float:
        """Earliest due time (monotonic s) of the wall tasks (sim tasks are polled)."""
        due = math.inf
        for task in self._periodic:
            if task.enabled and task.clock is time.monotonic and task.due < due:
                due = task.due
        return due

    def offer_reset(self, reset: Callable[[], str]) -> None:
        """Offer ``~/reset`` (std_srvs/Trigger): ``reset()`` forgets the node's run state
        (adaptive estimates, desired trajectory, motion history of the gates) and returns a
        sentence for the answer. The plant's ``~/reset`` calls every ``<namespace>/*/reset``
        after it stood the vehicle up and before it publishes the next state, so the next state
        meets fresh cores instead of tripping the motion gates; time keeps advancing."""
        from std_srvs.srv import Trigger

        def on_reset(request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
            response.message = reset()
            response.success = True
            self.resets += 1
            self.get_logger().info(f'reset: {response.message}')
            self.diagnostics_changed()
            return response

        self.resets = 0
        self.create_service(Trigger, '~/reset', on_reset)
