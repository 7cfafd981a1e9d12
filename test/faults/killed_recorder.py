"""Kill the recorder of a running lockstep stack and measure, per topic, what it lost.

How (:func:`kill_recorder_mid_run`): ``wip-bringup`` runs the stack in lockstep with its
recorder; ``stamp_observer.py`` follows the newest ``joint_states`` stamp. Once the run passed
``kill_at`` s of sim time, the plant is frozen (SIGSTOP) and at once the recorder is SIGKILLed;
then the observer's newest stamp stops moving: that is the last state ``t_k`` the plant
published, so every topic published at the kill holds stamps ``<= t_k`` (the nodes downstream
answer ``t_k`` or are still at ``t_{k-1}``: one step of uncertainty). The plant is resumed (the
bringup stops the run since its recorder died), the bag is recovered with ``recover_bag`` and
the loss of topic X is ``t_k - newest stamp of X on disk`` (``tail_loss_ms``).

As a script (used by ``bench/bench_recorder.py``)::

    python test/bag/killed_recorder.py WORK_DIR [--kill-at 1.0 2.0] [--duration 20]

prints one JSON line per kill: ``{"kill_at", "published_s", "loss_ms": {topic: ms}, ...}``.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import json
import os
from pathlib import Path
import re
import signal
import sys
import time

from wip_control.bag.loss import newest_stamps_ns, tail_loss_ms
from wip_control.bag.reader import BagReader
from wip_control.bag.ready import read_ready_file
from wip_control.bag.recover import recover_bag, RecoveryReport
from wip_control.tools.processes import (
    allocate_domain_id,
    ManagedProcess,
    ProcessGroup,
    ros_environment,
    wait_for,
)

HERE = Path(__file__).resolve().parent
OBSERVER = HERE / 'stamp_observer.py'
#: The topics that carry one message per control step in lockstep (adaptive controller).
PER_STEP = ('/clock', '/wip/joint_states', '/wip/odom', '/wip/tilt_reference',
            '/wip/reference_model', '/wip/wheel_torque_cmd', '/wip/controller_state')
QUIET = 0.5  # s of wall time without a new state: the frozen plant published its last one


@dataclass
class KillResult:
    """What one kill measured."""

    published_ns: int  # stamp of the last state the plant published (t_k)
    loss_ms: dict[str, float]  # per PER_STEP topic: t_k - newest stamp on disk
    on_disk_ns: dict[str, int]
    recovery: RecoveryReport
    bringup_output: str
    summary: dict[str, object]


def _observed(path: Path) -> dict | None:
    try:
        return json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None


def _alive(managed: ManagedProcess) -> None:
    if managed.proc.poll() is not None:
        raise AssertionError(f'{managed.name} exited with {managed.proc.returncode}:\n'
                             f'{(managed.output() + managed.errors())[-3000:]}')


def kill_recorder_mid_run(group: ProcessGroup, run_dir: Path, *, kill_at: float,
                          duration: float = 20.0, extra: tuple[str, ...] = ()) -> KillResult:
    """Run the stack, freeze the plant and SIGKILL the recorder at ``kill_at`` s of sim time.

    Parameters
    ----------
    group
        Starts (and at its end stops) the observer and the bringup.
    run_dir
        Bringup run directory (the bag is ``run_dir/bag``).
    kill_at
        Sim time [s] after which the recorder is killed.
    duration
        Run length [s] (the bringup ends the run early when its recorder dies).
    extra
        More ``wip-bringup`` arguments.
    """
    observed = run_dir.parent / f'{run_dir.name}_observer.json'
    observer = group.start(f'{run_dir.name}_observer', [sys.executable, str(OBSERVER),
                                                        str(observed)])
    wait_for(lambda: (_alive(observer), _observed(observed))[1], 60, 'the observer to start')
    bringup = group.start(f'{run_dir.name}_bringup', [
        sys.executable, '-m', 'wip_control.tools.bringup', '--duration', str(duration),
        '--run-dir', str(run_dir), *extra])

    def past_kill_time() -> bool:
        _alive(bringup)
        doc = _observed(observed)
        return doc is not None and doc['stamp_ns'] >= kill_at * 1e9

    wait_for(past_kill_time, 180, f'the run to pass {kill_at} s')
    line = next(x for x in bringup.output().splitlines() if x.startswith('processes:'))
    pids = {name: int(pid) for name, pid in re.findall(r'(\w+) \(pid (\d+)\)', line)}
    recorder_pid = read_ready_file(run_dir / 'recorder_ready.json')['pid']
    os.kill(pids['plant'], signal.SIGSTOP)
    try:
        os.kill(recorder_pid, signal.SIGKILL)
        frozen_at = time.time_ns()
        state = {'stamp': -1, 'since': time.monotonic()}

        def quiet() -> int | None:
            doc = _observed(observed)
            if doc is None or doc['wall_ns'] < frozen_at:
                return None
            if doc['stamp_ns'] != state['stamp']:
                state['stamp'], state['since'] = doc['stamp_ns'], time.monotonic()
                return None
            return doc['stamp_ns'] if time.monotonic() - state['since'] > QUIET else None

        published_ns = wait_for(quiet, 30, 'the frozen plant to go quiet')
    finally:
        os.kill(pids['plant'], signal.SIGCONT)
    wait_for(lambda: bringup.proc.poll() is not None, 120, 'the bringup to end')
    group.stop(observer.name)
    recovery = recover_bag(run_dir / 'bag')
    with BagReader(run_dir / 'bag') as reader:
        types = {name: info.type for name, info in reader.topics.items()}
        on_disk = newest_stamps_ns((m.topic, types[m.topic], m.data)
                                   for m in reader.messages(list(PER_STEP)))
    return KillResult(published_ns, tail_loss_ms(published_ns, on_disk, PER_STEP), on_disk,
                      recovery, bringup.output() + bringup.errors(),
                      json.loads((run_dir / 'summary.json').read_text()))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('work', type=Path)
    parser.add_argument('--kill-at', type=float, nargs='+', default=[1.0, 2.0])
    parser.add_argument('--duration', type=float, default=20.0)
    args = parser.parse_args()
    args.work.mkdir(parents=True, exist_ok=True)
    for k, kill_at in enumerate(args.kill_at):
        with allocate_domain_id() as lease:
            env = ros_environment(lease.domain_id)
            env['PYTHONPATH'] = os.pathsep.join(
                p for p in (str(HERE.parent.parent), env.get('PYTHONPATH', '')) if p)
            with ProcessGroup(args.work / f'logs{k}', env) as group:
                result = kill_recorder_mid_run(group, args.work / f'run{k}', kill_at=kill_at,
                                               duration=args.duration)
        print(json.dumps({'kill_at': kill_at, 'published_s': result.published_ns / 1e9,
                          'loss_ms': result.loss_ms,
                          'tail': result.recovery.tail or 'none',
                          'steps_per_s': result.summary.get('plant', {}).get('steps_per_s')}),
              flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
