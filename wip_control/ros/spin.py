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
from rclpy.exceptions import InvalidHandle
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

from wip_control.core import kernels
from wip_control.core.config import ConfigError, load_yaml
from wip_control.core.stopsignals import set_signal_handler
from wip_control.ros import middleware
from wip_control.ros.errors import StartupError
from wip_control.ros.node import StackNode
from wip_control.ros.params import params_files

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
    """Spin ``nodes`` until shutdown, a stop signal (:func:`install_stop_handlers`), every
    node finished, or ``until()`` is true.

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
                if not rclpy.ok() or _STOP.requested:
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


def _profiler(name: str) -> Callable[[], None] | None:
    """With ``WIP_PROFILE_DIR`` set, profile this process (cProfile) and return the function
    that writes ``<dir>/<name>.pstats``; a developer's tool (README: Executor and performance
    knobs)."""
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


def usage(name: str, description: str) -> str:
    """The ``--help`` text of a node executable."""
    return (f'usage: {name} [-h] [--ros-args [ROS arguments ...]]\n\n{description.strip()}\n\n'
            'ROS arguments (after --ros-args), e.g.:\n'
            '  --params-file FILE     parameters (bringup writes <run dir>/params.yaml)\n'
            '  -p NAME:=VALUE         one parameter\n'
            '  -r __ns:=/NAMESPACE    namespace (default /wip); -r __node:=NAME renames\n'
            '  --log-level LEVEL      debug, info, warn, error\n'
            f'The parameters with ranges and units: ros2 param describe <node> <name>, or the\n'
            f'resolved configuration the node logs at start.\n')


def wants_help(argv: Sequence[str]) -> bool:
    """Whether ``-h``/``--help`` is among the arguments before ``--ros-args``."""
    for arg in argv[1:]:
        if arg == '--ros-args':
            return False
        if arg in ('-h', '--help'):
            return True
    return False


def _description(factory: Callable[[], StackNode]) -> str:
    module = sys.modules.get(getattr(factory, '__module__', '') or '')
    doc = (getattr(module, '__doc__', None) or '').strip()
    return doc.split('\n\n')[0].replace('``', '') if doc else 'A node of the wip_control stack.'


class _StopRequest:
    """What the stop-signal handler of a node process has seen (one per process)."""

    requested = False
    code = 0


_STOP = _StopRequest()


def _on_stop_signal(signum: int, frame: Any) -> None:
    """SIGINT/SIGTERM of a node process: request a stop; never raise.

    rclpy chains its own handlers to this one (they wake the executors, then call it), and a
    ``KeyboardInterrupt`` raised here could surface inside a callback the C++ EventsExecutor
    is running, which aborts the process (``terminate called after throwing an instance of
    'pybind11::error_already_set'``). So the spin loop polls :func:`stop_requested` instead.
    A SIGTERM after the stop was requested (launch's escalation when the clean-up hangs) ends
    the process at once with the node's exit code; a repeated SIGINT (a terminal's Ctrl-C to
    the group plus the one ``ros2 launch`` forwards) does nothing more.
    """
    if _STOP.requested and signum == signal.SIGTERM:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_STOP.code)
    _STOP.requested = True


def install_stop_handlers() -> None:
    """SIGINT and SIGTERM request a clean stop (:func:`stop_requested`) from now on.

    Installed before ``rclpy.init`` so rclpy chains to it. The handlers are never restored:
    the process is ending (a late forwarded signal would otherwise raise during its exit).
    """
    for sig in (signal.SIGINT, signal.SIGTERM):
        set_signal_handler(sig, _on_stop_signal)


def stop_requested() -> bool:
    """Whether SIGINT or SIGTERM arrived since :func:`install_stop_handlers`."""
    return _STOP.requested


def stop_quietly(code: int) -> None:
    """The process is cleaning up: a further SIGINT is ignored, a SIGTERM exits with ``code``
    (see :func:`_on_stop_signal`)."""
    install_stop_handlers()
    _STOP.code = code
    _STOP.requested = True


def stopped_by_signal(context_ok: bool, exc: BaseException) -> bool:
    """Whether ``exc`` is what a stop signal causes: rclpy's signal handler shuts the context
    down from its own thread, so a callback running at that moment may fail to publish
    (``RCLError: publisher's context is invalid``) or touch a destroyed handle."""
    return not context_ok and isinstance(exc, (RCLError, InvalidHandle))


def node_main(factory: Callable[[], StackNode], args: list[str] | None = None) -> int:
    """The Jazzy main pattern for one node: init, build, spin, clean shutdown.

    Returns the process exit code: 0 for a clean end or SIGINT/SIGTERM (also one that arrives
    during start-up, during the clean-up, or twice), 0 after printing the usage for ``--help``,
    2 when the node cannot start (the message, naming the parameter, goes to stderr), the
    node's ``exit_code`` otherwise.
    """
    argv = sys.argv if args is None else args
    name = os.path.basename(argv[0]) if argv else getattr(factory, '__name__', 'node')
    if wants_help(argv):
        print(usage(name, _description(factory)), end='', flush=True)
        return 0
    node: StackNode | None = None
    code = 0
    install_stop_handlers()
    profile = _profiler(name)
    try:
        try:
            for path in params_files(argv):  # rcl's parser keeps the last of a duplicate key
                load_yaml(path)
            kernels.selected()  # a misspelt WIP_KERNELS stops every node, not only the user
            middleware.use_writer_profile()
            rclpy.init(args=argv)
        except (ConfigError, kernels.KernelChoiceError) as exc:
            print(f'[{name}] cannot start: {exc}', file=sys.stderr, flush=True)
            code = 2
            return code
        except RCLError as exc:  # e.g. a params file rcl cannot parse
            print(f'[{name}] cannot start: ROS could not initialise: {exc}', file=sys.stderr,
                  flush=True)
            code = 2
            return code
        try:
            node = factory()
            run_nodes([node])
            code = node.exit_code
        except (StartupError, kernels.KernelChoiceError) as exc:
            files = params_files(argv)
            where = f' (parameters file: {", ".join(files)})' if files else ''
            print(f'[{name}] cannot start: {exc}{where}', file=sys.stderr, flush=True)
            code = 2
        except (RCLError, InvalidHandle) as exc:
            if not stopped_by_signal(rclpy.ok(), exc):
                raise
            code = 0 if node is None else node.exit_code
    except (KeyboardInterrupt, ExternalShutdownException):
        code = 0 if node is None else node.exit_code
    finally:
        stop_quietly(code)
        if profile is not None:
            profile()
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code
