"""Run metrics (:mod:`wip_control.core.metrics`) on series with known answers."""

import math

import numpy as np
import pytest

from wip_control.core.metrics import (
    compute_metrics,
    format_table,
    markdown_table,
    METRIC_KEYS,
    settled_time,
    Z_TOL,
)


def signals(n: int = 101, **over) -> dict[str, np.ndarray]:
    t = np.linspace(0.0, 1.0, n)
    out = {'t': t, 'yaw': np.zeros(n), 'yaw_d': np.zeros(n), 'tilt': np.zeros(n),
           'tilt_d': np.zeros(n), 'v': np.ones(n), 'tau1': np.zeros(n), 'tau2': np.zeros(n),
           'z_yaw': np.zeros(n), 'z_tilt': np.zeros(n)}
    out.update(over)
    return out


def test_rms_final_and_peak_values():
    n = 101
    t = np.linspace(0.0, 1.0, n)
    m = compute_metrics(signals(yaw=np.full(n, 0.3), tilt=np.where(t < 0.5, 0.2, -0.2),
                                tau1=np.sin(2 * np.pi * t) * 4.0, tau2=-7.0 * t), fell=False)
    assert m['yaw_rms'] == pytest.approx(0.3)
    assert m['yaw_error_final'] == pytest.approx(0.3)
    assert m['tilt_rms'] == pytest.approx(0.2)
    assert m['tau1_max'] == pytest.approx(4.0, rel=1e-3)
    assert m['tau2_max'] == pytest.approx(7.0)
    assert m['fell'] is False and list(m) == list(METRIC_KEYS)


def test_first_time_below_the_velocity_threshold():
    t = np.linspace(0.0, 1.0, 101)
    m = compute_metrics(signals(v=0.5 - t), fell=False)  # |v| < 0.01 first at t = 0.5
    assert m['t_v_below_0p01'] == pytest.approx(0.5)
    m = compute_metrics(signals(v=1.0 - t), fell=False)
    assert m['v_final'] == pytest.approx(0.0)
    assert compute_metrics(signals(), fell=True)['t_v_below_0p01'] is None


def test_z_converged_is_the_start_of_the_final_stretch_inside_the_tolerance():
    t = np.linspace(0.0, 1.0, 101)
    z = np.where(t < 0.4, 1.0, 0.5 * Z_TOL)
    z[20] = 0.0  # a pass through zero early on does not count
    m = compute_metrics(signals(z_tilt=z), fell=False)
    assert m['t_z_converged'] == pytest.approx(0.4)
    z[-1] = 2 * Z_TOL  # out of tolerance at the end: never converged
    assert compute_metrics(signals(z_tilt=z), fell=False)['t_z_converged'] is None
    nan = np.full(101, math.nan)  # a controller without z (the baseline)
    assert compute_metrics(signals(z_yaw=nan, z_tilt=nan), fell=False)['t_z_converged'] is None


def test_settled_time_edge_cases():
    t = np.arange(4.0)
    assert settled_time(t, np.array([True] * 4)) == 0.0
    assert settled_time(t, np.array([False, True, False, True])) == 3.0
    assert settled_time(t, np.array([], dtype=bool)) is None


def test_tables_have_one_row_per_run_and_a_dash_for_never():
    results = {'a': compute_metrics(signals(), fell=False),
               'b': compute_metrics(signals(), fell=True)}
    text = format_table(results).splitlines()
    assert len(text) == 4 and text[2].startswith('a ') and text[3].startswith('b ')
    md = markdown_table(results).splitlines()
    assert len(md) == 4 and md[3].endswith('| yes |') and ' - |' in md[2]


def test_tilt_tracking_error_is_alpha_minus_zeta3d_beside_the_rms_of_alpha():
    n = 101
    t = np.linspace(0.0, 1.0, n)
    tilt_d = 0.1 * np.sin(2 * np.pi * t)
    m = compute_metrics(signals(tilt=tilt_d + 0.01, tilt_d=tilt_d), fell=False)
    assert m['tilt_tracking_rms'] == pytest.approx(0.01)  # a constant offset of 0.01 rad
    assert m['tilt_rms'] > 5 * m['tilt_tracking_rms']  # RMS(alpha) is mostly the reference


def test_yaw_error_at_t_is_reported_signed_and_unsigned():
    m = compute_metrics(signals(yaw=np.full(101, -0.4)), fell=False)
    assert m['yaw_error_final_signed'] == pytest.approx(-0.4)
    assert m['yaw_error_final'] == pytest.approx(0.4)


def test_z_in_the_boundary_layer_per_channel_against_its_width():
    t = np.linspace(0.0, 1.0, 101)
    eps = 3e-3
    z_yaw = np.where(t < 0.3, 0.1, 0.5 * eps)
    z_tilt = np.where(t < 0.6, 2 * eps, -0.9 * eps)  # inside 2 eps at once, inside eps at 0.6
    m = compute_metrics(signals(z_yaw=z_yaw, z_tilt=z_tilt), fell=False, boundary_width=eps)
    assert m['t_z_yaw_in_layer'] == pytest.approx(0.3)
    assert m['t_z_tilt_in_layer'] == pytest.approx(0.6)
    assert m['boundary_width'] == eps
    z_tilt[-1] = 1.5 * eps  # out of the layer at the end: not settled
    m = compute_metrics(signals(z_yaw=z_yaw, z_tilt=z_tilt), fell=False, boundary_width=eps)
    assert m['t_z_tilt_in_layer'] is None and m['t_z_yaw_in_layer'] == pytest.approx(0.3)
    # Without a width (a bag of unknown configuration) or without z there is no such time.
    assert compute_metrics(signals(z_yaw=z_yaw), fell=False)['t_z_yaw_in_layer'] is None
    nan = np.full(101, math.nan)
    m = compute_metrics(signals(z_yaw=nan, z_tilt=nan), fell=False, boundary_width=eps)
    assert m['t_z_yaw_in_layer'] is None and m['t_z_tilt_in_layer'] is None


def test_paper_scenario_adaptive_z_settles_after_the_continuous_restart():
    # After the z-continuity fix the adaptive run's z settles (within Z_TOL) before 5 s; the
    # old jump at the window restart left it unsettled (t_z_converged None).
    from wip_control.core.closed_loop import run_sampled
    from wip_control.core.config import load_config, packaged_config
    cfg = load_config(packaged_config('paper.yaml'))
    m = run_sampled(cfg, 'adaptive').metrics
    assert m['t_z_converged'] is not None and 3.0 < m['t_z_converged'] < 5.0
    assert m['t_z_yaw_in_layer'] is not None and m['boundary_width'] == 3e-3
    old = load_config(packaged_config('paper.yaml'),
                      overrides=['adaptive_controller.adaptive.z_at_gain_jump=jump'])
    assert run_sampled(old, 'adaptive').metrics['t_z_converged'] is None
