"""Malformed messages on every input topic: each node rejects and counts them, keeps running,
and the controller's torque stays finite and within its limit."""

from __future__ import annotations

import math

from conftest import DEFAULT, load_json, node_status, probe_cmd, start_graph, wait_file
import pytest

from wip_control.core.counters import MESSAGES_REJECTED
from wip_control.tools.processes import wait_for

TORQUE_LIMIT = 60.0  # N*m: finite for this test so "within the limit" can fail
REPEAT = 2
# Per node: the bad messages it receives per round (see probe.bad_messages).
EXPECTED = {
    'adaptive': {'trajectory_generator': 5 + 2 + 2, 'adaptive_controller': 5 + 3,
                 'reference_model': 3, 'plant': 3},
    'baseline': {'trajectory_generator': 5 + 2 + 2, 'baseline_controller': 5 + 3, 'plant': 3},
}


@pytest.mark.timeout(150)
@pytest.mark.parametrize('controller', ['adaptive', 'baseline'])
def test_bad_input_is_rejected_counted_and_survived(processes, tmp_path, controller):
    out = tmp_path / 'probe.json'
    processes.start('probe', probe_cmd('observe', str(out), controller=controller))
    # Lockstep: the chain paces itself, so no subscription queue overflows and every bad
    # message is looked at (in realtime a node that falls behind keeps only the newest 10).
    # default.yaml: paper.yaml falls on its own at ~7 s of sim time, which a fast graph reaches
    # before the checks below are done (a fall that is not the injection's).
    start_graph(processes, tmp_path, controller, (
        'plant.sim.pacing=lockstep', 'plant.sim.duration=600.0',
        f'{controller}_controller.safety.torque_limit={TORQUE_LIMIT}'),
        wait_for=('topic_probe',), config=DEFAULT)
    wait_file(out, 60, 'the graph to run', lambda d: len(d['controller_torques']) > 50)
    sent = tmp_path / 'sent.json'
    injector = processes.start('injector', probe_cmd('inject', str(sent), '--repeat',
                                                     str(REPEAT), '--controller', controller))
    wait_for(lambda: injector.proc.poll() is not None, 60, 'the injector to finish')
    assert injector.proc.returncode == 0, injector.errors()
    assert load_json(sent)['sent']['joint_states'] == 5 * REPEAT

    expected = {n: c * REPEAT for n, c in EXPECTED[controller].items()}

    def counted(doc: dict) -> bool:
        for name, n in expected.items():
            status = node_status(doc, name)
            if status is None or int(status['values'][MESSAGES_REJECTED]) < n:
                return False
        return True

    try:
        doc = wait_file(out, 30, 'every node to count the rejected messages', counted)
    except TimeoutError:
        doc = load_json(out)
        counts = {n: (node_status(doc, n) or {}).get('values', {}).get(MESSAGES_REJECTED)
                  for n in expected}
        raise AssertionError(f'rejected counts {counts}, expected at least {expected}') from None
    for name, n in expected.items():
        assert int(node_status(doc, name)['values'][MESSAGES_REJECTED]) == n, name
    # The graph kept running: every process alive, torques still coming, all of them safe.
    count = len(doc['controller_torques'])
    wait_file(out, 30, 'more controller output after the injection',
              lambda d: len(d['controller_torques']) > min(count + 50, 2900))
    for name, managed in processes.processes.items():
        if name != 'injector':
            assert managed.proc.poll() is None, f'{name} died:\n{managed.errors()[-2000:]}'
    doc = load_json(out)
    for _, tau_l, tau_r in doc['controller_torques']:
        assert math.isfinite(tau_l) and math.isfinite(tau_r)
        assert abs(tau_l) <= TORQUE_LIMIT and abs(tau_r) <= TORQUE_LIMIT
