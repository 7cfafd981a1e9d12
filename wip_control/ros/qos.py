"""QoS profiles of the stack: one definition per kind of stream, each with its reason."""

from __future__ import annotations

import os

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Subscriptions of ``joint_states``, ``tilt_reference``, ``reference_model``,
#: ``wheel_torque_cmd``: reliable because lockstep waits for every message of the chain (a lost
#: one would cost a lockstep timeout), volatile because a late joiner must not act on an old
#: state, and a short history (10) because a node uses only the newest sample when it falls
#: behind in realtime pacing, while lockstep has at most one message in flight.
STATE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST,
                       depth=int(os.environ.get('WIP_STATE_QOS_DEPTH', '10')),  # bench knob
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)

#: Publishers of those topics, ``odom``, ``controller_state`` and ``/clock``: the same policies
#: with a deep writer history (1000 samples, 1 s at 1 kHz). A reliable writer resends only what
#: its history still holds, so a recorder or collector that falls behind for a moment gets the
#: samples again instead of losing them; the chain's subscriptions still keep only 10 (depth
#: is not part of QoS compatibility).
STATE_PUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)

#: ``cmd_vel``: reliable, volatile, depth 10 is what teleop_twist_keyboard, teleop_twist_joy and
#: Foxglove publish, so every common teleop connects (a best-effort publisher would not).
CMD_VEL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)

#: ``/clock`` publisher: reliable with the deep history of :data:`STATE_PUB_QOS`, so a recorder
#: with a reliable subscription gets every tick; rclpy's time source subscribes best effort
#: (depth 1), which a reliable publisher serves.
CLOCK_QOS = STATE_PUB_QOS

#: ``/diagnostics``: reliable, depth 10, volatile, like diagnostic_updater; rqt_robot_monitor and
#: the bringup readiness wait both use it.
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)

#: Subscriptions of collectors and recorders: reliable and deep (5000 samples, 2.5 s of the
#: fastest lockstep run) so a consumer that falls behind the chain for a moment loses nothing.
COLLECTOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
