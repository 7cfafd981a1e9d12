"""Adaptive variable-structure controller (eqs 36-50) and the model-based baseline."""

import math

import numpy as np
import pytest

from wip_control.core.adaptive import (
    AdaptiveController,
    AdaptiveParams,
    control_law,
    initial_state,
    switch,
)
from wip_control.core.baseline import BaselineController, BaselineParams
from wip_control.core.metrics import settled_time
from wip_control.core.reference_model import LQRParams, LQRReferenceModel, ReferenceSample
from wip_sim.disturbances import DisturbanceParams, generalized_disturbance, NO_DISTURBANCE
from wip_sim.integrate import plant_step
from wip_sim.kinematics import (
    generalized_from_wheel_torques,
    Geometry,
    wheel_torques_from_generalized,
)
from wip_sim.model import accelerations, coefficients, VehicleParams


def _random_reference(rng):
    A = rng.normal(size=(2, 2))
    return ReferenceSample(rng.normal(size=2), rng.normal(size=2), rng.normal(size=2),
                           np.diag(rng.uniform(5, 20, size=2)), A @ A.T + np.eye(2),
                           np.diag(rng.uniform(1, 20, size=2)), rng.normal(size=(2, 2)),
                           rng.normal(size=2), rng.normal(size=2))


def test_filter_keeps_w_bar_equal_to_z_dot_plus_gamma_z():
    # Eq 44 must hold exactly with the constant-Gamma factorisation: for any state, reference
    # and plant acceleration, e_ddot + C_m e_dot + K_m e + K_eta eta == z_dot + Gamma z.
    rng = np.random.default_rng(0)
    p = AdaptiveParams(gamma_z=(0.7, 1.9))
    for _ in range(100):
        ref = _random_reference(rng)
        state = rng.normal(size=6)
        xi, xi_dot, xi_ddot = rng.normal(size=(3, 2))
        out = control_law(state, xi, xi_dot, ref, p)
        Md_inv = np.linalg.inv(ref.M_d)
        e, e_dot = xi - ref.xi_d, xi_dot - ref.xi_d_dot
        e_ddot = xi_ddot - ref.xi_d_ddot
        w_bar = e_ddot + Md_inv @ ref.C_d @ e_dot + Md_inv @ ref.K_r @ e + Md_inv @ ref.eta
        Lam = Md_inv @ ref.C_d - np.diag(p.gamma_z)
        Lam_dot = Md_inv @ ref.C_d_dot
        z_dot = e_ddot + Lam_dot @ e + Lam @ e_dot + out.state_dot[4:]
        assert np.allclose(w_bar, z_dot + np.array(p.gamma_z) * out.z, atol=1e-10)


def test_control_is_minus_y_theta_minus_k_sgn_z_and_update_is_nondecreasing():
    rng = np.random.default_rng(1)
    p = AdaptiveParams(switching='sign')
    for _ in range(50):
        ref = _random_reference(rng)
        state = np.concatenate([rng.uniform(0, 2, size=4), rng.normal(size=2)])
        out = control_law(state, *rng.normal(size=(2, 2)), ref, p)
        sgn = np.sign(out.z)
        assert np.all(np.sign(out.tau) == -sgn)  # both terms oppose z
        assert np.all(out.state_dot[:4] >= 0.0)  # Y^T z = phi |z|_1 >= 0 (eq 50)


def test_switching_functions():
    assert switch(0.2, 'sign', 1.0) == 1.0 and switch(-0.2, 'sign', 1.0) == -1.0
    assert switch(0.001, 'sat', 0.01) == pytest.approx(0.1)
    assert switch(5.0, 'sat', 0.01) == 1.0
    assert switch(0.01, 'tanh', 0.01) == pytest.approx(math.tanh(1.0))


def _closed_loop(p_adapt, duration, disturbance, yaw0=0.05, tilt0=0.02, dt=1e-3):
    """Plant + LQR reference model + adaptive controller tracking yaw_d = -0.05 t, tilt_d = 0
    (no trajectory generator)."""
    vehicle = VehicleParams()
    g = Geometry()
    model = LQRReferenceModel(LQRParams(after_tf='algebraic'))
    ctrl = AdaptiveController(p_adapt)
    x = [yaw0, 0.0, tilt0, 0.0, 0.0, 0.0, 0.0, 0.0]
    t_hist, z_hist, th_hist = [], [], []
    for k in range(int(round(duration / dt)) + 1):
        t = k * dt
        ref = model.sample(t, np.array([-0.05 * t, 0.0]), np.array([-0.05, 0.0]), np.zeros(2))
        out = ctrl.step(t, np.array([x[0], x[2]]), np.array([x[3], x[5]]), ref)
        t_hist.append(t)
        z_hist.append(out.z.copy())
        th_hist.append(out.theta_hat.copy())
        tl, tr = wheel_torques_from_generalized(out.tau1, out.tau2, g)
        u1, u2 = generalized_from_wheel_torques(tl, tr, g)
        x = plant_step(x, u1, u2, t, dt, 1, vehicle, disturbance)
    return np.array(t_hist), np.array(z_hist), np.array(th_hist)


@pytest.mark.parametrize('disturbance', [NO_DISTURBANCE, DisturbanceParams()],
                         ids=['undisturbed', 'disturbed'])
def test_z_reaches_zero_in_finite_time_and_stays_with_bounded_theta(disturbance):
    t, z, theta = _closed_loop(AdaptiveParams(), 3.0, disturbance)
    # "~0": Z_TOL-like band of a few boundary-layer widths (eps = 3e-3 rad/s).
    t_z = settled_time(t, np.abs(z).max(axis=1) < 0.01)
    assert t_z is not None and t_z < 0.5
    assert np.abs(z[0]).max() > 0.01  # it did start away from the sliding surface
    assert np.all(np.isfinite(theta)) and theta.max() < 1.0  # bounded, little adaptation


def test_theta_hat_bounds_and_deadzone_stop_adaptation():
    p = AdaptiveParams(theta_max=0.3, theta_deadzone=0.02)
    _, _, theta = _closed_loop(p, 1.0, DisturbanceParams())
    assert theta.max() <= 0.3 + 1e-12


def test_baseline_with_exact_model_gives_the_designed_error_dynamics():
    # With model_error 0 and the disturbance known, eq 22 under the baseline law gives
    # d11 e1_ddot + k11 e1_dot + k12 e1 = -d1_bar and m22 e3_ddot + k31 e3_dot + k32 e3 = 0.
    rng = np.random.default_rng(2)
    vehicle = VehicleParams()
    dist = DisturbanceParams()
    p = BaselineParams(k11=3.0, k12=5.0, k31=7.0, k32=11.0, model=vehicle, disturbance=dist)
    ctrl = BaselineController(p)
    for _ in range(100):
        t = rng.uniform(0, 10)
        yaw, tilt, omega, v, tilt_rate = rng.normal(scale=0.5, size=5)
        yd, yrd, yad, td, trd, tad = rng.normal(scale=0.5, size=6)
        out = ctrl.step(t, yaw, tilt, omega, tilt_rate, yd, yrd, yad, td, trd, tad)
        fd = generalized_disturbance(t, yaw, dist)
        omega_dot, _, alpha_ddot = accelerations(tilt, omega, v, tilt_rate, out.tau1,
                                                 out.tau2, fd, vehicle)
        c = coefficients(tilt, tilt_rate, omega, vehicle)
        m22 = (c.d22 * c.d33 - c.d23 ** 2) / c.d23
        r1 = c.d11 * (omega_dot - yad) + 3.0 * (omega - yrd) + 5.0 * (yaw - yd) + fd[0]
        r3 = m22 * (alpha_ddot - tad) + 7.0 * (tilt_rate - trd) + 11.0 * (tilt - td)
        assert abs(r1) < 1e-9 and abs(r3) < 1e-8


def test_baseline_model_error_scales_masses_and_inertias():
    p = BaselineParams(model_error=0.1)
    m = p.controller_model
    assert m.M == pytest.approx(16.5) and m.I_M == pytest.approx(22.0) and m.L == 1.0
    with pytest.raises(ValueError, match='baseline.model_error'):
        BaselineParams(model_error=-1.0)


def test_initial_state_and_bad_parameters():
    assert list(initial_state(AdaptiveParams())) == [0.27, 0.28, 0.16, 0.25, 0.0, 0.0]
    with pytest.raises(ValueError, match=r'adaptive\.K must be a list of 2'):
        AdaptiveParams(K=(1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match=r'adaptive\.gamma_theta\[2\] must be > 0 \(inf: frozen'):
        AdaptiveParams(gamma_theta=(1.0, 1.0, 0.0, 1.0))


def _sample(C_d, xi_d=(0.1, -0.02)):
    return ReferenceSample(np.array(xi_d), np.zeros(2), np.zeros(2), np.diag([15.0, 15.0]),
                           np.diag([5.0, 8.0]), np.asarray(C_d, dtype=float), np.zeros((2, 2)),
                           np.zeros(2), np.zeros(2))


@pytest.mark.parametrize('mode', ['continuous', 'jump'])
def test_a_gain_jump_leaves_z_continuous_or_jumps_by_d_lambda_e(mode):
    # Constant gains for 10 samples, then C_d jumps (a window restart): with 'continuous' z is
    # the same just before and just after (up to one Euler step of its own dynamics); with
    # 'jump' it changes by M_d^-1 dC_d e, as before the option existed.
    p = AdaptiveParams(z_at_gain_jump=mode)
    ctrl = AdaptiveController(p)
    xi, xi_dot = np.array([0.4, 0.01]), np.array([0.0, 0.0])
    dt = 1e-3
    C0, C1 = np.diag([2.0, 3.0]), np.diag([30.0, 45.0])
    zs = [ctrl.step(k * dt, xi, xi_dot, _sample(C0)).z.copy() for k in range(10)]
    z_after = ctrl.step(10 * dt, xi, xi_dot, _sample(C1)).z
    step = np.abs(zs[-1] - zs[-2])  # the change of z per sample without a jump
    e = xi - np.array([0.1, -0.02])
    d_lambda_e = np.linalg.inv(np.diag([15.0, 15.0])) @ (C1 - C0) @ e
    if mode == 'continuous':
        assert np.all(np.abs(z_after - zs[-1]) <= 2 * step + 1e-12)
    else:
        assert np.allclose(z_after - zs[-1], d_lambda_e + (zs[-1] - zs[-2]), atol=1e-9)
    assert np.abs(d_lambda_e).max() > 100 * step.max()  # the jump is far above a normal step


def test_with_constant_gains_both_gain_jump_options_are_bit_identical():
    rng = np.random.default_rng(3)
    a = AdaptiveController(AdaptiveParams(z_at_gain_jump='continuous'))
    b = AdaptiveController(AdaptiveParams(z_at_gain_jump='jump'))
    ref = _sample(np.diag([4.0, 6.0]))
    for k in range(50):
        xi, xi_dot = rng.normal(size=(2, 2)) * 0.1
        oa, ob = a.step(k * 1e-3, xi, xi_dot, ref), b.step(k * 1e-3, xi, xi_dot, ref)
        assert np.array_equal(oa.z, ob.z) and np.array_equal(oa.state_dot, ob.state_dot)


def test_a_change_of_gamma_z_at_run_time_is_bumpless():
    ctrl = AdaptiveController(AdaptiveParams())
    xi, xi_dot = np.array([0.3, 0.02]), np.zeros(2)
    ref = _sample(np.diag([4.0, 6.0]))
    zs = [ctrl.step(k * 1e-3, xi, xi_dot, ref).z.copy() for k in range(5)]
    ctrl.params = AdaptiveParams(gamma_z=(3.0, 3.0))  # what set_gains does
    z_after = ctrl.step(5e-3, xi, xi_dot, ref).z
    assert np.abs(z_after - zs[-1]).max() <= 2 * np.abs(zs[-1] - zs[-2]).max() + 1e-12


def test_error_regressor_is_yaw_invariant_and_eq53_is_not():
    # The same tracking situation after 100 rad of turning: with 'error' the control is the same
    # to rounding (|e| |xi_dot| does not see the heading); with eq 53's |xi| |xi_dot| the
    # regressor term grows with the yaw and the torque changes.
    rng = np.random.default_rng(3)
    ref = _random_reference(rng)
    shifted = ref._replace(xi_d=ref.xi_d + np.array([100.0, 0.0]))
    state = initial_state(AdaptiveParams())
    state[:4] = 1.0  # Theta_hat of 1 so every regressor term counts
    xi, xi_dot = ref.xi_d + np.array([0.02, -0.01]), np.array([0.3, 0.05])
    for position, invariant in (('error', True), ('absolute', False)):
        p = AdaptiveParams(regressor_position=position)
        a = control_law(state, xi, xi_dot, ref, p)
        b = control_law(state, xi + np.array([100.0, 0.0]), xi_dot, shifted, p)
        same = abs(a.tau1 - b.tau1) < 1e-9 and abs(a.tau2 - b.tau2) < 1e-9
        assert same is invariant, position


def test_bumpless_start_makes_z_zero_at_the_first_step():
    # Rates that differ from the desired ones (the paper scenario's 0.05 rad/s): without the
    # option z(0) = e_dot + Lambda e, which saturates the switching term; with it z(0) = 0.
    ref = _sample(np.diag([5.0, 8.0]))
    xi, xi_dot = np.array([0.12, -0.03]), np.array([0.05, 0.01])
    plain = AdaptiveController(AdaptiveParams()).step(0.0, xi, xi_dot, ref)
    assert np.abs(plain.z).max() > 0.04
    bumpless = AdaptiveController(AdaptiveParams(bumpless_start=True)).step(0.0, xi, xi_dot, ref)
    assert np.abs(bumpless.z).max() < 1e-15
