"""The pure wire contract (no rclpy): topic and joint names, labelled array layouts, the one
codec of a serialized ``Float64MultiArray`` and the one messages -> signals assembler. Imports
only :mod:`wip_control.core` and :mod:`wip_sim` below it."""
