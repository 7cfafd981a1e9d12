"""Pure control math and run logic (no rclpy, no ROS types): the paper's controllers, the
stabilised design, the one-step cores of each node, the in-process closed loop, metrics and the
typed configuration. Imports only :mod:`wip_sim` below it."""
