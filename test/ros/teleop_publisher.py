"""An independent teleop for the graph tests: plain rclpy, nothing of wip_control.

``teleop_publisher.py [--topic /wip/cmd_vel] [--rate 10] [--v 0.3] [--omega 0.0]``
publishes ``geometry_msgs/Twist`` (``linear.x`` = v, ``angular.z`` = omega) at ``rate`` Hz with
the default QoS of ``ros2 topic pub`` and teleop_twist_keyboard (reliable, volatile, depth 10)
until SIGINT or SIGTERM, like ``ros2 topic pub --rate 10 /wip/cmd_vel geometry_msgs/msg/Twist
"{linear: {x: 0.3}}"``.
"""

from __future__ import annotations

import argparse
import signal
import sys

from geometry_msgs.msg import Twist
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('--topic', default='/wip/cmd_vel')
    ap.add_argument('--rate', type=float, default=10.0)
    ap.add_argument('--v', type=float, default=0.3)
    ap.add_argument('--omega', type=float, default=0.0)
    args = ap.parse_args()
    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    rclpy.init()
    node = rclpy.create_node('independent_teleop')
    pub = node.create_publisher(Twist, args.topic, 10)
    msg = Twist()
    msg.linear.x = args.v
    msg.angular.z = args.omega
    node.create_timer(1.0 / args.rate, lambda: pub.publish(msg))
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
