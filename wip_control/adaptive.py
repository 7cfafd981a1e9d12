"""Variable-structure adaptive model-reference controller of the yaw and tilt subsystem
(eqs 36-50).

Symbols (``xi = [yaw, tilt]``, rad; all 2-vectors or 2x2):

* tracking error ``e = xi - xi_d`` (eq 25) and the reference model of
  :mod:`wip_control.reference_model`; ``C_m = M_d^-1 C_d``, ``K_m = M_d^-1 K_r``,
  ``K_eta = M_d^-1`` (eq 40);
* augmented matching error ``w_bar = e_ddot + C_m e_dot + K_m e + K_eta eta`` (eq 40);
* factorisation: eqs 41-42 ask for ``Lambda + Gamma = C_m`` and ``Gamma Lambda + Lambda_dot = K_m``
  with both positive definite; for the Section VI gains that Riccati-type equation has no such
  solution (it escapes). We keep ``Gamma`` constant (``gamma_z``), set ``Lambda = C_m - Gamma`` and
  feed the residual through the filter, which keeps ``w_bar = z_dot + Gamma z`` (eq 44) exact::

      eta_l_dot = -Gamma eta_l + K_eta eta + (K_m - Lambda_dot - Gamma Lambda) e

* filtered error ``z = e_dot + Lambda e + eta_l`` (eq 43); ``xi_r_dot = xi_d_dot - Lambda e - eta_l``
  and ``xi_r_ddot = xi_d_ddot - Lambda e_dot - Lambda_dot e - eta_l_dot`` (eq 48 with the missing
  ``-Lambda_dot e``);
* control ``tau = -Y Theta_hat - K sgn(z)`` (eqs 45-47) with row ``i`` of ``Y`` (derived from
  eq 53; eq 49 is garbled) ``sgn(z_i) [|xi_r_ddot|, |xi_dot| |xi_r_dot|, |xi| |xi_dot|, 1]``;
* update ``Theta_hat_dot = Gamma_Theta^-1 Y^T z`` (eq 50).

``tau`` is the input of eq 22, ``[tau1, -tau2]``. Remark 6: ``sgn`` may be replaced by
``tanh(z / eps)`` or ``sat(z / eps)``; ``eps`` is ``boundary_width``. Optional robustness
modifications, all off in the paper configuration: a dead zone on the update (``|z| <
theta_deadzone``), a leakage towards the initial estimate and an upper bound (projection).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import NamedTuple

import numpy as np

from wip_control.reference_model import ReferenceSample

SWITCHING = ('sign', 'tanh', 'sat')


def _vector(name: str, value: object, n: int, minimum: float, strict: bool) -> tuple:
    if not isinstance(value, (list, tuple)) or len(value) != n:
        raise ValueError(f'{name} must be a list of {n} numbers, got {value!r}')
    out = []
    for i, v in enumerate(value):
        if not isinstance(v, (int, float)) or isinstance(v, bool) or math.isnan(v):
            raise ValueError(f'{name}[{i}] must be a number, got {v!r}')
        if (strict and v <= minimum) or (not strict and v < minimum):
            raise ValueError(f'{name}[{i}] must be {">" if strict else ">="} {minimum}, '
                             f'got {v!r}')
        out.append(float(v))
    return tuple(out)


@dataclass(frozen=True)
class AdaptiveParams:
    """Gains of the adaptive controller (Section VI values as defaults).

    Parameters
    ----------
    K : (float, float)
        Diagonal of the switching gain ``K`` (eq 46), N*m. Paper: diag[40, 50].
    gamma_theta : 4 floats
        Diagonal of ``Gamma_Theta`` (eq 50). The paper prints ``diag[2, 2]`` for a 4-vector
        ``Theta``; we use 2 for every element.
    theta0 : 4 floats
        Initial ``Theta_hat``. Paper: [0.27, 0.28, 0.16, 0.25].
    gamma_z : (float, float)
        Constant ``Gamma`` of the ``eta_l`` filter and of ``w_bar = z_dot + Gamma z``, 1/s.
    switching : str
        ``'sign'`` (eq 46 literal), ``'tanh'`` or ``'sat'`` (Remark 6).
    boundary_width : float
        ``eps`` of ``tanh(z/eps)`` / ``sat(z/eps)``, rad/s.
    theta_deadzone : float
        No adaptation while ``|z|_inf < theta_deadzone`` (0: off).
    theta_leakage : float
        ``-theta_leakage (Theta_hat - theta0)`` added to the update, 1/s (0: off).
    theta_max : float
        Upper bound of every ``Theta_hat`` element (inf: off).
    """

    K: tuple[float, float] = (40.0, 50.0)
    gamma_theta: tuple[float, float, float, float] = (2.0, 2.0, 2.0, 2.0)
    theta0: tuple[float, float, float, float] = (0.27, 0.28, 0.16, 0.25)
    gamma_z: tuple[float, float] = (0.5, 0.5)
    switching: str = 'tanh'
    boundary_width: float = 3e-3
    theta_deadzone: float = 0.0
    theta_leakage: float = 0.0
    theta_max: float = math.inf

    def __post_init__(self) -> None:
        object.__setattr__(self, 'K', _vector('adaptive.K', self.K, 2, 0.0, True))
        object.__setattr__(self, 'gamma_theta',
                           _vector('adaptive.gamma_theta', self.gamma_theta, 4, 0.0, True))
        object.__setattr__(self, 'theta0', _vector('adaptive.theta0', self.theta0, 4, 0.0, False))
        object.__setattr__(self, 'gamma_z', _vector('adaptive.gamma_z', self.gamma_z, 2, 0.0, True))
        if self.switching not in SWITCHING:
            raise ValueError(f'adaptive.switching must be one of {SWITCHING}, '
                             f'got {self.switching!r}')
        for name in ('boundary_width', 'theta_deadzone', 'theta_leakage'):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0.0:
                raise ValueError(f'adaptive.{name} must be finite and >= 0, got {v!r}')
        if self.switching != 'sign' and self.boundary_width <= 0.0:
            raise ValueError('adaptive.boundary_width must be > 0 with switching '
                             f'{self.switching!r}')
        if not isinstance(self.theta_max, (int, float)) or math.isnan(self.theta_max) \
                or self.theta_max <= 0.0:
            raise ValueError(f'adaptive.theta_max must be > 0, got {self.theta_max!r}')


def switch(z: float, mode: str, eps: float) -> float:
    """``sgn(z)``, ``tanh(z/eps)`` or ``sat(z/eps)`` (Remark 6)."""
    if mode == 'sign':
        return 1.0 if z > 0.0 else (-1.0 if z < 0.0 else 0.0)
    if mode == 'tanh':
        return math.tanh(z / eps)
    r = z / eps
    return 1.0 if r > 1.0 else (-1.0 if r < -1.0 else r)


# Controller state vector: Theta_hat (4) then eta_l (2).
STATE_SIZE = 6


class AdaptiveOutput(NamedTuple):
    """One evaluation of the control law."""

    tau: np.ndarray        # [tau1, -tau2]: input of eq 22
    tau1: float            # yaw moment, N*m
    tau2: float            # forward force, N
    z: np.ndarray          # filtered matching error (eq 43), rad/s
    e: np.ndarray          # tracking error (eq 25), rad
    theta_hat: np.ndarray  # current estimate
    eta_l: np.ndarray
    state_dot: np.ndarray  # [Theta_hat_dot, eta_l_dot]


def initial_state(p: AdaptiveParams) -> np.ndarray:
    """``[Theta_hat(0), eta_l(0)] = [theta0, 0, 0]``."""
    return np.concatenate([np.asarray(p.theta0, dtype=float), np.zeros(2)])


def control_law(state: np.ndarray, xi: np.ndarray, xi_dot: np.ndarray, ref: ReferenceSample,
                p: AdaptiveParams) -> AdaptiveOutput:
    """Evaluate eqs 40-50 at one instant (pure: returns the state derivative, mutates nothing).

    Parameters
    ----------
    state : ndarray (6,)
        ``[Theta_hat (4), eta_l (2)]``.
    xi, xi_dot : ndarray (2,)
        Measured ``[yaw, tilt]`` (rad) and their rates (rad/s).
    ref : ReferenceSample
        Reference model at the same instant.
    """
    theta_hat = state[:4]
    eta_l = state[4:6]
    Md_inv = np.linalg.inv(ref.M_d)
    C_m = Md_inv @ ref.C_d
    K_m = Md_inv @ ref.K_r
    Gamma = np.diag(p.gamma_z)
    Lam = C_m - Gamma
    Lam_dot = Md_inv @ ref.C_d_dot
    e = xi - ref.xi_d
    e_dot = xi_dot - ref.xi_d_dot
    eta_l_dot = -Gamma @ eta_l + Md_inv @ ref.eta + (K_m - Lam_dot - Gamma @ Lam) @ e
    z = e_dot + Lam @ e + eta_l
    xi_r_dot = ref.xi_d_dot - Lam @ e - eta_l
    xi_r_ddot = ref.xi_d_ddot - Lam @ e_dot - Lam_dot @ e - eta_l_dot
    n_xi_dot = math.hypot(xi_dot[0], xi_dot[1])
    phi = np.array([math.hypot(xi_r_ddot[0], xi_r_ddot[1]),
                    n_xi_dot * math.hypot(xi_r_dot[0], xi_r_dot[1]),
                    math.hypot(xi[0], xi[1]) * n_xi_dot,
                    1.0])
    sig = np.array([switch(z[0], p.switching, p.boundary_width),
                    switch(z[1], p.switching, p.boundary_width)])
    gain = float(phi @ theta_hat)
    tau = -sig * gain - np.asarray(p.K) * sig  # -Y Theta_hat - K sgn(z)
    # Theta_hat_dot = Gamma_Theta^-1 Y^T z, with Y^T z = phi * sum_i sig_i z_i.
    theta_dot = phi * float(sig @ z) / np.asarray(p.gamma_theta)
    if p.theta_deadzone > 0.0 and max(abs(z[0]), abs(z[1])) < p.theta_deadzone:
        theta_dot = np.zeros(4)
    if p.theta_leakage > 0.0:
        theta_dot = theta_dot - p.theta_leakage * (theta_hat - np.asarray(p.theta0))
    if math.isfinite(p.theta_max):
        theta_dot = np.where((theta_hat >= p.theta_max) & (theta_dot > 0.0), 0.0, theta_dot)
    return AdaptiveOutput(tau, float(tau[0]), float(-tau[1]), z, e, theta_hat.copy(),
                          eta_l.copy(), np.concatenate([theta_dot, eta_l_dot]))


class AdaptiveController:
    """Sampled form of :func:`control_law`: one call per control period.

    The internal state advances by explicit Euler over the interval since the previous call,
    using the derivative computed then (the inputs are held over the period, as in the plant's
    zero-order hold). ``w_bar`` is estimated by a backward difference of ``z`` (eq 44).
    """

    def __init__(self, params: AdaptiveParams) -> None:
        self.params = params
        self.state = initial_state(params)
        self._t_prev: float | None = None
        self._dot_prev = np.zeros(STATE_SIZE)
        self._z_prev = np.zeros(2)
        self.w_bar = np.zeros(2)

    def step(self, t: float, xi: np.ndarray, xi_dot: np.ndarray,
             ref: ReferenceSample) -> AdaptiveOutput:
        """Advance to time ``t`` (s) and evaluate the law there."""
        dt = 0.0
        if self._t_prev is not None:
            dt = t - self._t_prev
            if dt < 0.0:
                raise ValueError(f'time went backwards: {t} < {self._t_prev}')
            self.state = self.state + dt * self._dot_prev
            if math.isfinite(self.params.theta_max):
                self.state[:4] = np.minimum(self.state[:4], self.params.theta_max)
        out = control_law(self.state, xi, xi_dot, ref, self.params)
        if dt > 0.0:
            self.w_bar = (out.z - self._z_prev) / dt + np.asarray(self.params.gamma_z) * out.z
        self._t_prev = t
        self._dot_prev = out.state_dot
        self._z_prev = out.z
        return out
