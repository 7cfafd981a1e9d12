"""Safety behaviour through the real graph: the tilt FAULT latch (zero torque) and stale
``cmd_vel`` (ramped to zero, reported)."""

from __future__ import annotations

from conftest import load_json, node_status, PAPER, probe_cmd, start_graph, wait_file
import numpy as np
import pytest

from wip_control.core.counters import STALE_INPUTS
from wip_control.tools.processes import wait_for
from wip_control.wire.layouts import CONTROLLER_STATE_LAYOUT, TILT_REFERENCE_LAYOUT


@pytest.mark.timeout(120)
def test_tilt_beyond_the_limit_latches_a_fault_with_zero_torque(run_bringup):
    # Start beyond safety.tilt_limit (1.2 rad) but short of the fall (moved to 1.5 rad).
    code, output, run_dir = run_bringup(
        '--config', str(PAPER), '--no-record', '--duration', '2.0',
        '--set', 'plant.initial.tilt=1.25', '--set', 'plant.sim.fall_tilt=1.5')
    assert code == 0, output  # a fall is a result, not a failure
    summary = load_json(run_dir / 'summary.json')
    assert summary['metrics']['fell'] is True
    cs = np.load(run_dir / 'collected.npz')['controller_state']
    ci = CONTROLLER_STATE_LAYOUT.index
    assert cs.shape[0] >= 1
    assert np.all(cs[:, ci('fault')] == 1.0)
    assert np.all(cs[:, ci('tau_left')] == 0.0) and np.all(cs[:, ci('tau_right')] == 0.0)


@pytest.mark.timeout(120)
def test_a_stale_cmd_vel_is_flagged_and_reported(processes, tmp_path):
    out = tmp_path / 'probe.json'
    processes.start('probe', probe_cmd('observe', str(out)))
    start_graph(processes, tmp_path, 'adaptive',
                ('plant.sim.pacing=lockstep', 'plant.sim.duration=600.0'),
                wait_for=('topic_probe',))
    wait_file(out, 60, 'the graph to run', lambda d: d['tilt_stale'] == 0.0
              and len(d['controller_torques']) > 20)
    processes.stop('command')
    # After cmd_timeout = 0.5 s of sim time without a command the generator ramps to zero.
    doc = wait_file(out, 60, 'cmd_stale in tilt_reference', lambda d: d['tilt_stale'] == 1.0)
    wait_for(lambda: (node_status(load_json(out), 'trajectory_generator') or {}).get(
        'message', '').startswith('cmd_vel stale'), 30, 'the generator to report it')
    status = node_status(load_json(out), 'trajectory_generator')
    assert status['level'] == 1 and int(status['values'][STALE_INPUTS]) == 1
    assert doc['tilt_stale'] == 1.0
    assert TILT_REFERENCE_LAYOUT.index('cmd_stale') > 0
