"""The stabilised tilt-reference law of :mod:`wip_control.core.honn` (README "Beyond the
paper")."""

from dataclasses import replace
import math

import numpy as np
import pytest

from wip_control.core.config import load_config, packaged_config
from wip_control.core.honn import AGICT, AGICTParams, DesiredForward, initial_state

REST = DesiredForward(0.0, 0.0, 0.0)


@pytest.fixture(scope='module')
def params():
    # The law without the disturbance estimate (its own tests: test_disturbance_observer.py).
    agict = load_config(packaged_config('default.yaml')).trajectory_generator.agict
    return replace(agict, dob_bandwidth=0.0)


def _state(p, tilt_d=0.0, rate_d=0.0, x_r=0.0, v_r=0.0, a_r=0.0, W=None):
    W = np.zeros(p.neurons) if W is None else W
    extra = [a_r] if p.jerk_limited else []
    return np.concatenate([[tilt_d, rate_d, x_r, v_r], W, extra])


def test_paper_law_ignores_every_stabilized_parameter():
    plain = AGICT(AGICTParams())
    loaded = AGICT(AGICTParams(K_s=(1.0,) * 6, honn_error_weights=(2.0,) * 6, x_err_limit=0.1,
                               accel_to_tilt=0.1, flat_length=2.0, ref_jerk_limit=0.2,
                               tilt_limit_bandwidth=3.0, honn_limit=0.01))
    rng = np.random.default_rng(0)
    for _ in range(50):
        state = rng.normal(size=4 + 65)
        d = DesiredForward(*rng.normal(size=3))
        x = rng.normal(size=4)
        a, b = plain.law(state, d, *x), loaded.law(state, d, *x)
        for u, v in zip(a, b):
            assert np.array_equal(np.asarray(u), np.asarray(v))
    assert initial_state(AGICTParams(ref_jerk_limit=0.2), 0.0, 0.0).size == 4 + 65


def test_linear_term_is_minus_K_s_x_s_with_the_flat_output_feedforward(params):
    g = AGICT(params)
    p = params
    # At rest with the reference at rest, x_s is the measured state directly.
    out = g.law(_state(p, tilt_d=0.01, rate_d=-0.02), REST, 0.1, 0.05, 0.003, -0.004)
    xs = np.array([0.1, 0.05, 0.01, -0.02, 0.003, -0.004])
    assert out.tilt_acc_linear == pytest.approx(-np.dot(p.K_s, xs), rel=1e-12)
    # A reference acceleration a_r shifts the tilt targets by a_r / g and the position target
    # by -beta a_r / g (flat output s + beta alpha): the state that holds it gives zero action.
    a_r = 0.2
    tilt = p.accel_to_tilt * a_r
    s = -p.flat_length * tilt
    state = _state(p, tilt_d=tilt, a_r=a_r, v_r=0.3)
    d = DesiredForward(0.0, 0.3, 0.0)  # v_d = v_r: the reference's jerk is -gain * a_r ...
    _, j_r = g.forward_reference(state, d)
    out = g.law(state, d, s - p.flat_length * 0.0, 0.3 - p.flat_length * p.accel_to_tilt * j_r,
                tilt, p.accel_to_tilt * j_r)
    xs = g.stabilized_state(state, a_r, j_r, s, 0.3 - p.flat_length * p.accel_to_tilt * j_r,
                            tilt, p.accel_to_tilt * j_r)
    assert np.allclose(xs, [0.0, 0.0, 0.0, -p.accel_to_tilt * j_r, 0.0, 0.0], atol=1e-15)
    assert out.tilt_acc_linear == pytest.approx(-p.K_s[3] * xs[3], rel=1e-9)


def test_position_error_feedback_is_bounded(params):
    g = AGICT(params)
    far = g.law(_state(params), REST, 100.0, 0.0, 0.0, 0.0)
    edge = g.law(_state(params), REST, params.x_err_limit, 0.0, 0.0, 0.0)
    assert far.tilt_acc_linear == edge.tilt_acc_linear
    # The clipped position feedback still outweighs the largest HONN bias (see README).
    assert params.K_s[0] * params.x_err_limit > params.honn_limit


def test_honn_output_is_clipped_and_its_weights_follow_c_dot_x_s(params):
    g = AGICT(params)
    W = np.full(params.neurons, 50.0)
    out = g.law(_state(params, W=W), DesiredForward(0.0, 0.4, 0.0), 0.0, 0.5, 0.01, 0.0)
    assert out.tilt_acc_honn == pytest.approx(params.honn_limit)
    a_r, j_r = g.forward_reference(_state(params, W=W), DesiredForward(0.0, 0.4, 0.0))
    xs = g.stabilized_state(_state(params, W=W), a_r, j_r, 0.0, 0.5, 0.01, 0.0)
    S = g.basis(np.array([0.0, 0.4, 0.0, 0.5, 0.0, 0.0]))
    expected = params.gamma_w * (S * float(np.dot(params.honn_error_weights, xs))
                                 - params.sigma * W)
    assert np.allclose(out.state_dot[4:4 + params.neurons], expected)


def test_tilt_reference_stays_inside_its_limit_under_any_demand(params):
    """Integrate the generator alone with a measured state that demands ever more tilt."""
    g = AGICT(params)
    state = _state(params)
    dt = 1e-3
    peak = 0.0
    for _ in range(4000):
        # Vehicle far behind a fast reference: the linear term pushes the tilt forward hard.
        out = g.law(state, DesiredForward(0.0, 2.0, 0.0), -5.0, -1.0, 0.0, 0.0)
        state = state + dt * out.state_dot
        peak = max(peak, abs(state[0]))
    assert peak <= params.tilt_limit * (1.0 + 1e-3)
    assert state[0] == pytest.approx(params.tilt_limit, rel=1e-2)  # held at the limit
    assert abs(state[1]) < 1e-3


def test_jerk_limited_reference_respects_its_bounds_and_does_not_overshoot(params):
    g = AGICT(params)
    state = _state(params)
    dt = 1e-3
    a_max = j_max = v_max = 0.0
    prev_a = 0.0
    for _ in range(int(12.0 / dt)):
        d = DesiredForward(0.0, 0.5, 0.0)  # a step of the (shaped) velocity
        a_r, _ = g.forward_reference(state, d)
        out = g.law(state, d, state[2], state[3], 0.0, 0.0)
        state = state + dt * out.state_dot
        a_max = max(a_max, abs(a_r))
        j_max = max(j_max, abs((state[-1] - prev_a) / dt))
        prev_a = state[-1]
        v_max = max(v_max, state[3])
    assert a_max <= params.ref_accel_limit + 1e-12
    assert j_max <= params.ref_jerk_limit * (1.0 + 1e-9)
    assert state[3] == pytest.approx(0.5, abs=1e-3)
    # Braking on sqrt(j_max |e|) reaches v_d without overshoot (beyond the Euler error of
    # dt = 1 ms, ~1e-4 m/s; the tighter 2 j_max curve overshoots ~5 % here).
    assert v_max < 0.5 + 1e-3


@pytest.mark.parametrize('kwargs, match', [
    ({'honn_error_weights': (1.0,) * 5}, 'agict.honn_error_weights must be a list of 6'),
    ({'x_err_limit': 0.0}, 'agict.x_err_limit'),
    ({'accel_to_tilt': -1.0}, 'agict.accel_to_tilt'),
    ({'tilt_limit_bandwidth': 0.0}, 'agict.tilt_limit_bandwidth'),
    ({'ref_jerk_limit': -1.0}, 'agict.ref_jerk_limit'),
    ({'ref_gains': (1.0,)}, 'agict.ref_gains must be a list of 2'),
    ({'flat_length': math.nan}, 'agict.flat_length'),
])
def test_bad_stabilized_parameters_are_rejected_naming_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        AGICTParams(**kwargs)
