"""Variable-structure adaptive model-reference controller of the yaw and tilt subsystem
(eqs 36-50).

Symbols (``xi = [yaw, tilt]``, rad; all 2-vectors or 2x2):

* tracking error ``e = xi - xi_d`` (eq 25) and the reference model of
  :mod:`wip_control.core.reference_model`; ``C_m = M_d^-1 C_d``, ``K_m = M_d^-1 K_r``,
  ``K_eta = M_d^-1`` (eq 40);
* augmented matching error ``w_bar = e_ddot + C_m e_dot + K_m e + K_eta eta`` (eq 40);
* factorisation: eqs 41-42 ask for ``Lambda + Gamma = C_m`` and ``Gamma Lambda + Lambda_dot = K_m``
  with both positive definite; for the Section VI gains that Riccati-type equation has no such
  solution (it escapes). We keep ``Gamma`` constant (``gamma_z``), set ``Lambda = C_m - Gamma`` and
  feed the residual through the filter, which keeps ``w_bar = z_dot + Gamma z`` (eq 44) exact::

      eta_l_dot = -Gamma eta_l + K_eta eta + (K_m - Lambda_dot - Gamma Lambda) e

* filtered error ``z = e_dot + Lambda e + eta_l`` (eq 43);
  ``xi_r_dot = xi_d_dot - Lambda e - eta_l``
  and ``xi_r_ddot = xi_d_ddot - Lambda e_dot - Lambda_dot e - eta_l_dot`` (eq 48 with the missing
  ``-Lambda_dot e``);
* control ``tau = -Y Theta_hat - K sgn(z)`` (eqs 45-47) with row ``i`` of ``Y`` (derived from
  eq 53; eq 49 is garbled) ``sgn(z_i) [|xi_r_ddot|, |xi_dot| |xi_r_dot|, |xi| |xi_dot|, 1]``;
* update ``Theta_hat_dot = Gamma_Theta^-1 Y^T z`` (eq 50).

Gain jumps (``z_at_gain_jump``): where the reference model's gains jump (a restart of the LQR
window, ``after_tf: restart``; the switch to the algebraic gains at ``tf``; a run-time change of
``gamma_z``), ``Lambda`` jumps by ``dLambda``. The filter equation contains ``-Lambda_dot e``,
whose distributional part at the jump is ``-dLambda e delta(t - t_j)``: integrated, it shifts
``eta_l`` by ``-dLambda e`` and keeps ``z = e_dot + Lambda e + eta_l`` continuous
(``'continuous'``, :func:`shift_eta_l`), as the Lyapunov function ``U1 = z^T M z / 2``
(eqs 51-58) needs. ``'jump'`` drops it: ``eta_l`` is continuous and ``z`` jumps by
``dLambda e`` (the behaviour before the option existed). The Lambda_dot terms cancel in
``xi_r_ddot``, so the shift adds no impulse to the torque.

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

from wip_control.core.reference_model import ReferenceSample
from wip_sim.fields import check_fields, param

SWITCHING = ('sign', 'tanh', 'sat')
GAIN_JUMP = ('continuous', 'jump')
#: ``|q| |xi_dot|`` term of the regressor: the absolute ``xi`` (eq 53) or the error ``e``.
REGRESSOR_POSITION = ('absolute', 'error')


@dataclass(frozen=True)
class AdaptiveParams:
    """Gains of the adaptive controller (Section VI values as defaults).

    Parameters
    ----------
    K : (float, float)
        Diagonal of the switching gain ``K`` (eq 46), N*m. Paper: diag[40, 50].
    gamma_theta : 4 floats
        Diagonal of ``Gamma_Theta`` (eq 50). The paper prints ``diag[2, 2]`` for a 4-vector
        ``Theta``; we use 2 for every element. ``inf`` freezes that element (adaptation gain
        ``Gamma_Theta^-1 = 0``).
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
    z_at_gain_jump : str
        Where the reference-model gains jump (LQR window restart): ``'continuous'`` shifts
        ``eta_l`` so that ``z(t+) = z(t-)`` (the paper's Lyapunov argument needs a continuous
        ``z``); ``'jump'`` keeps ``eta_l`` and lets ``z`` jump by ``dLambda e`` (old behaviour).
    regressor_position : str
        ``'absolute'``: ``|xi| |xi_dot|`` as eq 53 prints it; ``'error'``: ``|e| |xi_dot|``, which
        does not grow with the heading of a vehicle that keeps turning.
    bumpless_start : bool
        At the first step set ``eta_l(0) = -(e_dot(0) + Lambda(0) e(0))`` so that ``z(0) = 0``:
        no reaching phase at ``K`` when the vehicle's rates differ from the desired ones
        (False: ``eta_l(0) = 0`` as the paper).
    """

    K: tuple[float, float] = param((40.0, 50.0), unit='N*m', length=2, lo=0.0, lo_open=True)
    gamma_theta: tuple[float, float, float, float] = param(
        (2.0, 2.0, 2.0, 2.0), unit='1', length=4, lo=0.0, lo_open=True, inf='frozen')
    theta0: tuple[float, float, float, float] = param(
        (0.27, 0.28, 0.16, 0.25), unit='1', length=4, lo=0.0)
    gamma_z: tuple[float, float] = param((0.5, 0.5), unit='1/s', length=2, lo=0.0, lo_open=True)
    switching: str = param('tanh', unit='', choices=SWITCHING)
    boundary_width: float = param(3e-3, unit='rad/s', lo=0.0)
    theta_deadzone: float = param(0.0, unit='rad/s', lo=0.0)
    theta_leakage: float = param(0.0, unit='1/s', lo=0.0)
    theta_max: float = param(math.inf, unit='1', lo=0.0, lo_open=True, inf='off')
    z_at_gain_jump: str = param('continuous', unit='', choices=GAIN_JUMP)
    regressor_position: str = param('absolute', unit='', choices=REGRESSOR_POSITION)
    bumpless_start: bool = param(False, unit='')

    def __post_init__(self) -> None:
        check_fields(self, 'adaptive')
        if self.switching != 'sign' and self.boundary_width <= 0.0:
            raise ValueError('adaptive.boundary_width must be > 0 with switching '
                             f'{self.switching!r}')


def switch(z: float, mode: str, eps: float) -> float:
    """``sgn(z)``, ``tanh(z/eps)`` or ``sat(z/eps)`` (Remark 6)."""
    if mode == 'sign':
        return 1.0 if z > 0.0 else (-1.0 if z < 0.0 else 0.0)
    if mode == 'tanh':
        return math.tanh(z / eps)
    r = z / eps
    return 1.0 if r > 1.0 else (-1.0 if r < -1.0 else r)


# Controller state vector: Theta_hat (4) then eta_l (2).
THETA = slice(0, 4)
ETA_L = slice(4, 6)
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


class ReferenceFloats(NamedTuple):
    """What the law reads of a reference-model sample, as plain floats (index 0: yaw,
    1: tilt; the 2x2 matrices row-major): ``xi_d``, its two derivatives, ``M_d``, ``K_r``,
    ``C_d``, ``C_d_dot`` and ``eta``. From a :class:`ReferenceSample` with
    :func:`reference_floats`; the controller node builds it straight from the wire array
    (:func:`wip_control.core.stack.reference_floats_from_array`), with the same values."""

    r0: float
    r1: float
    rd0: float
    rd1: float
    rdd0: float
    rdd1: float
    m00: float
    m01: float
    m10: float
    m11: float
    k00: float
    k01: float
    k10: float
    k11: float
    c00: float
    c01: float
    c10: float
    c11: float
    d00: float
    d01: float
    d10: float
    d11: float
    eta0: float
    eta1: float


def reference_floats(ref: ReferenceSample | ReferenceFloats) -> ReferenceFloats:
    """``ref`` as :class:`ReferenceFloats` (returned as it is if it already is one)."""
    if isinstance(ref, ReferenceFloats):
        return ref
    return ReferenceFloats(*ref.xi_d.tolist(), *ref.xi_d_dot.tolist(),
                           *ref.xi_d_ddot.tolist(), *ref.M_d.ravel().tolist(),
                           *ref.K_r.ravel().tolist(), *ref.C_d.ravel().tolist(),
                           *ref.C_d_dot.ravel().tolist(), *ref.eta.tolist())


def lambda_of(ref: ReferenceSample | ReferenceFloats,
              gamma_z: tuple[float, float]) -> tuple[float, ...]:
    """``Lambda = M_d^-1 C_d - Gamma`` and ``Lambda_dot = M_d^-1 C_d_dot``, row-major: 8 floats
    ``(L00, L01, L10, L11, Ld00, Ld01, Ld10, Ld11)``."""
    f = reference_floats(ref)
    m00, m01, m10, m11 = f.m00, f.m01, f.m10, f.m11
    det = m00 * m11 - m01 * m10
    i00, i01, i10, i11 = m11 / det, -m01 / det, -m10 / det, m00 / det
    c00, c01, c10, c11 = f.c00, f.c01, f.c10, f.c11
    d00, d01, d10, d11 = f.d00, f.d01, f.d10, f.d11
    g0, g1 = gamma_z
    return (i00 * c00 + i01 * c10 - g0, i00 * c01 + i01 * c11,
            i10 * c00 + i11 * c10, i10 * c01 + i11 * c11 - g1,
            i00 * d00 + i01 * d10, i00 * d01 + i01 * d11,
            i10 * d00 + i11 * d10, i10 * d01 + i11 * d11)


def shift_eta_l(eta_l: tuple[float, float], d_lambda: tuple[float, float, float, float],
                e: tuple[float, float]) -> tuple[float, float]:
    """``eta_l - dLambda e``: the ``eta_l`` after a jump ``dLambda`` (row-major 2x2) of
    ``Lambda`` at tracking error ``e``, so that ``z = e_dot + Lambda e + eta_l`` is unchanged."""
    return (eta_l[0] - (d_lambda[0] * e[0] + d_lambda[1] * e[1]),
            eta_l[1] - (d_lambda[2] * e[0] + d_lambda[3] * e[1]))


def control_law(state: np.ndarray, xi: np.ndarray, xi_dot: np.ndarray,
                ref: ReferenceSample | ReferenceFloats, p: AdaptiveParams) -> AdaptiveOutput:
    """Evaluate eqs 40-50 at one instant (pure: returns the state derivative, mutates nothing).

    Parameters
    ----------
    state : ndarray (6,)
        ``[Theta_hat (4), eta_l (2)]``.
    xi, xi_dot : ndarray (2,)
        Measured ``[yaw, tilt]`` (rad) and their rates (rad/s).
    ref : ReferenceSample or ReferenceFloats
        Reference model at the same instant.
    """
    # Plain-float 2x2 algebra: several times faster than NumPy at this size (DESIGN.md).
    th0, th1, th2, th3, el0, el1 = state.tolist()
    (r0, r1, rd0, rd1, rdd0, rdd1, m00, m01, m10, m11, k00, k01, k10, k11, c00, c01, c10, c11,
     d00, d01, d10, d11, eta0, eta1) = reference_floats(ref)
    det = m00 * m11 - m01 * m10
    i00, i01, i10, i11 = m11 / det, -m01 / det, -m10 / det, m00 / det  # M_d^-1
    g0, g1 = p.gamma_z
    # C_m = M_d^-1 C_d, K_m = M_d^-1 K_r, Lambda = C_m - Gamma, Lambda_dot = M_d^-1 C_d_dot.
    L00 = i00 * c00 + i01 * c10 - g0
    L01 = i00 * c01 + i01 * c11
    L10 = i10 * c00 + i11 * c10
    L11 = i10 * c01 + i11 * c11 - g1
    Km00 = i00 * k00 + i01 * k10
    Km01 = i00 * k01 + i01 * k11
    Km10 = i10 * k00 + i11 * k10
    Km11 = i10 * k01 + i11 * k11
    Ld00 = i00 * d00 + i01 * d10
    Ld01 = i00 * d01 + i01 * d11
    Ld10 = i10 * d00 + i11 * d10
    Ld11 = i10 * d01 + i11 * d11
    x0, x1 = float(xi[0]), float(xi[1])
    xd0, xd1 = float(xi_dot[0]), float(xi_dot[1])
    e0, e1 = x0 - r0, x1 - r1
    ed0, ed1 = xd0 - rd0, xd1 - rd1
    # Residual gain R = K_m - Lambda_dot - Gamma Lambda.
    R00 = Km00 - Ld00 - g0 * L00
    R01 = Km01 - Ld01 - g0 * L01
    R10 = Km10 - Ld10 - g1 * L10
    R11 = Km11 - Ld11 - g1 * L11
    eld0 = -g0 * el0 + i00 * eta0 + i01 * eta1 + R00 * e0 + R01 * e1
    eld1 = -g1 * el1 + i10 * eta0 + i11 * eta1 + R10 * e0 + R11 * e1
    Le0 = L00 * e0 + L01 * e1
    Le1 = L10 * e0 + L11 * e1
    z0 = ed0 + Le0 + el0
    z1 = ed1 + Le1 + el1
    xr_d0 = rd0 - Le0 - el0
    xr_d1 = rd1 - Le1 - el1
    xr_dd0 = rdd0 - (L00 * ed0 + L01 * ed1) - (Ld00 * e0 + Ld01 * e1) - eld0
    xr_dd1 = rdd1 - (L10 * ed0 + L11 * ed1) - (Ld10 * e0 + Ld11 * e1) - eld1
    n_xi_dot = math.hypot(xd0, xd1)
    phi0 = math.hypot(xr_dd0, xr_dd1)
    phi1 = n_xi_dot * math.hypot(xr_d0, xr_d1)
    # eq 53 uses |xi|: the absolute yaw grows without bound on a vehicle that keeps turning;
    # 'error' uses |e| (yaw-invariant: the same law after any heading).
    phi2 = (math.hypot(e0, e1) if p.regressor_position == 'error'
            else math.hypot(x0, x1)) * n_xi_dot
    phi3 = 1.0
    sig0 = switch(z0, p.switching, p.boundary_width)
    sig1 = switch(z1, p.switching, p.boundary_width)
    gain = phi0 * th0 + phi1 * th1 + phi2 * th2 + phi3 * th3
    K0, K1 = p.K
    tau0 = -sig0 * (gain + K0)  # -Y Theta_hat - K sgn(z)
    tau1_ = -sig1 * (gain + K1)
    # Theta_hat_dot = Gamma_Theta^-1 Y^T z, with Y^T z = phi * sum_i sig_i z_i.
    yz = sig0 * z0 + sig1 * z1
    gt = p.gamma_theta
    theta_dot = [phi0 * yz / gt[0], phi1 * yz / gt[1], phi2 * yz / gt[2], phi3 * yz / gt[3]]
    theta_hat = [th0, th1, th2, th3]
    if p.theta_deadzone > 0.0 and max(abs(z0), abs(z1)) < p.theta_deadzone:
        theta_dot = [0.0, 0.0, 0.0, 0.0]
    if p.theta_leakage > 0.0:
        theta_dot = [d - p.theta_leakage * (th - t0)
                     for d, th, t0 in zip(theta_dot, theta_hat, p.theta0)]
    if math.isfinite(p.theta_max):
        theta_dot = [0.0 if (th >= p.theta_max and d > 0.0) else d
                     for d, th in zip(theta_dot, theta_hat)]
    return AdaptiveOutput(np.array([tau0, tau1_]), tau0, -tau1_, np.array([z0, z1]),
                          np.array([e0, e1]), np.array(theta_hat), np.array([el0, el1]),
                          np.array(theta_dot + [eld0, eld1]))


class AdaptiveController:
    """Sampled form of :func:`control_law`: one call per control period.

    The internal state advances by explicit Euler over the interval since the previous call,
    using the derivative computed then (the inputs are held over the period, as in the plant's
    zero-order hold). ``w_bar`` is estimated by a backward difference of ``z`` (eq 44).

    With ``z_at_gain_jump='continuous'`` the change of ``Lambda`` between two samples that its
    derivative does not explain, ``Lambda_k - (Lambda_{k-1} + dt Lambda_dot_{k-1})``, is treated
    as a jump (:func:`shift_eta_l`): at a window restart that is the jump itself, with constant
    gains it is exactly zero, on smooth time-varying gains it is O(dt^2) per sample.
    """

    def __init__(self, params: AdaptiveParams) -> None:
        self.params = params
        self.state = initial_state(params)
        self._t_prev: float | None = None
        self._dot_prev = np.zeros(STATE_SIZE)
        self._z_prev = np.zeros(2)
        self._lambda_prev: tuple[float, ...] | None = None
        self.w_bar = np.zeros(2)

    def step(self, t: float, xi: np.ndarray, xi_dot: np.ndarray,
             ref: ReferenceSample | ReferenceFloats) -> AdaptiveOutput:
        """Advance to time ``t`` (s) and evaluate the law there."""
        ref = reference_floats(ref)
        dt = 0.0
        if self._t_prev is not None:
            dt = t - self._t_prev
            if dt < 0.0:
                raise ValueError(f'time went backwards: {t} < {self._t_prev}')
            self.state = self.state + dt * self._dot_prev
            if math.isfinite(self.params.theta_max):
                self.state[THETA] = np.minimum(self.state[THETA], self.params.theta_max)
        bumpless = self._t_prev is None and self.params.bumpless_start
        continuous = self.params.z_at_gain_jump == 'continuous'
        if bumpless or continuous:
            lam = lambda_of(ref, self.params.gamma_z)
            e = (float(xi[0]) - ref.r0, float(xi[1]) - ref.r1)
        if bumpless:  # eta_l(0) = -(e_dot + Lambda e): z(0) = 0
            ed0 = float(xi_dot[0]) - ref.rd0
            ed1 = float(xi_dot[1]) - ref.rd1
            self.state[ETA_L] = (-(ed0 + lam[0] * e[0] + lam[1] * e[1]),
                                 -(ed1 + lam[2] * e[0] + lam[3] * e[1]))
        if continuous:
            prev = self._lambda_prev
            if prev is not None:
                jump = (lam[0] - prev[0] - dt * prev[4], lam[1] - prev[1] - dt * prev[5],
                        lam[2] - prev[2] - dt * prev[6], lam[3] - prev[3] - dt * prev[7])
                if any(jump):
                    el = self.state[ETA_L]
                    self.state[ETA_L] = shift_eta_l((float(el[0]), float(el[1])), jump, e)
            self._lambda_prev = lam
        out = control_law(self.state, xi, xi_dot, ref, self.params)
        if dt > 0.0:  # (z - z_prev) / dt + Gamma z, element by element
            (z0, z1), (p0, p1) = out.z.tolist(), self._z_prev.tolist()
            g0, g1 = self.params.gamma_z
            self.w_bar = np.array([(z0 - p0) / dt + g0 * z0, (z1 - p1) / dt + g1 * z1])
        self._t_prev = t
        self._dot_prev = out.state_dot
        self._z_prev = out.z
        return out
