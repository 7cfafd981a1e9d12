"""The ROS side of every node: message codecs, QoS profiles, diagnostics and the spin loop.

This is the only module that knows how the stack's values sit in ROS messages (the topic names,
joint names and array layouts themselves are data in :mod:`wip_control.layouts`):

* QoS profiles, each with the reason for its choice (:data:`STATE_QOS` ...).
* Codecs that turn core values into serialized messages and back. The per-step topics are
  published and received as serialized bytes: a *template* (the CDR bytes of a prototype
  message, serialized by rclpy itself) has fixed slots for the values that change, so encoding is
  one ``struct.pack_into`` and decoding one ``struct.unpack_from``; the bytes are what
  ``serialize_message`` writes for the same message, with the alignment padding (which Fast CDR
  leaves uninitialised) zeroed. Bytes that do not match the template (another publisher's
  padding, a different joint order) fall back to ``deserialize_message`` and a full check, so
  any valid message is accepted. Measured here: ``serialize_message`` of a 27-field labelled
  ``Float64MultiArray`` costs ~85 us and ``deserialize_message`` ~120 us; the template costs
  3-5 us each way.
* Input validation: a message that is not finite, has the wrong length, labels or joint names
  raises :class:`InputError` with a reason; nodes count it and keep running.
* :class:`StackNode`: the base of every node (parameters from the config dataclass, diagnostics,
  throttled logs, periodic tasks) and :func:`run_nodes` / :func:`node_main`, the Jazzy ``main``
  pattern around a ``spin_once`` loop.

Why a hand-written spin loop: ``rclpy.experimental.EventsExecutor`` dispatches callbacks 4-8x
faster than ``SingleThreadedExecutor`` here, but in this build its ``spin()`` is broken and its
timers misbehave (a 20 ms sim-time timer fired every ~13 ms, wall timers drift under load). The
loop calls ``spin_once(timeout)`` and runs the nodes' periodic tasks itself (wall clock via
``time.monotonic``, sim clock via the node's ROS clock), identically for both executors
(``WIP_EXECUTOR=events|single``, default ``events``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
import math
import os
import struct
import sys
import time
from typing import Any, NamedTuple

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from wip_control.kinematics import Measurement
from wip_control.layouts import ArrayLayout, BASE_FRAME, DEFAULT_NAMESPACE, JOINT_NAMES, \
    LEFT_WHEEL_JOINT, ODOM_FRAME, RIGHT_WHEEL_JOINT, TILT_JOINT
from wip_sim.simulator import ns_to_s, s_to_ns

# ---------------------------------------------------------------------------------------------
# QoS: one definition per kind of stream.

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


class InputError(ValueError):
    """A received message that the stack rejects; the message says why."""


# ---------------------------------------------------------------------------------------------
# Time stamps: integer nanoseconds on the wire, one conversion to float seconds.

def stamp_to_ns(sec: int, nanosec: int) -> int:
    """Integer nanoseconds of a ``builtin_interfaces/Time``."""
    return sec * 1_000_000_000 + nanosec


def ns_to_stamp(t_ns: int) -> tuple[int, int]:
    """``(sec, nanosec)`` of integer nanoseconds ``t_ns >= 0``."""
    return divmod(t_ns, 1_000_000_000)


def time_msg(t_ns: int) -> TimeMsg:
    sec, nsec = ns_to_stamp(t_ns)
    return TimeMsg(sec=sec, nanosec=nsec)


# ---------------------------------------------------------------------------------------------
# Serialized templates.

_SENTINEL_BASE = 0x7FE1234500000000  # finite doubles of distinctive bit patterns


def _sentinel(i: int) -> float:
    return struct.unpack('<d', struct.pack('<Q', _SENTINEL_BASE + 977 * (i + 1)))[0]


def _int_sentinel(i: int) -> int:
    return 0x3A5C0000 + 4099 * (i + 1)


class _Slot(NamedTuple):
    offset: int
    fmt: str  # struct format of the slot (little endian)


_PRIMITIVES = {'boolean': 1, 'octet': 1, 'char': 1, 'uint8': 1, 'int8': 1, 'int16': 2,
               'uint16': 2, 'int32': 4, 'uint32': 4, 'float': 4, 'int64': 8, 'uint64': 8,
               'double': 8}


def _padding(msg: Any) -> list[tuple[int, int]]:
    """Byte ranges of the alignment padding in the plain-CDR serialization of ``msg``.

    Fast CDR leaves padding bytes uninitialised (they differ between two serializations of one
    message); the templates zero them and ignore them when matching received bytes.
    """
    pads: list[tuple[int, int]] = []
    pos = 4  # after the encapsulation header; alignment is relative to this origin

    def align(n: int) -> None:
        nonlocal pos
        rel = (pos - 4) % n
        if rel:
            pads.append((pos, pos + n - rel))
            pos += n - rel

    def value(kind: str, v: Any) -> None:
        nonlocal pos
        if kind in _PRIMITIVES:
            align(_PRIMITIVES[kind])
            pos += _PRIMITIVES[kind]
        elif kind == 'string':
            align(4)
            pos += 4 + len(v.encode()) + 1
        else:
            walk(v)

    def walk(m: Any) -> None:
        nonlocal pos
        for name, kind in m.get_fields_and_field_types().items():
            v = getattr(m, name)
            if kind.startswith('sequence<'):
                inner = kind[len('sequence<'):-1]
                align(4)
                pos += 4
                for item in v:
                    value(inner, item)
            elif kind.endswith(']'):
                inner = kind[:kind.index('[')]
                for item in v:
                    value(inner, item)
            else:
                value(kind, v)

    walk(msg)
    return pads


class _Template:
    """CDR bytes of a prototype message with the offsets of its variable values.

    ``slots`` are located by serializing the prototype with sentinel values (each must occur
    exactly once). Values are packed in slot order. Padding (``pads``) is zeroed, so the bytes
    of one message are always the same.
    """

    def __init__(self, data: bytes, slots: Sequence[_Slot],
                 pads: Sequence[tuple[int, int]] = ()) -> None:
        if data[:2] != b'\x00\x01':
            raise RuntimeError('expected little-endian plain CDR from serialize_message')
        buf = bytearray(data)
        for start, end in pads:
            buf[start:end] = bytes(end - start)
        data = bytes(buf)
        self.data = data
        self.slots = tuple(slots)
        # Received bytes match when everything but the slots equals the template. Padding is
        # compared too (one comparison per gap between slots): our publishers send zeroed
        # padding; bytes with other padding take the slow, fully checked path.
        spans = sorted((s.offset, s.offset + struct.calcsize('<' + s.fmt)) for s in slots)
        fixed: list[tuple[int, int]] = []
        pos = 0
        for start, end in spans:
            if start < pos:
                raise RuntimeError('overlapping template slots')
            if start > pos:
                fixed.append((pos, start))
            pos = end
        if pos < len(data):
            fixed.append((pos, len(data)))
        self.fixed = tuple((a, data[a:b]) for a, b in fixed)

    @staticmethod
    def find(data: bytes, needle: bytes, what: str) -> int:
        i = data.find(needle)
        if i < 0 or data.find(needle, i + 1) >= 0:
            raise RuntimeError(f'template: sentinel of {what} not found exactly once')
        return i

    def matches(self, buf: bytes) -> bool:
        return len(buf) == len(self.data) and all(
            buf[start:start + len(chunk)] == chunk for start, chunk in self.fixed)


def _array_template(layout: ArrayLayout) -> tuple[_Template, Float64MultiArray]:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=lab, size=1, stride=1) for lab in layout.labels]
    msg.layout.data_offset = 0
    msg.data = [_sentinel(i) for i in range(len(layout))]
    data = serialize_message(msg)
    first = _Template.find(data, struct.pack('<d', _sentinel(0)), f'{layout.topic} data')
    for i in range(len(layout)):
        if data[first + 8 * i:first + 8 * i + 8] != struct.pack('<d', _sentinel(i)):
            raise RuntimeError(f'template: {layout.topic} data not contiguous')
    return _Template(data, [_Slot(first, f'{len(layout)}d')], _padding(msg)), msg


class ArrayCodec:
    """``std_msgs/Float64MultiArray`` in a stack layout: one labelled dimension per field.

    Parameters
    ----------
    layout : ArrayLayout
        The fields (labels ``'<name> [<unit>]'``); element 0 is the stamp, s.
    """

    def __init__(self, layout: ArrayLayout) -> None:
        self.layout = layout
        self.size = len(layout)
        self._tpl, proto = _array_template(layout)
        self._offset = self._tpl.slots[0].offset
        self._struct = struct.Struct(f'<{self.size}d')
        self.prototype_layout = proto.layout

    def encode(self, values: Sequence[float]) -> bytes:
        """Serialized message with ``values`` (length ``len(layout)``) as its data."""
        buf = bytearray(self._tpl.data)
        self._struct.pack_into(buf, self._offset, *values)
        return bytes(buf)

    def message(self, values: Sequence[float]) -> Float64MultiArray:
        """The same as a message object (for tools that publish messages, not bytes)."""
        return Float64MultiArray(layout=self.prototype_layout, data=[float(v) for v in values])

    def decode(self, buf: bytes, finite: bool = True) -> tuple[float, ...]:
        """Values of a serialized message; :class:`InputError` if it does not fit the layout.

        Parameters
        ----------
        buf : bytes
            Serialized ``Float64MultiArray``.
        finite : bool
            Also reject NaN and infinities.
        """
        if self._tpl.matches(buf):
            values = self._struct.unpack_from(buf, self._offset)
        else:
            try:
                msg = deserialize_message(buf, Float64MultiArray)
            except Exception as exc:  # rclpy raises plain Exception subclasses
                raise InputError(f'not a Float64MultiArray: {exc}') from exc
            values = self.check_message(msg)
        if finite and not all(map(math.isfinite, values)):
            raise InputError(f'{self.layout.topic}: non-finite value in '
                             f'{_nonfinite_fields(self.layout.names, values)}')
        return values

    def check_message(self, msg: Float64MultiArray) -> tuple[float, ...]:
        """Values of a message object after checking labels and length."""
        labels = tuple(d.label for d in msg.layout.dim)
        if labels != self.layout.labels:
            raise InputError(f'{self.layout.topic}: layout labels {list(labels)[:4]}... do not '
                             f'match the documented layout {list(self.layout.labels)[:4]}...')
        if len(msg.data) != self.size:
            raise InputError(f'{self.layout.topic}: {len(msg.data)} elements, expected '
                             f'{self.size}')
        return tuple(float(v) for v in msg.data)


def _nonfinite_fields(names: Sequence[str], values: Sequence[float]) -> list[str]:
    return [n for n, v in zip(names, values, strict=True) if not math.isfinite(v)]


def stamp_ns_of(values: Sequence[float]) -> int:
    """Integer nanoseconds of an array's stamp element (exact for stamps below ~100 days)."""
    return s_to_ns(values[0])


class JointStateCodec:
    """``sensor_msgs/JointState`` of the plant: the three joints of :data:`JOINT_NAMES`.

    Wheels carry angle (rad), rate (rad/s) and the torque applied over the last period (N*m);
    ``tilt_joint`` carries alpha (rad) and alpha_dot (rad/s) with effort 0 (it is not actuated).
    """

    def __init__(self) -> None:
        msg = JointState()
        msg.header.stamp = TimeMsg(sec=_int_sentinel(0), nanosec=_int_sentinel(1))
        msg.name = list(JOINT_NAMES)
        msg.position = [_sentinel(i) for i in range(3)]
        msg.velocity = [_sentinel(i) for i in range(3, 6)]
        msg.effort = [_sentinel(i) for i in range(6, 9)]
        data = serialize_message(msg)
        stamp = _Template.find(data, struct.pack('<iI', _int_sentinel(0), _int_sentinel(1)),
                               'stamp')
        pos = _Template.find(data, struct.pack('<3d', *msg.position), 'position')
        vel = _Template.find(data, struct.pack('<3d', *msg.velocity), 'velocity')
        eff = _Template.find(data, struct.pack('<3d', *msg.effort), 'effort')
        self._tpl = _Template(data, [_Slot(stamp, 'iI'), _Slot(pos, '3d'), _Slot(vel, '3d'),
                                     _Slot(eff, '3d')], _padding(msg))
        self._stamp = struct.Struct('<iI')
        self._pos, self._vel, self._eff = pos, vel, eff
        self._stamp_off = stamp
        self._vec = struct.Struct('<3d')

    def encode(self, t_ns: int, m: Measurement) -> bytes:
        buf = bytearray(self._tpl.data)
        sec, nsec = ns_to_stamp(t_ns)
        self._stamp.pack_into(buf, self._stamp_off, sec, nsec)
        self._vec.pack_into(buf, self._pos, m.wheel_pos_l, m.wheel_pos_r, m.tilt)
        self._vec.pack_into(buf, self._vel, m.wheel_vel_l, m.wheel_vel_r, m.tilt_rate)
        self._vec.pack_into(buf, self._eff, m.effort_l, m.effort_r, 0.0)
        return bytes(buf)

    def message(self, t_ns: int, m: Measurement) -> JointState:
        return deserialize_message(self.encode(t_ns, m), JointState)

    def decode(self, buf: bytes) -> tuple[int, Measurement]:
        """``(t_ns, measurement)``; :class:`InputError` for a message the stack cannot use."""
        if self._tpl.matches(buf):
            sec, nsec = self._stamp.unpack_from(buf, self._stamp_off)
            pl, pr, tilt = self._vec.unpack_from(buf, self._pos)
            wl, wr, tilt_rate = self._vec.unpack_from(buf, self._vel)
            el, er, _ = self._vec.unpack_from(buf, self._eff)
            values = (pl, pr, wl, wr, tilt, tilt_rate, el, er)
        else:
            try:
                msg = deserialize_message(buf, JointState)
            except Exception as exc:
                raise InputError(f'not a JointState: {exc}') from exc
            sec, nsec, values = self._check_message(msg)
        if sec < 0 or not 0 <= nsec < 1_000_000_000:
            raise InputError(f'joint_states: invalid stamp {sec}.{nsec:09d}')
        if not all(map(math.isfinite, values)):
            raise InputError('joint_states: non-finite value in '
                             f'{_nonfinite_fields(Measurement._fields, values)}')
        return stamp_to_ns(sec, nsec), Measurement(*values)

    @staticmethod
    def _check_message(msg: JointState) -> tuple[int, int, tuple[float, ...]]:
        names = list(msg.name)
        unknown = sorted(set(names) - set(JOINT_NAMES))
        missing = sorted(set(JOINT_NAMES) - set(names))
        if unknown or missing or len(names) != len(JOINT_NAMES):
            raise InputError(f'joint_states: joint names {names}; expected each of '
                             f'{list(JOINT_NAMES)} once'
                             + (f' (unknown: {unknown})' if unknown else '')
                             + (f' (missing: {missing})' if missing else ''))
        n = len(names)
        if len(msg.position) != n or len(msg.velocity) != n or len(msg.effort) not in (0, n):
            raise InputError(f'joint_states: {len(msg.position)} positions, '
                             f'{len(msg.velocity)} velocities, {len(msg.effort)} efforts for '
                             f'{n} joints')
        idx = {name: i for i, name in enumerate(names)}
        effort = list(msg.effort) if len(msg.effort) else [0.0] * n
        il, ir, it = idx[LEFT_WHEEL_JOINT], idx[RIGHT_WHEEL_JOINT], idx[TILT_JOINT]
        values = (msg.position[il], msg.position[ir], msg.velocity[il], msg.velocity[ir],
                  msg.position[it], msg.velocity[it], effort[il], effort[ir])
        return msg.header.stamp.sec, msg.header.stamp.nanosec, tuple(float(v) for v in values)


class OdometryCodec:
    """``nav_msgs/Odometry`` ``odom`` -> ``base_link``: x, y (m), heading (rad), v (m/s) along
    the heading and omega (rad/s); covariances are zero (simulated ground truth)."""

    def __init__(self) -> None:
        msg = Odometry()
        msg.header.stamp = TimeMsg(sec=_int_sentinel(0), nanosec=_int_sentinel(1))
        msg.header.frame_id = ODOM_FRAME
        msg.child_frame_id = BASE_FRAME
        p, q, tw = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
        p.x, p.y, p.z = _sentinel(0), _sentinel(1), _sentinel(2)
        q.x, q.y, q.z, q.w = _sentinel(3), _sentinel(4), _sentinel(5), _sentinel(6)
        tw.linear.x, tw.linear.y, tw.linear.z = _sentinel(7), _sentinel(8), _sentinel(9)
        tw.angular.x, tw.angular.y, tw.angular.z = _sentinel(10), _sentinel(11), _sentinel(12)
        data = serialize_message(msg)
        stamp = _Template.find(data, struct.pack('<iI', _int_sentinel(0), _int_sentinel(1)),
                               'stamp')
        pose = _Template.find(data, struct.pack('<7d', *[_sentinel(i) for i in range(7)]),
                              'pose')
        twist = _Template.find(data, struct.pack('<6d', *[_sentinel(i) for i in range(7, 13)]),
                               'twist')
        self._tpl = _Template(data, [_Slot(stamp, 'iI'), _Slot(pose, '7d'),
                                     _Slot(twist, '6d')], _padding(msg))
        self._stamp_off, self._pose, self._twist = stamp, pose, twist

    def encode(self, t_ns: int, x: float, y: float, yaw: float, v: float,
               omega: float) -> bytes:
        buf = bytearray(self._tpl.data)
        sec, nsec = ns_to_stamp(t_ns)
        struct.pack_into('<iI', buf, self._stamp_off, sec, nsec)
        half = 0.5 * yaw
        struct.pack_into('<7d', buf, self._pose, x, y, 0.0, 0.0, 0.0, math.sin(half),
                         math.cos(half))
        struct.pack_into('<6d', buf, self._twist, v, 0.0, 0.0, 0.0, 0.0, omega)
        return bytes(buf)

    def decode(self, buf: bytes) -> tuple[int, float, float, float, float, float]:
        """``(t_ns, x, y, yaw, v, omega)`` of a serialized odometry message."""
        if self._tpl.matches(buf):
            sec, nsec = struct.unpack_from('<iI', buf, self._stamp_off)
            x, y, _, qx, qy, qz, qw = struct.unpack_from('<7d', buf, self._pose)
            v, _, _, _, _, omega = struct.unpack_from('<6d', buf, self._twist)
        else:
            msg = deserialize_message(buf, Odometry)
            sec, nsec = msg.header.stamp.sec, msg.header.stamp.nanosec
            p, q = msg.pose.pose.position, msg.pose.pose.orientation
            x, y, qx, qy, qz, qw = p.x, p.y, q.x, q.y, q.z, q.w
            v, omega = msg.twist.twist.linear.x, msg.twist.twist.angular.z
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        return stamp_to_ns(sec, nsec), x, y, yaw, v, omega


class ClockCodec:
    """``rosgraph_msgs/Clock``."""

    def __init__(self) -> None:
        data = serialize_message(Clock(clock=TimeMsg(sec=_int_sentinel(0),
                                                     nanosec=_int_sentinel(1))))
        self._off = _Template.find(data, struct.pack('<iI', _int_sentinel(0),
                                                     _int_sentinel(1)), 'clock')
        self._data = data

    def encode(self, t_ns: int) -> bytes:
        buf = bytearray(self._data)
        struct.pack_into('<iI', buf, self._off, *ns_to_stamp(t_ns))
        return bytes(buf)

    def decode(self, buf: bytes) -> int:
        sec, nsec = struct.unpack_from('<iI', buf, self._off)
        return stamp_to_ns(sec, nsec)


def twist_command(msg: Twist) -> tuple[float, float]:
    """``(v, omega)`` of a ``cmd_vel`` Twist: ``linear.x`` (m/s), ``angular.z`` (rad/s)."""
    v, w = float(msg.linear.x), float(msg.angular.z)
    if not (math.isfinite(v) and math.isfinite(w)):
        raise InputError(f'cmd_vel: non-finite command linear.x={v}, angular.z={w}')
    return v, w


def twist_message(v: float, omega: float) -> Twist:
    msg = Twist()
    msg.linear.x = float(v)
    msg.angular.z = float(omega)
    return msg


# ---------------------------------------------------------------------------------------------
# Diagnostics.

OK = 0
WARN = 1
ERROR = 2
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', 3: 'STALE'}
#: Counters every node reports (the ``values`` of its DiagnosticStatus).
COUNTERS = ('messages_rejected', 'stale_inputs', 'lockstep_misses', 'overruns')


def diagnostic_array(stamp: TimeMsg, name: str, hardware_id: str, level: int, message: str,
                     values: dict[str, Any]) -> DiagnosticArray:
    status = DiagnosticStatus(level=bytes([level]), name=name, message=message,
                              hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=_kv(v)) for k, v in values.items()])
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    arr.status = [status]
    return arr


def _kv(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


def status_values(status: DiagnosticStatus) -> dict[str, str]:
    """``{key: value}`` of a DiagnosticStatus."""
    return {kv.key: kv.value for kv in status.values}


def status_level(status: DiagnosticStatus) -> int:
    lvl = status.level
    return lvl[0] if isinstance(lvl, (bytes, bytearray)) else int(lvl)


# ---------------------------------------------------------------------------------------------
# Node base and spin loop.

class StartupError(RuntimeError):
    """A node cannot start (bad parameter, ...); the message names the cause."""


class Periodic:
    """A task run by :func:`run_nodes` every ``period`` seconds of wall or sim time.

    The callback receives its lateness (s, >= 0). Late by more than a period, the schedule is
    re-anchored at the current time (periods are skipped, never run in a burst).
    """

    def __init__(self, period: float, callback: Callable[[float], None],
                 clock: Callable[[], float]) -> None:
        if not period > 0.0:
            raise ValueError(f'period must be > 0, got {period}')
        self.period = period
        self.callback = callback
        self.clock = clock
        self.due = clock() + period
        self.enabled = True

    def reset(self, period: float | None = None) -> None:
        if period is not None:
            self.period = period
        self.due = self.clock() + self.period

    def poll(self) -> None:
        now = self.clock()
        if now + self.period < self.due:  # the clock jumped back (a new sim run): re-anchor
            self.due = now + self.period
            return
        if now < self.due:
            return
        late = now - self.due
        self.due = now + self.period if late > self.period else self.due + self.period
        self.callback(late)


#: Topics whose publisher matches are not part of readiness (every node has them).
UNWATCHED_TOPICS = ('/diagnostics', '/rosout', '/parameter_events')


class StackNode(Node):
    """Base of every wip_control node.

    Parameters
    ----------
    name : str
        Default node name (remappable with ``__node:=``).
    config_cls : type
        The node's config dataclass (:mod:`wip_control.config`); its fields become parameters.
    writable : tuple of str
        Dotted names or prefixes (ending in ``.``) of parameters that may change at run time;
        every other parameter is read-only.
    extra : sequence of ParamSpec
        Node parameters that are not part of the config dataclass (e.g. ``autostart``).
    sim_time : bool
        Default of ``use_sim_time`` (True for every node but the plant).
    """

    hardware_id = 'wip_control'

    def __init__(self, name: str, config_cls: type, *, writable: tuple[str, ...] = (),
                 extra: Sequence[Any] = (), sim_time: bool = True, **kwargs: Any) -> None:
        kwargs.setdefault('namespace', DEFAULT_NAMESPACE)
        super().__init__(name, **kwargs)
        from wip_control.params import NodeParameters  # params imports rclpy types only
        self.finished = False
        self.exit_code = 0
        self.counters = {k: 0 for k in COUNTERS}
        self._periodic: list[Periodic] = []
        self._throttle: dict[str, tuple[float, int]] = {}
        self._last_diag: tuple[Any, ...] | None = None
        if 'use_sim_time' not in self._parameter_overrides:
            self.set_parameters([Parameter('use_sim_time', value=sim_time)])
        self.params = NodeParameters(self, config_cls, writable=writable, extra=extra,
                                     on_change=self.on_config_change)
        self.cfg = self.params.config
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', DIAGNOSTICS_QOS)
        self.every(1.0, lambda late: self.publish_diagnostics())
        # Readiness and publisher matches are re-checked often: a start waits on them.
        self.every(0.1, lambda late: self.diagnostics_changed())

    # -- hooks for subclasses --
    def on_config_change(self, cfg: Any, changed: list[str]) -> None:
        """Apply a validated configuration change (names of the changed parameters)."""
        self.cfg = cfg

    def status(self) -> tuple[int, str, dict[str, Any]]:
        """``(level, message, extra values)`` of the node's diagnostics."""
        return OK, 'running', {}

    def ready(self) -> bool:
        """Whether the node has what it needs for a deterministic first step."""
        return True

    # -- helpers --
    def every(self, period: float, callback: Callable[[float], None],
              sim: bool = False) -> Periodic:
        """Run ``callback(lateness)`` every ``period`` s of wall (default) or sim time."""
        clock = self._sim_seconds if sim else time.monotonic
        task = Periodic(period, callback, clock)
        self._periodic.append(task)
        return task

    def _sim_seconds(self) -> float:
        return ns_to_s(self.get_clock().now().nanoseconds)

    def reject(self, topic: str, reason: str) -> None:
        """Count a rejected message and log it (first time, then at most every 5 s)."""
        self.counters['messages_rejected'] += 1
        self.warn_throttled(f'reject:{topic}', f'rejected a message on {topic}: {reason}')

    def warn_throttled(self, key: str, text: str, period: float = 5.0) -> None:
        now = time.monotonic()
        last, suppressed = self._throttle.get(key, (-math.inf, 0))
        if now - last >= period:
            more = f' ({suppressed} more since the last report)' if suppressed else ''
            self.get_logger().warning(text + more)
            self._throttle[key] = (now, 0)
        else:
            self._throttle[key] = (last, suppressed + 1)

    def matched_subscribers(self) -> dict[str, int]:
        """Per stack topic this node publishes: subscriptions matched on the publisher side.

        Reported in the diagnostics as ``subscribers <topic>`` so that a start can wait until
        every publisher has matched every subscriber (a reliable sample written before the
        writer has matched a reader is never sent to it).
        """
        return {p.topic_name: p.get_subscription_count() for p in self.publishers
                if p.topic_name not in UNWATCHED_TOPICS}

    def publish_diagnostics(self) -> None:
        level, message, values = self.status()
        ready = self.ready()
        matched = self.matched_subscribers()
        out: dict[str, Any] = {'ready': ready, **self.counters, **values,
                               **{f'subscribers {t}': n for t, n in matched.items()}}
        self._last_diag = (level, message, ready, tuple(sorted(matched.items())))
        self.diag_pub.publish(diagnostic_array(self.get_clock().now().to_msg(),
                                               self.get_fully_qualified_name(),
                                               self.hardware_id, level, message, out))

    def diagnostics_changed(self) -> None:
        """Publish diagnostics now if level, message, readiness or publisher matches changed."""
        level, message, _ = self.status()
        state = (level, message, self.ready(), tuple(sorted(self.matched_subscribers().items())))
        if self._last_diag != state:
            self.publish_diagnostics()

    def poll_tasks(self) -> None:
        for task in self._periodic:
            if task.enabled:
                task.poll()

    def next_wall_due(self) -> float:
        """Earliest due time (monotonic s) of the wall tasks (sim tasks are polled)."""
        due = math.inf
        for task in self._periodic:
            if task.enabled and task.clock is time.monotonic and task.due < due:
                due = task.due
        return due


def make_executor() -> Any:
    """The executor named by ``WIP_EXECUTOR`` (``events``, default, or ``single``)."""
    kind = os.environ.get('WIP_EXECUTOR', 'events')
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    if kind == 'single':
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor()
    raise StartupError(f'WIP_EXECUTOR must be "events" or "single", got {kind!r}')


SIM_TASK_POLL = 0.002  # s wall between polls of sim-time tasks (each poll reads the ROS clock)


def run_nodes(nodes: Iterable[StackNode], executor: Any = None,
              until: Callable[[], bool] | None = None, max_wait: float = 0.05) -> None:
    """Spin ``nodes`` until shutdown, every node finished, or ``until()`` is true.

    Between ``spin_once`` calls only a clock read and a comparison run; the periodic tasks,
    ``rclpy.ok()`` and ``until`` are checked when the earliest wall task is due, every
    :data:`SIM_TASK_POLL` s when a node has sim-time tasks, and at least every ``max_wait`` s.
    A node that finishes ends the wait at once.
    """
    nodes = list(nodes)
    ex = executor or make_executor()
    for node in nodes:
        ex.add_node(node)
    has_sim = any(task.clock is not time.monotonic for n in nodes for task in n._periodic)
    monotonic = time.monotonic
    next_poll = 0.0
    try:
        while True:
            now = monotonic()
            if now >= next_poll:
                if not rclpy.ok():
                    return
                for node in nodes:
                    node.poll_tasks()
                if until is not None and until():
                    return
                now = monotonic()
                next_poll = min(min(n.next_wall_due() for n in nodes), now + max_wait)
                if has_sim:
                    next_poll = min(next_poll, now + SIM_TASK_POLL)
            if all(n.finished for n in nodes):
                return
            ex.spin_once(timeout_sec=max(next_poll - now, 0.0))
    finally:
        for node in nodes:
            ex.remove_node(node)


def node_main(factory: Callable[[], StackNode], args: list[str] | None = None) -> int:
    """The Jazzy main pattern for one node: init, build, spin, clean shutdown.

    Returns the process exit code: 0 for a clean end or SIGINT/SIGTERM, 2 when the node cannot
    start (the message, naming the parameter, goes to stderr), the node's ``exit_code``
    otherwise.
    """
    rclpy.init(args=sys.argv if args is None else args)
    node: StackNode | None = None
    try:
        node = factory()
        run_nodes([node])
        return node.exit_code
    except StartupError as exc:
        print(f'[{getattr(factory, "__name__", "node")}] cannot start: {exc}', file=sys.stderr,
              flush=True)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0 if node is None else node.exit_code
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
