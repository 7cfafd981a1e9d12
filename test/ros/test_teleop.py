"""Issue 11, habit 1: any ``cmd_vel`` publisher drives the vehicle under bringup.

An independent rclpy process publishes ``/wip/cmd_vel`` at 10 Hz (as ``ros2 topic pub --rate
10`` does) with ``linear.x = 0.3`` while a realtime bringup of the working configuration runs,
once without the scripted command node (``--no-command``) and once with it (its profile of the
default scenario is standing still: the teleop must override it). The generator must follow the
teleop (``cmd_v`` of ``tilt_reference``) and the plant's forward velocity rise toward 0.3 m/s.
"""

from __future__ import annotations

import sys

from conftest import DEFAULT, HERE, load_json
import numpy as np
import pytest

from wip_control.wire.layouts import TILT_REFERENCE_LAYOUT

V_TELEOP = 0.3  # m/s
DURATION = 8.0  # s of sim time: the working design settles a 0.5 m/s step in ~2.4 s


@pytest.mark.timeout(300)
@pytest.mark.parametrize('scripted', [False, True], ids=['no_command', 'overrides_profile'])
def test_an_independent_teleop_drives_the_vehicle(processes, run_bringup, scripted):
    processes.start('teleop', [sys.executable, str(HERE / 'teleop_publisher.py'),
                               '--topic', '/wip/cmd_vel', '--rate', '10', '--v', str(V_TELEOP)])
    args = ['--config', str(DEFAULT), '--mode', 'realtime', '--duration', str(DURATION),
            '--no-record']
    if not scripted:
        args.append('--no-command')
    code, output, run_dir = run_bringup(*args, timeout=240.0)
    assert code == 0, output
    summary = load_json(run_dir / 'summary.json')
    assert summary['ok'] and summary['metrics']['fell'] is False, output
    data = np.load(run_dir / 'collected.npz')
    t = data['t_ns'] / 1e9
    cmd_v = data['tilt_reference'][:, TILT_REFERENCE_LAYOUT.index('cmd_v')]
    stale = data['tilt_reference'][:, TILT_REFERENCE_LAYOUT.index('cmd_stale')]
    # The teleop publishes all along, but DDS discovery between it and the generator may
    # finish after the plant started: from its first command on it is followed at every step.
    first = int(np.argmax(cmd_v == V_TELEOP))
    assert cmd_v[first] == V_TELEOP and t[first] < 3.0, t[first]
    assert np.all(cmd_v[first:] == V_TELEOP) and not stale[first:].any()
    v = data['signal_v']
    # The shaped reference rises to 0.3 m/s; the vehicle follows it (ripple of ~0.04 m/s from
    # the Section VI disturbance): in the last two seconds v is within 0.1 m/s of 0.3.
    tail = t > DURATION - 2.0
    assert np.all(np.abs(v[tail] - V_TELEOP) < 0.1), v[tail].min()
    assert v[:first + 1].max() < 0.15  # from rest until the teleop came: the rise is its doing
