"""Killing the plant mid-run: the controller sees its state go stale, publishes zero torque and
reports ERROR (DESIGN: stale state -> zero torque, ERROR)."""

from __future__ import annotations

import time

from conftest import load_json, probe_cmd, start_graph, wait_file
import pytest

ERROR = 2
# Generous bound for "within its timeout" (safety.state_timeout = 0.1 s plus the watchdog
# period): wall-clock latencies on this shared machine are printed, not asserted tightly.
DEADLINE = 10.0


@pytest.mark.timeout(120)
def test_killing_the_plant_makes_the_controller_output_zero_torque_and_error(processes,
                                                                            tmp_path):
    out = tmp_path / 'probe.json'
    processes.start('probe', probe_cmd('observe', str(out)))
    start_graph(processes, tmp_path, 'adaptive',
                ('plant.sim.pacing=realtime', 'plant.sim.duration=60.0'),
                wait_for=('topic_probe',))
    wait_file(out, 60, 'the graph to run', lambda d: len(d['controller_torques']) > 100)
    t_kill = time.monotonic()
    processes.kill('plant')

    def reacted(d: dict) -> bool:
        zero = any(t > t_kill and tl == 0.0 and tr == 0.0 for t, _, tl, tr in d['torques'])
        error = any(t > t_kill and level == ERROR and 'joint_states stale' in m
                    for t, level, m in d['controller_levels'])
        return zero and error

    doc = wait_file(out, DEADLINE, 'zero torque and ERROR from the controller', reacted)
    first_zero = min(t for t, _, tl, tr in doc['torques'] if t > t_kill and tl == tr == 0.0)
    first_error = min(t for t, lv, m in doc['controller_levels']
                      if t > t_kill and lv == ERROR and 'joint_states stale' in m)
    print(f'zero torque {first_zero - t_kill:.3f} s and ERROR {first_error - t_kill:.3f} s after '
          'the kill')
    assert processes.processes['adaptive_controller'].proc.poll() is None
    # While stale it keeps commanding zero (the watchdog repeats it).
    later = wait_file(out, DEADLINE, 'repeated zero torque',
                      lambda d: sum(t > first_zero for t, *_ in d['torques']) >= 3)
    assert all(tl == tr == 0.0 for t, _, tl, tr in later['torques'] if t > first_zero)
    load_json(out)
