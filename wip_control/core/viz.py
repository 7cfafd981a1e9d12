"""Geometry of the live 3D view: the vehicle as boxes and cylinders, and its path (pure).

The ``viz`` node turns each ``odom`` pose (x, y, yaw) and ``joint_states`` tilt into
:class:`Shape` values in the odometry frame and publishes them as a
``visualization_msgs/MarkerArray``; this module has the arithmetic only.

Frames: the odometry frame is x forward at yaw 0, y left, z up; the wheel axle lies at height
``R`` above the ground. The body is a box whose centre is the centre of mass, ``L`` from the
axle, tilted by the pitch angle ``tilt`` about the axle (a positive tilt leans the top forward,
along the heading), so its orientation is ``yaw`` about z followed by ``tilt`` about the body's
y axis. The wheels are cylinders on the axle, ``d / 2`` either side of the centre, their axes
along the axle.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import NamedTuple

from wip_sim.fields import check_fields, param

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]  # (x, y, z, w), ROS order


@dataclass(frozen=True)
class VizConfig:
    """``viz`` node: marker rate, path length and the vehicle's dimensions.

    Parameters
    ----------
    rate : float
        Marker publication rate, Hz (wall time; only when a new state arrived).
    path_points : int
        Points kept in the path (the oldest are dropped).
    path_spacing : float
        Distance between path points, m (a new point once the vehicle moved this far).
    wheel_radius, track, body_length : float
        ``R``, ``d`` and ``L`` of the vehicle (bringup and launch pass the plant's).
    """

    rate: float = param(30.0, unit='Hz', lo=0.0, hi=1000.0, lo_open=True)
    path_points: int = param(2000, unit='1', lo=2, hi=1_000_000)
    path_spacing: float = param(0.02, unit='m', lo=0.0)
    wheel_radius: float = param(0.5, unit='m', lo=0.0, lo_open=True)
    track: float = param(1.0, unit='m', lo=0.0, lo_open=True)
    body_length: float = param(1.0, unit='m', lo=0.0, lo_open=True)

    def __post_init__(self) -> None:
        check_fields(self, '')


class Shape(NamedTuple):
    """One solid of the vehicle: ``kind`` is ``'cube'`` or ``'cylinder'`` (axis along its z)."""

    name: str
    kind: str
    position: Vec3
    orientation: Quat
    scale: Vec3
    color: tuple[float, float, float, float]  # r, g, b, a


BODY_COLOR = (0.2, 0.45, 0.8, 0.9)
WHEEL_COLOR = (0.15, 0.15, 0.15, 1.0)


def quat_multiply(a: Quat, b: Quat) -> Quat:
    """Hamilton product ``a * b`` of (x, y, z, w) quaternions."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz)


def yaw_quat(yaw: float) -> Quat:
    return (0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0))


def body_orientation(yaw: float, tilt: float) -> Quat:
    """Yaw about z, then the tilt (pitch) about the body's y axis."""
    return quat_multiply(yaw_quat(yaw), (0.0, math.sin(tilt / 2.0), 0.0, math.cos(tilt / 2.0)))


def vehicle_shapes(x: float, y: float, yaw: float, tilt: float, cfg: VizConfig) -> list[Shape]:
    """The body and both wheels for the pose ``(x, y, yaw)`` (m, rad) and ``tilt`` (rad)."""
    R, d, L = cfg.wheel_radius, cfg.track, cfg.body_length
    cy, sy = math.cos(yaw), math.sin(yaw)
    lean = L * math.sin(tilt)
    body_pos = (x + lean * cy, y + lean * sy, R + L * math.cos(tilt))
    shapes = [Shape('body', 'cube', body_pos, body_orientation(yaw, tilt),
                    (0.3 * L, 0.6 * d, 2.0 * L), BODY_COLOR)]
    # A cylinder's axis is its z: turn it onto the axle (body y) by 90 degrees about x.
    axle = quat_multiply(yaw_quat(yaw), (math.sin(math.pi / 4.0), 0.0, 0.0,
                                         math.cos(math.pi / 4.0)))
    for name, side in (('left_wheel', 1.0), ('right_wheel', -1.0)):
        off = side * d / 2.0
        shapes.append(Shape(name, 'cylinder', (x - off * sy, y + off * cy, R), axle,
                            (2.0 * R, 2.0 * R, 0.1 * d), WHEEL_COLOR))
    return shapes


class PathTrace:
    """The ground track: a point every ``spacing`` m, at most ``max_points`` (oldest dropped)."""

    def __init__(self, max_points: int, spacing: float) -> None:
        self.max_points = max_points
        self.spacing = spacing
        self.points: list[tuple[float, float]] = []

    def add(self, x: float, y: float) -> bool:
        """Offer the position (m); returns whether it became a point."""
        if not (math.isfinite(x) and math.isfinite(y)):
            return False
        if self.points:
            px, py = self.points[-1]
            if math.hypot(x - px, y - py) < self.spacing:
                return False
        self.points.append((x, y))
        if len(self.points) > self.max_points:
            del self.points[:len(self.points) - self.max_points]
        return True

    def clear(self) -> None:
        self.points.clear()
