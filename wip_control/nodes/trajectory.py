"""``trajectory_generator``: command shaping and the HONN AGICT tilt reference.

Subscribes ``joint_states`` and ``cmd_vel``; for every state publishes one ``tilt_reference``
(:data:`~wip_control.wire.layouts.TILT_REFERENCE_LAYOUT`: the desired yaw, forward and tilt motion,
the AGICT internals and the command it applied, with its ``cmd_stale`` flag). It is the only
consumer of ``cmd_vel``, so shaping and staleness are decided in one place: a command older than
``cmd_timeout`` (sim time, measured from its arrival on this node's ROS clock) is stale and
ramped to zero by the shaper. The arithmetic is
:class:`wip_control.core.stack.TrajectoryGenerator`.
"""

from __future__ import annotations

import sys
from typing import Any

from geometry_msgs.msg import Twist
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from wip_control.core.config import TrajectoryConfig
from wip_control.core.stack import TrajectoryGenerator
from wip_control.ros import codecs, diagnostics, errors, qos, spin
from wip_control.ros.node import StackNode
from wip_control.wire.layouts import CMD_VEL, JOINT_STATES, TILT_REFERENCE, TILT_REFERENCE_LAYOUT
from wip_sim.simulator import ns_to_s


class TrajectoryNode(StackNode):
    """The trajectory generator node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('trajectory_generator', TrajectoryConfig,
                         writable=('shaping.', 'cmd_timeout'), **kwargs)
        self.core = TrajectoryGenerator(self.cfg)
        self._joints = codecs.JointStateCodec()
        self._out = codecs.ArrayCodec(TILT_REFERENCE_LAYOUT)
        self.pub = self.create_publisher(Float64MultiArray, TILT_REFERENCE, qos.STATE_PUB_QOS)
        self.state_sub = self.create_subscription(JointState, JOINT_STATES, self._on_state,
                                                  qos.STATE_QOS, raw=True)
        self.cmd_sub = self.create_subscription(Twist, CMD_VEL, self._on_cmd,
                                                qos.CMD_VEL_QOS)
        self.cmd: tuple[float, float] | None = None
        self.cmd_time = 0.0  # sim time of the latest command's arrival, s
        self.stale = True
        self.last: tuple[int, bytes] | None = None  # (stamp ns, published bytes)
        self.get_logger().info(f'configuration:\n{self.params.describe()}')

    def on_config_change(self, cfg: TrajectoryConfig, changed: list[str]) -> None:
        self.cfg = cfg
        self.core.cfg = cfg
        if self.core.shaper is not None:
            self.core.shaper.params = cfg.shaping

    def ready(self) -> bool:
        return self.cmd is not None and self.state_sub.get_publisher_count() > 0 and \
            self.pub.get_subscription_count() > 0

    def _on_cmd(self, msg: Twist) -> None:
        try:
            cmd = codecs.twist_command(msg)
        except errors.InputError as exc:
            self.reject(CMD_VEL, str(exc))
            return
        first = self.cmd is None
        self.cmd = cmd
        self.cmd_time = self._sim_seconds()
        if first:
            self.diagnostics_changed()

    def _on_state(self, buf: bytes) -> None:
        try:
            t_ns, meas = self._joints.decode(buf)
        except errors.InputError as exc:
            self.reject(JOINT_STATES, str(exc))
            return
        if self.last is not None:
            if t_ns == self.last[0]:  # a republished state: answer it again, identically
                self.pub.publish(self.last[1])
                return
            if t_ns < self.last[0]:
                self.get_logger().warning('joint_states time went back (a new run?): '
                                          'restarting the generator')
                self.core = TrajectoryGenerator(self.cfg)
        t = ns_to_s(t_ns)
        stale = self.cmd is None or t - self.cmd_time > self.cfg.cmd_timeout
        if stale and not self.stale:
            self.counters['stale_inputs'] += 1
            self.get_logger().warning(f'cmd_vel stale (older than {self.cfg.cmd_timeout} s): '
                                      'ramping the command to zero')
        elif self.stale and not stale and self.last is not None:
            self.get_logger().info('cmd_vel fresh again')
        self.stale = stale
        v, omega = self.cmd if self.cmd is not None else (0.0, 0.0)
        sample = self.core.step(t, meas, v, omega, stale)
        data = self._out.encode(sample)
        self.pub.publish(data)
        self.last = (t_ns, data)

    def status(self) -> tuple[int, str, dict[str, Any]]:
        values = {'cmd_received': self.cmd is not None, 'cmd_stale': self.stale}
        if self.cmd is None:
            return diagnostics.WARN, 'no cmd_vel received yet', values
        if self.stale and self.last is not None:
            return diagnostics.WARN, 'cmd_vel stale: ramping to zero', values
        return diagnostics.OK, 'running', values


def main(args: list[str] | None = None) -> int:
    return spin.node_main(TrajectoryNode, args)


if __name__ == '__main__':
    sys.exit(main())
