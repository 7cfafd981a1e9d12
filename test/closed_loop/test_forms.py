"""The two closed-loop forms: sampled converges to continuous as Tc -> 0; determinism."""

import numpy as np

from wip_control.core.closed_loop import run_continuous, run_sampled
from wip_control.core.config import load_config, packaged_config

# A 0.5 s paper-scenario excerpt with the yaw read as -3 degrees and a wide boundary layer
# (eps = 0.05 rad/s), so that every Tc below stays well inside the Tc/eps < 2 region of
# DESIGN.md: the comparison then measures the sampling error, not sliding-mode chattering.
OVERRIDES = ['plant.initial.yaw=-0.0524', 'adaptive_controller.adaptive.boundary_width=0.05']
STATE = ('yaw', 'tilt', 'omega', 'v', 'tilt_rate', 'tilt_d')


def _at(result, times):
    t = result.signals['t']
    idx = [int(np.argmin(np.abs(t - tt))) for tt in times]
    return np.array([[result.signals[k][i] for k in STATE] for i in idx])


def test_sampled_form_converges_to_the_continuous_form_as_tc_shrinks():
    times = np.linspace(0.1, 0.5, 5)
    ref_cfg = load_config(packaged_config('paper.yaml'), overrides=OVERRIDES
                          + ['plant.sim.control_period=0.00025'])
    ref = _at(run_continuous(ref_cfg, 'adaptive', duration=0.5), times)
    errors = []
    for tc in (0.004, 0.002, 0.001):
        cfg = load_config(packaged_config('paper.yaml'),
                          overrides=OVERRIDES + [f'plant.sim.control_period={tc}'])
        errors.append(np.abs(_at(run_sampled(cfg, 'adaptive', duration=0.5), times) - ref)
                      .max())
    # First order (Euler controller states, ZOH torque): halving Tc roughly halves the error.
    assert errors[0] > errors[1] > errors[2]
    assert 1.5 < errors[0] / errors[1] < 3.0 and 1.5 < errors[1] / errors[2] < 3.0
    assert errors[2] < 1e-3


def test_sampled_runs_are_deterministic():
    cfg = load_config(packaged_config('paper.yaml'))
    a = run_sampled(cfg, 'adaptive', duration=0.3)
    b = run_sampled(cfg, 'adaptive', duration=0.3)
    for k in a.signals:
        assert np.array_equal(a.signals[k], b.signals[k], equal_nan=True), k


def test_baseline_run_records_no_adaptive_internals():
    cfg = load_config(packaged_config('paper.yaml'))
    r = run_sampled(cfg, 'baseline', duration=0.1)
    assert np.all(np.isnan(r.signals['z_yaw'])) and r.metrics['t_z_converged'] is None
    assert np.all(np.isfinite(r.signals['tau1']))
