"""wip_control: the Yang-Li-Li (2013) wheeled inverted pendulum control stack for ROS 2 Jazzy.

Pure cores (no rclpy): :mod:`reference_model`, :mod:`adaptive`, :mod:`honn`, :mod:`baseline`,
:mod:`kinematics`, :mod:`commands`, :mod:`safety`, :mod:`stack`, :mod:`closed_loop`; nodes and
tools import rclpy only in their own modules.
"""

__version__ = '0.1.0'
