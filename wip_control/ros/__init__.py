"""The rclpy side: QoS profiles, codecs bound to message classes, diagnostics, the node base,
the scheduler and spin loop, parameters declared from the config dataclasses, errors. The only
layer below :mod:`wip_control.nodes` that imports rclpy."""
