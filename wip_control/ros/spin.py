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


SIM_TASK_POLL = 0.002  # s wall between polls of sim-time tasks (each poll reads the ROS clock)


def run_nodes(nodes: Iterable[StackNode], executor: Any = None,
              until: Callable[[], bool] | None = None, max_wait: float = 0.05) -> None:
    """Spin ``nodes`` until shutdown, every node finished, or ``until()`` is true.

    Between ``spin_once`` calls only a clock read and a comparison run; the periodic tasks,
    ``rclpy.ok()`` and ``until`` are checked when the earliest wall task is due, every
    :data:`SIM_TASK_POLL` s when a node has sim-time tasks, and at least every ``max_wait`` s.
    A node that finishes ends the wait at once.
    """
    nodes = list(nodes)
    ex = executor or make_executor()
    for node in nodes:
        ex.add_node(node)
    has_sim = any(task.clock is not time.monotonic for n in nodes for task in n._periodic)
    monotonic = time.monotonic
    next_poll = 0.0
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
                if has_sim:
                    next_poll = min(next_poll, now + SIM_TASK_POLL)
            if all(n.finished for n in nodes):
                return
            ex.spin_once(timeout_sec=max(next_poll - now, 0.0))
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
        try:
            if node is not None:
                node.destroy_node()
            rclpy.try_shutdown()
        finally:
            if previous is not None:  # None: the handler was not installed from Python
                signal.signal(signal.SIGINT, previous)
