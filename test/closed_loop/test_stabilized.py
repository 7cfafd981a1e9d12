"""The working stack (``config/default.yaml``) in the sampled closed loop: the 60 s command
sequence with the Section VI disturbances, scaled plants, the paper's 5 s scenario."""

from dataclasses import replace

import numpy as np
import pytest

from wip_control.core.closed_loop import run_sampled
from wip_control.core.config import load_config, packaged_config
from wip_control.tools.sweep import run_metrics


def _cfg(scenario, overrides=()):
    return load_config(packaged_config('default.yaml'), scenario, list(overrides))


def _chatter_ratio(x):
    """Total variation at 1 kHz over the total variation of every 10th sample: ~1 for a smooth
    signal, ~10 for one that alternates sample to sample (sliding-mode chattering)."""
    return np.sum(np.abs(np.diff(x))) / max(np.sum(np.abs(np.diff(x[::10]))), 1e-12)


@pytest.fixture(scope='module')
def sequence():
    cfg = _cfg('sequence_60s')
    assert cfg.plant.sim.duration == 60.0
    r = run_sampled(cfg, 'adaptive')
    return cfg, r, run_metrics(r.signals, r.fell, 60.0)


def test_sixty_second_sequence_never_falls_and_tracks_the_shaped_command(sequence):
    _, r, m = sequence
    assert not r.fell and m['completed']
    s = r.signals
    # The command visits 0 -> 0.5 -> 0 -> -0.3 -> 0 m/s and +-0.3 rad/s.
    assert set(np.round(s['cmd_v'], 6)) == {0.0, 0.5, -0.3}
    assert set(np.round(s['cmd_omega'], 6)) == {0.0, 0.3, -0.3}
    # Nominal: v_rms 0.043 m/s (the d_alpha = 0.5 sin t ripple, ~0.03 m/s rms, and the
    # non-minimum-phase transients); w_rms 0.036 rad/s (reference-model lag). 2x margins.
    assert m['v_rms'] < 0.08
    assert m['w_rms'] < 0.07
    # Every step settles into the bands (0.1 m/s, 0.05 rad/s) of the raw command; nominal
    # worst 3.7 s (jerk-limited reference) and 0.9 s.
    assert m['v_settle'] is not None and m['v_settle'] < 6.0
    assert m['w_settle'] is not None and m['w_settle'] < 2.0
    # Tilt stays within the generator's limit (0.05 rad) plus the reference-model transient.
    assert m['tilt_max'] < 0.06


def test_sixty_second_sequence_has_no_torque_chatter_and_bounded_estimates(sequence):
    cfg, r, m = sequence
    s = r.signals
    for k in ('tau_left', 'tau_right', 'tau1', 'tau2'):
        assert _chatter_ratio(s[k]) < 1.1, k  # nominal 1.00
    assert m['torque_tv'] < 30.0  # N*m/s per wheel; nominal 10
    assert m['torque_max'] < cfg.adaptive_controller.safety.torque_limit
    theta = np.vstack([s[f'theta_hat_{i}'] for i in range(4)])
    assert np.all(theta <= cfg.adaptive_controller.adaptive.theta_max)
    assert np.all(theta >= 0.0)
    # HONN weights: initial |W| = 0.05 sqrt(65) = 0.40; sigma modification keeps them there.
    assert np.max(s['w_norm']) < 1.0
    tg = s['tilt_acc_d']
    assert np.all(np.isfinite(tg))


@pytest.mark.parametrize('scale', [0.5, 1.5])
def test_scaled_plants_stay_up_with_the_nominal_design(scale):
    """First 22 s of the sequence (0.5 m/s, a turn at speed, stop) with masses and inertias
    scaled together; the 60 s numbers for x0.5 .. x1.5 are in the README (wip-sweep --scales)."""
    cfg = _cfg('sequence_60s')
    plant = replace(cfg.plant, vehicle=cfg.plant.vehicle.scaled(mass=scale, inertia=scale))
    r = run_sampled(replace(cfg, plant=plant), 'adaptive', duration=22.0)
    m = run_metrics(r.signals, r.fell, 22.0)
    assert not r.fell
    assert m['v_rms'] < 0.12 and m['w_rms'] < 0.07
    assert m['tilt_max'] < 0.06


def test_worst_beta_corner_stays_up():
    """M x0.5 with I_M x1.5: beta = 5.0 m instead of 2.33 (zero at 1.40 instead of 2.05 rad/s,
    3x the tilt inertia m22): the hardest +-50 % plant for the forward loop."""
    cfg = _cfg('sequence_60s', ['plant.vehicle.M=7.5', 'plant.vehicle.I_M=30.0'])
    r = run_sampled(cfg, 'adaptive', duration=22.0)
    m = run_metrics(r.signals, r.fell, 22.0)
    assert not r.fell
    assert m['v_rms'] < 0.2  # graceful: ~0.1 m/s, twice the nominal
    assert m['torque_max'] < cfg.adaptive_controller.safety.torque_limit


def test_paper_scenario_with_the_working_stack():
    cfg = _cfg('paper')
    r = run_sampled(cfg, 'adaptive')
    assert not r.fell and r.signals['t'][-1] == pytest.approx(5.0)
    s = r.signals
    # Forward velocity from 0.084 m/s to the commanded 0, heading on the -0.05 rad/s ramp.
    # The jerk-limited reference brakes the initial 0.084 m/s gently: v_r(5 s) ~ 0.01 m/s.
    assert abs(s['v_r'][-1]) < 0.02 and abs(s['v'][-1]) < 0.06
    assert abs(s['omega'][-1] + 0.05) < 0.01
    assert np.max(np.abs(s['yaw'] - s['yaw_d'])) < 0.05
