"""``wip-bringup``: fails naming the node that died, refuses a bad configuration."""

from __future__ import annotations

import os
import re
import signal

from conftest import bringup_cmd, load_json, PAPER, wait_exit
import pytest

from wip_control.tools.processes import wait_for


@pytest.mark.timeout(150)
def test_bringup_exits_non_zero_naming_the_plant_when_it_dies(processes, tmp_path):
    run_dir = tmp_path / 'run'
    managed = processes.start('bringup', bringup_cmd(
        '--config', str(PAPER), '--no-record', '--mode', 'lockstep', '--duration', '600',
        '--run-dir', str(run_dir)))
    text = wait_for(lambda: 'started:' in managed.output() and managed.output(), 90,
                    'bringup to start the run')
    pid = int(re.search(r'plant \(pid (\d+)\)', text).group(1))
    os.kill(pid, signal.SIGKILL)
    code = wait_exit(managed.proc, 60, 'bringup to notice')
    out = managed.output()
    assert code == 1, out
    assert re.search(r'FAILED: plant exited with status -9', out), out
    summary = load_json(run_dir / 'summary.json')
    assert not summary['ok'] and 'plant' in summary['message']
    # Every other node was stopped by bringup the way ros2 launch does it.
    for name in ('command', 'trajectory_generator', 'reference_model', 'adaptive_controller'):
        assert summary['stopped'][name].startswith('sigint'), summary['stopped']


@pytest.mark.timeout(60)
def test_bringup_refuses_a_bad_override_with_status_2(processes, tmp_path):
    managed = processes.start('bringup', bringup_cmd(
        '--config', str(PAPER), '--no-record', '--run-dir', str(tmp_path / 'r'),
        '--set', 'plant.vehicle.MM=3'))
    assert wait_exit(managed.proc, 40, 'bringup to refuse') == 2
    assert 'vehicle.MM' in managed.errors()
