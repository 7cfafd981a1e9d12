"""The rosbag2 (Jazzy, metadata v9) MCAP bag format, pure (no rclpy).

:mod:`.metadata` (bag layout, metadata.yaml, QoS serialization), :mod:`.msgdefs` (schemas and
type hashes from the ament index), :mod:`.writer`, :mod:`.reader`, :mod:`.recover` (salvage a
bag whose recorder was killed), :mod:`.loss` (gap counters), :mod:`.ready` (recorder ready
file). The nodes that use them are :mod:`wip_control.nodes.recorder` and
:mod:`wip_control.nodes.player`; their rclpy glue is :mod:`wip_control.ros.bag_qos`; the
``wip-bag`` command is :mod:`wip_control.tools.bag_cli`.

Import the submodules directly (``from wip_control.bag.reader import BagReader``); this package
imports nothing at import time.
"""
