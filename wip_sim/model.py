"""Three-DOF dynamics of the wheeled inverted pendulum (Yang, Li & Li 2013, eqs 10-22).

Generalised coordinates ``zeta = [zeta1, zeta2, zeta3] = [yaw, s, alpha]``: heading (yaw, rad,
counter-clockwise from the x axis), forward displacement along the path (s, m) and pendulum tilt
from the vertical (alpha, rad, positive forward). Their rates are ``[omega, v, alpha_dot]``
(eq 15). After the nonholonomic constraint (eqs 11-14) is eliminated, the dynamics are (eq 16)::

    D(zeta) zeta_ddot + C(zeta, zeta_dot) zeta_dot + G(zeta) + f_d = tau,   tau = [tau1, tau2, 0]

with the entries of eq 17 (``d11``, ``d22``, ``d23 = d32``, ``d33``, ``c11``, ``c13``, ``c23``,
``c31``, ``g3``). Corrections to the printed text (see the README's reproduction section):

* ``c11 = (1/2) M L^2 alpha_dot sin(2 alpha)`` (printed ``sin^2 2alpha``): only this makes
  ``D_dot - 2C`` skew-symmetric (Property 2) and conserves energy.
* eqs 20-21 are re-derived from eq 19 (the printed denominators were lost) and the subsystem form
  (22) uses ``d22`` where ``d12`` is printed and ``d1_bar`` as the first row of ``h``.

``inertia_convention='printed'`` uses eq 17 exactly as printed (``I_M`` in ``d11`` and ``d22``);
``'physical'`` swaps ``I_M`` and ``I_w`` there, which is what a rigid-body derivation gives (wheel
inertia in the forward mass and the yaw inertia, body inertia in the yaw inertia). The paper's
reproduction uses ``'printed'``.

Wheel torques ``tau_v = [tau_l, tau_r]`` enter through ``Phi^T B_v`` (eq 17); B_v is not printed,
we use the usual differential-drive map ``tau1 = d (tau_r - tau_l) / (2R)`` (yaw moment) and
``tau2 = (tau_l + tau_r) / R`` (forward force); see :mod:`wip_sim.kinematics`.

Units: SI, angles in radians. All functions are pure; integration lives in
:mod:`wip_sim.integrate`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
import math
from typing import NamedTuple

import numpy as np

from wip_sim.fields import check_fields, param

GRAVITY = 9.81  # m/s^2; the paper does not print g, 9.81 is the usual value.


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of the WIP (Section II notation; Section VI values as defaults).

    Parameters
    ----------
    M : float
        Mass of the platform together with the pendulum, kg.
    m : float
        Mass of each wheel, kg.
    I_w : float
        Moment of inertia of each wheel, kg*m^2.
    I_M : float
        Moment of inertia of the platform with the pendulum, kg*m^2.
    L : float
        Length of the pendulum (axle to centre of mass), m.
    d : float
        Distance between the two wheels, m.
    R : float
        Wheel radius, m.
    g : float
        Gravitational acceleration, m/s^2.
    inertia_convention : str
        ``'printed'`` (eq 17 as printed) or ``'physical'`` (I_M and I_w swapped in d11, d22).
    """

    M: float = param(15.0, unit='kg', lo=0.0, lo_open=True)
    m: float = param(2.0, unit='kg', lo=0.0, lo_open=True)
    I_w: float = param(1.0, unit='kg*m^2', lo=0.0, lo_open=True)
    I_M: float = param(20.0, unit='kg*m^2', lo=0.0, lo_open=True)
    L: float = param(1.0, unit='m', lo=0.0, lo_open=True)
    d: float = param(1.0, unit='m', lo=0.0, lo_open=True)
    R: float = param(0.5, unit='m', lo=0.0, lo_open=True)
    g: float = param(GRAVITY, unit='m/s^2', lo=0.0, lo_open=True)
    inertia_convention: str = param('printed', unit='', choices=('printed', 'physical'))

    def __post_init__(self) -> None:
        check_fields(self, 'vehicle')

    @cached_property
    def constants(self) -> tuple[float, float, float, float, float, float]:
        """State-independent parts of eq 17: ``(d11_0, d22, M L, M L^2, d33, M g L)``."""
        d11_0, d22 = _inertia_terms(self)
        ML = self.M * self.L
        return d11_0, d22, ML, ML * self.L, ML * self.L + self.I_M, self.M * self.g * self.L

    def scaled(self, mass: float = 1.0, inertia: float = 1.0) -> VehicleParams:
        """Copy with masses (M, m) and inertias (I_w, I_M) multiplied by the given factors."""
        return VehicleParams(
            M=self.M * mass, m=self.m * mass, I_w=self.I_w * inertia, I_M=self.I_M * inertia,
            L=self.L, d=self.d, R=self.R, g=self.g, inertia_convention=self.inertia_convention)


class Coefficients(NamedTuple):
    """Entries of D, C and G (eq 17) at one state."""

    d11: float
    d22: float
    d23: float
    d33: float
    c11: float
    c13: float
    c23: float
    c31: float
    g3: float


def _inertia_terms(p: VehicleParams) -> tuple[float, float]:
    """Constant parts of d11 and d22 (eq 17) under the chosen convention."""
    if p.inertia_convention == 'printed':
        d11_0 = p.d ** 2 * p.m / 2.0 + p.I_M * p.d ** 2 / (2.0 * p.R ** 2) + p.I_w
        d22 = 2.0 * p.m + 2.0 * p.I_M / p.R ** 2 + p.M
    else:
        d11_0 = p.d ** 2 * p.m / 2.0 + p.I_w * p.d ** 2 / (2.0 * p.R ** 2) + p.I_M
        d22 = 2.0 * p.m + 2.0 * p.I_w / p.R ** 2 + p.M
    return d11_0, d22


def coefficients(alpha: float, alpha_dot: float, omega: float,
                 p: VehicleParams) -> Coefficients:
    """Entries of eq 17 at tilt ``alpha`` (rad), tilt rate (rad/s) and yaw rate (rad/s)."""
    sa = math.sin(alpha)
    ca = math.cos(alpha)
    s2a = 2.0 * sa * ca
    d11_0, d22, ML, ML2, d33, MgL = p.constants
    return Coefficients(
        d11=d11_0 + ML2 * sa * sa,
        d22=d22,
        d23=ML * ca,
        d33=d33,
        c11=0.5 * ML2 * alpha_dot * s2a,
        c13=0.5 * omega * ML2 * s2a,
        c23=-ML * alpha_dot * sa,
        c31=-0.5 * omega * ML2 * s2a,
        g3=-MgL * sa,
    )


def mass_matrix(alpha: float, p: VehicleParams) -> np.ndarray:
    """D(zeta) of eq 17, 3x3, kg*m^2 / kg / kg*m blocks."""
    c = coefficients(alpha, 0.0, 0.0, p)
    return np.array([[c.d11, 0.0, 0.0], [0.0, c.d22, c.d23], [0.0, c.d23, c.d33]])


def coriolis_matrix(alpha: float, alpha_dot: float, omega: float,
                    p: VehicleParams) -> np.ndarray:
    """C(zeta, zeta_dot) of eq 17, 3x3."""
    c = coefficients(alpha, alpha_dot, omega, p)
    return np.array([[c.c11, 0.0, c.c13], [0.0, 0.0, c.c23], [c.c31, 0.0, 0.0]])


def gravity_vector(alpha: float, p: VehicleParams) -> np.ndarray:
    """G(zeta) of eq 17: ``[0, 0, g3]`` with ``g3 = -M g L sin(alpha)``."""
    return np.array([0.0, 0.0, -p.M * p.g * p.L * math.sin(alpha)])


def accelerations(alpha: float, omega: float, v: float, alpha_dot: float,
                  tau1: float, tau2: float, fd: tuple[float, float, float],
                  p: VehicleParams) -> tuple[float, float, float]:
    """Solve eq 16 for ``(omega_dot, v_dot, alpha_ddot)``.

    Parameters
    ----------
    alpha, omega, v, alpha_dot : float
        Tilt (rad), yaw rate (rad/s), forward velocity (m/s), tilt rate (rad/s).
    tau1, tau2 : float
        Generalised inputs: yaw moment (N*m) and forward force (N), eq 17.
    fd : tuple of float
        Generalised disturbance ``[d1_bar, d2_bar, d3_bar]`` (N*m, N, N*m), eq 17.
    p : VehicleParams
    """
    # The entries of eq 17 inlined (same expressions as :func:`coefficients`; this is the
    # simulator's hot path, and the tests check both against each other).
    sa = math.sin(alpha)
    ca = math.cos(alpha)
    s2a = 2.0 * sa * ca
    d11_0, d22, ML, ML2, d33, MgL = p.constants
    d11 = d11_0 + ML2 * sa * sa
    d23 = ML * ca
    h = 0.5 * ML2 * s2a
    # c11 omega + c13 alpha_dot = h (alpha_dot omega + omega alpha_dot)
    omega_dot = (tau1 - 2.0 * h * alpha_dot * omega - fd[0]) / d11
    # Eq 19: [[d22, d23], [d23, d33]] [v_dot, alpha_ddot] = [r2, r3].
    r2 = tau2 + ML * sa * alpha_dot * alpha_dot - fd[1]   # - c23 alpha_dot
    r3 = h * omega * omega - fd[2] + MgL * sa             # - c31 omega - g3
    det = d22 * d33 - d23 * d23
    v_dot = (d33 * r2 - d23 * r3) / det
    alpha_ddot = (d22 * r3 - d23 * r2) / det
    return omega_dot, v_dot, alpha_ddot


# Plant state vector layout (what the simulator integrates).
YAW, S, TILT, OMEGA, V, TILT_RATE, X, Y = range(8)
STATE_NAMES = ('yaw', 's', 'tilt', 'omega', 'v', 'tilt_rate', 'x', 'y')
STATE_SIZE = 8


def state_derivative(x: tuple[float, ...] | list[float] | np.ndarray, tau1: float, tau2: float,
                     fd: tuple[float, float, float], p: VehicleParams) -> list[float]:
    """Time derivative of the plant state ``[yaw, s, alpha, omega, v, alpha_dot, px, py]``.

    Positions ``px, py`` (m) follow the platform kinematics ``px_dot = v cos(yaw)``,
    ``py_dot = v sin(yaw)`` (eq 14 with ``Phi``).
    """
    yaw = x[YAW]
    alpha = x[TILT]
    omega = x[OMEGA]
    v = x[V]
    alpha_dot = x[TILT_RATE]
    omega_dot, v_dot, alpha_ddot = accelerations(alpha, omega, v, alpha_dot, tau1, tau2, fd, p)
    return [omega, v, alpha_dot, omega_dot, v_dot, alpha_ddot,
            v * math.cos(yaw), v * math.sin(yaw)]


def energy(x: tuple[float, ...] | list[float] | np.ndarray, p: VehicleParams) -> float:
    """Total mechanical energy ``(1/2) zeta_dot^T D zeta_dot + M g L cos(alpha)`` in J.

    With no input and no disturbance it is conserved (Property 2 gives ``dE/dt = 0``).
    """
    alpha = x[TILT]
    c = coefficients(alpha, 0.0, 0.0, p)
    omega, v, ad = x[OMEGA], x[V], x[TILT_RATE]
    kinetic = 0.5 * (c.d11 * omega * omega + c.d22 * v * v + 2.0 * c.d23 * v * ad
                     + c.d33 * ad * ad)
    return kinetic + p.M * p.g * p.L * math.cos(alpha)


class SubsystemForm(NamedTuple):
    """Eq 22 for ``xi = [yaw, alpha]``: ``Mc xi_ddot + Cc xi_dot + h = [tau1, -tau2]``."""

    Mc: np.ndarray  # 2x2
    Cc: np.ndarray  # 2x2
    h: np.ndarray   # 2


def subsystem_form(alpha: float, alpha_dot: float, omega: float,
                   fd: tuple[float, float, float], p: VehicleParams) -> SubsystemForm:
    """Yaw-and-tilt subsystem of eq 22, re-derived from eqs 18-21.

    ``m22 = (d22 d33 - d23^2) / d23``; ``Cc = [[c11, c13], [c31, m22_dot / 2]]``;
    ``h = [d1_bar, (d22/d23)(g3 + d3_bar) - d2_bar] + [[0, 0], [(d22 - d23)/d23 c31,
    -c23 - m22_dot / 2]] xi_dot``. The second row equals eq 21 multiplied out.
    """
    c = coefficients(alpha, alpha_dot, omega, p)
    det = c.d22 * c.d33 - c.d23 * c.d23
    m22 = det / c.d23
    # d/dt of m22 with d23 = M L cos(alpha): d(d23)/dt = -M L sin(alpha) alpha_dot = c23.
    d23_dot = c.c23
    m22_dot = (-2.0 * c.d23 * d23_dot * c.d23 - det * d23_dot) / (c.d23 * c.d23)
    Mc = np.array([[c.d11, 0.0], [0.0, m22]])
    Cc = np.array([[c.c11, c.c13], [c.c31, 0.5 * m22_dot]])
    h0 = np.array([fd[0], c.d22 / c.d23 * (c.g3 + fd[2]) - fd[1]])
    H = np.array([[0.0, 0.0], [(c.d22 - c.d23) / c.d23 * c.c31, -c.c23 - 0.5 * m22_dot]])
    h = h0 + H @ np.array([omega, alpha_dot])
    return SubsystemForm(Mc, Cc, h)
