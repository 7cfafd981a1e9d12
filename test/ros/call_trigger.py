"""Call a std_srvs/Trigger service once, as ``ros2 service call SERVICE std_srvs/srv/Trigger``
would: plain rclpy, nothing of wip_control.

``call_trigger.py SERVICE OUT.json [--timeout S]`` writes ``{"success", "message"}`` (exit 0),
or exits 1 when the service is not there or does not answer within the timeout.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_srvs.srv import Trigger


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('service')
    ap.add_argument('out', type=Path)
    ap.add_argument('--timeout', type=float, default=30.0)
    args = ap.parse_args()
    rclpy.init()
    node = rclpy.create_node('trigger_caller')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    client = node.create_client(Trigger, args.service)
    deadline = time.monotonic() + args.timeout
    try:
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                print(f'{args.service} not available', file=sys.stderr)
                return 1
            executor.spin_once(timeout_sec=0.1)
        future = client.call_async(Trigger.Request())
        while not future.done():
            if time.monotonic() > deadline:
                print(f'no answer from {args.service}', file=sys.stderr)
                return 1
            executor.spin_once(timeout_sec=0.1)
        result = future.result()
        args.out.write_text(json.dumps({'success': result.success, 'message': result.message}))
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
