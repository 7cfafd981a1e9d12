"""The run signals (Figs 5-10 and the metrics): the one definition of one step's row.

A run is recorded as one :class:`SignalRow` per control step, assembled by
:func:`step_signals` from what the stack computed at that step:

* the plant's generalised state: yaw (rad), forward displacement ``s`` (m), tilt (rad), their
  rates (rad/s, m/s, rad/s) and the ground position ``x``, ``y`` (m);
* the trajectory generator's :class:`~wip_control.core.stack.TrajectorySample` (desired
  trajectory, AGICT internals, the applied command ``cmd_v`` m/s, ``cmd_omega`` rad/s);
* the controller's :class:`~wip_control.core.stack.TorqueOutput` (z, Theta_hat, tau1 N*m,
  tau2 N, wheel torques N*m).

The in-process loop (:mod:`wip_control.core.closed_loop`) calls it with the simulator's state;
:mod:`wip_control.wire.signals` calls it with the same values decoded from the topics (a graph
run collected by ``wip-bringup``, or a bag read by ``wip-plot``), so the three agree by
construction. :func:`signals_from_rows` turns the rows into ``{name: array}``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from wip_control.core.stack import TorqueOutput, TrajectorySample
from wip_sim.kinematics import BodyState
from wip_sim.model import STATE_NAMES


class SignalRow(NamedTuple):
    """One control step of a run (SI units; see the module docstring)."""

    t: float  # s
    yaw: float
    s: float
    tilt: float
    omega: float
    v: float
    tilt_rate: float
    x: float
    y: float
    yaw_d: float
    yaw_rate_d: float
    tilt_d: float
    tilt_rate_d: float
    tilt_acc_d: float
    x_d: float
    v_d: float
    x_r: float
    v_r: float
    w_norm: float
    z_yaw: float
    z_tilt: float
    theta_hat_0: float
    theta_hat_1: float
    theta_hat_2: float
    theta_hat_3: float
    tau1: float
    tau2: float
    tau_left: float
    tau_right: float
    cmd_v: float
    cmd_omega: float


#: Names of the recorded signals, in row order.
SIGNALS: tuple[str, ...] = SignalRow._fields

# Positions in the plant state vector, by name.
_BODY = tuple(STATE_NAMES.index(name) for name in BodyState._fields)
_X, _Y = STATE_NAMES.index('x'), STATE_NAMES.index('y')


def plant_state(x: Sequence[float]) -> tuple[BodyState, float, float]:
    """``(body, x, y)`` of a plant state vector in :data:`wip_sim.model.STATE_NAMES` order."""
    return BodyState._make(x[i] for i in _BODY), x[_X], x[_Y]


def step_signals(t: float, body: BodyState, x: float, y: float, traj: TrajectorySample,
                 out: TorqueOutput) -> SignalRow:
    """The row of one step.

    Parameters
    ----------
    t : float
        Time of the state, s.
    body : BodyState
        Yaw (rad), s (m), tilt (rad) and their rates: the true state in process, the one
        reconstructed from ``joint_states`` over the wire.
    x, y : float
        Ground position, m (NaN when unknown).
    traj : TrajectorySample
        What the trajectory generator computed for this state.
    out : TorqueOutput
        What the controller computed for this state.
    """
    return SignalRow(
        t, body.yaw, body.s, body.tilt, body.omega, body.v, body.tilt_rate, x, y,
        traj.yaw_d, traj.yaw_rate_d, traj.tilt_d, traj.tilt_rate_d, traj.tilt_acc_d,
        traj.x_d, traj.v_d, traj.x_r, traj.v_r, traj.w_norm,
        out.z_yaw, out.z_tilt, out.theta_hat_0, out.theta_hat_1, out.theta_hat_2,
        out.theta_hat_3, out.tau1, out.tau2, out.tau_left, out.tau_right,
        traj.cmd_v, traj.cmd_omega)


def signals_from_rows(rows: Sequence[SignalRow]) -> dict[str, np.ndarray]:
    """``{name: float array}`` of the rows, one entry per :data:`SIGNALS` name (also empty)."""
    data = np.array(rows, dtype=float).reshape(-1, len(SIGNALS))
    return {k: data[:, i] for i, k in enumerate(SIGNALS)}
