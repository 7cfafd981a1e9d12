"""Wheel kinematics and the input map of a differential-drive WIP.

Wheel angles are absolute rotations about the axle (the wheels hang from the non-tilting axle
frame; ``tilt_joint`` is the pendulum relative to that frame), initialised so that

    yaw = R (phi_r - phi_l) / d,       s = R (phi_l + phi_r) / 2

hold exactly: the same relations give yaw rate and forward velocity from the wheel rates.
Inputs: ``tau1 = d (tau_r - tau_l) / (2 R)`` (yaw moment, N*m) and ``tau2 = (tau_l + tau_r) / R``
(forward force, N) — ``Phi^T B_v tau_v`` of eq 17 with the usual ``B_v``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

from wip_sim.fields import check_fields, param
from wip_sim.model import OMEGA, S, TILT, TILT_RATE, V, YAW


@dataclass(frozen=True)
class Geometry:
    """Wheel radius ``R`` and track width ``d`` (m), the only vehicle data kinematics needs."""

    R: float = param(0.5, unit='m', lo=0.0, lo_open=True)
    d: float = param(1.0, unit='m', lo=0.0, lo_open=True)

    def __post_init__(self) -> None:
        check_fields(self, 'geometry')


def generalized_from_wheel_torques(tau_l: float, tau_r: float,
                                   g: Geometry) -> tuple[float, float]:
    """``(tau1, tau2)``: yaw moment (N*m) and forward force (N) from wheel torques (N*m)."""
    return g.d * (tau_r - tau_l) / (2.0 * g.R), (tau_l + tau_r) / g.R


def wheel_torques_from_generalized(tau1: float, tau2: float,
                                   g: Geometry) -> tuple[float, float]:
    """Inverse of :func:`generalized_from_wheel_torques`: ``(tau_l, tau_r)`` in N*m."""
    common = 0.5 * g.R * tau2
    diff = g.R * tau1 / g.d
    return common - diff, common + diff


def wheel_from_body(yaw: float, s: float, g: Geometry) -> tuple[float, float]:
    """Wheel angles or rates ``(phi_l, phi_r)`` (rad or rad/s) from yaw and forward motion."""
    half = 0.5 * g.d * yaw
    return (s - half) / g.R, (s + half) / g.R


def body_from_wheel(phi_l: float, phi_r: float, g: Geometry) -> tuple[float, float]:
    """``(yaw, s)`` (rad, m) — or ``(omega, v)`` from wheel rates — from the two wheels."""
    return g.R * (phi_r - phi_l) / g.d, 0.5 * g.R * (phi_l + phi_r)


class Measurement(NamedTuple):
    """What the plant reports (the content of ``joint_states``)."""

    wheel_pos_l: float   # rad
    wheel_pos_r: float   # rad
    wheel_vel_l: float   # rad/s
    wheel_vel_r: float   # rad/s
    tilt: float          # rad
    tilt_rate: float     # rad/s
    effort_l: float      # N*m, torque applied over the last period
    effort_r: float      # N*m


class BodyState(NamedTuple):
    """Generalised state reconstructed from a :class:`Measurement`."""

    yaw: float        # rad
    s: float          # m
    tilt: float       # rad
    omega: float      # rad/s
    v: float          # m/s
    tilt_rate: float  # rad/s


def measure(x: list[float] | tuple[float, ...], tau_l: float, tau_r: float,
            g: Geometry) -> Measurement:
    """The measurement of plant state ``x = [yaw, s, alpha, omega, v, alpha_dot, ...]``."""
    pl, pr = wheel_from_body(x[YAW], x[S], g)
    wl, wr = wheel_from_body(x[OMEGA], x[V], g)
    return Measurement(pl, pr, wl, wr, x[TILT], x[TILT_RATE], tau_l, tau_r)


def body_state(m: Measurement, g: Geometry) -> BodyState:
    """Reconstruct yaw, forward displacement and their rates from the wheel measurement."""
    yaw, s = body_from_wheel(m.wheel_pos_l, m.wheel_pos_r, g)
    omega, v = body_from_wheel(m.wheel_vel_l, m.wheel_vel_r, g)
    return BodyState(yaw, s, m.tilt, omega, v, m.tilt_rate)
