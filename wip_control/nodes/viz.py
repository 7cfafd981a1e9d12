"""``viz``: a live 3D view of the vehicle as ``visualization_msgs/MarkerArray`` (optional).

Subscribes ``odom`` (x, y, yaw) and ``joint_states`` (tilt) and publishes ``viz/markers`` in the
odometry frame (``odom``), at most ``rate`` Hz of wall time and only when a new state arrived:
the body (a box tilted about the axle), both wheels (cylinders) and the ground path (a line
strip), stamped with the state's stamp. The geometry is :mod:`wip_control.core.viz`. It shows
a live graph (RViz, Foxglove through foxglove_bridge) and a replayed bag (``wip-play BAG``
alongside). ``~/reset`` clears the path (the plant's reset calls it too).
"""

from __future__ import annotations

import sys
from typing import Any

from builtin_interfaces.msg import Time as TimeMsg
from geometry_msgs.msg import Point
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from visualization_msgs.msg import Marker, MarkerArray

from wip_control.core.viz import PathTrace, Shape, vehicle_shapes, VizConfig
from wip_control.ros import codecs, diagnostics, qos, spin
from wip_control.ros.node import StackNode
from wip_control.wire.layouts import JOINT_STATES, ODOM, ODOM_FRAME, VIZ_MARKERS

NAMESPACE = 'wip'
PATH_COLOR = (0.9, 0.5, 0.1, 1.0)
PATH_WIDTH = 0.03  # m
TILTS_KEPT = 64  # joint-state tilts kept by stamp, to pair with the odometry of the same stamp


class VizNode(StackNode):
    """The marker node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('viz', VizConfig, **kwargs)
        cfg: VizConfig = self.cfg
        self._joints = codecs.JointStateCodec()
        self._odom = codecs.OdometryCodec()
        self.pub = self.create_publisher(MarkerArray, VIZ_MARKERS, 10)
        self.joint_sub = self.create_subscription(JointState, JOINT_STATES, self._on_joints,
                                                  qos.STATE_QOS, raw=True)
        self.odom_sub = self.create_subscription(Odometry, ODOM, self._on_odom, qos.STATE_QOS,
                                                 raw=True)
        self.tilts: dict[int, float] = {}  # stamp ns -> tilt (rad), the newest TILTS_KEPT
        self.pose: tuple[int, float, float, float] | None = None  # (stamp ns, x, y, yaw)
        self.shown_ns: int | None = None
        self.published = 0
        self.path = PathTrace(cfg.path_points, cfg.path_spacing)
        self.every(1.0 / cfg.rate, lambda late: self._publish())
        self.offer_reset(self._reset)
        self.get_logger().info(f'configuration:\n{self.params.describe()}')

    def ready(self) -> bool:
        return self.joint_sub.get_publisher_count() > 0 and \
            self.odom_sub.get_publisher_count() > 0

    def _reset(self) -> str:
        self.path.clear()
        return 'path cleared'

    def _on_joints(self, buf: bytes) -> None:
        decoded = self.decode_or_reject(self._joints.decode, buf, JOINT_STATES)
        if decoded is not None:
            self.tilts[decoded[0]] = decoded[1].tilt
            if len(self.tilts) > TILTS_KEPT:
                del self.tilts[next(iter(self.tilts))]

    def _on_odom(self, buf: bytes) -> None:
        decoded = self.decode_or_reject(self._odom.decode, buf, ODOM)
        if decoded is not None:
            t_ns, x, y, yaw = decoded[:4]
            self.pose = (t_ns, x, y, yaw)
            self.path.add(x, y)

    def _publish(self) -> None:
        """Markers of the newest pose, with the tilt of the same stamp (the two topics arrive
        separately: a pose whose tilt is not in yet waits for the next tick)."""
        if self.pose is None:
            return
        t_ns, x, y, yaw = self.pose
        tilt = self.tilts.get(t_ns)
        if tilt is None or t_ns == self.shown_ns:
            return
        self.shown_ns = t_ns
        stamp = codecs.time_msg(t_ns)
        markers = [_marker(i, s, stamp) for i, s in
                   enumerate(vehicle_shapes(x, y, yaw, tilt, self.cfg))]
        markers.append(self._path_marker(len(markers), stamp))
        self.pub.publish(MarkerArray(markers=markers))
        self.published += 1

    def _path_marker(self, marker_id: int, stamp: TimeMsg) -> Marker:
        m = Marker(ns=NAMESPACE, id=marker_id, type=Marker.LINE_STRIP, action=Marker.ADD)
        m.header.frame_id = ODOM_FRAME
        m.header.stamp = stamp
        m.pose.orientation.w = 1.0
        m.scale.x = PATH_WIDTH
        m.color.r, m.color.g, m.color.b, m.color.a = PATH_COLOR
        m.points = [Point(x=float(px), y=float(py), z=0.0) for px, py in self.path.points]
        return m

    def status(self) -> tuple[int, str, dict[str, Any]]:
        values = {'published': self.published, 'path_points': len(self.path.points)}
        if self.pose is None or not self.tilts:
            return diagnostics.OK, 'waiting for odom and joint_states', values
        return diagnostics.OK, 'publishing', values


def _marker(marker_id: int, shape: Shape, stamp: TimeMsg) -> Marker:
    kind = Marker.CUBE if shape.kind == 'cube' else Marker.CYLINDER
    m = Marker(ns=NAMESPACE, id=marker_id, type=kind, action=Marker.ADD)
    m.header.frame_id = ODOM_FRAME
    m.header.stamp = stamp
    m.pose.position.x, m.pose.position.y, m.pose.position.z = shape.position
    o = m.pose.orientation
    o.x, o.y, o.z, o.w = shape.orientation
    m.scale.x, m.scale.y, m.scale.z = shape.scale
    m.color.r, m.color.g, m.color.b, m.color.a = shape.color
    return m


def main(args: list[str] | None = None) -> int:
    return spin.node_main(VizNode, args)


if __name__ == '__main__':
    sys.exit(main())
