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

import numpy as np
import pytest

from wip_control.closed_loop import run_sampled
from wip_control.config import load_config
from wip_control.kinematics import Geometry, measure
from wip_control.layouts import CONTROLLER_STATE_LAYOUT, TILT_REFERENCE_LAYOUT

from conftest import load_json, PAPER

TILT_FIELDS = ('yaw_d', 'yaw_rate_d', 'tilt_d', 'tilt_rate_d', 'tilt_acc_d', 'x_d', 'v_d',
               'x_r', 'v_r', 'w_norm')
CONTROLLER_FIELDS = ('z_yaw', 'z_tilt', 'theta_hat_0', 'theta_hat_1', 'theta_hat_2',
                     'theta_hat_3', 'tau1', 'tau2', 'tau_left', 'tau_right')


@pytest.mark.timeout(300)
@pytest.mark.parametrize('controller', ['adaptive', 'baseline'])
def test_lockstep_graph_equals_in_process_sampled_loop(run_bringup, controller):
    code, output, run_dir = run_bringup('--config', str(PAPER), '--controller', controller,
                                        '--mode', 'lockstep', '--no-record')
    assert code == 0, output
    summary = load_json(run_dir / 'summary.json')
    assert summary['ok'], output
    data = np.load(run_dir / 'collected.npz')
    cfg = load_config(PAPER)
    steps = cfg.plant.sim.steps
    t_ns = data['t_ns']
    assert len(t_ns) == steps + 1, 'every state 0..N must have been collected'
    assert np.array_equal(t_ns, np.arange(steps + 1) * cfg.plant.sim.period_ns)

    tr = data['tilt_reference']
    ti = TILT_REFERENCE_LAYOUT.index
    cmd_v, cmd_w = tr[:, ti('cmd_v')], tr[:, ti('cmd_omega')]
    # Deterministic start: the command reached the generator before step 0 and never went stale.
    assert not tr[:, ti('cmd_stale')].any()
    profile = [cfg.command.profile(t) for t in t_ns / 1e9]
    assert np.array_equal(cmd_v, [p[0] for p in profile])
    assert np.array_equal(cmd_w, [p[1] for p in profile])

    ref = run_sampled(cfg, controller, command=lambda k, t: (cmd_v[k], cmd_w[k]))
    sig = ref.signals
    assert not ref.fell and len(sig['t']) == steps + 1
    assert np.array_equal(sig['t'], t_ns / 1e9)

    geometry = Geometry(R=cfg.plant.vehicle.R, d=cfg.plant.vehicle.d)
    states = np.column_stack([sig[k] for k in ('yaw', 's', 'tilt', 'omega', 'v', 'tilt_rate')])
    applied_l = np.concatenate([[0.0], sig['tau_left'][:-1]])
    applied_r = np.concatenate([[0.0], sig['tau_right'][:-1]])
    expected_joints = np.array([measure(x, tl, tr_, geometry)
                                for x, tl, tr_ in zip(states, applied_l, applied_r, strict=True)])
    joints = data['joints']
    bad = np.flatnonzero(np.any(joints != expected_joints, axis=1))
    assert bad.size == 0, f'joint_states differ from the in-process states from step {bad[:1]}'
    assert np.array_equal(data['odom'][:, 0], sig['x'])
    assert np.array_equal(data['odom'][:, 1], sig['y'])

    for name in TILT_FIELDS:
        assert np.array_equal(tr[:, ti(name)], sig[name], equal_nan=True), name
    cs = data['controller_state']
    ci = CONTROLLER_STATE_LAYOUT.index
    for name in CONTROLLER_FIELDS:
        assert np.array_equal(cs[:, ci(name)], sig[name], equal_nan=True), name
    # The torque the plant applied over each period is in the next state's joint efforts,
    # checked bit for bit above (expected_joints uses the in-process torques).

    for name in ('yaw', 's', 'omega', 'v'):  # reconstructed from the wheels (see docstring)
        np.testing.assert_allclose(data[f'signal_{name}'], sig[name], rtol=0, atol=1e-12)
    assert summary['metrics']['fell'] is False
    for key in ('yaw_error_final', 'tilt_rms', 'tau1_max', 'tau2_max'):
        assert summary['metrics'][key] == pytest.approx(ref.metrics[key], rel=1e-9, abs=1e-12)
