"""The spin loop and the Jazzy ``main`` pattern of every node.

Why a hand-written spin loop: ``rclpy.experimental.EventsExecutor`` dispatches callbacks 4-8x
faster than ``SingleThreadedExecutor`` here, but in this build its ``spin()`` is broken and its
timers misbehave. The loop calls ``spin_once(timeout)`` and runs the nodes' periodic tasks
itself (wall clock via ``time.monotonic``, sim clock via the node's ROS clock), identically for
both executors (``WIP_EXECUTOR=events|single``, default ``events``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
import os
import signal
import sys
import time
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from wip_control.core.config import ConfigError, load_yaml
from wip_control.ros.errors import StartupError
from wip_control.ros.node import StackNode

RCLError = _rclpy.RCLError


def make_executor() -> Any:
    """The executor named by ``WIP_EXECUTOR`` (``events``, default, or ``single``)."""
    kind = os.environ.get('WIP_EXECUTOR', 'events')
    if kind == 'events':
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    if kind == 'single':
        from rclpy.executors import SingleThreadedExecutor
        return SingleThreadedExecutor()
    raise StartupError(f'WIP_EXECUTOR must be "events" or "single", got {kind!r}')


SIM_TASK_POLL = 0.002  # s wall between polls of sim-time tasks on a clock that runs by itself


def _on_sim_time(node: StackNode) -> bool:
    """Whether ``node``'s ROS clock is sim time (it moves only when a /clock message is taken)."""
    return node.get_clock().ros_time_is_active


def run_nodes(nodes: Iterable[StackNode], executor: Any = None,
              until: Callable[[], bool] | None = None, max_wait: float = 0.05) -> None:
    """Spin ``nodes`` until shutdown, every node finished, or ``until()`` is true.

    Between ``spin_once`` calls only a clock read and a comparison run; the periodic tasks,
    ``rclpy.ok()`` and ``until`` are checked when the earliest wall task is due and at least
    every ``max_wait`` s. Sim-time tasks: on sim time the ROS clock moves only when a
    ``/clock`` message is taken, so they are polled after every ``spin_once`` that returned
    (no timed wake-ups: each costs ~100 us of CPU here); on a ROS clock that runs by itself
    (``use_sim_time`` false) every :data:`SIM_TASK_POLL` s. A node that finishes ends the
    wait at once.
    """
    nodes = list(nodes)
    ex = executor or make_executor()
    for node in nodes:
        ex.add_node(node)
    sim_nodes = [n for n in nodes if any(task.clock is not time.monotonic
                                         for task in n._periodic)]
    monotonic = time.monotonic
    next_poll = 0.0
    on_clock = False
    try:
        while True:
            now = monotonic()
            if now >= next_poll:
                if not rclpy.ok():
                    return
                for node in nodes:
                    node.poll_tasks()
                if until is not None and until():
                    return
                now = monotonic()
                next_poll = min(min(n.next_wall_due() for n in nodes), now + max_wait)
                on_clock = all(_on_sim_time(n) for n in sim_nodes)
                if sim_nodes and not on_clock:
                    next_poll = min(next_poll, now + SIM_TASK_POLL)
            if all(n.finished for n in nodes):
                return
            ex.spin_once(timeout_sec=max(next_poll - now, 0.0))
            if on_clock:
                for node in sim_nodes:
                    node.poll_tasks()
    finally:
        for node in nodes:
            ex.remove_node(node)


def params_files(argv: Sequence[str]) -> list[str]:
    """The ``--params-file`` arguments among the ROS arguments of ``argv`` (in order)."""
    files, in_ros, i = [], False, 0
    while i < len(argv):
        arg = argv[i]
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg == '--params-file' and i + 1 < len(argv):
            files.append(argv[i + 1])
            i += 1
        i += 1
    return files


def _profiler(name: str) -> Callable[[], None] | None:
    """With ``WIP_PROFILE_DIR`` set, profile this process (cProfile) and return the function
    that writes ``<dir>/<name>.pstats``; a developer's tool (``bench/profile_graph.py``)."""
    folder = os.environ.get('WIP_PROFILE_DIR')
    if not folder:
        return None
    import cProfile
    prof = cProfile.Profile()
    prof.enable()

    def dump() -> None:
        prof.disable()
        prof.dump_stats(os.path.join(folder, f'{name}.pstats'))
    return dump


def node_main(factory: Callable[[], StackNode], args: list[str] | None = None) -> int:
    """The Jazzy main pattern for one node: init, build, spin, clean shutdown.

    Returns the process exit code: 0 for a clean end or SIGINT/SIGTERM, 2 when the node cannot
    start (the message, naming the parameter, goes to stderr), the node's ``exit_code``
    otherwise.
    """
    argv = sys.argv if args is None else args
    name = os.path.basename(argv[0]) if argv else getattr(factory, '__name__', 'node')
    try:
        for path in params_files(argv):  # rcl's parser keeps the last of a duplicate key
            load_yaml(path)
        rclpy.init(args=argv)
    except ConfigError as exc:
        print(f'[{name}] cannot start: {exc}', file=sys.stderr, flush=True)
        return 2
    except RCLError as exc:  # e.g. a params file rcl cannot parse
        print(f'[{name}] cannot start: ROS could not initialise: {exc}', file=sys.stderr,
              flush=True)
        return 2
    node: StackNode | None = None
    profile = _profiler(name)
    try:
        node = factory()
        run_nodes([node])
        return node.exit_code
    except StartupError as exc:
        files = params_files(argv)
        where = f' (parameters file: {", ".join(files)})' if files else ''
        print(f'[{name}] cannot start: {exc}{where}', file=sys.stderr, flush=True)
        return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        return 0 if node is None else node.exit_code
    finally:
        # A terminal's Ctrl-C reaches the whole process group and ros2 launch forwards its own
        # SIGINT as well: a second interrupt during the clean-up must not turn a clean stop
        # into a KeyboardInterrupt traceback (SIGTERM and SIGKILL still end a hung clean-up).
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        if profile is not None:
            profile()
        try:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
        finally:
            if previous is not None:  # None: the handler was not installed from Python
                signal.signal(signal.SIGINT, previous)
