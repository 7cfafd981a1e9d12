"""Estimate of the lumped forward-acceleration disturbance, for the stabilized tilt reference.

The unactuated third row of eq 19, linearised at rest with the tilt as input, gives::

    v_dot = g alpha - beta alpha_ddot + delta

where ``beta = (M L^2 + I_M)/(M L)`` and ``delta`` lumps the pendulum disturbance
(``-d_alpha/(M L)``, the ``0.5 sin t`` ripple of Section VI), the error of the nominal
``beta`` and every other unmodelled term. With ``q = v + beta alpha_dot`` (measured), ``q_dot =
g alpha + delta``: no derivative of a measurement is needed. The observer (a constant-``delta``
internal model, both poles at ``-w``)::

    q_hat_dot = g alpha + delta_hat + 2 w (q - q_hat)
    delta_hat_dot = w^2 (q - q_hat)

gives ``delta_hat = w^2/(s^2 + 2 w s + w^2) delta``. ``delta_hat`` is an adaptive estimate (its
gain ``w^2`` is an adaptation gain: ``w = 0`` freezes it at 0). The stabilized law subtracts it
from the reference acceleration of the flat output, ``alpha_r = (a_r - delta_hat)/g``, so that
``g alpha + delta`` follows ``a_r`` (:mod:`wip_control.core.honn`).

Symbols: ``v`` forward velocity (m/s), ``alpha`` tilt (rad), ``g`` (m/s^2), ``beta`` (m),
``delta`` (m/s^2), ``w`` observer bandwidth (rad/s).
"""

from __future__ import annotations

from typing import NamedTuple


class ObserverOutput(NamedTuple):
    """Observer derivatives and the estimate used at one instant."""

    q_hat_dot: float      # m/s^2
    delta_hat_dot: float  # m/s^3
    delta: float          # the estimate, clipped to +-limit, m/s^2


def observer_rhs(q_hat: float, delta_hat: float, v: float, tilt: float, tilt_rate: float,
                 g: float, beta: float, bandwidth: float, limit: float) -> ObserverOutput:
    """Right-hand side of the observer (module docstring) and the clipped estimate.

    Parameters
    ----------
    q_hat, delta_hat : float
        Observer state: estimate of ``q = v + beta alpha_dot`` (m/s) and of ``delta`` (m/s^2).
    v, tilt, tilt_rate : float
        Measured forward velocity (m/s), tilt (rad) and tilt rate (rad/s).
    g, beta : float
        Gravity (m/s^2) and the nominal ``beta`` (m).
    bandwidth : float
        ``w`` (rad/s); 0 freezes the estimate.
    limit : float
        Bound on the estimate that is used, m/s^2.
    """
    innovation = v + beta * tilt_rate - q_hat
    d = min(max(delta_hat, -limit), limit)  # only the estimate used is clipped (no windup)
    return ObserverOutput(g * tilt + delta_hat + 2.0 * bandwidth * innovation,
                          bandwidth * bandwidth * innovation, d)


def initial_observer_state(v0: float, tilt_rate0: float, beta: float) -> tuple[float, float]:
    """``(q_hat(0), delta_hat(0)) = (v0 + beta alpha_dot0, 0)``: no initial innovation."""
    return v0 + beta * tilt_rate0, 0.0
