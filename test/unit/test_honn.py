"""HONN basis (eqs 1-4), P_W (eq 79) and the AGICT weight law (eq 77)."""

import numpy as np
import pytest

from wip_control.core.honn import (
    AGICT,
    AGICTParams,
    DesiredForward,
    HONNBasis,
    lyapunov_P_W,
    monomial_exponents,
)


def test_lyapunov_equation_residual_is_zero_and_P_W_positive_definite():
    for k1, k2 in ((1.0, 2.0), (4.0, 1.0), (0.3, 5.0)):
        P = lyapunov_P_W(k1, k2, (1.0, 2.0))
        Am = np.array([[0.0, 1.0], [-k1, -k2]])
        assert np.abs(Am.T @ P + P @ Am + np.diag([1.0, 2.0])).max() < 1e-12
        assert np.allclose(P, P.T) and np.linalg.eigvalsh(P).min() > 0


def test_paper_basis_has_65_non_constant_monomials_of_degree_1_to_3():
    E = monomial_exponents(6, 65, 3)
    assert E.shape == (65, 6)
    deg = E.sum(axis=1)
    assert deg.min() == 1 and deg.max() == 3
    assert (deg == 1).sum() == 6 and (deg == 2).sum() == 21 and (deg == 3).sum() == 38
    assert len({tuple(r) for r in E}) == 65  # no repeated neuron
    with pytest.raises(ValueError, match='raise honn.max_order'):
        monomial_exponents(6, 100, 3)


def test_basis_satisfies_lemma_1_bounds():
    rng = np.random.default_rng(3)
    basis = HONNBasis(6, 65, 3)
    normalized = HONNBasis(6, 65, 3, normalize=True)
    for z in rng.normal(scale=3.0, size=(500, 6)):
        S = basis(z)
        lam = np.linalg.eigvalsh(np.outer(S, S)).max()
        assert S @ S < 65  # eq 4, second bound: every |s_i| < 1
        assert lam == pytest.approx(S @ S, rel=1e-9)  # rank one: lambda_max = S^T S
        Sn = normalized(z)
        assert np.linalg.eigvalsh(np.outer(Sn, Sn)).max() < 1.0  # eq 4, first bound


def test_basis_is_the_column_order_product_of_its_powers_bit_for_bit():
    """S_i = prod_j t_j^d_j(i), t = tanh(z / scale), t^e = t^(e-1) t, multiplied over the
    columns in order (the definition the batch engine also follows): the factor tables give
    exactly that, normalised or not, for the paper's basis and for other sizes and orders."""
    rng = np.random.default_rng(11)
    for m, l, order, scale, normalize in ((6, 65, 3, None, False),
                                          (6, 65, 3, [1e3, 0.5, 1e3, 0.5, 0.05, 0.05], True),
                                          (6, 120, 4, None, True), (3, 10, 4, None, False),
                                          (6, 6, 1, None, False)):
        basis = HONNBasis(m, l, order, None if scale is None else np.array(scale), normalize)
        for z in rng.normal(scale=2.0, size=(300, m)):
            t = np.tanh(z / basis.input_scale)
            expected = []
            for row in basis.exponents:
                prod = 1.0
                for j, e in enumerate(row):
                    power = 1.0
                    for _ in range(e):
                        power = power * t[j]
                    prod = prod * power
                expected.append(basis.factor * prod)
            assert basis(z).tolist() == expected
        # Each call returns its own array (the power table is the basis' scratch space).
        first = basis(np.full(m, 0.3))
        kept = first.copy()
        basis(np.full(m, -0.7))
        assert np.array_equal(first, kept)


def test_weight_law_direction_and_sigma_modification():
    p = AGICTParams()
    g = AGICT(p)
    state = np.concatenate([[0.0, 0.0, 0.0, 0.0], np.full(p.neurons, 0.05)])
    d = DesiredForward(0.0, 0.0, 0.0)
    # No tracking error (s = x_r, v = v_r): only the sigma term, W_dot = -gamma sigma W.
    out = g.law(state, d, 0.0, 0.0, 0.0, 0.0)
    assert np.allclose(out.state_dot[4:], -p.gamma_w * p.sigma * state[4:])
    # v above its reference: eq 77 moves W along +S * (P_W phi_tilde)_2 (b < 0 compensation).
    state[4:] = 0.0
    out = g.law(state, d, 0.0, 0.3, 0.0, 0.0)
    S = g.basis(np.array([0.0, 0.0, 0.0, 0.3, 0.0, 0.0]))
    expected = p.gamma_w * S * (g.P_W[0, 1] * 0.0 + g.P_W[1, 1] * 0.3)
    assert np.allclose(out.state_dot[4:], expected)
    # The tilt reference is a double integrator of v_hat (eq 69).
    assert out.state_dot[0] == state[1] and out.state_dot[1] == out.tilt_acc_d


def test_initial_weights_are_seeded_with_the_printed_magnitude():
    g1, g2 = AGICT(AGICTParams(seed=4)), AGICT(AGICTParams(seed=4))
    g1.reset(0.0, 0.084)
    g2.reset(0.0, 0.084)
    assert np.array_equal(g1.state, g2.state)
    assert np.allclose(np.abs(g1.state[4:]), 0.05)
    assert g1.state[2] == 0.0 and g1.state[3] == 0.084  # reference model starts at the plant


@pytest.mark.parametrize('kwargs, match', [
    ({'neurons': 0}, 'agict.neurons'),
    ({'input_scale': (1.0, 1.0)}, 'agict.input_scale must be a list of 6'),
    ({'k1': -1.0}, r'agict\.k1 must be finite and > 0'),
    ({'law': 'other'}, 'agict.law'),
])
def test_bad_agict_parameters_are_rejected_naming_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        AGICTParams(**kwargs)


def _neuron_peaks(honn_inputs):
    """max_t |s_i(z(t))| of every neuron along the paper scenario (5 s, sampled)."""
    from wip_control.core.closed_loop import run_sampled
    from wip_control.core.config import load_config, packaged_config
    cfg = load_config(packaged_config('paper.yaml'),
                      overrides=[f'trajectory_generator.agict.honn_inputs={honn_inputs}'])
    sig = run_sampled(cfg, 'adaptive').signals
    g = AGICT(cfg.trajectory_generator.agict)
    peaks = np.zeros(g.params.neurons)
    state = np.zeros(4 + g.params.neurons)
    for k in range(0, len(sig['t']), 10):
        state[0], state[1] = sig['tilt_d'][k], sig['tilt_rate_d'][k]
        desired = DesiredForward(sig['x_d'][k], sig['v_d'][k], 0.0)
        S = g.basis(g.honn_input(state, desired, sig['s'][k], sig['v'][k], sig['tilt'][k],
                                 sig['tilt_rate'][k]))
        peaks = np.maximum(peaks, np.abs(S))
    return peaks


def test_eq73_inputs_leave_most_neurons_dead_and_the_error_inputs_activate_all():
    # With zeta2d = zeta2d_dot = 0 every monomial containing them is identically zero: 16 of
    # the 65 eq-73 neurons are ever non-zero (4 linear, 10 quadratic, 2 cubic in s, v,
    # zeta3d, zeta3d_dot). The 'errors' set has six inputs that all vary: all 65 are active.
    paper = _neuron_peaks('eq73')
    assert np.count_nonzero(paper) == 16
    errors = _neuron_peaks('errors')
    assert np.count_nonzero(errors) == 65 and errors.min() > 1e-12


def test_uniform_initial_weights_are_inside_the_magnitude():
    g = AGICT(AGICTParams(seed=4, w0_draw='uniform'))
    g.reset(0.0, 0.084)
    w = g.state[4:]
    assert np.all(np.abs(w) < 0.05) and np.std(w) < 0.05 / np.sqrt(3) * 1.5
    assert len(np.unique(np.abs(w))) == w.size  # not a sign pattern
