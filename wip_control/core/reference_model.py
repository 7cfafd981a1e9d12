"""Finite-horizon LQR reference model for the yaw and tilt subsystem (eqs 23-37).

The impedance model (eq 23, with ``M_r = M_d`` and ``C_r = C_d`` as eq 32 implies)::

    M_d xi_ddot + C_d(t) xi_dot + K_r(t) xi = -F_eta(t)

is the LQR-optimal motion of the double integrator ``xi_bar_dot = A xi_bar + B u`` (eqs 26-28,
``xi_bar = [xi, xi_dot]``, ``u = xi_ddot``) for the cost (eq 31)::

    int_{t0}^{tf} (xi_bar - xi_bar_d)^T Q_bar (xi_bar - xi_bar_d) + u^T M_d u dt

``P(t)`` solves the Riccati equation (eq 33, ``P(tf) = 0``) and ``[K_r, C_d] = B^T P`` (eq 35).
``Q_bar = diag(q, q_rate)``; the paper has ``q_rate = 0`` (eq 30), a positive ``q_rate`` makes the
model overdamped (needs ``q_rate >= 2 sqrt(q M_d)`` per channel in the algebraic limit).

Corrections (README, reproduction section): the costate derivation gives
``-s_dot = (A - B M_d^-1 B^T P)^T s - Q_bar xi_bar_d`` (eq 34 prints ``+`` and ``g`` for ``s``), so
that the model tracks ``+xi_d``; ``F_eta = B^T s``; eq 37 reads
``eta = F_eta + M_d xi_d_ddot + C_d xi_d_dot + K_r xi_d``.

Causal prediction of ``xi_d``: ``s(t)`` needs ``xi_d`` over ``[t, tf]`` but the tilt reference is
generated online. We extrapolate the current rate, ``xi_d(tau) = xi_d(t) + xi_d_dot(t) (tau - t)``
(exact for the yaw ramp of Section VI). That prediction is the output of the exosystem
``w_dot = A w`` with ``w = xi_bar_d``, so ``s(t) = N(t) xi_bar_d(t)`` with::

    -N_dot = (A - B M_d^-1 B^T P)^T N + N A - Q_bar,   N(tf) = 0

solved once with ``P``. What happens after ``tf`` is a named choice (``after_tf``): ``zero``
(``P = N = 0`` continued: no stiffness, no damping), ``restart`` (the horizon restarts every
``tf - t0``), ``algebraic`` (the infinite-horizon limit from ``solve_continuous_are``).
``horizon_mode='receding'`` uses the fixed-length receding horizon instead, whose gain is the
constant ``P(t0)``; ``'algebraic'`` uses the ARE solution throughout.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
from typing import NamedTuple

import numpy as np

from wip_sim.fields import check_fields, check_number, param

HORIZON_MODES = ('finite', 'receding', 'algebraic')
AFTER_TF = ('zero', 'restart', 'algebraic')


@dataclass(frozen=True)
class LQRParams:
    """Reference-model design (Section VI: ``Q = diag[5, 10]``, ``M_d = diag[15, 15]``, tf 3 s).

    Parameters
    ----------
    q : (float, float)
        Diagonal of ``Q`` on the yaw and tilt errors (eq 27), 1/rad^2 (cost units).
    q_rate : (float, float)
        Diagonal weight on the rate errors (0 in the paper, eq 30).
    M_d : (float, float)
        Diagonal desired inertia ``M_d`` (= ``M_r``), kg*m^2.
    t0, tf : float
        Horizon of the performance index (eq 24), s.
    horizon_mode : str
        One of ``HORIZON_MODES``.
    after_tf : str
        One of ``AFTER_TF`` (used with ``horizon_mode='finite'``).
    grid_step : float
        Spacing of the table of ``P`` and ``N`` (cubic Hermite interpolation in between), s.
    """

    q: tuple[float, float] = param((5.0, 10.0), unit='1/rad^2', length=2, lo=0.0, lo_open=True)
    q_rate: tuple[float, float] = param((0.0, 0.0), unit='s^2/rad^2', length=2, lo=0.0)
    M_d: tuple[float, float] = param((15.0, 15.0), unit='kg*m^2', length=2, lo=0.0,
                                     lo_open=True)
    t0: float = param(0.0, unit='s')
    tf: float = param(3.0, unit='s')
    horizon_mode: str = param('finite', unit='', choices=HORIZON_MODES)
    after_tf: str = param('restart', unit='', choices=AFTER_TF)
    grid_step: float = param(1e-3, unit='s', lo=0.0, lo_open=True)

    def __post_init__(self) -> None:
        check_fields(self, 'lqr')
        check_number('lqr.tf - lqr.t0', self.tf - self.t0, lo=0.0, lo_open=True)


class ReferenceSample(NamedTuple):
    """Reference model at one instant: desired trajectory, gains and virtual force."""

    xi_d: np.ndarray        # [yaw_d, tilt_d], rad
    xi_d_dot: np.ndarray    # rad/s
    xi_d_ddot: np.ndarray   # rad/s^2
    M_d: np.ndarray         # 2x2
    K_r: np.ndarray         # 2x2
    C_d: np.ndarray         # 2x2
    C_d_dot: np.ndarray     # 2x2, time derivative of C_d
    F_eta: np.ndarray       # 2, virtual force B^T s (eq 35)
    eta: np.ndarray         # 2, eq 37


A4 = np.block([[np.zeros((2, 2)), np.eye(2)], [np.zeros((2, 2)), np.zeros((2, 2))]])
B4 = np.vstack([np.zeros((2, 2)), np.eye(2)])


def problem_matrices(p: LQRParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(Q_bar, M_d, M_d^-1)`` of eqs 30-31."""
    Qbar = np.diag([p.q[0], p.q[1], p.q_rate[0], p.q_rate[1]])
    Md = np.diag(p.M_d)
    return Qbar, Md, np.linalg.inv(Md)


def riccati_rhs(P: np.ndarray, Qbar: np.ndarray, Md_inv: np.ndarray) -> np.ndarray:
    """``P_dot`` from eq 33: ``-(P A + A^T P - P B M_d^-1 B^T P + Q_bar)``."""
    S = B4 @ Md_inv @ B4.T
    return -(P @ A4 + A4.T @ P - P @ S @ P + Qbar)


def feedforward_rhs(P: np.ndarray, N: np.ndarray, Qbar: np.ndarray,
                    Md_inv: np.ndarray) -> np.ndarray:
    """``N_dot`` from ``-N_dot = (A - B M_d^-1 B^T P)^T N + N A - Q_bar``."""
    Acl = A4 - B4 @ Md_inv @ B4.T @ P
    return -(Acl.T @ N + N @ A4 - Qbar)


def algebraic_solution(p: LQRParams) -> tuple[np.ndarray, np.ndarray]:
    """Infinite-horizon limits ``(P_inf, N_inf)``: the ARE and ``Acl^T N + N A = Q_bar``."""
    # Imported here: a process that never solves this does not load SciPy.
    from scipy.linalg import solve_continuous_are, solve_sylvester

    Qbar, Md, Md_inv = problem_matrices(p)
    P = solve_continuous_are(A4, B4, Qbar, Md)
    Acl = A4 - B4 @ Md_inv @ B4.T @ P
    N = solve_sylvester(Acl.T, A4, Qbar)
    return P, N


def solve_backward(p: LQRParams, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``P(t)`` and ``N(t)`` on ``times`` within ``[t0, tf]`` (arrays of shape (n, 4, 4)).

    Integrates eqs 33-34 backwards from ``tf`` in the reversed time ``r = tf - t`` with
    ``solve_ivp`` (DOP853, dense output, rtol 1e-10).
    """
    # Imported here: a process that never solves this does not load SciPy.
    from scipy.integrate import solve_ivp

    Qbar, _, Md_inv = problem_matrices(p)

    def rhs(r: float, y: np.ndarray) -> np.ndarray:
        P = y[:16].reshape(4, 4)
        N = y[16:].reshape(4, 4)
        # d/dr = -d/dt.
        return -np.concatenate([riccati_rhs(P, Qbar, Md_inv).ravel(),
                                feedforward_rhs(P, N, Qbar, Md_inv).ravel()])

    horizon = p.tf - p.t0
    sol = solve_ivp(rhs, (0.0, horizon), np.zeros(32), method='DOP853', rtol=1e-10,
                    atol=1e-12, dense_output=True)
    if not sol.success:
        raise RuntimeError(f'Riccati integration failed: {sol.message}')
    r = np.clip(p.tf - np.asarray(times, dtype=float), 0.0, horizon)
    y = sol.sol(r).T
    P = y[:, :16].reshape(-1, 4, 4)
    N = y[:, 16:].reshape(-1, 4, 4)
    return 0.5 * (P + np.transpose(P, (0, 2, 1))), N


# Layout of the tabulated gain vector: K_r (4), C_d (4), C_d_dot (4), G = B^T N (8).
_KR, _CD, _CDD, _G = slice(0, 4), slice(4, 8), slice(8, 12), slice(12, 20)
_NVAL = 20


def _gain_vector(P: np.ndarray, N: np.ndarray, Pdot: np.ndarray,
                 Ndot: np.ndarray, Pddot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Values and time derivatives of the tabulated quantities at one instant."""
    val = np.concatenate([P[2:, :2].ravel(), P[2:, 2:].ravel(), Pdot[2:, 2:].ravel(),
                          N[2:, :].ravel()])
    der = np.concatenate([Pdot[2:, :2].ravel(), Pdot[2:, 2:].ravel(), Pddot[2:, 2:].ravel(),
                          Ndot[2:, :].ravel()])
    return val, der


class LQRReferenceModel:
    """Time-varying reference model: gains ``K_r(t)``, ``C_d(t)``, ``F_eta(t)`` and ``eta``.

    The Riccati and feed-forward equations are solved once at construction and tabulated;
    :meth:`sample` costs a table lookup and a cubic Hermite interpolation.
    """

    def __init__(self, params: LQRParams) -> None:
        self.params = params
        self._Qbar, self._Md, self._Md_inv = problem_matrices(params)
        self._Md_list = self._Md.tolist()
        self._horizon = params.tf - params.t0
        n = max(2, int(math.ceil(self._horizon / params.grid_step)) + 1)
        self._grid = np.linspace(params.t0, params.tf, n)
        self._h = self._grid[1] - self._grid[0]
        P, N = solve_backward(params, self._grid)
        S = B4 @ self._Md_inv @ B4.T
        Acl = A4 - S @ P  # (n, 4, 4)
        Pdot = -(P @ A4 + A4.T @ P - P @ S @ P + self._Qbar)
        Ndot = -(np.transpose(Acl, (0, 2, 1)) @ N + N @ A4 - self._Qbar)
        Pddot = -(Pdot @ A4 + A4.T @ Pdot - Pdot @ S @ P - P @ S @ Pdot)
        vals = np.concatenate([P[:, 2:, :2].reshape(n, 4), P[:, 2:, 2:].reshape(n, 4),
                               Pdot[:, 2:, 2:].reshape(n, 4), N[:, 2:, :].reshape(n, 8)], axis=1)
        ders = np.concatenate([Pdot[:, 2:, :2].reshape(n, 4), Pdot[:, 2:, 2:].reshape(n, 4),
                               Pddot[:, 2:, 2:].reshape(n, 4), Ndot[:, 2:, :].reshape(n, 8)],
                              axis=1)
        self._vals = vals
        self._ders = ders * self._h  # scaled for the unit-interval Hermite basis
        P_inf, N_inf = algebraic_solution(params)
        zero = np.zeros((4, 4))
        self._algebraic, _ = _gain_vector(P_inf, N_inf, zero, zero, zero)
        self._start = vals[0].copy()
        self._start[_CDD] = 0.0  # receding horizon: constant gains

    def gain_vector(self, t: float) -> np.ndarray:
        """Tabulated quantities at time ``t`` under the configured horizon policy."""
        p = self.params
        if p.horizon_mode == 'algebraic':
            return self._algebraic
        if p.horizon_mode == 'receding':
            return self._start
        if t < p.t0:
            return self._vals[0]
        if t > p.tf:
            if p.after_tf == 'zero':
                return np.zeros(_NVAL)
            if p.after_tf == 'algebraic':
                return self._algebraic
            t = p.t0 + math.fmod(t - p.t0, self._horizon)  # restart
        u = (t - p.t0) / self._h
        i = min(int(u), len(self._grid) - 2)
        s = u - i
        s2 = s * s
        s3 = s2 * s
        h00 = 2.0 * s3 - 3.0 * s2 + 1.0
        h10 = s3 - 2.0 * s2 + s
        h01 = -2.0 * s3 + 3.0 * s2
        h11 = s3 - s2
        return (h00 * self._vals[i] + h10 * self._ders[i] + h01 * self._vals[i + 1]
                + h11 * self._ders[i + 1])

    def window_index(self, t: float) -> int:
        """Index of the stretch of smooth gains that ``t`` belongs to under the horizon policy:
        it changes exactly where :meth:`gain_vector` jumps (a window restart, or the switch to
        the algebraic gains at ``tf``; with ``after_tf='zero'`` the gains reach 0 continuously,
        since ``P(tf) = 0``)."""
        p = self.params
        if p.horizon_mode != 'finite' or t <= p.tf or p.after_tf == 'zero':
            return 0
        if p.after_tf == 'algebraic':
            return 1
        r = math.fmod(t - p.t0, self._horizon)  # as in gain_vector
        return int(round((t - p.t0 - r) / self._horizon))

    def damping_jump(self, t_a: float, t_b: float) -> np.ndarray | None:
        """Jump ``C_d(after) - C_d(before)`` (2x2) of the damping gain if a window boundary
        lies between ``t_a`` and ``t_b`` (``window_index`` differs), else None."""
        if self.window_index(t_a) == self.window_index(t_b):
            return None
        before = self._vals[-1][_CD]  # the end of a window
        after = self._algebraic[_CD] if self.params.after_tf == 'algebraic' else self._vals[0][_CD]
        return (after - before).reshape(2, 2)

    def _sample_floats(self, t: float, xi_d: Sequence[float], xi_d_dot: Sequence[float],
                       xi_d_ddot: Sequence[float]) -> tuple[list[float], list[float]]:
        """``(g, values)``: the gain vector at ``t`` as floats, and ``[y0, y1, yd0, yd1, ydd0,
        ydd1, f0, f1, eta0, eta1]`` (the inputs as floats, ``F_eta`` and ``eta``)."""
        g = self.gain_vector(t).tolist()
        k00, k01, k10, k11, c00, c01, c10, c11 = g[:8]
        G = g[_G]
        y0, y1 = float(xi_d[0]), float(xi_d[1])
        yd0, yd1 = float(xi_d_dot[0]), float(xi_d_dot[1])
        ydd0, ydd1 = float(xi_d_ddot[0]), float(xi_d_ddot[1])
        # F_eta = B^T N xi_bar_d (plain floats: faster than NumPy for 2x4).
        f0 = G[0] * y0 + G[1] * y1 + G[2] * yd0 + G[3] * yd1
        f1 = G[4] * y0 + G[5] * y1 + G[6] * yd0 + G[7] * yd1
        (m00, m01), (m10, m11) = self._Md_list
        eta0 = f0 + m00 * ydd0 + m01 * ydd1 + c00 * yd0 + c01 * yd1 + k00 * y0 + k01 * y1
        eta1 = f1 + m10 * ydd0 + m11 * ydd1 + c10 * yd0 + c11 * yd1 + k10 * y0 + k11 * y1
        return g, [y0, y1, yd0, yd1, ydd0, ydd1, f0, f1, eta0, eta1]

    def sample(self, t: float, xi_d: Sequence[float], xi_d_dot: Sequence[float],
               xi_d_ddot: Sequence[float]) -> ReferenceSample:
        """Reference model at ``t`` for the desired ``xi_d`` and its derivatives (2-vectors:
        yaw, tilt)."""
        g, (y0, y1, yd0, yd1, ydd0, ydd1, f0, f1, eta0, eta1) = \
            self._sample_floats(t, xi_d, xi_d_dot, xi_d_ddot)
        return ReferenceSample(np.array([y0, y1]), np.array([yd0, yd1]),
                               np.array([ydd0, ydd1]), self._Md,
                               np.array(g[_KR]).reshape(2, 2),
                               np.array(g[_CD]).reshape(2, 2),
                               np.array(g[_CDD]).reshape(2, 2), np.array([f0, f1]),
                               np.array([eta0, eta1]))

    def sample_flat(self, t: float, xi_d: Sequence[float], xi_d_dot: Sequence[float],
                    xi_d_ddot: Sequence[float]) -> list[float]:
        """:meth:`sample` flattened, without the arrays: ``[t, xi_d[0], xi_d_dot[0],
        xi_d_ddot[0], xi_d[1], xi_d_dot[1], xi_d_ddot[1], M_d, K_r, C_d, C_d_dot (row-major
        2x2 each), F_eta, eta]``, the order of
        :func:`wip_control.core.stack.reference_to_array` (a unit test keeps the two equal,
        value for value). The reference-model node's per-message path."""
        g, (y0, y1, yd0, yd1, ydd0, ydd1, f0, f1, eta0, eta1) = \
            self._sample_floats(t, xi_d, xi_d_dot, xi_d_ddot)
        (m00, m01), (m10, m11) = self._Md_list
        return [float(t), y0, yd0, ydd0, y1, yd1, ydd1, m00, m01, m10, m11, *g[:12],
                f0, f1, eta0, eta1]
