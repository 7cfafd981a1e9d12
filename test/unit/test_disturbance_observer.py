"""Forward-disturbance estimate of the stabilized tilt reference (disturbance_observer.py)."""

import numpy as np
import pytest

from wip_control.core.config import load_config, packaged_config
from wip_control.core.design import closed_loop_linearization, corner_plants
from wip_control.core.disturbance_observer import initial_observer_state, observer_rhs
from wip_control.core.honn import AGICT, AGICTParams, DesiredForward, W_START


def _observe(delta, w, beta_model, beta_true, T=6.0, dt=1e-3):
    """Observer on v_dot = g alpha - beta_true alpha_ddot + delta with a tilt oscillation."""
    g = 9.81
    q_hat, d_hat = initial_observer_state(0.0, 0.0, beta_model)
    v = 0.0
    out = []
    for k in range(int(T / dt)):
        t = k * dt
        alpha, alpha_dot, alpha_ddot = (0.01 * np.sin(t), 0.01 * np.cos(t), -0.01 * np.sin(t))
        o = observer_rhs(q_hat, d_hat, v, alpha, alpha_dot, g, beta_model, w, 1.0)
        q_hat += dt * o.q_hat_dot
        d_hat += dt * o.delta_hat_dot
        v += dt * (g * alpha - beta_true * alpha_ddot + delta)
        out.append(o.delta)
    return np.array(out)


def test_estimate_converges_to_a_constant_disturbance_with_the_right_model():
    d = _observe(0.03, w=3.0, beta_model=2.33, beta_true=2.33)
    assert d[-1] == pytest.approx(0.03, abs=1e-4)  # double pole at -3: e^-18 after 6 s
    assert abs(d[0]) < 1e-12  # starts at zero, no initial innovation


def test_a_wrong_beta_appears_in_the_estimate_as_minus_d_beta_alpha_ddot():
    # The estimate lumps the model error: delta_hat -> delta - (beta_true - beta_model)
    # alpha_ddot (low-passed), which is why the observer's beta must not be below the plant's.
    d = _observe(0.0, w=20.0, beta_model=2.33, beta_true=5.0)
    t = np.arange(len(d)) * 1e-3
    expected = -(5.0 - 2.33) * (-0.01 * np.sin(t))
    assert np.abs(d[-1000:] - expected[-1000:]).max() < 0.1 * np.abs(expected).max()


def test_the_estimate_is_clipped_and_frozen_at_zero_bandwidth():
    o = observer_rhs(0.0, 2.0, 1.0, 0.0, 0.0, 9.81, 2.0, 3.0, 0.5)
    assert o.delta == 0.5
    o = observer_rhs(0.0, 0.0, 1.0, 0.0, 0.0, 9.81, 2.0, 0.0, 0.5)
    assert o.delta_hat_dot == 0.0


def test_generator_carries_the_observer_states_after_the_weights():
    p = AGICTParams(law='stabilized', accel_to_tilt=1 / 9.81, flat_length=2.33,
                    ref_jerk_limit=0.2, dob_bandwidth=3.0, dob_length=5.0)
    assert p.extra_states == ('a_r', 'q_hat', 'delta_hat')
    g = AGICT(p)
    g.reset(0.0, 0.1)
    assert g.state.size == W_START + p.neurons + 3
    assert g.state[-2] == pytest.approx(0.1) and g.state[-1] == 0.0
    out = g.law(g.state, DesiredForward(0.0, 0.0, 0.0), 0.0, 0.1, 0.0, 0.0)
    assert out.state_dot.size == g.state.size
    with pytest.raises(ValueError, match='accel_to_tilt'):
        AGICTParams(law='stabilized', dob_bandwidth=3.0)


def _worst(overrides):
    cfg = load_config(packaged_config('default.yaml'), overrides=overrides)
    corners = corner_plants(cfg.plant.vehicle, 0.5) + [('nominal', cfg.plant.vehicle)]
    return max(float(np.max(closed_loop_linearization(cfg, vehicle=v).eigenvalues.real))
               for _, v in corners)


def test_observer_with_the_largest_beta_keeps_every_corner_stable_and_nominal_beta_does_not():
    # With the observer's beta >= the plant's the spurious loop through delta_hat only damps:
    # all 16 corners of +-50 % and the nominal plant stay stable (slowest mode the design's
    # -0.10 1/s). With the nominal beta (2.33 m) the beta = 5 m corners go unstable.
    w = 'trajectory_generator.agict.dob_bandwidth=3.0'
    assert _worst([w, 'trajectory_generator.agict.dob_length=5.0']) < -0.09
    assert _worst([w]) > 1.0
