"""The plant's run bookkeeping (:mod:`wip_control.core.pacing`), without ROS."""

from __future__ import annotations

import numpy as np

from wip_control.core.pacing import (
    LockstepGate,
    node_fqn,
    RealtimeStats,
    run_summary,
    RunClock,
    StartDecision,
    StartGate,
)

MS = 1_000_000  # ns


def test_node_names_resolve_in_the_namespace():
    assert node_fqn('command', '/wip') == '/wip/command'
    assert node_fqn('command', '/') == '/command'
    assert node_fqn('/other/command', '/wip') == '/other/command'


def test_start_waits_for_graph_and_ready_nodes_then_starts():
    gate = StartGate(['command', '', '/x/recorder'], '/wip', deadline=10.0)
    assert gate.wait_for == ['/wip/command', '/x/recorder']  # empty names are dropped
    missing = gate.missing(['a subscriber of /wip/joint_states'])
    assert missing == ['a subscriber of /wip/joint_states', '/wip/command ready',
                       '/x/recorder ready']
    assert gate.decide(5.0, missing) is StartDecision.WAIT
    gate.report('/wip/command', True)
    gate.report('/x/recorder', False)
    gate.report('/wip/unrelated', False)
    assert gate.missing([]) == ['/x/recorder ready']
    gate.report('/x/recorder', True)
    assert gate.decide(5.0, gate.missing([])) is StartDecision.START
    gate.report('/wip/command', False)  # readiness can be lost again
    assert gate.missing([]) == ['/wip/command ready']


def test_start_gives_up_only_after_the_deadline():
    gate = StartGate([], '/wip', deadline=10.0)
    assert gate.decide(10.0, ['x']) is StartDecision.WAIT
    assert gate.decide(10.1, ['x']) is StartDecision.GIVE_UP
    assert gate.decide(99.0, []) is StartDecision.START  # nothing missing: start, however late


def test_lockstep_gate_accepts_only_the_awaited_stamp_once():
    gate = LockstepGate()
    assert not gate.accept(0)  # before the start nothing is awaited
    gate.published(0, now=1.0)
    assert not gate.accept(1 * MS)  # a stray stamp
    assert gate.accept(0)
    assert not gate.accept(0)  # the repeated answer to a republished state
    assert gate.ignored == 3 and gate.pending_ns is None


def test_lockstep_miss_after_timeout_and_republication_restarts_the_wait():
    gate = LockstepGate()
    assert not gate.missed(100.0, timeout=1.0)  # nothing pending
    gate.published(4 * MS, now=1.0)
    assert not gate.missed(2.0, timeout=1.0)  # exactly the timeout is not a miss
    assert gate.missed(2.01, timeout=1.0)
    gate.republished(now=2.01)
    assert not gate.missed(2.5, timeout=1.0)
    assert gate.missed(2.5, timeout=0.1)  # the timeout may change at run time
    assert gate.accept(4 * MS) and not gate.missed(100.0, timeout=1.0)


def test_realtime_stats_overruns_age_and_percentiles():
    stats = RealtimeStats(period=0.002, window=8)
    assert stats.summary() == {}
    assert not stats.tick(0.001, 10 * MS, None)  # no command yet: no age
    assert stats.tick(0.003, 12 * MS, 9 * MS)  # later than one period: an overrun
    assert not stats.tick(0.002, 14 * MS, 12 * MS)  # exactly one period is not
    s = stats.summary()
    assert s['jitter_p50_us'] == 2000.0 and s['jitter_max_us'] == 3000.0
    assert s['cmd_age_p50_ms'] == 2.5 and s['cmd_age_max_ms'] == 3.0  # ages 3 and 2 ms
    for k in range(10):
        stats.tick(1e-4 * k, 20 * MS, 20 * MS)
    assert len(stats.late) <= 8  # bounded: the oldest half is dropped past the window
    lates = np.asarray(stats.late) * 1e6
    s = stats.summary()
    assert s['jitter_p99_us'] == round(float(np.percentile(lates, 99)), 1)
    # The maxima are over the whole run, not the window: the 3 ms tick and the 3 ms age were
    # dropped from the lists but stay the maxima; ages in control periods (Tc = 2 ms).
    assert s['jitter_max_us'] == 3000.0 and s['cmd_age_max_ms'] == 3.0
    assert s['cmd_age_max_periods'] == 1.5


def test_run_clock_and_summary():
    clock = RunClock()
    assert clock.wall(5.0) == 0.0
    assert run_summary(0, 100, False, False, 'lockstep', 0.0, 0.0)['steps_per_s'] == 0.0
    clock.start(1.0)
    assert clock.wall(3.0) == 2.0
    clock.finish(5.0)
    assert clock.wall(100.0) == 4.0  # frozen at the end of the run
    s = run_summary(400, 500, True, False, 'realtime', clock.wall(100.0), 0.8)
    assert s == {'step': 400, 'steps_total': 500, 'finished': True, 'fell': False,
                 'pacing': 'realtime', 'wall_s': 4.0, 'steps_per_s': 100.0, 'rtf': 0.2}
    assert list(s) == ['step', 'steps_total', 'finished', 'fell', 'pacing', 'wall_s',
                       'steps_per_s', 'rtf']  # the order of the plant's 'finished' log line


def test_a_realtime_torque_must_answer_a_published_state_and_not_be_older():
    from wip_control.core.pacing import realtime_torque_verdict
    assert realtime_torque_verdict(5 * MS, 4 * MS, 5 * MS) is None
    assert realtime_torque_verdict(5 * MS, 5 * MS, 6 * MS) is None  # a repeat is harmless
    assert 'later than the plant time' in realtime_torque_verdict(7 * MS, 4 * MS, 6 * MS)
    assert 'older than' in realtime_torque_verdict(3 * MS, 4 * MS, 6 * MS)
    assert realtime_torque_verdict(0, None, 0) is None  # the first torque
