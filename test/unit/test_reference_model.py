"""Finite-horizon LQR reference model (eqs 23-37)."""

import math

import numpy as np
import pytest

from wip_control.core.reference_model import (
    algebraic_solution,
    LQRParams,
    LQRReferenceModel,
    solve_backward,
)


def test_long_horizon_riccati_approaches_the_algebraic_solution():
    p = LQRParams(tf=40.0)
    P0, N0 = solve_backward(p, np.array([0.0]))
    P_inf, N_inf = algebraic_solution(p)
    # The Riccati transient decays like exp(-2 * 0.54 t) (slowest closed-loop pole): after
    # 40 s the difference is far below 1e-8.
    assert np.abs(P0[0] - P_inf).max() < 1e-8 * np.abs(P_inf).max()
    assert np.abs(N0[0] - N_inf).max() < 1e-8 * np.abs(N_inf).max()


def test_algebraic_gains_match_the_scalar_closed_form():
    # Per channel: x_ddot = u, cost q x^2 + r u^2 -> K_r = sqrt(q r), C_d = sqrt(2 r K_r).
    p = LQRParams(horizon_mode='algebraic')
    m = LQRReferenceModel(p)
    ref = m.sample(0.0, np.zeros(2), np.zeros(2), np.zeros(2))
    for i, (q, r) in enumerate(zip(p.q, p.M_d)):
        k = math.sqrt(q * r)
        assert ref.K_r[i, i] == pytest.approx(k, rel=1e-9)
        assert ref.C_d[i, i] == pytest.approx(math.sqrt(2 * r * k), rel=1e-9)
    assert ref.K_r[0, 1] == pytest.approx(0.0, abs=1e-12)


def test_rate_weight_makes_the_algebraic_model_overdamped():
    q, r = 5.0, 15.0
    qv = 2.0 * math.sqrt(q * r) * 1.2  # above the critical weight 2 sqrt(q r)
    m = LQRReferenceModel(LQRParams(q=(q, q), q_rate=(qv, qv), M_d=(r, r),
                                    horizon_mode='algebraic'))
    ref = m.sample(0.0, np.zeros(2), np.zeros(2), np.zeros(2))
    c, k = ref.C_d[0, 0] / r, ref.K_r[0, 0] / r
    assert c * c > 4.0 * k  # real poles of s^2 + c s + k
    m0 = LQRReferenceModel(LQRParams(horizon_mode='algebraic'))
    ref0 = m0.sample(0.0, np.zeros(2), np.zeros(2), np.zeros(2))
    assert (ref0.C_d[0, 0] / 15.0) ** 2 < 4.0 * ref0.K_r[0, 0] / 15.0  # the paper's: zeta 0.71


def _simulate(model, xi_d_fn, xi_d_dot_fn, t0, tf, u_extra=None, dt=1e-3):
    """Integrate the reference model (as a control law) on the double integrator; return the
    LQR cost of eq 31."""
    p = model.params
    Qbar = np.diag([*p.q, *p.q_rate])
    Md = np.diag(p.M_d)
    xi = np.zeros(2)
    xid = np.zeros(2)
    J = 0.0
    n = int(round((tf - t0) / dt))
    for k in range(n):
        t = t0 + (k + 0.5) * dt  # midpoint rule
        ref = model.sample(t, xi_d_fn(t), xi_d_dot_fn(t), np.zeros(2))
        u = -np.linalg.solve(ref.M_d, ref.K_r @ xi + ref.C_d @ xid + ref.F_eta)
        if u_extra is not None:
            u = u + u_extra(t)
        err = np.concatenate([xi - xi_d_fn(t), xid - xi_d_dot_fn(t)])
        J += (err @ Qbar @ err + u @ Md @ u) * dt
        xi = xi + dt * xid + 0.5 * dt * dt * u
        xid = xid + dt * u
    return J


def test_lqr_tracking_costs_less_than_any_perturbed_control():
    # A ramp desired trajectory is predicted exactly by the constant-rate extrapolation, so the
    # reference model is the optimal control for eq 31 on [t0, tf]; every perturbation costs
    # more. Perturbations are random smooth signals of 0.05-0.5 rad/s^2 (8 seeds).
    p = LQRParams()
    model = LQRReferenceModel(p)

    def xd(t):
        return np.array([-0.05 * t + 0.3, 0.1 * t])

    def xdd(t):
        return np.array([-0.05, 0.1])

    J_opt = _simulate(model, xd, xdd, p.t0, p.tf)
    rng = np.random.default_rng(7)
    for scale in (0.05, 0.5):
        for _ in range(4):
            a = rng.normal(size=(3, 2)) * scale
            w = rng.uniform(0.5, 3.0, size=3)

            def extra(t, a=a, w=w):
                return (a * np.sin(w * t)[:, None]).sum(axis=0)

            assert _simulate(model, xd, xdd, p.t0, p.tf, extra) > J_opt


@pytest.mark.parametrize('mode', ['algebraic', 'receding'])
def test_sign_of_the_s_equation_makes_the_model_track_plus_xi_d(mode):
    model = LQRReferenceModel(LQRParams(horizon_mode=mode))
    target = np.array([0.7, -0.2])
    xi = np.zeros(2)
    xid = np.zeros(2)
    dt = 1e-3
    for k in range(20000):
        ref = model.sample(k * dt, target, np.zeros(2), np.zeros(2))
        u = -np.linalg.solve(ref.M_d, ref.K_r @ xi + ref.C_d @ xid + ref.F_eta)
        xid += dt * u
        xi += dt * xid
    assert np.allclose(xi, target, atol=1e-4)


def test_gains_vanish_at_tf_and_after_tf_policies():
    zero = LQRReferenceModel(LQRParams(after_tf='zero'))
    restart = LQRReferenceModel(LQRParams(after_tf='restart'))
    alg = LQRReferenceModel(LQRParams(after_tf='algebraic'))
    # P(tf) = 0: the gains vanish at the end of the horizon (so Remark 4 cannot hold).
    assert np.abs(zero.gain_vector(3.0)).max() < 1e-12
    assert np.abs(zero.gain_vector(4.0)).max() == 0.0
    assert np.allclose(restart.gain_vector(4.0), restart.gain_vector(1.0), atol=1e-12)
    P_inf, _ = algebraic_solution(LQRParams())
    assert alg.gain_vector(4.0)[0] == pytest.approx(P_inf[2, 0])


def test_hermite_table_matches_the_ode_solution_between_grid_points():
    p = LQRParams(grid_step=1e-2)
    m = LQRReferenceModel(p)
    t = np.array([0.123, 1.4567, 2.9871])
    P, _ = solve_backward(p, t)
    for i, ti in enumerate(t):
        g = m.gain_vector(float(ti))
        assert g[4] == pytest.approx(P[i, 2, 2], rel=1e-7)  # C_d[0, 0]


@pytest.mark.parametrize('kwargs, match', [
    ({'q': (5.0,)}, r'lqr\.q must be a list of 2'),
    ({'M_d': (15.0, -1.0)}, r'lqr\.M_d\[1\] must be finite and > 0'),
    ({'tf': 0.0}, r'lqr\.tf - lqr\.t0 must be finite and > 0'),
    ({'after_tf': 'hold'}, r'lqr\.after_tf'),
])
def test_bad_lqr_parameters_are_rejected_naming_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        LQRParams(**kwargs)


def test_window_index_changes_exactly_where_the_gains_jump():
    restart = LQRReferenceModel(LQRParams(after_tf='restart'))
    # The gains at tf belong to the first window; just after tf the table starts again.
    assert restart.window_index(2.999) == restart.window_index(3.0) == 0
    assert restart.window_index(3.001) == 1 and restart.window_index(6.0) == 2
    jump = restart.damping_jump(3.0, 3.001)
    C_end = restart.sample(3.0, (0, 0), (0, 0), (0, 0)).C_d
    C_start = restart.sample(0.0, (0, 0), (0, 0), (0, 0)).C_d
    assert np.allclose(jump, C_start - C_end, atol=1e-12) and np.abs(jump).max() > 1.0
    assert restart.damping_jump(1.0, 1.001) is None
    alg = LQRReferenceModel(LQRParams(after_tf='algebraic'))
    P_inf, _ = algebraic_solution(LQRParams())
    assert alg.damping_jump(3.0, 3.001)[0, 0] == pytest.approx(P_inf[2, 2])
    assert alg.damping_jump(4.0, 4.001) is None
    # P(tf) = 0: continued with zero gains nothing jumps.
    assert LQRReferenceModel(LQRParams(after_tf='zero')).damping_jump(3.0, 3.001) is None
