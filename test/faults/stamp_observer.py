"""Test helper process: follows the newest ``joint_states`` stamp of a running stack.

``python stamp_observer.py OUT.json [--namespace /wip]`` subscribes (reliable, deep queue) to
``<ns>/joint_states`` and rewrites OUT.json (atomically) every 20 ms of wall time with
``{"stamp_ns": newest header stamp [ns] or -1, "count": states received, "errors": the first
ERROR-level /diagnostics statuses seen ({"name", "message"}, at most 20), "wall_ns": time of
the write}``. A test that freezes the plant (SIGSTOP) waits until ``stamp_ns`` stops moving:
that is the last state the plant published. Plain rclpy; SIGINT/SIGTERM end it with status 0.
"""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

WRITE_PERIOD = 0.02  # s of wall time between rewrites of the output file


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument('out')
    parser.add_argument('--namespace', default='/wip')
    args = parser.parse_args()
    out = Path(args.out)
    state: dict = {'stamp_ns': -1, 'count': 0, 'errors': []}

    def on_state(msg: JointState) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        state['stamp_ns'] = max(state['stamp_ns'], stamp)
        state['count'] += 1

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for st in msg.status:
            level = st.level[0] if isinstance(st.level, bytes) else int(st.level)
            if level >= 2 and len(state['errors']) < 20:
                state['errors'].append({'name': st.name, 'message': st.message})

    def write() -> None:
        tmp = out.with_name(f'.{out.name}.tmp')
        tmp.write_text(json.dumps({**state, 'wall_ns': time.time_ns()}))
        os.replace(tmp, out)

    rclpy.init()
    node = rclpy.create_node('stamp_observer', namespace=args.namespace)
    node.create_subscription(JointState, 'joint_states', on_state,
                             QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diagnostics,
                             QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    node.create_timer(WRITE_PERIOD, write)
    try:
        write()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
