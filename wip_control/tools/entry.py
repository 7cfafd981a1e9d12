"""Entry points of the ``ros2 run`` executables: a stop signal at any moment ends them quietly.

``ros2 launch`` starts every node in its own process group and forwards its SIGINT to each;
a terminal's Ctrl-C reaches the whole group as well, so a node often gets SIGINT twice, and it
may get it while it is still importing numpy, scipy and rclpy (seconds on a loaded machine),
long before rclpy installs its signal handlers. Python's default would print a
``KeyboardInterrupt`` traceback and die with status -2 (``ros2 launch``: "process has died").

So the console scripts of :data:`wip_control.tools.executables.ROS_EXECUTABLES` call this
module, which imports nothing heavy at module level:

* from the first instruction SIGTERM behaves like SIGINT (it raises ``KeyboardInterrupt``),
  and the node's module is imported and its ``main`` run inside ``try``: an interrupt before
  the node runs is a clean exit (status 0), and so is one that escapes ``main``;
* once running, a node's ``main`` installs its own handlers before ``rclpy.init``
  (:func:`wip_control.ros.spin.install_stop_handlers`: a stop flag the spin loop polls, no
  ``KeyboardInterrupt`` inside an executor callback; the recorder: its stop flag);
* after ``main`` returned (or the first interrupt), further SIGINT/SIGTERM are ignored until
  the process is gone (a late forwarded SIGINT would otherwise raise, or kill the process
  during the interpreter's exit).

Before the node's module is imported, OpenBLAS (NumPy's and SciPy's) is told to use one
thread (:func:`single_thread_blas`), unless the environment already says how many. The nodes'
matrices are 2x2 to 8x8, far below the size where OpenBLAS would split work; but each library
starts one worker per further core at import, and a new worker spins (busy-waits for work)
for about 0.1 s before it sleeps. Measured here (2 cores): ``import numpy, scipy.linalg``
took 0.67 s of CPU with the workers and 0.47 s without, in every node process of a start.

``python -m wip_control.tools.entry <executable> [args]`` runs one executable the same way
(what :func:`wip_control.tools.graph.command` and bringup start). ``from
wip_control.tools.entry import plant`` gives the console-script function of ``plant``.
"""

from __future__ import annotations

from collections.abc import Callable, MutableMapping, Sequence
import importlib
import os
import signal
import sys
from typing import Any

from wip_control.core.stopsignals import set_signal_handler
from wip_control.tools.executables import ROS_EXECUTABLES

#: Status of a process stopped by SIGINT/SIGTERM before or after its node ran: a clean stop.
STOPPED = 0


class _Interrupted:
    """Whether :func:`_interrupt` ran in this process."""

    seen = False


def _interrupt(signum: int, frame: Any) -> None:
    _Interrupted.seen = True
    ignore_stop_signals()  # the second SIGINT (group + launch) must not raise again
    raise KeyboardInterrupt


#: What CPython reports (as an unraisable ``OSError``) for a stop signal that arrived while a
#: Python handler was set and is handled after the handler became ``SIG_IGN``: the second
#: SIGINT/SIGTERM of a stop (the group's and the one launch forwards), which is ignored on
#: purpose (:func:`ignore_stop_signals`).
IGNORED_SIGNAL_RACE = frozenset(f'Signal {int(s)} ignored due to race condition'
                                for s in (signal.SIGINT, signal.SIGTERM))


def _unraisable(unraisable: Any) -> None:
    """``sys.unraisablehook`` of a node's process (set by :func:`run`).

    * Our own interrupt, raised where Python cannot propagate it (a weakref callback of
      importlib's module locks, a ``__del__``), is a stop, not an error to print; :func:`run`
      sees :attr:`_Interrupted.seen` after the import.
    * A stop signal that raced with its handler's reset to ``SIG_IGN`` was meant to be
      ignored (:data:`IGNORED_SIGNAL_RACE`).

    Anything else goes to Python's default hook.
    """
    exc = unraisable.exc_value
    if isinstance(exc, KeyboardInterrupt) and _Interrupted.seen:
        return
    if isinstance(exc, OSError) and str(exc) in IGNORED_SIGNAL_RACE:
        return
    sys.__unraisablehook__(unraisable)


def ignore_stop_signals() -> None:
    """SIGINT and SIGTERM are ignored from now on (the process is ending anyway).

    ``SIG_IGN`` rather than a Python handler: at exit CPython resets every signal with a Python
    handler to the default action (a late SIGINT would then kill the process with status -2),
    but leaves ignored signals ignored.
    """
    for sig in (signal.SIGINT, signal.SIGTERM):
        set_signal_handler(sig, signal.SIG_IGN)


#: The variables OpenBLAS reads for its thread count, in its order of precedence; any one set
#: means the user chose, and :func:`single_thread_blas` leaves the count alone.
BLAS_THREAD_VARIABLES = ('OPENBLAS_NUM_THREADS', 'GOTO_NUM_THREADS', 'OMP_NUM_THREADS')


def single_thread_blas(environ: MutableMapping[str, str] = os.environ) -> bool:
    """Set ``OPENBLAS_NUM_THREADS=1`` unless one of :data:`BLAS_THREAD_VARIABLES` is set;
    whether it set it. Only effective before NumPy is imported."""
    if any(name in environ for name in BLAS_THREAD_VARIABLES):
        return False
    environ['OPENBLAS_NUM_THREADS'] = '1'
    return True


def run(target: str, argv: Sequence[str] | None = None) -> int:
    """Import ``module:function`` ``target`` and return ``function()`` as the exit status.

    ``argv`` replaces ``sys.argv`` (the node's ROS arguments) when given.
    """
    single_thread_blas()
    sys.unraisablehook = _unraisable
    for sig in (signal.SIGINT, signal.SIGTERM):
        set_signal_handler(sig, _interrupt)
    if argv is not None:
        sys.argv = list(argv)
    result: Any = STOPPED
    try:
        module, _, attr = target.partition(':')
        main: Callable[[], Any] = getattr(importlib.import_module(module), attr)
        if _Interrupted.seen:  # an extension swallowed the KeyboardInterrupt while importing
            _exit_stopped()
        result = main()
    except KeyboardInterrupt:
        _exit_stopped()
    except Exception:
        # raised inside a C extension's import, the interrupt comes back as another error
        # (numpy: "ImportError: ... PyCapsule_Import could not import module"): a stop too
        if not _Interrupted.seen:
            raise
        _exit_stopped()
    finally:
        ignore_stop_signals()
    return int(result or 0)


def _exit_stopped() -> None:
    """End a process interrupted before its node ran, with :data:`STOPPED`, at once.

    Not ``sys.exit``: when the interrupt was raised inside Python code that an extension runs
    with ``PyRun_String`` (pybind11 modules do, while they are imported), CPython notes an
    "unhandled" ``KeyboardInterrupt`` even though it was caught here, and at the end of a
    normal exit kills the process with SIGINT (status -2, silently). Nothing was started, so
    there is nothing to finalise.
    """
    ignore_stop_signals()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(STOPPED)


def __getattr__(name: str) -> Callable[[], int]:
    """``entry.<executable>``: the console-script function of one ROS executable."""
    target = ROS_EXECUTABLES.get(name)
    if target is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')

    def entry() -> int:
        return run(target)
    entry.__name__ = entry.__qualname__ = name
    entry.__doc__ = f'``{name}``: runs ``{target}`` (see :mod:`wip_control.tools.entry`).'
    return entry


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m wip_control.tools.entry <executable> [args ...]``."""
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] not in ROS_EXECUTABLES:
        print(f'usage: python -m wip_control.tools.entry {{{",".join(ROS_EXECUTABLES)}}} '
              '[args ...]', file=sys.stderr)
        return 0 if args and args[0] in ('-h', '--help') else 2
    return run(ROS_EXECUTABLES[args[0]], [args[0], *args[1:]])


if __name__ == '__main__':
    sys.exit(main())
