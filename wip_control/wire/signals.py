"""Messages -> run signals: the one assembler of a run seen on the topics (pure, no rclpy).

Every message of one control step carries the stamp of the plant state it was computed from
(``joint_states`` and ``odom`` in the header, the arrays in element 0), so a run is rebuilt by
joining the topics by stamp (integer ns): for each ``joint_states`` stamp that also has an
``odom``, a ``tilt_reference`` and a ``controller_state`` message, the step is the core row
:func:`wip_control.core.signals.step_signals` of

* the body state reconstructed from the wheels (:func:`wip_sim.kinematics.body_state`, what the
  controllers themselves compute), ``x``, ``y`` from ``odom``;
* the :class:`~wip_control.core.stack.TrajectorySample` and
  :class:`~wip_control.core.stack.TorqueOutput` read back by field name from the arrays.

``wip-bringup`` (from what its collector received) and ``wip-plot`` (from a bag) both feed a
:class:`SignalAssembler`; the in-process loop calls the same core row directly, which is why
their metrics agree. The first message of each stamp counts. A message that cannot be used
(malformed bytes, labels other than the documented layout, a non-finite stamp) is counted in
:attr:`RunSteps.rejected` and left out, never raised; a state without every topic counts as
incomplete.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from pathlib import Path
from typing import NamedTuple

import numpy as np

from wip_control.core.signals import signals_from_rows, step_signals
from wip_control.core.stack import TorqueOutput, TrajectorySample
from wip_control.wire import cdr
from wip_control.wire.layouts import (
    ArrayLayout,
    CONTROLLER_STATE,
    CONTROLLER_STATE_LAYOUT,
    JOINT_STATES,
    ODOM,
    TILT_REFERENCE,
    TILT_REFERENCE_LAYOUT,
)
from wip_sim.kinematics import body_state, Geometry, Measurement

#: The topics a run is assembled from (relative names).
TOPICS = (JOINT_STATES, ODOM, TILT_REFERENCE, CONTROLLER_STATE)
_ARRAYS: dict[str, tuple[ArrayLayout, type]] = {
    TILT_REFERENCE: (TILT_REFERENCE_LAYOUT, TrajectorySample),
    CONTROLLER_STATE: (CONTROLLER_STATE_LAYOUT, TorqueOutput),
}


class OdomSample(NamedTuple):
    """What ``odom`` says of one state: x, y (m), heading (rad), v (m/s), omega (rad/s)."""

    x: float
    y: float
    yaw: float
    v: float
    omega: float


def yaw_from_quaternion(qx: float, qy: float, qz: float, qw: float) -> float:
    """Heading (rad, about z) of a unit quaternion."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def stamp_ns(seconds: float) -> int | None:
    """Integer ns of an array's stamp element (s); ``None`` if it is not a usable time."""
    ns = seconds * 1e9
    if not math.isfinite(ns):
        return None
    return int(round(ns))


def array_stamp_ns(buffer: bytes, headers: cdr.HeaderCache | None = None) -> int | None:
    """Stamp (ns) of a serialized stack array, ``None`` if the bytes or the stamp are bad."""
    try:
        header = (headers or cdr.HeaderCache()).header(buffer)
        return stamp_ns(cdr.first_value(buffer, header)) if header.count else None
    except cdr.CdrError:
        return None


@dataclass
class RunSteps:
    """Per-step data of a run seen on the topics, joined by stamp (complete steps only)."""

    t_ns: np.ndarray                      # (N,) int64
    joints: np.ndarray                    # (N, 8) Measurement fields
    odom: np.ndarray                      # (N, 5) OdomSample fields (NaN without odom)
    tilt_reference: np.ndarray            # (N, 18) TILT_REFERENCE_LAYOUT
    controller_state: np.ndarray          # (N, 17) CONTROLLER_STATE_LAYOUT
    torque: np.ndarray                    # (N, 3) stamp, tau_left, tau_right (controller)
    signals: dict[str, np.ndarray] = field(default_factory=dict)  # core.signals.SIGNALS
    incomplete: int = 0                   # joint_states stamps without every other topic
    rejected: dict[str, int] = field(default_factory=dict)  # unusable messages per topic

    def save(self, path: Path) -> None:
        """Write everything as ``.npz`` (signals under ``signal_<name>``)."""
        np.savez(path, t_ns=self.t_ns, joints=self.joints, odom=self.odom,
                 tilt_reference=self.tilt_reference, controller_state=self.controller_state,
                 torque=self.torque, **{f'signal_{k}': v for k, v in self.signals.items()})


class SignalAssembler:
    """Collects the decoded messages of a run by stamp and assembles the signals.

    Parameters
    ----------
    geometry : Geometry
        Wheel radius and track (m) used to rebuild yaw, s and their rates from the wheels.
    odom : bool
        Whether ``odom`` is part of the run: if so a step needs it; if not (a bag recorded
        without it) ``x`` and ``y`` are NaN.
    """

    def __init__(self, geometry: Geometry, *, odom: bool = True) -> None:
        self.geometry = geometry
        self.use_odom = odom
        self._joints: dict[int, Measurement] = {}
        self._odom: dict[int, OdomSample] = {}
        self._arrays: dict[str, dict[int, tuple[float, ...]]] = {t: {} for t in _ARRAYS}
        self._headers = {t: cdr.HeaderCache() for t in _ARRAYS}
        self.rejected = {t: 0 for t in TOPICS}

    def reject(self, topic: str) -> None:
        """Count a message of ``topic`` that its decoder refused."""
        self.rejected[topic] += 1

    def add_joint_state(self, t_ns: int, measurement: Measurement) -> None:
        """A decoded ``joint_states`` message (stamp in ns)."""
        self._joints.setdefault(t_ns, measurement)

    def add_odom(self, t_ns: int, odom: OdomSample) -> None:
        """A decoded ``odom`` message (stamp in ns)."""
        self._odom.setdefault(t_ns, odom)

    def add_array(self, topic: str, buffer: bytes) -> bool:
        """Serialized ``tilt_reference`` or ``controller_state``; False if it was rejected.

        The bytes are walked by :mod:`wip_control.wire.cdr` and must carry the documented
        labels; non-finite values other than the stamp are kept (the baseline controller
        publishes NaN for the adaptive internals).
        """
        layout = _ARRAYS[topic][0]
        try:
            array = self._headers[topic].decode(buffer)
        except cdr.CdrError:
            self.reject(topic)
            return False
        if cdr.layout_mismatch(array.labels, len(array.data), layout) is not None:
            self.reject(topic)
            return False
        return self.add_values(topic, array.data)

    def add_values(self, topic: str, values: tuple[float, ...]) -> bool:
        """A decoded array of ``topic`` in its layout's order; False if the stamp is bad."""
        t_ns = stamp_ns(values[0]) if values else None
        if t_ns is None:
            self.reject(topic)
            return False
        self._arrays[topic].setdefault(t_ns, tuple(values))
        return True

    def result(self) -> RunSteps:
        """The complete steps in stamp order, their signals and the counts."""
        tilt, cstate = self._arrays[TILT_REFERENCE], self._arrays[CONTROLLER_STATE]
        stamps = sorted(self._joints)
        complete = [t for t in stamps if t in tilt and t in cstate
                    and (t in self._odom or not self.use_odom)]
        nan_odom = OdomSample(math.nan, math.nan, math.nan, math.nan, math.nan)
        traj_idx = _indices(TILT_REFERENCE_LAYOUT, TrajectorySample)
        out_idx = _indices(CONTROLLER_STATE_LAYOUT, TorqueOutput)
        rows = []
        for t in complete:
            od = self._odom.get(t, nan_odom)
            tr, cs = tilt[t], cstate[t]
            rows.append(step_signals(
                t / 1e9, body_state(self._joints[t], self.geometry), od.x, od.y,
                TrajectorySample._make(tr[i] for i in traj_idx),
                TorqueOutput._make(cs[i] for i in out_idx)))
        n = len(complete)
        cstate_rows = np.array([cstate[t] for t in complete], dtype=float).reshape(
            n, len(CONTROLLER_STATE_LAYOUT))
        ci = CONTROLLER_STATE_LAYOUT.index
        return RunSteps(
            t_ns=np.array(complete, dtype=np.int64),
            joints=np.array([self._joints[t] for t in complete], dtype=float).reshape(n, 8),
            odom=np.array([self._odom.get(t, nan_odom) for t in complete],
                          dtype=float).reshape(n, 5),
            tilt_reference=np.array([tilt[t] for t in complete], dtype=float).reshape(
                n, len(TILT_REFERENCE_LAYOUT)),
            controller_state=cstate_rows,
            torque=cstate_rows[:, [ci('stamp'), ci('tau_left'), ci('tau_right')]],
            signals=signals_from_rows(rows),
            incomplete=len(stamps) - n,
            rejected=dict(self.rejected))


def _indices(layout: ArrayLayout, cls: type) -> tuple[int, ...]:
    """Positions in ``layout`` of the fields of the NamedTuple ``cls``, by name."""
    return tuple(layout.index(name) for name in cls._fields)  # type: ignore[attr-defined]
