"""Recorder and player as real ROS processes (own domain, localhost discovery).

The stack nodes do not exist yet, so ``stack_publisher.py`` (plain rclpy) publishes stack-like
messages and logs exactly what it sent. Every process is stopped by the ``processes`` fixture,
also when a test fails. Timing assertions compare relative gaps, never absolute wall times.
"""

from __future__ import annotations

import itertools
import json
from pathlib import Path
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.typesys import get_typestore, Stores
import yaml

from wip_control.bag.metadata import BagError
from wip_control.bag.reader import BagReader
from wip_control.bag.ready import read_ready_file, recording_with_publishers
from wip_control.bag.writer import BagWriter
from wip_control.tools.processes import ManagedProcess, ProcessGroup, StopHow, wait_for
from wip_control.wire import layouts

pytestmark = pytest.mark.timeout(180)

HERE = Path(__file__).resolve().parent
PUBLISHER = str(HERE / 'stack_publisher.py')
RECORDER = 'wip_control.nodes.recorder'
PLAYER = 'wip_control.nodes.player'
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
NS = layouts.DEFAULT_NAMESPACE
STACK_TOPICS = [layouts.resolve(t, NS) for t in (layouts.CMD_VEL, layouts.JOINT_STATES,
                                                   layouts.WHEEL_TORQUE_CMD)]
TORQUE = layouts.resolve(layouts.WHEEL_TORQUE_CMD, NS)
START_TIMEOUT = 60.0  # s: process start + discovery; ~1.5 s normally, generous for loaded CI


def _alive(managed: ManagedProcess) -> None:
    if managed.proc.poll() is not None:
        raise AssertionError(f'{managed.name} exited with {managed.proc.returncode}:\n'
                             f'{managed.errors()[-3000:]}')


def start_recorder(processes: ProcessGroup, python_module, tmp_path: Path, name: str,
                   *params: str, wait_topics: tuple[str, ...] = ()) -> tuple[ManagedProcess,
                                                                          Path, Path]:
    """Start a recorder and wait until its ready file says it is subscribed."""
    bag, ready = tmp_path / name, tmp_path / f'{name}.ready.json'
    args = ['--ros-args', '-p', f'output:={bag}', '-p', f'ready_file:={ready}']
    for param in params:
        args += ['-p', param]
    managed = processes.start(name, python_module(RECORDER, *args))

    def ready_now() -> dict | None:
        _alive(managed)
        return recording_with_publishers(ready, wait_topics)

    wait_for(ready_now, START_TIMEOUT, f'{name} ready file')
    return managed, bag, ready


def topics_param(topics: list[str]) -> str:
    return 'topics:=[' + ','.join(topics) + ']'


def run_publisher(processes: ProcessGroup, tmp_path: Path, name: str, ready: Path, *args: str,
                  wait_done: bool = True) -> tuple[ManagedProcess, Path]:
    """Run stack_publisher.py; it starts once the recorder (``ready``) matched its topics."""
    log = tmp_path / f'{name}.jsonl'
    managed = processes.start(name, [sys.executable, PUBLISHER, '--log', str(log),
                                     '--wait-ready', str(ready), *args])
    if wait_done:
        def done() -> bool:
            _alive_or_done(managed)
            return 'done' in managed.output()
        wait_for(done, 120, f'{name} to finish publishing')
    return managed, log


def _alive_or_done(managed: ManagedProcess) -> None:
    code = managed.proc.poll()
    if code not in (None, 0):
        raise AssertionError(f'{managed.name} failed ({code}):\n{managed.errors()[-3000:]}')


def read_log(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def stop_clean(processes: ProcessGroup, name: str) -> None:
    result = processes.stop(name)
    assert result.how is StopHow.SIGINT and result.returncode == 0, (
        result, processes.processes[name].errors()[-3000:])


def messages(bag: Path, topics: list[str] | None = None) -> list[tuple[str, int, bytes]]:
    with BagReader(bag) as reader:
        return [(m.topic, m.log_time_ns, m.data) for m in reader.messages(topics)]


def test_recorded_stack_messages_open_in_rosbags_with_published_values(
        processes, python_module, tmp_path):
    recorder, bag, ready = start_recorder(processes, python_module, tmp_path, 'rec')
    document = read_ready_file(ready)
    assert set(document['topics']) == {layouts.resolve(t, NS) for t in layouts.TOPIC_TYPES}
    run_publisher(processes, tmp_path, 'pub', ready, '--mode', 'script', '--count', '60')
    stop_clean(processes, 'rec')
    sent = read_log(tmp_path / 'pub.jsonl')
    report = recorder.output()
    for topic in STACK_TOPICS:
        assert any(line.split()[:2] == [topic, '20'] for line in report.splitlines()), report
    assert read_ready_file(ready)['state'] == 'closed'

    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        types = {c.topic: c.msgtype for c in reader.connections}
        got: dict[str, list] = {t: [] for t in counts}
        for connection, log_time, raw in reader.messages():
            got[connection.topic].append((log_time, reader.deserialize(raw, connection.msgtype)))
    for topic in STACK_TOPICS:
        assert counts[topic] == 20
        assert types[topic] == layouts.TOPIC_TYPES[topic.rsplit('/', 1)[1]]
    by_topic = {t: [r['values'] for r in sent if r['topic'] == t] for t in STACK_TOPICS}
    for (_, twist), values in zip(got['/wip/cmd_vel'], by_topic['/wip/cmd_vel'], strict=True):
        assert (twist.linear.x, twist.angular.z) == (values['linear_x'], values['angular_z'])
    for (_, joints), values in zip(got['/wip/joint_states'], by_topic['/wip/joint_states'],
                                   strict=True):
        assert list(joints.name) == ['left_wheel_joint', 'right_wheel_joint', 'tilt_joint']
        assert joints.position.tolist() == values['position']
        assert joints.velocity.tolist() == values['velocity']
        assert joints.effort.tolist() == values['effort']
        assert (joints.header.stamp.sec, joints.header.stamp.nanosec) == (values['sec'],
                                                                          values['nanosec'])
    for (_, array), values in zip(got[TORQUE], by_topic[TORQUE], strict=True):
        assert array.data.tolist() == values['data']
        assert [d.label for d in array.layout.dim] == list(layouts.WHEEL_TORQUE_LAYOUT.labels)

    # Receive times on the system clock, between the first publish and the recorder's stop;
    # publish_time is the DDS source timestamp, taken on the same clock before reception.
    first_sent = min(r['t_ns'] for r in sent)
    with BagReader(bag) as reader:
        stack = list(reader.messages(STACK_TOPICS))
        meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
        custom = reader.metadata.custom_data
    for m in stack:
        assert first_sent - 10**9 < m.log_time_ns
        assert 0 < m.publish_time_ns <= m.log_time_ns < m.publish_time_ns + 10**9
    assert [m.sequence for m in stack if m.topic == TORQUE] == list(range(1, 21))
    entries = {t['topic_metadata']['name']: t['topic_metadata']
               for t in meta['topics_with_message_count']}
    (offered,) = entries['/wip/cmd_vel']['offered_qos_profiles']
    assert offered['reliability'] == 'reliable' and offered['durability'] == 'volatile'
    assert entries['/wip/cmd_vel']['type_description_hash'] == TYPESTORE.hash_rihs01(
        'geometry_msgs/msg/Twist')
    assert custom['wip_control.version']
    assert 'flush_period: 0.05' in custom['wip_control.recorder']


def _index_in(reference: list[bytes], data: list[bytes]) -> list[int]:
    position = {d: i for i, d in enumerate(reference)}
    assert len(position) == len(reference), 'test messages must be unique'
    return [position[d] for d in data]


def test_record_replay_rerecord_keeps_bytes_order_and_timing(processes, python_module,
                                                             tmp_path):
    only = topics_param(STACK_TOPICS)
    _, _, ready1 = start_recorder(processes, python_module, tmp_path, 'rec1', only)
    run_publisher(processes, tmp_path, 'pub', ready1, '--mode', 'script', '--count', '90',
                  '--seed', '4')
    stop_clean(processes, 'rec1')
    original = messages(tmp_path / 'rec1')
    assert len(original) == 90
    t1 = np.array([t for _, t, _ in original], dtype=np.float64) * 1e-9
    replays, done_lines = {}, {}
    for rate in (1.0, 2.0):
        name = f'rec_rate{rate:g}'
        _, _, ready = start_recorder(processes, python_module, tmp_path, name, only)
        # --delay 1: both sides have matched, and yet two CI runs saw the first samples held:
        # the player sent on time (source stamps within 0.2 ms of the schedule), and the first
        # 16 and 25 samples arrived together 238 and ~330 ms after the first was sent (a DDS
        # start-up effect; the cause is not established). This test is about the player's
        # schedule, so it starts 1 s after the match, as `ros2 bag play --delay 1` would.
        player = processes.start(f'play_rate{rate:g}', python_module(
            PLAYER, str(tmp_path / 'rec1'), '--rate', str(rate), '--wait-for-recorder',
            str(ready), '--delay', '1', '--topics', *STACK_TOPICS))
        wait_for(lambda p=player: p.proc.poll() is not None, 120, f'player at rate {rate}')
        assert player.proc.returncode == 0, player.errors()[-3000:]
        assert '[player] done: 90 messages published' in player.errors()
        done_lines[rate] = next(line for line in player.errors().splitlines()
                                if '[player] done:' in line)  # says if it fell behind
        stop_clean(processes, name)
        replays[rate] = messages(tmp_path / name)

    for rate, replay in replays.items():
        # Payload bytes identical, topic by topic and in order.
        for topic in STACK_TOPICS:
            assert [d for t, _, d in replay if t == topic] == [
                d for t, _, d in original if t == topic], f'rate {rate}, {topic}'
        # Global order: identical except that two messages on different topics sent less than
        # 10 ms of bag time apart may swap (different DDS writers and readers give no order
        # between topics; the scripted gaps are 5..25 ms).
        order = _index_in([d for _, _, d in original], [d for _, _, d in replay])
        for a, b in itertools.pairwise(order):
            if b < a:
                assert t1[a] - t1[b] < 0.010, f'rate {rate}: {a} after {b}'
        # Timing: receive times of the replay against the original's. A least-squares slope
        # over the ~1.3 s run is insensitive to isolated stalls (a 20 ms stall moves it by
        # ~1.5 %), so 4 % holds on a loaded 2-core machine; the median gap error (jitter of
        # sleep + DDS + recorder, typically < 0.5 ms) must stay under 3 ms.
        t2 = np.array([t for _, t, _ in replay], dtype=np.float64)[np.argsort(order)] * 1e-9
        slope = np.polyfit(t1 - t1[0], t2 - t2[0], 1)[0]
        assert abs(slope * rate - 1.0) < 0.04, f'rate {rate}: slope {slope} ({done_lines[rate]})'
        gap_error = np.abs(np.diff(t2) - np.diff(t1) / rate)
        print(f'rate {rate}: slope*rate {slope * rate:.4f}, gap error median '
              f'{np.median(gap_error) * 1e3:.3f} ms, max {gap_error.max() * 1e3:.3f} ms')
        assert np.median(gap_error) < 0.003, \
            f'rate {rate}: median gap error {gap_error} ({done_lines[rate]})'


def test_sigkilled_recorder_is_recovered_with_everything_flushed(processes, python_module,
                                                                 tmp_path):
    flush_period = 0.05
    _, _, ready = start_recorder(processes, python_module, tmp_path, 'rec',
                                 topics_param([TORQUE]), f'flush_period:={flush_period}')
    publisher, log = run_publisher(processes, tmp_path, 'pub', ready, '--mode', 'stream',
                                   '--count', '5000', '--period', '0.002', wait_done=False)
    wait_for(lambda: log.exists() and log.read_text().count('\n') >= 500, 60,
             '500 messages published')
    kill_ns = time.time_ns()
    processes.kill('rec')
    time.sleep(0.2)  # the publisher goes on for a while after the kill
    processes.stop('pub')
    sent = read_log(log)
    bag = tmp_path / 'rec'
    with pytest.raises(BagError, match='wip-bag recover'):
        BagReader(bag)
    result = subprocess.run([sys.executable, '-m', 'wip_control.tools.bag_cli', 'recover',
                             str(bag)],
                            capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 0, result.stderr
    assert 'was not closed; summary and metadata rebuilt' in result.stdout

    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        stamps = [reader.deserialize(raw, c.msgtype).data[0] for c, _, raw in reader.messages()]
    published = [r['values']['data'][0] for r in sent]
    # Every recovered message is a published one, in publication order (no duplicates).
    index = {s: i for i, s in enumerate(published)}
    positions = [index[s] for s in stamps]
    assert positions == sorted(set(positions))
    # Everything published well before the kill was flushed. "Well before": one flush period
    # plus 0.25 s for delivery and scheduling (DDS latency is ~0.1 ms, stalls on a loaded
    # machine ~20 ms): what the recorder had only in memory, or not yet received, may be lost.
    threshold = kill_ns - int((flush_period + 0.25) * 1e9)
    expected = [r['values']['data'][0] for r in sent if r['t_ns'] < threshold]
    assert len(expected) >= 300
    assert set(expected) <= set(stamps), f'{len(set(expected) - set(stamps))} flushed lost'
    assert publisher.proc.returncode is not None


def test_sigterm_closes_a_valid_bag_with_run_parameters_and_diagnostics(
        processes, python_module, tmp_path):
    run_parameters = tmp_path / 'run.yaml'
    run_parameters.write_text('plant:\n  Tc: 0.002  # s\ncontroller: {eps: 0.003}\n')
    recorder, bag, ready = start_recorder(processes, python_module, tmp_path, 'rec',
                                          'diagnostics_period:=0.2',
                                          f'run_parameters_file:={run_parameters}')
    time.sleep(0.5)  # let it publish (and record) a few of its own /diagnostics
    recorder.proc.send_signal(signal.SIGTERM)
    assert recorder.proc.wait(timeout=60) == 0, recorder.errors()
    assert read_ready_file(ready)['state'] == 'closed'
    with AnyReader([bag], default_typestore=TYPESTORE) as reader:
        diagnostics = [reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages()
                       if c.topic == '/diagnostics']
    assert diagnostics, 'its own /diagnostics should be recorded'
    status = diagnostics[-1].status
    assert status[0].name.endswith(': bag') and status[0].level in (0, b'\x00')
    assert {s.name.split(': ', 1)[1] for s in status[1:]} == {
        layouts.resolve(t, NS) for t in layouts.TOPIC_TYPES}
    assert 'recorder:' in recorder.output() and '/wip/joint_states' in recorder.output()
    # The run's parameters and the code version, in metadata.yaml and in the MCAP file.
    with BagReader(bag) as reader:
        custom = reader.metadata.custom_data
        record = reader.metadata_records()['wip_control']
    assert custom['wip_control.run_parameters'] == run_parameters.read_text()
    assert custom['wip_control.run_parameters_file'] == str(run_parameters)
    assert record == custom
    assert custom['wip_control.git_commit']  # a sha, or 'unknown (...)' outside a checkout


def _call_trigger(ros_env: dict[str, str], service: str, tmp_path: Path) -> dict:
    out = tmp_path / 'trigger.json'
    result = subprocess.run([sys.executable, str(HERE.parent / 'ros' / 'call_trigger.py'),
                             service, str(out), '--timeout', str(START_TIMEOUT)],
                            env=ros_env, capture_output=True, text=True, timeout=120,
                            check=False)
    assert result.returncode == 0, result.stderr
    return json.loads(out.read_text())


def test_deferred_topic_is_subscribed_on_the_service_call_and_then_recorded_whole(
        processes, python_module, ros_env, tmp_path):
    joints = layouts.resolve(layouts.JOINT_STATES, NS)
    early = [t for t in STACK_TOPICS if t != joints]
    recorder, bag, ready = start_recorder(processes, python_module, tmp_path, 'rec',
                                          topics_param(STACK_TOPICS),
                                          f'deferred_topics:=[{joints}]')
    publisher, _ = run_publisher(processes, tmp_path, 'pub', ready, '--mode', 'script',
                                 '--count', '60', wait_done=False)
    # The publisher's other topics match; joint_states has no reader: nothing is sent yet.
    wait_for(lambda: recording_with_publishers(ready, early), START_TIMEOUT,
             'the early topics matched')
    assert joints not in read_ready_file(ready)['topics']
    assert 'matched' not in publisher.output()
    assert _call_trigger(ros_env, '/wip/recorder/subscribe_deferred', tmp_path) == {
        'success': True, 'message': 'subscribed to 1 deferred topics'}
    wait_for(lambda: 'done' in publisher.output(), 120, 'the publisher to finish')
    assert _call_trigger(ros_env, '/wip/recorder/subscribe_deferred', tmp_path) == {
        'success': True, 'message': 'no deferred topics left'}
    stop_clean(processes, 'rec')
    sent = read_log(tmp_path / 'pub.jsonl')
    with BagReader(bag) as reader:
        recorded = list(reader.messages(STACK_TOPICS))
    for topic in STACK_TOPICS:  # every message sent, in order: 20 each
        assert [m.sequence for m in recorded if m.topic == topic] == list(range(1, 21)), topic
        assert sum(r['topic'] == topic for r in sent) == 20
    assert 'subscribed to the deferred topics' in recorder.errors() + recorder.output()


@pytest.mark.parametrize(('param', 'message'), [
    ('flush_period:=0.5', 'flush_period out of range'),
    ('run_parameters_file:=/no/such/file.yaml', 'run_parameters_file: cannot read'),
    ('topics:=[bad topic]', 'invalid topic name'),
    ('deferred_topics:=[/wip/not_recorded]',
     'deferred_topics: /wip/not_recorded is not one of the recorded topics'),
])
def test_bad_recorder_parameters_fail_at_start_naming_the_parameter(
        ros_env, python_module, tmp_path, param, message):
    result = subprocess.run(
        python_module(RECORDER, '--ros-args', '-p', f'output:={tmp_path / "bag"}', '-p', param),
        env=ros_env, capture_output=True, text=True, timeout=120, check=False)
    assert result.returncode == 1
    assert message in result.stderr
    assert not (tmp_path / 'bag').exists()


def _synthetic_bag(path: Path, start_ns: int, n: int, step_ns: int) -> list[tuple[int, bytes]]:
    t = TYPESTORE.types
    dims = [t['std_msgs/msg/MultiArrayDimension'](label=x, size=1, stride=1)
            for x in layouts.WHEEL_TORQUE_LAYOUT.labels]
    out = []
    with BagWriter(path) as bag:
        torque = bag.add_topic(TORQUE, 'std_msgs/msg/Float64MultiArray')
        twist = bag.add_topic('/wip/cmd_vel', 'geometry_msgs/msg/Twist')
        for k in range(n):
            log_ns = start_ns + k * step_ns
            msg = t['std_msgs/msg/Float64MultiArray'](
                layout=t['std_msgs/msg/MultiArrayLayout'](dim=dims, data_offset=0),
                data=np.array([log_ns * 1e-9, k, -k], dtype=np.float64))
            data = bytes(TYPESTORE.serialize_cdr(msg, 'std_msgs/msg/Float64MultiArray'))
            bag.write(torque, data, log_ns)
            bag.write(twist, b'\x00\x01\x00\x00' + bytes(48), log_ns)
            out.append((log_ns, data))
    return out


def test_player_clock_start_offset_topic_filter_and_loop(processes, python_module, tmp_path):
    start_ns, step = 100 * 10**9, 20 * 10**6
    original = _synthetic_bag(tmp_path / 'src', start_ns, n=40, step_ns=step)
    # Recorder on sim time: its log times come from the player's /clock.
    _, _, ready = start_recorder(processes, python_module, tmp_path, 'rec',
                                 topics_param([TORQUE, '/wip/cmd_vel', '/clock']),
                                 'use_sim_time:=true')
    player = processes.start('play', python_module(
        PLAYER, str(tmp_path / 'src'), '--clock', '--start-offset', '0.3', '--topics', TORQUE,
        '--wait-for-recorder', str(ready)))
    wait_for(lambda: player.proc.poll() is not None, 120, 'player to finish')
    assert player.proc.returncode == 0, player.errors()[-3000:]
    stop_clean(processes, 'rec')
    got = messages(tmp_path / 'rec')
    expected = [(t, d) for t, d in original if t >= start_ns + 300 * 10**6]
    assert [d for topic, _, d in got if topic == TORQUE] == [d for _, d in expected]
    assert not [1 for topic, _, _ in got if topic == '/wip/cmd_vel']  # filtered out
    clock = [t for topic, t, _ in got if topic == '/clock']
    assert clock == [t for t, _ in expected]  # one /clock per message, at its log time
    # A data message is stamped with the newest /clock the recorder had: its own log time, or
    # the previous one if it overtook its /clock on the way (other topic, other DDS writer).
    for k, ((_, log_ns, _), (t, _)) in enumerate(zip([g for g in got if g[0] == TORQUE],
                                                     expected, strict=True)):
        assert log_ns in (t, t - step) or (k == 0 and log_ns == 0), (k, log_ns, t)

    # --loop repeats the bag until interrupted; SIGINT ends playback with status 0.
    _, _, ready = start_recorder(processes, python_module, tmp_path, 'rec_loop',
                                 topics_param([TORQUE]))
    looper = processes.start('loop', python_module(
        PLAYER, str(tmp_path / 'src'), '--loop', '--rate', '8', '--topics', TORQUE,
        '--wait-for-subscribers', '1', '--wait-for-recorder', str(ready)))
    wait_for(lambda: looper.errors().count('msgs, rate 8') >= 2, 60, 'two progress lines')
    assert processes.stop('loop').returncode == 0
    stop_clean(processes, 'rec_loop')
    looped = [d for _, _, d in messages(tmp_path / 'rec_loop')]
    once = [d for _, d in original]
    assert len(looped) > len(once)
    assert looped == (once * (len(looped) // len(once) + 1))[:len(looped)]


@pytest.mark.parametrize('option, value, said', [
    ('--rate', '0', '--rate must be > 0 and finite, got 0.0'),
    ('--rate', 'inf', '--rate must be > 0 and finite, got inf'),
    ('--start-offset', 'nan', '--start-offset must be >= 0 s and finite, got nan'),
    ('--delay', '-1', '--delay must be >= 0 s, got -1.0'),
    ('--qos-depth', '0', '--qos-depth must be >= 1, got 0'),
    ('--wait-timeout', 'nan', '--wait-timeout must be >= 0 s and finite, got nan'),
])
def test_player_refuses_a_bad_option_before_it_waits_for_anyone(processes, python_module,
                                                                 tmp_path, option, value, said):
    # Nobody subscribes, and the wait allows 600 s: a player that checked its options only
    # after the wait would not have exited when wait_for gives up.
    _synthetic_bag(tmp_path / 'src', 10**9, n=3, step_ns=10**6)
    player = processes.start('play', python_module(
        PLAYER, str(tmp_path / 'src'), '--wait-for-subscribers', '1', '--wait-timeout', '600',
        option, value))
    wait_for(lambda: player.proc.poll() is not None, 60, 'the player to exit')
    assert player.proc.returncode == 1, player.errors()[-3000:]
    assert f'wip-play: error: {said}' in player.errors()
