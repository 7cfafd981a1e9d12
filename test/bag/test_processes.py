"""wip_control.tools.processes: environments, stop escalation, waits and domain leases."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from wip_control.tools.processes import (
    allocate_domain_id,
    bound_udp_ports,
    domain_in_use,
    ProcessGroup,
    ros_environment,
    start,
    stop,
    StopHow,
    wait_for,
)

# A child that reports when its handlers are installed, then ignores the given signals.
IGNORE = """
import signal, sys, time
for name in sys.argv[1:]:
    signal.signal(getattr(signal, name), signal.SIG_IGN)
print('ready', flush=True)
time.sleep(120)
"""


def _child(*ignored: str) -> subprocess.Popen[bytes]:
    proc = start([sys.executable, '-c', IGNORE, *ignored], stdout=subprocess.PIPE)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == b'ready'
    return proc


@pytest.mark.parametrize(('ignored', 'how'), [
    ((), StopHow.SIGINT),
    (('SIGINT',), StopHow.SIGTERM),
    (('SIGINT', 'SIGTERM'), StopHow.SIGKILL),
])
def test_stop_escalates_like_ros2_launch(ignored, how):
    proc = _child(*ignored)
    result = stop(proc, sigint_timeout=0.5, sigterm_timeout=0.5)
    assert result.how is how
    assert proc.poll() is not None
    assert stop(proc).how is StopHow.ALREADY_EXITED


def test_wait_for_returns_the_value_or_names_the_condition():
    assert wait_for(lambda: 42, 1.0, 'the answer') == 42
    with pytest.raises(TimeoutError, match='waiting for the impossible'):
        wait_for(lambda: None, 0.05, 'the impossible')


def test_ros_environment_presets_the_bootstrapper_and_localhost_discovery():
    env = ros_environment(17, base={'PATH': '/usr/bin', 'ROS_LOCALHOST_ONLY': '1'})
    assert env['ROS_DOMAIN_ID'] == '17'
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert 'ROS_LOCALHOST_ONLY' not in env
    assert env['_ROS_WHEELS_BOOTSTRAP_COMPLETE'] == '1'
    assert env['LD_LIBRARY_PATH'].split(os.pathsep)[0] == os.path.join(sys.prefix, 'lib')
    assert sys.prefix in env['AMENT_PREFIX_PATH'].split(os.pathsep)
    with pytest.raises(ValueError, match='0..232'):
        ros_environment(300)


def test_child_with_ros_environment_does_not_re_exec():
    # The bootstrapper re-execs (same PID, new process image) unless preset; a preset child
    # sees exactly the LD_LIBRARY_PATH we gave it.
    env = ros_environment(3)
    code = 'import os; print(os.environ["LD_LIBRARY_PATH"])'
    out = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True, text=True,
                         timeout=60, check=True).stdout.strip()
    assert out == env['LD_LIBRARY_PATH']


def never(domain_id: int) -> bool:
    return False


def test_domain_ids_are_exclusive_until_released(tmp_path):
    leases = [allocate_domain_id(lock_dir=tmp_path, first=1, last=3, probe=never)
              for _ in range(3)]
    assert sorted(lease.domain_id for lease in leases) == [1, 2, 3]
    with pytest.raises(RuntimeError, match='all ROS domain ids 1..3 are held'):
        allocate_domain_id(lock_dir=tmp_path, first=1, last=3, probe=never)
    freed = leases[1].domain_id
    leases[1].release()
    with allocate_domain_id(lock_dir=tmp_path, first=1, last=3, probe=never) as again:
        assert again.domain_id == freed
    for lease in leases:
        lease.release()


def test_domain_lease_is_held_against_other_processes(tmp_path):
    # Another process cannot take an id this process holds (fcntl locks are per process).
    code = ('import sys; from wip_control.tools.processes import allocate_domain_id as a\n'
            'l = a(lock_dir=sys.argv[1], first=215, last=216); print(l.domain_id)')
    with allocate_domain_id(lock_dir=tmp_path, first=215, last=216) as mine:
        other = subprocess.run([sys.executable, '-c', code, str(tmp_path)], capture_output=True,
                               text=True, timeout=60, check=True).stdout.strip()
        assert int(other) == 431 - mine.domain_id


def test_process_group_stops_everything_and_keeps_output(tmp_path):
    group = ProcessGroup(tmp_path, sigint_timeout=0.5, sigterm_timeout=0.5)
    with group:
        talk = 'print("hello", flush=True); import time; time.sleep(60)'
        a = group.start('talker', [sys.executable, '-c', talk])
        b = group.start('stubborn', [sys.executable, '-c', IGNORE, 'SIGINT'])
        wait_for(lambda: 'hello' in a.output() and 'ready' in b.output(), 30, 'both started')
        with pytest.raises(ValueError, match='already used'):
            group.start('talker', [sys.executable, '-c', 'pass'])
    assert group.results['talker'].how is StopHow.SIGINT
    assert group.results['stubborn'].how is StopHow.SIGTERM
    assert 'hello' in group.report()


def test_children_die_with_their_parent(tmp_path):
    # A parent that starts a sleeper via start() and is then SIGKILLed: the kernel sends the
    # sleeper SIGTERM (setpriv --pdeathsig), so nothing is left behind.
    # The parent waits for the child's first line, so setpriv has set the signal before the
    # parent dies (a parent killed within microseconds of the fork is a race setpriv ignores).
    code = ('import subprocess, sys, time; from wip_control.tools.processes import start\n'
            'p = start([sys.executable, "-c", "import time; print(1, flush=True); '
            'time.sleep(120)"], stdout=subprocess.PIPE)\n'
            'p.stdout.readline(); print(p.pid, flush=True); time.sleep(120)')
    parent = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE)
    assert parent.stdout is not None
    child_pid = int(parent.stdout.readline())
    parent.kill()
    parent.wait(timeout=30)

    def gone() -> bool:
        try:
            with open(f'/proc/{child_pid}/stat') as f:
                return f.read().split()[2] == 'Z'  # zombie until init reaps it
        except FileNotFoundError:
            return True

    if not any(os.access(os.path.join(p, 'setpriv'), os.X_OK)
               for p in os.environ.get('PATH', '').split(os.pathsep)):
        pytest.skip('setpriv not installed')
    start_time = time.monotonic()
    wait_for(gone, 30, f'child {child_pid} to exit after its parent was killed')
    assert time.monotonic() - start_time < 30


def rtps_port(domain_id: int, participant: int = 0) -> int:
    """Metatraffic unicast port of a participant (RTPS: PB + DG d + d1 + PG p)."""
    return 7400 + 250 * domain_id + 10 + 2 * participant


def test_a_domain_with_a_bound_rtps_port_is_in_use_and_skipped(tmp_path):
    """A live graph that took no lease: its participant's UDP port is what the probe sees."""
    import socket
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(('127.0.0.1', rtps_port(220, participant=3)))
        assert domain_in_use(220)
        assert not domain_in_use(221) and not domain_in_use(219)
        with pytest.raises(RuntimeError, match='live participants'):
            allocate_domain_id(lock_dir=tmp_path, first=220, last=220)
        with allocate_domain_id(lock_dir=tmp_path, first=220, last=221) as lease:
            assert lease.domain_id == 221
    finally:
        sock.close()
    assert not domain_in_use(220)


def test_bound_udp_ports_reads_the_kernel_tables(tmp_path):
    table = tmp_path / 'udp'
    table.write_text(
        '  sl  local_address rem_address   st tx_queue rx_queue tr tm->when retrnsmt   uid\n'
        '   1: 0100007F:F3CA 00000000:0000 07 00000000:00000000 00:00000000 00000000     0\n'
        '   2: 00000000:1CE8 00000000:0000 07 00000000:00000000 00:00000000 00000000     0\n')
    assert bound_udp_ports([str(table), str(tmp_path / 'missing')]) == {0xF3CA, 0x1CE8}
    assert domain_in_use(0, {0x1CE8})  # 7400: domain 0's discovery multicast port
    assert not domain_in_use(1, {0x1CE8})


def test_a_child_stops_on_sigint_even_when_its_parent_ignores_sigint():
    """A bringup started with `cmd &` from a script ignores SIGINT (so would its children)."""
    import signal
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        proc = start([sys.executable, '-c', 'import time; time.sleep(60)'])
    finally:
        signal.signal(signal.SIGINT, previous)
    try:
        result = stop(proc, sigint_timeout=10.0)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert result.how is StopHow.SIGINT, result
