"""Issue 14: two hosts on one machine, for real: the graph split over a veth link.

Two network namespaces joined by a veth pair (``wip_control.tools.netns``) are two hosts:
host ``a`` (the workstation) runs ``wip-bringup`` with the plant, the command node, the
recorder and bringup's collector; host ``b`` (the vehicle's computer) runs the trajectory
generator, the reference model and the adaptive controller, started the way a user starts them
there (``ros2 run``-equivalent commands with the same params file). Each namespace has only
``lo`` and its end of the pair, so everything between the two sides crosses the link. Each
side's environment is what a user sets on each host: the same ``ROS_DOMAIN_ID`` and
``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` (Fast DDS's default multicast discovery on the
link's interface; ``lo`` up for the processes of one host).

* the lockstep run across the link equals the in-process sampled loop bit for bit (collected
  by bringup and recorded in the bag), and the per-step traffic went over the pair;
* the link drops (``ip link set down``; this kernel has no ``sch_netem`` for ``tc ... netem
  loss``): the controller reports its state stale, the plant side's watchdog acts (realtime:
  the drive watchdog and its balance loop; lockstep: misses, the state republished), nothing
  crashes, and after the link is back the run goes on to its end (lockstep: still equal to
  the in-process loop).

Root and ``ip netns`` are required (CI runs as root); otherwise the tests skip, naming why.
Both namespaces are deleted after each test, also on failure.
"""

from __future__ import annotations

from collections.abc import Iterator
import os
import time

from conftest import bringup_cmd, load_json, PAPER, probe_cmd, REPO, wait_exit, wait_file
from equality import assert_equals_in_process, steps_mapping
import numpy as np
import pytest

from wip_control.core.config import load_config
from wip_control.core.counters import LOCKSTEP_MISSES, MESSAGES_REJECTED, STALE_INPUTS
from wip_control.tools import graph, netns
from wip_control.tools.plot import bag_steps
from wip_control.tools.processes import ProcessGroup, ros_environment

REMOTE = ('trajectory_generator', 'reference_model', 'adaptive_controller')  # host b
OK, ERROR = 0, 2
OUTAGE = 3.0  # s the link stays down (below Fast DDS's 20 s participant lease: no re-discovery)


@pytest.fixture
def link(processes: ProcessGroup) -> Iterator[netns.VethLink]:
    reason = netns.unavailable()
    if reason is not None:
        pytest.skip(f'two network namespaces are not available: {reason}')
    veth = netns.VethLink().up()
    try:
        yield veth
    finally:
        try:
            processes.stop_all()  # nothing left running inside the namespaces
        finally:
            veth.close()
    assert not veth.exists()


def host_env(domain_id: int) -> dict[str, str]:
    """What a user sets on each host: one domain, discovery beyond localhost."""
    env = ros_environment(domain_id, localhost_only=False)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'SUBNET'
    env.pop('ROS_STATIC_PEERS', None)
    env['PYTHONPATH'] = os.pathsep.join(p for p in (str(REPO), env.get('PYTHONPATH', '')) if p)
    return env


def start_vehicle_side(processes: ProcessGroup, link: netns.VethLink, env: dict[str, str],
                       params: str) -> None:
    for name in REMOTE:
        processes.start(f'b.{name}', link.b.command(graph.command(
            name, graph.ros_arguments(name, params))), env=env)


def bringup_on_a(processes: ProcessGroup, link: netns.VethLink, env: dict[str, str],
                 run_dir: object, *args: str):
    return processes.start('a.bringup', link.a.command(bringup_cmd(
        '--config', str(PAPER), '--discovery', 'subnet', '--remote', ','.join(REMOTE),
        '--run-dir', str(run_dir), *args)), env=env)


@pytest.mark.timeout(400)
def test_lockstep_across_a_veth_link_equals_the_in_process_loop(link, processes,
                                                                ros_domain_id, tmp_path):
    env = host_env(ros_domain_id)
    duration = 1.0
    cfg = load_config(PAPER, None, [f'plant.sim.duration={duration}'])
    params = graph.write_params(cfg, tmp_path / 'vehicle_params.yaml', graph.plant_extra(False))
    start_vehicle_side(processes, link, env, str(params))
    before = link.a.counters()
    run_dir = tmp_path / 'run'
    bringup = bringup_on_a(processes, link, env, run_dir, '--duration', str(duration))
    code = wait_exit(bringup.proc, 300, 'bringup on host a')
    out = bringup.output() + bringup.errors()
    print(out)
    assert code == 0, out
    after = link.a.counters()
    # The vehicle's side ran with exactly bringup's parameters.
    assert (run_dir / 'params.yaml').read_text() == params.read_text()
    summary = load_json(run_dir / 'summary.json')
    assert summary['ok'] and summary['plant']['finished'] == 'true'
    assert summary['counters']['adaptive_controller'][MESSAGES_REJECTED] == '0'

    assert_equals_in_process(np.load(run_dir / 'collected.npz'), cfg, 'adaptive')
    steps, _ = bag_steps(run_dir / 'bag')
    assert_equals_in_process(steps_mapping(steps), cfg, 'adaptive')

    # The per-step messages crossed the pair: host b sends tilt_reference, reference_model,
    # wheel_torque_cmd and controller_state (each > 100 bytes serialized) every step to host
    # a's plant, collector and recorder; host a sends joint_states and /clock the other way.
    n = cfg.plant.sim.steps + 1
    rx, tx = (after[k] - before[k] for k in ('rx_bytes', 'tx_bytes'))
    print(f'veth a: received {rx} B, sent {tx} B over {n} steps '
          f'({rx / n:.0f} / {tx / n:.0f} B per step)')
    assert rx > 4 * 100 * n and tx > 2 * 100 * n


def _status(doc: dict, name: str) -> dict:
    return doc['diagnostics'].get(f'/wip/{name}', {'level': -1, 'message': '', 'values': {},
                                                   't': 0.0})


@pytest.mark.timeout(500)
@pytest.mark.parametrize('mode', ['realtime', 'lockstep'])
def test_link_drop(link, processes, ros_domain_id, tmp_path, mode):
    """The link goes down for OUTAGE s in the middle of a run, then comes back."""
    env = host_env(ros_domain_id)
    duration = 20.0 if mode == 'realtime' else 4.0
    cfg = load_config(PAPER, None, [f'plant.sim.duration={duration}',
                                    f'plant.sim.pacing={mode}'])
    params = graph.write_params(cfg, tmp_path / 'vehicle_params.yaml', graph.plant_extra(False))
    probe_a, probe_b = tmp_path / 'probe_a.json', tmp_path / 'probe_b.json'
    processes.start('a.probe', link.a.command(probe_cmd(
        'observe', str(probe_a), '--name', 'probe_a') + ['--topics', '/diagnostics']), env=env)
    processes.start('b.probe', link.b.command(probe_cmd(
        'observe', str(probe_b), '--name', 'probe_b') + ['--topics', '/diagnostics']), env=env)
    start_vehicle_side(processes, link, env, str(params))
    run_dir = tmp_path / 'run'
    bringup = bringup_on_a(processes, link, env, run_dir, '--duration', str(duration),
                           '--mode', mode, '--no-record')

    def plant_running(d: dict) -> bool:
        st = _status(d, 'plant')
        return st['message'].startswith('running') and int(st['values'].get('step', 0)) > 200

    before = wait_file(probe_a, 240, 'the run to be under way on host a', plant_running)
    steps_before = int(_status(before, 'plant')['values']['step'])
    misses_before = int(_status(before, 'plant')['values'].get(LOCKSTEP_MISSES, 0))
    t_down = time.monotonic()
    link.set_down()
    try:
        def stale(d: dict) -> bool:
            return any(t > t_down and lv == ERROR and 'stale' in m
                       for t, lv, m in d['controller_levels'])

        doc_b = wait_file(probe_b, 30, 'host b: the controller reports stale input', stale)
        t_stale = min(t for t, lv, m in doc_b['controller_levels']
                      if t > t_down and lv == ERROR and 'stale' in m)
        stale_message = next(m for t, lv, m in doc_b['controller_levels'] if t == t_stale)

        if mode == 'realtime':
            def plant_acts(d: dict) -> bool:
                st = _status(d, 'plant')
                return st['t'] > t_down and 'drive watchdog' in st['message']
        else:
            def plant_acts(d: dict) -> bool:
                st = _status(d, 'plant')
                return st['t'] > t_down and \
                    int(st['values'].get(LOCKSTEP_MISSES, 0)) > misses_before
        doc_a = wait_file(probe_a, 30, f'host a: the plant side acts ({mode})', plant_acts)
        plant_during = _status(doc_a, 'plant')
        t_plant = plant_during['t']
        alive = {n: m.proc.poll() for n, m in processes.processes.items()}
        assert all(code is None for code in alive.values()), alive
        time.sleep(max(0.0, OUTAGE - (time.monotonic() - t_down)))  # the outage lasts OUTAGE s
    finally:
        t_up = time.monotonic()
        link.set_up()

    def controller_ok(d: dict) -> bool:
        return any(t > t_up and lv == OK for t, lv, m in d['controller_levels'])

    doc_b = wait_file(probe_b, 60, 'host b: the controller OK again', controller_ok)
    t_ok = min(t for t, lv, m in doc_b['controller_levels'] if t > t_up and lv == OK)
    code = wait_exit(bringup.proc, 300, 'bringup on host a to finish')
    out = bringup.output() + bringup.errors()
    assert code == 0, out
    summary = load_json(run_dir / 'summary.json')
    assert summary['ok'], out  # every process ran to the end and stopped on SIGINT
    plant = summary['plant']
    assert plant['finished'] == 'true', plant
    assert int(plant['step']) > steps_before  # the run went on after the outage
    stale_count = int(summary['counters']['adaptive_controller'][STALE_INPUTS])
    assert stale_count >= 1
    if mode == 'realtime':
        # The drives bridged the outage (hold, then their balance loop). Whether the vehicle
        # stays up depends on the machine's load (a realtime loop that answers late is
        # another plant), so a fall is printed, not asserted.
        assert int(plant['drive_timeouts']) >= 1
    else:
        assert plant['fell'] == 'false' and plant['step'] == plant['steps_total']
        assert int(plant[LOCKSTEP_MISSES]) > misses_before
    print(f'{mode}: link down at step {steps_before}; controller stale after '
          f'{t_stale - t_down:.3f} s ({stale_message!r}); plant side after '
          f'{t_plant - t_down:.3f} s ({plant_during["message"]!r}, lockstep_misses '
          f'{plant_during["values"].get(LOCKSTEP_MISSES)}, drive_timeouts '
          f'{plant_during["values"].get("drive_timeouts")}); link up after '
          f'{t_up - t_down:.3f} s; controller OK {t_ok - t_up:.3f} s later; run finished: '
          f'{plant["step"]}/{plant["steps_total"]} steps, lockstep_misses '
          f'{plant.get(LOCKSTEP_MISSES)}, drive_timeouts {plant.get("drive_timeouts")}, '
          f'stale_inputs {stale_count}, fell {plant["fell"]}, real-time factor '
          f'{plant.get("rtf")}, command age p50 {plant.get("cmd_age_p50_ms")} ms; '
          f'load average {os.getloadavg()[0]:.1f}')
    if mode == 'lockstep':  # the outage cost time, not a single bit of the result
        assert_equals_in_process(np.load(run_dir / 'collected.npz'), cfg, 'adaptive')
