"""Test helper process: writes a bag forever, flushing every ``--every`` messages.

After each flush it prints ``flushed <n>`` (n = messages on disk). The test SIGKILLs it.
Message ``i`` is a geometry_msgs/Twist whose bytes encode ``i`` (linear.x = i).
"""

from __future__ import annotations

import argparse
import struct
import sys
import time

from wip_control.bag.writer import BagWriter

HEADER = b'\x00\x01\x00\x00'


def twist_bytes(i: int) -> bytes:
    """CDR of a Twist with linear.x = i and everything else 0."""
    return HEADER + struct.pack('<6d', float(i), 0.0, 0.0, 0.0, 0.0, 0.0)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument('bag')
    parser.add_argument('--every', type=int, default=20)
    args = parser.parse_args()
    writer = BagWriter(args.bag, custom_data={'wip_control.test': 'killed'})
    writer.add_metadata('wip_control', {'wip_control.test': 'killed'})
    channel = writer.add_topic('/wip/cmd_vel', 'geometry_msgs/msg/Twist')
    i = 0
    while True:
        writer.write(channel, twist_bytes(i), log_time_ns=1_000_000 * (i + 1), sequence=i)
        i += 1
        if i % args.every == 0:
            writer.flush()
            print(f'flushed {i}', flush=True)
            time.sleep(0.001)


if __name__ == '__main__':
    sys.exit(main())
