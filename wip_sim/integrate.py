"""Fixed-step classical Runge-Kutta (RK4) integration.

:func:`rk4_step` integrates any ``x_dot = f(t, x)`` on NumPy arrays. :func:`plant_step` is the
simulator's zero-order-hold step: wheel torques held over one control period, ``substeps``
RK4 steps inside it, the disturbance evaluated at each stage time. It works on plain floats,
which is several times faster than NumPy for the 8-element plant state.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

from wip_sim.disturbances import DisturbanceParams, generalized_disturbance
from wip_sim.model import state_derivative, VehicleParams


def rk4_step(f: Callable[[float, np.ndarray], np.ndarray], t: float, x: np.ndarray,
             dt: float) -> np.ndarray:
    """One classical RK4 step of ``x_dot = f(t, x)`` from ``t`` to ``t + dt`` (local error
    O(dt^5), global O(dt^4))."""
    k1 = f(t, x)
    k2 = f(t + 0.5 * dt, x + 0.5 * dt * k1)
    k3 = f(t + 0.5 * dt, x + 0.5 * dt * k2)
    k4 = f(t + dt, x + dt * k3)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def plant_step(x: Sequence[float], tau1: float, tau2: float, t: float, dt: float,
               substeps: int, vehicle: VehicleParams,
               disturbance: DisturbanceParams) -> list[float]:
    """Advance the plant state from ``t`` to ``t + dt`` (s) with generalised inputs held.

    Parameters
    ----------
    x : sequence of float
        Plant state ``[yaw, s, alpha, omega, v, alpha_dot, px, py]`` (see :mod:`wip_sim.model`).
    tau1, tau2 : float
        Yaw moment (N*m) and forward force (N), held constant over the period (ZOH).
    t, dt : float
        Start time and control period, s.
    substeps : int
        Number of RK4 steps inside ``dt`` (>= 1).
    """
    if substeps < 1:
        raise ValueError(f'substeps must be >= 1, got {substeps}')
    h = dt / substeps
    y = list(x)
    n = len(y)
    for i in range(substeps):
        ts = t + i * h
        th = ts + 0.5 * h
        k1 = state_derivative(y, tau1, tau2, generalized_disturbance(ts, y[0], disturbance),
                              vehicle)
        y2 = [y[j] + 0.5 * h * k1[j] for j in range(n)]
        k2 = state_derivative(y2, tau1, tau2, generalized_disturbance(th, y2[0], disturbance),
                              vehicle)
        y3 = [y[j] + 0.5 * h * k2[j] for j in range(n)]
        k3 = state_derivative(y3, tau1, tau2, generalized_disturbance(th, y3[0], disturbance),
                              vehicle)
        y4 = [y[j] + h * k3[j] for j in range(n)]
        k4 = state_derivative(y4, tau1, tau2, generalized_disturbance(ts + h, y4[0],
                                                                      disturbance), vehicle)
        y = [y[j] + (h / 6.0) * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]) for j in range(n)]
    return y
