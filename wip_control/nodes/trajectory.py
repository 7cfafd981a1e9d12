"""``trajectory_generator``: command shaping and the HONN AGICT tilt reference.

Subscribes ``joint_states``, ``cmd_vel`` (any teleop) and ``command/cmd_vel`` (the scripted
profile of the ``command`` node); for every state publishes one ``tilt_reference``
(:data:`~wip_control.wire.layouts.TILT_REFERENCE_LAYOUT`: the desired yaw, forward and tilt motion,
the AGICT internals and the command it applied, with its ``cmd_stale`` flag). It is the only
consumer of velocity commands, so the choice of source, shaping and staleness are decided in one
place: at each state it follows the highest-priority live source, ``cmd_vel`` over the scripted
profile (:class:`wip_control.core.mux.CommandMux`, twist_mux's rule); a source is live while
its latest command is younger than ``cmd_timeout`` (sim time, measured from its arrival on
this node's ROS clock); with none live the command is stale and ramped to zero by the shaper.
With ``require_command`` (default true: the scripted profile's first command reaches the
generator before step 0) the node reports ready only after a first command; bringup's
``--no-command`` sets it false (teleop only). Each state must
pass the time and plausibility gates (:class:`wip_control.core.gates.JointStateGate`); a
repeated state stamp gets the identical answer again
(:class:`wip_control.core.pairing.AnswerCache`). Commands are clamped by the speed limiter of
the core (counted as ``commands_limited``). The arithmetic is
:class:`wip_control.core.stack.TrajectoryGenerator`.
"""

from __future__ import annotations

import functools
import sys
from typing import Any

from geometry_msgs.msg import Twist
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from wip_control.core.config import TrajectoryConfig
from wip_control.core.counters import STALE_INPUTS
from wip_control.core.gates import JointStateGate
from wip_control.core.mux import CommandMux, MuxSource
from wip_control.core.pairing import AnswerCache, Arrival
from wip_control.core.stack import TrajectoryGenerator
from wip_control.core.watchdog import Freshness
from wip_control.ros import codecs, diagnostics, qos, spin
from wip_control.ros.node import StackNode
from wip_control.ros.params import extra_spec
from wip_control.wire.layouts import (
    CMD_VEL,
    JOINT_STATES,
    SCRIPTED_CMD_VEL,
    TILT_REFERENCE,
    TILT_REFERENCE_LAYOUT,
)
from wip_sim.simulator import ns_to_s, s_to_ns

EXTRA = (
    extra_spec('require_command', True, 'report ready only once a first velocity command '
               'arrived (false: start without one, e.g. teleop only)'),
)
#: Command sources, highest priority first (twist_mux: the higher priority wins while live).
TELEOP_PRIORITY, SCRIPTED_PRIORITY = 100, 10


class TrajectoryNode(StackNode):
    """The trajectory generator node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('trajectory_generator', TrajectoryConfig,
                         writable=('shaping.', 'cmd_timeout'), extra=EXTRA, **kwargs)
        self.core = TrajectoryGenerator(self.cfg)
        self._joints = codecs.JointStateCodec()
        self._out = codecs.ArrayCodec(TILT_REFERENCE_LAYOUT)
        self.pub = self.create_publisher(Float64MultiArray, TILT_REFERENCE, qos.STATE_PUB_QOS)
        self.state_sub = self.single_source(self.create_subscription(
            JointState, JOINT_STATES, self._on_state, qos.STATE_QOS, raw=True))
        self.gate = JointStateGate(s_to_ns(self.cfg.plausibility.stamp_horizon),
                                   self.cfg.plausibility)
        self.require_command = bool(self.params.value('require_command'))
        # On this node's sim time; both sources stale after cmd_timeout.
        self.cmd_watch = CommandMux([MuxSource(CMD_VEL, TELEOP_PRIORITY, self.cfg.cmd_timeout),
                                     MuxSource(SCRIPTED_CMD_VEL, SCRIPTED_PRIORITY,
                                               self.cfg.cmd_timeout)])
        self.cmd_subs = [self.create_subscription(
            Twist, topic, functools.partial(self._on_cmd, topic), qos.CMD_VEL_QOS)
            for topic in (CMD_VEL, SCRIPTED_CMD_VEL)]
        self.followed: str | None = None
        self.offer_reset(self._reset)
        self.answers: AnswerCache[bytes] = AnswerCache()
        self.get_logger().info(f'configuration:\n{self.params.describe()}')

    def on_config_change(self, cfg: TrajectoryConfig, changed: list[str]) -> None:
        self.cfg = cfg
        self.core.cfg = cfg
        for topic in (CMD_VEL, SCRIPTED_CMD_VEL):
            self.cmd_watch.set_timeout(topic, cfg.cmd_timeout)
        if self.core.shaper is not None:
            self.core.shaper.params = cfg.shaping

    def _reset(self) -> str:
        self.core.reset()
        self.gate = JointStateGate(s_to_ns(self.cfg.plausibility.stamp_horizon),
                                   self.cfg.plausibility)
        self.answers = AnswerCache()
        return 'desired trajectory and AGICT restart from the next state'

    def ready(self) -> bool:
        return (self.cmd_watch.command is not None or not self.require_command) and \
            self.state_sub.get_publisher_count() > 0 and self.pub.get_subscription_count() > 0

    def _on_cmd(self, topic: str, msg: Twist) -> None:
        cmd = self.decode_or_reject(codecs.twist_command, msg, topic)
        if cmd is not None and self.cmd_watch.receive(topic, cmd, self._sim_seconds()):
            self.diagnostics_changed()  # the first command: ready now

    def _on_state(self, buf: bytes) -> None:
        decoded = self.decode_or_reject(self._joints.decode, buf, JOINT_STATES)
        if decoded is None or not self.admit_state(self.gate, *decoded, JOINT_STATES):
            return
        t_ns, meas = decoded
        arrival = self.answers.arrival(t_ns)
        if arrival is Arrival.REPEAT:  # a republished state: answer it again, identically
            self.pub.publish(self.answers.answer)
            return
        t = ns_to_s(t_ns)
        self._log_freshness(self.cmd_watch.check(t))
        if self.cmd_watch.active != self.followed and self.cmd_watch.active is not None:
            self.get_logger().info(f'following {self.cmd_watch.active}'
                                   + (f' (was {self.followed})' if self.followed else ''))
            self.followed = self.cmd_watch.active
            self.diagnostics_changed()
        sample = self.core.step(t, meas, *self.cmd_watch.current(), self.cmd_watch.stale)
        data = self._out.encode(sample)
        self.pub.publish(data)
        self.answers.store(t_ns, data)

    def _log_freshness(self, change: Freshness) -> None:
        if change is Freshness.BECAME_STALE:
            self.counters[STALE_INPUTS] += 1
            self.get_logger().warning(f'cmd_vel stale (older than {self.cfg.cmd_timeout} s): '
                                      'ramping the command to zero')
        elif change is Freshness.BECAME_FRESH and self.answers.stamp_ns is not None:
            self.get_logger().info('cmd_vel fresh again')

    def status(self) -> tuple[int, str, dict[str, Any]]:
        received = self.cmd_watch.command is not None
        values = {'cmd_received': received, 'cmd_stale': self.cmd_watch.stale,
                  'cmd_source': self.cmd_watch.active or '',
                  'commands_limited': self.core.limiter.clamped_count}
        if not received:
            return diagnostics.WARN, 'no cmd_vel received yet', values
        if self.cmd_watch.stale and self.answers.stamp_ns is not None:
            return diagnostics.WARN, 'cmd_vel stale: ramping to zero', values
        return diagnostics.OK, 'running', values


def main(args: list[str] | None = None) -> int:
    return spin.node_main(TrajectoryNode, args)


if __name__ == '__main__':
    sys.exit(main())
