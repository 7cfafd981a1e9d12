"""``StackNode.clock_ns`` reads the same clock as ``get_clock().now()``: sim time when
``use_sim_time`` (frozen at 0 before the first ``/clock``, then at the override the time source
sets), the system clock otherwise. A real node in a child process on the test's domain."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

CHILD = """
import json, sys, time
import rclpy
from rclpy.parameter import Parameter
from rclpy.time import Time
from wip_control.nodes.reference import ReferenceNode
rclpy.init()
out = {}
sim = ReferenceNode(parameter_overrides=[Parameter('use_sim_time', value=True)])
out['sim_before'] = [sim.clock_ns(), sim.get_clock().now().nanoseconds]
sim.get_clock().set_ros_time_override(Time(nanoseconds=1_234_567_891))
out['sim_set'] = [sim.clock_ns(), sim.get_clock().now().nanoseconds]
wall = ReferenceNode(parameter_overrides=[Parameter('use_sim_time', value=False)])
a = wall.get_clock().now().nanoseconds
b = wall.clock_ns()
c = wall.get_clock().now().nanoseconds
out['wall'] = [a, b, c, time.time_ns()]
print(json.dumps(out), flush=True)
"""


@pytest.mark.timeout(60)
def test_clock_ns_is_the_node_clock_on_sim_and_on_wall_time(ros_env):
    done = subprocess.run([sys.executable, '-c', CHILD], env=ros_env, capture_output=True,
                          text=True, timeout=50)
    assert done.returncode == 0, done.stderr[-3000:]
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out['sim_before'] == [0, 0]
    assert out['sim_set'] == [1_234_567_891, 1_234_567_891]
    a, b, c, now = out['wall']
    assert 0 < a <= b <= c <= now  # the system clock, read between two now() calls
