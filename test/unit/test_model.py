"""The plant model (eqs 10-22): Properties 1-4, energy conservation, RK4 order, eq 22 vs eq 16."""

import math

import numpy as np
import pytest

from wip_sim.disturbances import DisturbanceParams, generalized_disturbance, NO_DISTURBANCE
from wip_sim.integrate import plant_step, rk4_step
from wip_sim.model import (
    accelerations,
    coefficients,
    coriolis_matrix,
    energy,
    mass_matrix,
    state_derivative,
    subsystem_form,
    VehicleParams,
)

PAPER = VehicleParams()
CONVENTIONS = [PAPER, VehicleParams(inertia_convention='physical')]


@pytest.mark.parametrize('p', CONVENTIONS, ids=['printed', 'physical'])
def test_property1_mass_matrix_symmetric_positive_definite(p):
    for alpha in np.linspace(-math.pi / 2 + 1e-3, math.pi / 2 - 1e-3, 201):
        D = mass_matrix(alpha, p)
        assert np.array_equal(D, D.T)
        assert np.linalg.eigvalsh(D).min() > 0.0


def _trajectory(p, x0, dt=1e-3, n=2000):
    """Unforced plant trajectory (no disturbance): states at every step."""
    xs = [list(x0)]
    for k in range(n):
        xs.append(plant_step(xs[-1], 0.0, 0.0, k * dt, dt, 1, p, NO_DISTURBANCE))
    return np.array(xs)


@pytest.mark.parametrize('p', CONVENTIONS, ids=['printed', 'physical'])
def test_property2_D_dot_minus_2C_is_skew_along_a_trajectory(p):
    # D_dot by central finite differences of D(alpha(t)); error O(h^2) ~ 1e-7 relative.
    dt = 1e-3
    xs = _trajectory(p, [0.2, 0.0, 0.3, 0.8, 0.4, -1.0, 0.0, 0.0], dt, 1500)
    for k in range(1, len(xs) - 1, 100):
        D_dot = (mass_matrix(xs[k + 1][2], p) - mass_matrix(xs[k - 1][2], p)) / (2 * dt)
        C = coriolis_matrix(xs[k][2], xs[k][5], xs[k][3], p)
        S = D_dot - 2.0 * C
        scale = np.abs(D_dot).max() + np.abs(C).max()
        assert np.abs(S + S.T).max() < 1e-5 * scale


def test_printed_c11_with_sin_squared_would_break_skew_symmetry():
    # The erratum: c11 = (1/2) M L^2 alpha_dot sin^2(2 alpha) as printed is not (1/2) d11_dot.
    p = PAPER
    alpha, alpha_dot = 0.3, 1.0
    d11_dot = p.M * p.L ** 2 * math.sin(2 * alpha) * alpha_dot
    printed = 0.5 * p.M * p.L ** 2 * alpha_dot * math.sin(2 * alpha) ** 2
    assert abs(d11_dot - 2 * printed) > 0.1 * abs(d11_dot)
    assert coefficients(alpha, alpha_dot, 0.0, p).c11 == pytest.approx(0.5 * d11_dot)


@pytest.mark.parametrize('p', CONVENTIONS, ids=['printed', 'physical'])
def test_energy_is_conserved_without_input_or_disturbance(p):
    # Large swings (the 3-DOF model is regular through alpha = pi/2). RK4 at 1 ms over 5 s:
    # the relative drift is O(dt^4) ~ 1e-10; 1e-7 leaves margin yet catches any wrong term
    # (a 1 % error in one coefficient drifts by ~1e-2).
    xs = _trajectory(p, [0.0, 0.0, 0.5, 1.0, 0.5, 0.5, 0.0, 0.0], 1e-3, 5000)
    e = np.array([energy(x, p) for x in xs])
    assert np.abs(xs[:, 2]).max() > 1.0  # it really swung
    assert np.abs(e - e[0]).max() / abs(e[0]) < 1e-7


def test_rk4_global_error_is_fourth_order():
    p = PAPER
    x0 = np.array([0.0, 0.0, 0.4, 0.5, 0.2, 0.3, 0.0, 0.0])

    def f(t, x):
        return np.array(state_derivative(x, 0.0, 0.0, (0.0, 0.0, 0.0), p))

    def integrate(dt, T=1.0):
        x = x0.copy()
        for k in range(int(round(T / dt))):
            x = rk4_step(f, k * dt, x, dt)
        return x

    ref = integrate(1.0 / 1280)
    errs = [np.abs(integrate(dt) - ref).max() for dt in (1 / 20, 1 / 40, 1 / 80)]
    ratios = [errs[0] / errs[1], errs[1] / errs[2]]
    # Halving dt divides the error by 2^4 = 16 for a fourth-order method.
    assert all(12.0 < r < 20.0 for r in ratios), ratios


def test_plant_step_equals_generic_rk4_with_held_input():
    p = PAPER
    dist = DisturbanceParams()
    x0 = [0.1, 0.0, 0.05, 0.1, 0.2, 0.0, 0.0, 0.0]

    def f(t, x):
        return np.array(state_derivative(x, 3.0, -5.0, generalized_disturbance(t, x[0], dist),
                                         p))

    a = plant_step(x0, 3.0, -5.0, 0.2, 0.01, 4, p, dist)
    x = np.array(x0)
    for i in range(4):
        x = rk4_step(f, 0.2 + i * 0.0025, x, 0.0025)
    assert np.allclose(a, x, rtol=0, atol=1e-14)


@pytest.mark.parametrize('p', CONVENTIONS, ids=['printed', 'physical'])
def test_subsystem_form_22_reproduces_16(p):
    rng = np.random.default_rng(1)
    for _ in range(200):
        alpha = rng.uniform(-1.4, 1.4)
        omega, v, alpha_dot = rng.normal(size=3)
        tau1, tau2 = rng.normal(scale=20.0, size=2)
        fd = tuple(rng.normal(size=3))
        omega_dot, _, alpha_ddot = accelerations(alpha, omega, v, alpha_dot, tau1, tau2, fd, p)
        sf = subsystem_form(alpha, alpha_dot, omega, fd, p)
        lhs = sf.Mc @ np.array([omega_dot, alpha_ddot]) + sf.Cc @ np.array([omega, alpha_dot]) \
            + sf.h
        assert np.allclose(lhs, [tau1, -tau2], rtol=1e-10, atol=1e-9)


@pytest.mark.parametrize('p', CONVENTIONS, ids=['printed', 'physical'])
def test_properties_3_and_4_of_the_subsystem_form(p):
    dt = 1e-3
    xs = _trajectory(p, [0.0, 0.0, 0.2, 0.6, 0.3, -0.8, 0.0, 0.0], dt, 800)
    for k in range(1, len(xs) - 1, 50):
        a, ad, w = xs[k][2], xs[k][5], xs[k][3]
        sf = subsystem_form(a, ad, w, (0.0, 0.0, 0.0), p)
        assert np.array_equal(sf.Mc, sf.Mc.T) and np.linalg.eigvalsh(sf.Mc).min() > 0
        Mc_dot = (subsystem_form(xs[k + 1][2], 0, 0, (0, 0, 0), p).Mc
                  - subsystem_form(xs[k - 1][2], 0, 0, (0, 0, 0), p).Mc) / (2 * dt)
        S = Mc_dot - 2.0 * sf.Cc
        assert np.abs(S + S.T).max() < 1e-5 * (np.abs(Mc_dot).max() + np.abs(sf.Cc).max())


def test_vehicle_params_reject_bad_values_naming_the_field():
    with pytest.raises(ValueError, match=r'vehicle\.M must be finite and > 0'):
        VehicleParams(M=-1.0)
    with pytest.raises(ValueError, match='inertia_convention'):
        VehicleParams(inertia_convention='other')
