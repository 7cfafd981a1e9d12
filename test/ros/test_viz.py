"""Issue 11 (deliver 8): the live 3D view. The ``viz`` node's body marker, in the odometry
frame, follows the joint-state tilt and the odometry yaw of the same stamp (an independent
listener compares them); the array holds the body, two wheels and the path."""

from __future__ import annotations

import math
import sys

from conftest import HERE, start_graph, wait_file
import numpy as np
import pytest

from wip_control.tools import graph

L, R = 1.0, 0.5  # the paper vehicle's pendulum length and wheel radius, m
MARKERS = 10  # marker arrays compared with their state


@pytest.mark.timeout(200)
def test_markers_follow_the_vehicle(processes, tmp_path):
    out = tmp_path / 'markers.json'
    processes.start('listener', [sys.executable, str(HERE / 'marker_listener.py'), str(out)])
    # The plant waits for the listener too: started beside the graph, it once matched the plant
    # 0.7 s of sim time late and heard 18 marker arrays (CI). The run falls at ~1 s of sim time
    # and viz publishes at 30 Hz of wall time, so the count depends on the step rate: 23 at
    # ~1300 steps/s (a quiet machine), more under load; MARKERS leaves a factor 2.
    params = start_graph(processes, tmp_path, 'adaptive',
                         ('plant.sim.duration=3.0', 'plant.initial.tilt=0.3'),
                         wait_for=('viz', 'marker_listener'))
    processes.start('viz', graph.command('viz', graph.ros_arguments('viz', str(params))))

    def enough(doc: dict) -> bool:
        tilts = [doc['tilt'][k] for k in doc['markers'] if k in doc['tilt'] and k in doc['odom']]
        return len(tilts) >= MARKERS and np.ptp(tilts) > 0.01  # while the tilt moves

    doc = wait_file(out, 150, f'{MARKERS} marker arrays with their state, the tilt moving', enough)
    checked = 0
    tilts = []
    for key, marker in doc['markers'].items():
        if key not in doc['tilt'] or key not in doc['odom']:
            continue
        tilt = doc['tilt'][key]
        x, y, yaw = doc['odom'][key]
        assert marker['frame'] == 'odom' and marker['types'] == [1, 3, 3, 4]  # cube, 2 cyl, line
        qx, qy, qz, qw = marker['orientation']
        # The body's up axis (the quaternion applied to z) leans by the tilt along the heading.
        up = np.array([2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx),
                       1 - 2 * (qx * qx + qy * qy)])
        expected = np.array([math.sin(tilt) * math.cos(yaw), math.sin(tilt) * math.sin(yaw),
                             math.cos(tilt)])
        np.testing.assert_allclose(up, expected, atol=1e-9)
        np.testing.assert_allclose(marker['position'], np.array([x, y, R]) + L * expected,
                                   atol=1e-9)
        tilts.append(tilt)
        checked += 1
    assert checked >= MARKERS
