"""The central integration test: the lockstep graph of separate processes over real DDS equals
the in-process sampled loop (``closed_loop.run_sampled``) for the paper scenario.

Every node computes with the same ``stack`` cores on the same floats (stamps travel as integer
nanoseconds and are converted with ``ns_to_s``, values as IEEE doubles), so the published values
must be *bit-identical* to the in-process ones, step by step:

* ``joint_states`` of step k equal ``kinematics.measure`` of the in-process state and the torque
  applied over the previous period; odometry x, y equal the state;
* every field of ``tilt_reference`` and ``controller_state`` that ``run_sampled`` records
  (desired trajectory, AGICT internals, z, Theta_hat, tau1, tau2, wheel torques) is equal.

The only non-identical signals are yaw, s, omega and v as *reconstructed from the wheel
measurements* (``body_state`` of ``wheel_from_body``: two roundings, ~1e-16 relative); they are
checked to 1e-12, far below any physical effect and far above that rounding.
"""

from __future__ import annotations

from conftest import DEFAULT, load_json, PAPER
from equality import assert_equals_in_process
import numpy as np
import pytest

from wip_control.core import batch, kernels
from wip_control.core.closed_loop import run_sampled
from wip_control.core.config import load_config


def _assert_graph_equals_in_process(run_bringup, config, scenario, controller, timeout):
    """Run the graph in lockstep and compare it, step by step, with ``run_sampled`` fed the
    command series the graph applied; returns (applied command, profile) per step."""
    args = ['--config', str(config), '--controller', controller, '--mode', 'lockstep',
            '--no-record']
    if scenario:
        args += ['--scenario', scenario]
    code, output, run_dir = run_bringup(*args, timeout=timeout)
    assert code == 0, output
    summary = load_json(run_dir / 'summary.json')
    assert summary['ok'], output
    data = np.load(run_dir / 'collected.npz')
    cfg = load_config(config, scenario)
    applied, profile, ref = assert_equals_in_process(data, cfg, controller)
    assert summary['metrics']['fell'] is False
    for key in ('yaw_error_final', 'tilt_rms', 'tau1_max', 'tau2_max'):
        assert summary['metrics'][key] == pytest.approx(ref.metrics[key], rel=1e-9, abs=1e-12)
    return applied, profile, cfg


@pytest.mark.timeout(300)
@pytest.mark.parametrize('controller', ['adaptive', 'baseline'])
def test_lockstep_graph_equals_in_process_sampled_loop(run_bringup, controller):
    applied, profile, _ = _assert_graph_equals_in_process(run_bringup, PAPER, None, controller,
                                                          180.0)
    # Deterministic start: the command reached the generator before step 0, so for the
    # paper's constant command the applied series is the profile itself.
    assert np.array_equal(applied, profile)


@pytest.mark.timeout(300)
@pytest.mark.skipif(not batch.COMPILED, reason='numba is not installed')
def test_with_compiled_kernels_the_graph_equals_the_in_process_loop_of_the_same_choice(
        run_bringup, processes, monkeypatch):
    """``WIP_KERNELS=compiled`` in the nodes and in this process: bit-identical again. The
    compiled loop differs from the NumPy one (by rounding), so the graph equalling it shows
    that the generator node ran the kernel."""
    processes.env[kernels.ENV] = kernels.COMPILED
    monkeypatch.setenv(kernels.ENV, kernels.COMPILED)
    applied, profile, cfg = _assert_graph_equals_in_process(run_bringup, PAPER, None,
                                                            'adaptive', 180.0)
    assert np.array_equal(applied, profile)
    compiled_run = run_sampled(cfg, 'adaptive')
    monkeypatch.setenv(kernels.ENV, kernels.NUMPY)
    numpy_run = run_sampled(cfg, 'adaptive')
    assert not np.array_equal(compiled_run.signals['tau1'], numpy_run.signals['tau1'])
    np.testing.assert_allclose(compiled_run.signals['tau1'], numpy_run.signals['tau1'],
                               rtol=0.0, atol=1e-9)


@pytest.mark.timeout(900)
def test_sixty_second_sequence_over_the_graph_equals_in_process(run_bringup):
    """Issue 5: the working configuration's 60 s command sequence (velocity and yaw-rate
    steps, Section VI disturbances) over the lockstep graph equals the in-process run."""
    applied, profile, cfg = _assert_graph_equals_in_process(run_bringup, DEFAULT,
                                                            'sequence_60s', 'adaptive', 600.0)
    # Twist carries no stamp, so a command change takes effect when it reaches the generator:
    # the command node publishes on a publish_period sim-time timer, plus DDS delivery (a few
    # steps). The applied series is the profile delayed by at most publish_period + 30 ms.
    period_ns = cfg.plant.sim.period_ns
    max_lag = int(round((cfg.command.publish_period + 0.03) * 1e9 / period_ns))
    differs = np.flatnonzero(np.any(applied != profile, axis=1))
    changes = np.flatnonzero(np.any(np.diff(profile, axis=0) != 0, axis=1)) + 1
    assert changes.size >= 4  # the sequence has velocity and yaw-rate steps
    for k in differs:
        assert np.any((k >= changes) & (k < changes + max_lag)), (k, changes)
