"""Recording and replay: rosbag2-compatible (Jazzy, metadata v9) MCAP bags.

Pure modules (no rclpy): :mod:`.metadata` (bag layout, metadata.yaml, QoS serialization),
:mod:`.msgdefs` (schemas and type hashes from the ament index), :mod:`.writer`, :mod:`.reader`,
:mod:`.recover` (salvage a bag whose recorder was killed), :mod:`.loss` (gap counters),
:mod:`.ready` (recorder ready file) and :mod:`.cli` (``wip-bag``).
ROS nodes: :mod:`.recorder_node` (``recorder``) and :mod:`.player_node` (``player``/``wip-play``),
with :mod:`.rosutil` (message classes, QoS conversion and rosbag2's QoS adaptation rules).

Import the submodules directly (``from wip_control.bag.reader import BagReader``); this package
imports nothing at import time.
"""
