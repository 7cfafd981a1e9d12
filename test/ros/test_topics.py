"""Every topic as documented (DESIGN.md, ``layouts``), seen by an independent plain-rclpy node:
types, joint names, array labels and lengths, frames, /clock, /diagnostics of every node."""

from __future__ import annotations

from conftest import node_status, probe_cmd, start_graph, wait_file
import pytest

from wip_control.core.counters import COUNTERS
from wip_control.wire import layouts

STACK = ('command', 'trajectory_generator', 'reference_model', 'adaptive_controller', 'plant')


@pytest.mark.timeout(120)
def test_every_topic_has_the_documented_type_names_and_labels(processes, tmp_path):
    out = tmp_path / 'probe.json'
    processes.start('probe', probe_cmd('observe', str(out)))
    start_graph(processes, tmp_path, 'adaptive', ('plant.sim.duration=2.0',),
                wait_for=('topic_probe',))

    def complete(doc: dict) -> bool:
        seen = doc['topics']
        return all(seen.get(t, {}).get('count', 0) >= 3 for t in probe_topics()) and all(
            node_status(doc, n) for n in STACK) and min(len(doc['torques']),
                                                        len(doc['efforts'])) >= 100

    doc = wait_file(out, 90, 'the probe to see every topic and node', complete)
    seen = doc['topics']
    for topic in probe_topics():
        assert seen[topic]['type'] == layouts.TOPIC_TYPES.get(
            topic, 'std_msgs/msg/Float64MultiArray'), topic
    joints = seen[layouts.JOINT_STATES]['first']
    assert joints['name'] == list(layouts.JOINT_NAMES)
    assert joints['position'] == joints['velocity'] == joints['effort'] == 3
    for topic, layout in layouts.ARRAY_LAYOUTS.items():
        first = seen[topic]['first']
        assert first['labels'] == list(layout.labels), topic
        assert first['sizes'] == [1] * len(layout)
        assert first['length'] == len(layout)
    assert seen[layouts.ODOM]['first']['frame_id'] == layouts.ODOM_FRAME
    assert seen[layouts.ODOM]['first']['child_frame_id'] == layouts.BASE_FRAME
    # The paper command, published by the command node on its own topic (cmd_vel is the
    # teleop input: nobody in the stack publishes it).
    assert seen[layouts.SCRIPTED_CMD_VEL]['first'] == {'v': 0.0, 'omega': -0.05}
    # Issue 11 (habit 9): the bare wheel efforts for a ros2_control JointGroupEffortController:
    # no layout, exactly [tau_left, tau_right], equal to the stamped torques message by message.
    effort = seen[EFFORTS]['first']
    assert effort['labels'] == [] and effort['length'] == 2
    # The probe keeps the newest 100 samples per topic, so on a loaded machine it may drop
    # some of either stream: each bare pair must be one of the stamped pairs (exact floats of a
    # moving vehicle: a swapped, scaled or stale pair matches none), nearly all of them.
    stamped = {tuple(t[2:]) for t in doc['torques']}
    efforts = [tuple(e[1:]) for e in doc['efforts']]
    matched = sum(e in stamped for e in efforts)
    assert len(efforts) >= 100 and matched >= 0.9 * len(efforts), (matched, len(efforts))
    clock = doc['clock']
    assert clock == sorted(clock) and len(set(clock)) > 1
    for name in STACK:
        status = node_status(doc, name)
        assert status['level'] in (0, 1, 2), name
        for key in ('ready', *COUNTERS):
            assert key in status['values'], (name, key)


EFFORTS = 'effort_controller/commands'


def probe_topics() -> list[str]:
    """What the stack publishes: every documented topic but the teleop input, plus the
    bare efforts."""
    return [t for t in layouts.TOPIC_TYPES
            if t not in (layouts.PARAMETER_EVENTS, layouts.CMD_VEL)] + [EFFORTS]
