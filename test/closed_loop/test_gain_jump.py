"""z across the LQR window restart of the paper scenario (t = tf = 3 s), in both forms.

With ``after_tf: restart`` the damping gain jumps from 0 (``P(tf) = 0``) to ``C_d(0)`` at 3 s.
``z_at_gain_jump: jump`` (the old behaviour) lets z jump by ``dLambda e(3)`` (~+0.030 yaw,
-0.011 tilt); ``continuous`` shifts ``eta_l`` so that z has no jump: its change over the
restart step is then of the size of an ordinary step of its dynamics.
"""

import numpy as np
import pytest

from wip_control.core.closed_loop import run_continuous, run_sampled
from wip_control.core.config import load_config, packaged_config


def _dz_at_restart(run, option):
    cfg = load_config(packaged_config('paper.yaml'),
                      overrides=[f'adaptive_controller.adaptive.z_at_gain_jump={option}'])
    r = run(cfg, 'adaptive', duration=3.01)
    t = r.signals['t']
    z = np.vstack([r.signals['z_yaw'], r.signals['z_tilt']])
    i = int(np.argmin(np.abs(t - 3.0)))
    assert abs(t[i] - 3.0) < 1e-9
    return np.abs(z[:, i + 1] - z[:, i]), np.abs(z[:, i] - z[:, i - 1])


@pytest.mark.parametrize('run', [run_sampled, run_continuous], ids=['sampled', 'continuous'])
def test_z_has_no_jump_at_the_window_restart_and_the_old_option_keeps_it(run):
    old, old_before = _dz_at_restart(run, 'jump')
    new, new_before = _dz_at_restart(run, 'continuous')
    # The old jump is C_m(0) e(3): 0.030 yaw, 0.011 tilt, far above an ordinary step (< 1e-3).
    assert old[0] > 0.025 and old[1] > 0.009
    assert old_before.max() < 1e-3
    # Kept continuous: the restart step changes z by less than 5 % of the old jump (the
    # continuous form's first RK4 stage still sees the old gains with the shifted eta_l).
    assert np.all(new < 0.05 * old)
    assert np.allclose(new_before, old_before, atol=1e-4)  # nothing else changed before 3 s
