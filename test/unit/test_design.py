"""Design of the stabilised tilt-reference law: cascade model, LQR, and the linearised closed loop
of the real code (``config/default.yaml``) for nominal and +-50 % plants."""

import math

import numpy as np
import pytest

from wip_control.core.config import load_config, packaged_config
from wip_control.core.design import (
    cascade_eigenvalues,
    closed_loop_linearization,
    corner_plants,
    design_stabilized,
    DesignWeights,
    forward_beta,
    forward_cascade,
    ideal_agict_eigenvalues,
    nmp_zero,
    scaled_plants,
    tilt_reference_model,
)
from wip_control.core.reference_model import LQRParams
from wip_sim.model import accelerations, VehicleParams


@pytest.fixture(scope='module')
def default_cfg():
    return load_config(packaged_config('default.yaml'))


def test_forward_row_of_the_cascade_is_the_linearised_plant():
    # v_dot = g alpha - beta alpha_ddot for any input: eliminate tau2 between the rows of eq 19.
    p = VehicleParams()
    beta = forward_beta(p)
    assert beta == pytest.approx((15.0 + 20.0) / 15.0)
    for alpha, tau2 in ((1e-4, 0.0), (-2e-4, 3.0), (1e-4, -7.0)):
        _, v_dot, alpha_ddot = accelerations(alpha, 0.0, 0.0, 0.0, 0.0, tau2, (0.0, 0.0, 0.0), p)
        # sin(alpha) = alpha to 1e-12 here; the relation holds to rounding.
        assert v_dot == pytest.approx(p.g * alpha - beta * alpha_ddot, rel=1e-7, abs=1e-12)


def test_exact_implicit_control_of_eqs_71_72_has_the_unstable_pole_sqrt_g_over_beta():
    p = VehicleParams()
    pole = math.sqrt(p.M * p.g * p.L / (p.M * p.L ** 2 + p.I_M))
    assert nmp_zero(p) == pytest.approx(pole)
    assert pole == pytest.approx(2.0504, abs=1e-4)
    eig = ideal_agict_eigenvalues(p, 1.0, 2.0)
    assert np.max(eig.real) == pytest.approx(pole, rel=1e-9)
    assert sorted(np.round(eig.real, 6)) == pytest.approx([-pole, -1.0, -1.0, pole], abs=1e-5)


def test_algebraic_tilt_reference_model_tracks_the_tilt_reference_with_unit_dc_gain():
    tm = tilt_reference_model(LQRParams(q=(5.0, 10.0), horizon_mode='algebraic'))
    # Double integrator LQR: k_m = sqrt(q / M_d), c_m = sqrt(2 k_m); feed-forward -[k_m, c_m].
    assert tm.k_m == pytest.approx(math.sqrt(10.0 / 15.0))
    assert tm.c_m == pytest.approx(math.sqrt(2.0 * math.sqrt(10.0 / 15.0)))
    assert tm.f_p == pytest.approx(-tm.k_m) and tm.f_r == pytest.approx(-tm.c_m)
    with pytest.raises(ValueError, match='time-invariant'):
        tilt_reference_model(LQRParams())


def test_without_the_stabilising_term_the_cascade_is_not_asymptotically_stable(default_cfg):
    # K_s = 0 is what the paper's generator reduces to at small weights: zeta3d a double
    # integrator of the HONN output, s and v integrators of the tilt.
    eig = cascade_eigenvalues(np.zeros(6), VehicleParams(), default_cfg.reference_model.lqr)
    assert np.sum(np.abs(eig) < 1e-9) == 4


def test_lqr_design_solves_the_riccati_equation_and_stabilises_the_cascade(default_cfg):
    lqr = default_cfg.reference_model.lqr
    w = DesignWeights()
    d = design_stabilized(VehicleParams(), lqr, w)
    A, B = d.cascade.A, d.cascade.B
    Q, R = np.diag(w.q), w.r
    residual = A.T @ d.P + d.P @ A - d.P @ B @ B.T @ d.P / R + Q
    assert np.abs(residual).max() < 1e-8 * np.abs(d.P).max()
    assert np.max(d.eigenvalues.real) < -0.05
    assert np.allclose(d.honn_error_weights, -(d.P @ B).ravel())
    assert np.linalg.matrix_rank(np.hstack([np.linalg.matrix_power(A, i) @ B
                                            for i in range(6)])) == 6


def test_default_config_carries_the_design_gains(default_cfg):
    ap = default_cfg.trajectory_generator.agict
    d = design_stabilized(default_cfg.plant.vehicle, default_cfg.reference_model.lqr)
    # The YAML stores 6 significant digits.
    assert np.allclose(ap.K_s, d.K_s, rtol=1e-5)
    assert np.allclose(ap.honn_error_weights, d.honn_error_weights, rtol=1e-5)
    assert ap.accel_to_tilt == pytest.approx(d.accel_to_tilt, rel=1e-9)
    assert ap.flat_length == pytest.approx(d.flat_length, rel=1e-9)


def test_cascade_with_the_nominal_gain_is_stable_for_every_plus_minus_50_percent_corner(
        default_cfg):
    lqr = default_cfg.reference_model.lqr
    K = default_cfg.trajectory_generator.agict.K_s
    worst = max(np.max(cascade_eigenvalues(K, p, lqr).real)
                for _, p in corner_plants(VehicleParams(), 0.5))
    assert worst < -0.05


PLANTS = [('nominal', VehicleParams())] + scaled_plants(VehicleParams()) + \
    corner_plants(VehicleParams(), 0.5)


@pytest.mark.parametrize('label, plant', PLANTS, ids=[p[0] for p in PLANTS])
def test_linearised_closed_loop_of_the_stabilised_stack_is_stable(default_cfg, label, plant):
    """The real code (plant, adaptive controller with Theta_hat at theta0, LQR reference model,
    stabilised generator with the HONN off), nominal design, plant ``label``."""
    cont = closed_loop_linearization(default_cfg, 'adaptive', plant)
    assert cont.stable, (label, cont.eigenvalues)
    # Slowest loop mode: the position-error mode of the design (-0.10 1/s nominal). On the
    # beta = 5 m corners the resonant observer, with its beta estimate still at the initial
    # 2.33 m, slows it to -0.032 1/s; a margin of 0.02 1/s keeps the check away from the
    # numerical noise of the central differences (~1e-6).
    assert np.max(cont.eigenvalues.real) < -0.02
    sampled = closed_loop_linearization(default_cfg, 'adaptive', plant, form='sampled')
    assert sampled.stable
    # The boundary-layer modes at Tc = 1 ms: mu = 1 - Tc K / (m eps) stays positive (no
    # period-2 chatter; the design aims at Tc K / (m eps) <= 0.5 on the worst corner).
    assert np.min(sampled.eigenvalues.real) > 0.4


def test_linearisation_of_the_code_agrees_with_the_cascade_design(default_cfg):
    cont = closed_loop_linearization(default_cfg, 'adaptive')
    d = design_stabilized(default_cfg.plant.vehicle, default_cfg.reference_model.lqr)
    # The cascade assumes exact model matching; the code's slowest mode must be the design's
    # (the boundary layer adds only fast modes).
    assert np.max(cont.eigenvalues.real) == pytest.approx(np.max(d.eigenvalues.real), rel=0.02)


def test_forward_cascade_moves_only_through_beta():
    lqr = LQRParams(q=(5.0, 10.0), q_rate=(20.0, 30.0), horizon_mode='algebraic')
    tm = tilt_reference_model(lqr)
    a = forward_cascade(VehicleParams(), tm).A
    b = forward_cascade(VehicleParams().scaled(mass=1.5, inertia=1.5), tm).A
    assert np.allclose(a, b)  # masses and inertias scaled together leave beta unchanged
    c = forward_cascade(VehicleParams(M=7.5, I_M=30.0), tm).A
    assert not np.allclose(a, c)
