"""``wip-bringup``: fails naming the node that died, refuses a bad configuration."""

from __future__ import annotations

import os
from pathlib import Path
import re
import signal

from conftest import bringup_cmd, load_json, PAPER, wait_exit
import pytest

from wip_control.tools.processes import wait_for


def start_long_run(processes, run_dir: Path) -> tuple[object, dict[str, int]]:
    """A 600 s lockstep bringup, started: ``(managed bringup, {node: pid})``."""
    managed = processes.start('bringup', bringup_cmd(
        '--config', str(PAPER), '--no-record', '--mode', 'lockstep', '--duration', '600',
        '--run-dir', str(run_dir)))
    text = wait_for(lambda: 'started:' in managed.output() and managed.output(), 90,
                    'bringup to start the run')
    return managed, {name: int(pid) for name, pid in re.findall(r'(\w+) \(pid (\d+)\)', text)}


@pytest.mark.timeout(150)
def test_bringup_exits_non_zero_naming_the_plant_when_it_dies(processes, tmp_path):
    run_dir = tmp_path / 'run'
    managed, pids = start_long_run(processes, run_dir)
    os.kill(pids['plant'], signal.SIGKILL)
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


@pytest.mark.timeout(150)
def test_a_second_ctrl_c_while_stopping_kills_the_rest_cleanly(processes, tmp_path):
    """The first SIGINT stops the nodes as ros2 launch does (newest first); a node that does
    not stop (SIGSTOPped here, so the window is certain) and a second SIGINT: bringup
    SIGKILLs what is left, prints no traceback and still writes its summary."""
    run_dir = tmp_path / 'run'
    managed, pids = start_long_run(processes, run_dir)
    os.kill(pids['reference_model'], signal.SIGSTOP)  # deaf to SIGINT until SIGKILL
    managed.proc.send_signal(signal.SIGINT)
    # plant and controller are stopped before the reference model: then bringup is stuck
    wait_for(lambda: not any(Path(f'/proc/{pids[n]}').exists()
                             for n in ('plant', 'adaptive_controller')), 60,
             'bringup to stop the plant and the controller')
    managed.proc.send_signal(signal.SIGINT)
    code = wait_exit(managed.proc, 60, 'bringup to end after the second interrupt')
    out = managed.output() + managed.errors()
    assert 'Traceback' not in out, out
    assert re.search(r'second interrupt: killing [\w, ]*reference_model', out), out
    assert code == 1, out
    summary = load_json(run_dir / 'summary.json')
    assert summary['message'] == 'interrupted'
    assert summary['stopped']['reference_model'] == 'sigint (status -9)', summary
