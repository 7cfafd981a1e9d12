"""``command``: publishes ``command/cmd_vel`` from the scenario's command profile.

The scripted profile has its own topic so that any teleop on ``cmd_vel`` overrides it: the
trajectory generator follows ``cmd_vel`` while it is live and the profile otherwise
(:mod:`wip_control.core.mux`). Bringup's ``--no-command`` (launch ``command:=false``) leaves
this node out.

``linear.x`` = v (m/s), ``angular.z`` = omega (rad/s) of
:class:`wip_control.core.commands.CommandProfile` evaluated at the node's ROS time (sim time),
every ``publish_period`` of sim time, and at once whenever a new subscriber appears (so the
trajectory generator has the command before the first step). ``profile.*`` and
``publish_period`` may change at run time (set the profile's lists together, e.g. with
``ros2 param load``: they must keep equal lengths).
"""

from __future__ import annotations

import sys
from typing import Any

from geometry_msgs.msg import Twist

from wip_control.core.config import CommandConfig
from wip_control.ros import codecs, diagnostics, qos, spin
from wip_control.ros.node import StackNode
from wip_control.wire.layouts import SCRIPTED_CMD_VEL

SUBSCRIBER_POLL = 0.05  # s wall


class CommandNode(StackNode):
    """The command-profile node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('command', CommandConfig, writable=('profile.', 'publish_period'),
                         **kwargs)
        self.pub = self.create_publisher(Twist, SCRIPTED_CMD_VEL, qos.CMD_VEL_QOS)
        self.subscribers = 0
        self.published = 0
        self.command = (0.0, 0.0)
        self.timer = self.every(self.cfg.publish_period, lambda late: self.publish(), sim=True)
        self.every(SUBSCRIBER_POLL, self._poll_subscribers)
        self.get_logger().info(f'configuration:\n{self.params.describe()}')

    def on_config_change(self, cfg: CommandConfig, changed: list[str]) -> None:
        self.cfg = cfg
        self.timer.reset(cfg.publish_period)

    def publish(self) -> None:
        self.command = self.cfg.profile(self._sim_seconds())
        self.pub.publish(codecs.twist_message(*self.command))
        self.published += 1

    def _poll_subscribers(self, late: float) -> None:
        n = self.pub.get_subscription_count()
        if n > self.subscribers:
            self.publish()
            self.diagnostics_changed()
        self.subscribers = n

    def ready(self) -> bool:
        return self.subscribers > 0 and self.published > 0

    def status(self) -> tuple[int, str, dict[str, Any]]:
        return diagnostics.OK, 'publishing', {'v': self.command[0], 'omega': self.command[1],
                                         'published': self.published}


def main(args: list[str] | None = None) -> int:
    return spin.node_main(CommandNode, args)


if __name__ == '__main__':
    sys.exit(main())
