"""Killing the plant mid-run: the controller sees its state go stale, reports ERROR and stops
commanding (no torque stream into a dead plant; a stale controller publishes nothing, the
plant's drives take over when it is the controller that is gone)."""

from __future__ import annotations

import time

from conftest import probe_cmd, start_graph, wait_file
import pytest

ERROR = 2
# Generous bound for "within its timeout" (safety.state_timeout = 0.1 s plus the watchdog
# period): wall-clock latencies on this shared machine are printed, not asserted tightly.
DEADLINE = 10.0


@pytest.mark.timeout(120)
def test_killing_the_plant_makes_the_controller_report_error_and_go_silent(processes,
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
        return any(t > t_kill and level == ERROR and 'joint_states stale' in m
                   for t, level, m in d['controller_levels'])

    doc = wait_file(out, DEADLINE, 'ERROR from the controller', reacted)
    first_error = min(t for t, lv, m in doc['controller_levels']
                      if t > t_kill and lv == ERROR and 'joint_states stale' in m)
    print(f'ERROR {first_error - t_kill:.3f} s after the kill')
    assert processes.processes['adaptive_controller'].proc.poll() is None
    # Silent while stale: no torque stamped after the error (the last answers may still be in
    # flight when the error is raised, so count only those received well after it).
    later = wait_file(out, DEADLINE, 'another diagnostics period',
                      lambda d: any(t > first_error + 1.0 for t, *_ in d['controller_levels']))
    assert not [x for x in later['torques'] if x[0] > first_error + 0.5]
