"""Geometry of the live 3D view (``wip_control.core.viz``): the body follows tilt and yaw."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wip_control.core.viz import body_orientation, PathTrace, vehicle_shapes, VizConfig


def rotate(q, v):
    """``v`` rotated by unit quaternion ``q`` = (x, y, z, w)."""
    x, y, z, w = q
    u = np.array([x, y, z])
    v = np.asarray(v, dtype=float)
    return 2.0 * u.dot(v) * u + (w * w - u.dot(u)) * v + 2.0 * w * np.cross(u, v)


@pytest.mark.parametrize('yaw', [0.0, 0.7, -3.0])
@pytest.mark.parametrize('tilt', [0.0, 0.3, -1.1])
def test_body_axes_follow_yaw_and_tilt(yaw, tilt):
    q = body_orientation(yaw, tilt)
    assert math.isclose(sum(c * c for c in q), 1.0, abs_tol=1e-12)
    heading = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    # The body's up axis leans by the tilt along the heading; its y axis stays the axle.
    up = rotate(q, (0.0, 0.0, 1.0))
    np.testing.assert_allclose(up, math.sin(tilt) * heading + [0.0, 0.0, math.cos(tilt)],
                               atol=1e-12)
    np.testing.assert_allclose(rotate(q, (0.0, 1.0, 0.0)),
                               [-math.sin(yaw), math.cos(yaw), 0.0], atol=1e-12)


def test_vehicle_shapes_place_body_and_wheels_on_the_axle():
    cfg = VizConfig(wheel_radius=0.5, track=1.0, body_length=1.0)
    x, y, yaw, tilt = 2.0, -1.0, 0.4, 0.2
    body, left, right = vehicle_shapes(x, y, yaw, tilt, cfg)
    assert (body.kind, left.kind, right.kind) == ('cube', 'cylinder', 'cylinder')
    axle = np.array([x, y, 0.5])
    # The centre of mass is L from the axle along the tilted up axis.
    np.testing.assert_allclose(body.position, axle + rotate(body.orientation, (0, 0, 1.0)),
                               atol=1e-12)
    np.testing.assert_allclose((np.array(left.position) + right.position) / 2.0, axle,
                               atol=1e-12)
    assert math.isclose(math.dist(left.position, right.position), 1.0, abs_tol=1e-12)
    # Wheel axes (cylinder z) lie along the axle, from right to left wheel.
    along = (np.array(left.position) - right.position) / 1.0
    np.testing.assert_allclose(np.abs(rotate(left.orientation, (0, 0, 1.0))), np.abs(along),
                               atol=1e-12)
    assert left.scale[0] == left.scale[1] == 1.0  # diameter 2R


def test_path_trace_spacing_and_length():
    p = PathTrace(max_points=3, spacing=0.1)
    assert p.add(0.0, 0.0) and not p.add(0.05, 0.0) and p.add(0.1, 0.0)
    assert not p.add(math.nan, 0.0)
    for px in (0.25, 0.4, 0.55):
        assert p.add(px, 0.0)
    assert [px for px, _ in p.points] == [0.25, 0.4, 0.55]  # the oldest dropped
    p.clear()
    assert p.points == []


def test_viz_config_is_validated():
    with pytest.raises(ValueError, match='rate'):
        VizConfig(rate=0.0)
