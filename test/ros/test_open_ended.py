"""Issue 11, habit 4: open-ended realtime runs and ``/wip/plant/reset``.

* ``wip-bringup --duration 0`` runs past any configured length until SIGINT, then stops every
  node and exits 0 with its summary (realtime with the working config, the realtime default).
* A vehicle that fell (started at 1.1 rad tilt, beyond what the stack can catch) is paused by
  the plant; ``/wip/plant/reset`` (called by an independent rclpy client) stands it up, every
  node resets its run state, and the stack keeps it up for several seconds of sim time.
"""

from __future__ import annotations

import sys

from conftest import bringup_cmd, DEFAULT, HERE, load_json, node_status, wait_exit, wait_file
import numpy as np
import pytest

from wip_control.core.config import load_config
from wip_control.core.counters import MESSAGES_REJECTED

PROBE_TOPICS = '/clock,/diagnostics'


def _start(processes, tmp_path, *extra, mode='realtime'):
    probe_out = tmp_path / 'probe.json'
    processes.start('probe', [sys.executable, str(HERE / 'probe.py'), 'observe',
                              str(probe_out), '--topics', PROBE_TOPICS])
    run_dir = tmp_path / 'run'
    bringup = processes.start('bringup', bringup_cmd(
        '--run-dir', str(run_dir), '--mode', mode, '--duration', '0', '--no-record',
        *extra))
    return probe_out, run_dir, bringup


def _sim_time(doc) -> float:
    return max(doc['clock'], default=0) / 1e9


def _plant(doc) -> dict:
    return (node_status(doc, 'plant') or {}).get('values', {})


@pytest.mark.timeout(300)
def test_duration_zero_runs_until_sigint_and_exits_0(processes, tmp_path):
    # The configured length (1 s) is not used: the run goes on until SIGINT.
    probe_out, run_dir, bringup = _start(processes, tmp_path, '--set', 'plant.sim.duration=1.0')
    wait_file(probe_out, 180, 'sim time beyond 3 s', lambda doc: _sim_time(doc) > 3.0)
    assert bringup.proc.poll() is None
    result = processes.stop('bringup')
    assert result.returncode == 0, bringup.output() + bringup.errors()
    summary = load_json(run_dir / 'summary.json')
    assert summary['ok'] and summary['message'] == 'open-ended run ended by SIGINT'
    # Beyond the configured second (the plant's last diagnostics are up to 1 s old).
    tc = load_config(DEFAULT, None, ['plant.sim.pacing=realtime']).plant.sim.control_period
    assert int(summary['plant']['step']) * tc > 2.0 and summary['plant']['open_ended'] == 'true'
    assert 'default.yaml' in bringup.output()  # the working configuration by default
    assert all(how.startswith(('sigint (status 0)', 'already_exited (status 0)'))
               for how in summary['stopped'].values()), summary['stopped']


@pytest.mark.timeout(400)
def test_reset_stands_a_fallen_vehicle_up_and_the_stack_resumes(processes, tmp_path):
    # Lockstep (open-ended too): every state is answered by the stack itself, never bridged by
    # the drives' watchdog as on this loaded machine in realtime, so "stays up" is the stack's.
    probe_out, run_dir, bringup = _start(processes, tmp_path, '--config', str(DEFAULT),
                                         '--set', 'plant.initial.tilt=1.1', mode='lockstep')
    doc = wait_file(probe_out, 180, 'the plant to pause after the fall',
                    lambda doc: _plant(doc).get('paused') == 'true')
    assert _plant(doc)['fell'] == 'true'
    answer = tmp_path / 'reset.json'
    caller = processes.start('reset', [sys.executable, str(HERE / 'call_trigger.py'),
                                       '/wip/plant/reset', str(answer)])
    assert wait_exit(caller.proc, 60, 'the reset call') == 0, caller.errors()
    assert load_json(answer)['success'] is True
    doc = wait_file(probe_out, 60, 'the reset to complete',
                    lambda doc: _plant(doc).get('resets') == '1')
    t_reset = _sim_time(doc)
    # Up again and staying up: 4 s of sim time later the plant has not fallen.
    doc = wait_file(probe_out, 180, '4 s of sim time after the reset',
                    lambda doc: _sim_time(doc) > t_reset + 4.0 or _plant(doc)['fell'] == 'true')
    assert _plant(doc)['fell'] == 'false' and _plant(doc)['paused'] == 'false'
    for node in ('trajectory_generator', 'reference_model', 'adaptive_controller'):
        assert node_status(doc, node)['values'].get(MESSAGES_REJECTED) == '0', node
    result = processes.stop('bringup')
    assert result.returncode == 0, bringup.output() + bringup.errors()
    data = np.load(run_dir / 'collected.npz')
    t, tilt = data['t_ns'] / 1e9, data['signal_tilt']
    tc = load_config(DEFAULT).plant.sim.control_period
    # Every state after the reset was answered (complete steps, no gap), and the tilt stays
    # small: the working design keeps |tilt| below 0.03 rad on the 60 s sequence; 0.1 rad
    # leaves room for the restart transient.
    after = t > t_reset
    assert after.sum() >= 4.0 / tc
    assert np.all(np.diff(data['t_ns'][after]) == round(tc * 1e9))
    assert np.abs(tilt[after]).max() < 0.1, np.abs(tilt[after]).max()
    assert data['t_ns'][0] == 0 and np.abs(tilt[:10]).min() > 1.0  # it did start fallen
