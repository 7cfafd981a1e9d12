"""An independent listener for the viz test: plain rclpy, nothing of wip_control.

``marker_listener.py OUT.json [--ns /wip]`` subscribes ``<ns>/viz/markers``
(visualization_msgs/MarkerArray), ``<ns>/joint_states`` and ``<ns>/odom`` and rewrites OUT.json
every 0.2 s with, per stamp (ns, as a string key): the body marker's pose and the frame, the
joint-state tilt (``tilt_joint`` position), the odometry pose (x, y, yaw from the quaternion).

Once each of the three subscriptions has matched a publisher it reports ``ready`` on
``/diagnostics`` as ``<ns>/marker_listener``, so a plant that waits for it (``wait_for_nodes``)
starts only when the listener hears every state from the first one.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

KEEP = 5000


def stamp_ns(header) -> str:
    return str(header.stamp.sec * 10**9 + header.stamp.nanosec)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('out', type=Path)
    ap.add_argument('--ns', default='/wip')
    args = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node('marker_listener')
    doc: dict = {'markers': {}, 'tilt': {}, 'odom': {}}
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)

    def on_markers(msg: MarkerArray) -> None:
        body = msg.markers[0]
        p, o = body.pose.position, body.pose.orientation
        doc['markers'][stamp_ns(body.header)] = {
            'frame': body.header.frame_id, 'type': body.type, 'count': len(msg.markers),
            'position': [p.x, p.y, p.z], 'orientation': [o.x, o.y, o.z, o.w],
            'types': [m.type for m in msg.markers]}

    def on_joints(msg: JointState) -> None:
        doc['tilt'][stamp_ns(msg.header)] = msg.position[list(msg.name).index('tilt_joint')]
        if len(doc['tilt']) > KEEP:
            del doc['tilt'][next(iter(doc['tilt']))]

    def on_odom(msg: Odometry) -> None:
        q = msg.pose.pose.orientation
        doc['odom'][stamp_ns(msg.header)] = [msg.pose.pose.position.x, msg.pose.pose.position.y,
                                             2.0 * math.atan2(q.z, q.w)]
        if len(doc['odom']) > KEEP:
            del doc['odom'][next(iter(doc['odom']))]

    subs = [node.create_subscription(MarkerArray, f'{args.ns}/viz/markers', on_markers, 10),
            node.create_subscription(JointState, f'{args.ns}/joint_states', on_joints, qos),
            node.create_subscription(Odometry, f'{args.ns}/odom', on_odom, qos)]
    diagnostics = node.create_publisher(DiagnosticArray, '/diagnostics', 10)

    def write() -> None:
        tmp = args.out.with_suffix('.tmp')
        tmp.write_text(json.dumps(doc))
        tmp.replace(args.out)
        ready = all(sub.get_publisher_count() > 0 for sub in subs)
        status = DiagnosticStatus(name=f'{args.ns}/marker_listener', hardware_id='test',
                                  message='ready' if ready else 'waiting for publishers',
                                  values=[KeyValue(key='ready', value=str(ready).lower())])
        diagnostics.publish(DiagnosticArray(status=[status]))

    node.create_timer(0.2, write)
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
