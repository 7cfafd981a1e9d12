"""The executables' entry (``wip_control.tools.entry``): an interrupt while a node starts is a
quiet stop, also when Python cannot propagate it where it lands.

A stop signal that arrives while a node's modules are imported makes the handler raise
``KeyboardInterrupt`` wherever the interpreter is. Inside a weakref callback (importlib's
module locks have one) Python cannot propagate it: it prints "Exception ignored in ..." with a
traceback and goes on importing. The victim module below lands the signal in such a callback
on purpose; the control run shows that without the entry's hook the text is printed.
"""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys
import textwrap

REPO = Path(__file__).resolve().parents[2]

VICTIM = textwrap.dedent("""
    import os, signal, weakref

    class Thing:
        pass

    thing = Thing()
    # The signal arrives inside the callback: the handler's KeyboardInterrupt is unraisable.
    ref = weakref.ref(thing, lambda _: os.kill(os.getpid(), signal.SIGINT))
    del thing
    print('import went on', flush=True)

    def main():
        print('main ran', flush=True)
        return 3
""")


def _run(tmp_path: Path, code: str) -> subprocess.CompletedProcess[str]:
    (tmp_path / 'victim.py').write_text(VICTIM)
    prelude = f'import sys; sys.path[:0] = [{str(tmp_path)!r}, {str(REPO)!r}]\n'
    return subprocess.run([sys.executable, '-c', prelude + code], capture_output=True,
                          text=True, timeout=60, check=False)


def test_an_interrupt_python_cannot_raise_during_the_import_is_a_quiet_stop(tmp_path):
    control = _run(tmp_path, textwrap.dedent("""
        import signal
        def handler(signum, frame):
            raise KeyboardInterrupt
        signal.signal(signal.SIGINT, handler)
        import victim
    """))
    assert 'Exception ignored' in control.stderr and 'KeyboardInterrupt' in control.stderr
    assert 'import went on' in control.stdout  # the scenario is real: the import continues

    result = _run(tmp_path, textwrap.dedent("""
        from wip_control.tools.entry import run
        sys.exit(run('victim:main'))
    """))
    assert result.returncode == 0, result
    assert result.stderr == '', result.stderr
    assert 'import went on' in result.stdout and 'main ran' not in result.stdout


def test_other_unraisable_errors_still_reach_python_s_default_hook(tmp_path):
    result = _run(tmp_path, textwrap.dedent("""
        import weakref
        from wip_control.tools import entry
        class Thing:
            pass
        sys.unraisablehook = entry._unraisable
        entry._Interrupted.seen = True
        obj = Thing()
        ref = weakref.ref(obj, lambda _: 1 / 0)
        del obj
    """))
    assert 'Exception ignored' in result.stderr and 'ZeroDivisionError' in result.stderr


def test_a_stop_signal_ignored_after_a_race_is_not_reported_other_os_errors_are(monkeypatch):
    """CPython reports a SIGINT/SIGTERM handled after its handler became SIG_IGN as an
    unraisable ``OSError`` (seen in CI during a stop under launch); the hook drops exactly
    that, for those two signals, and hands everything else to Python's default hook."""
    from types import SimpleNamespace

    from wip_control.tools import entry
    passed: list[str] = []
    monkeypatch.setattr(sys, '__unraisablehook__', lambda u: passed.append(str(u.exc_value)))
    texts = ['Signal 2 ignored due to race condition', 'Signal 15 ignored due to race condition',
             'Signal 10 ignored due to race condition', 'No space left on device']
    for text in texts:
        entry._unraisable(SimpleNamespace(exc_value=OSError(text)))
    assert passed == texts[2:]


BLAS_VICTIM = textwrap.dedent("""
    import os
    import numpy
    import scipy.linalg

    def main():
        # the interpreter's own threads are the main one only: what else runs came with BLAS
        print(os.environ.get('OPENBLAS_NUM_THREADS'), len(os.listdir('/proc/self/task')))
        return 0
""")


def _blas_run(tmp_path: Path, code: str, **env: str) -> tuple[str, int]:
    (tmp_path / 'blas_victim.py').write_text(BLAS_VICTIM)
    prelude = f'import sys; sys.path[:0] = [{str(tmp_path)!r}, {str(REPO)!r}]\n'
    clean = {k: v for k, v in os.environ.items()
             if k not in ('OPENBLAS_NUM_THREADS', 'GOTO_NUM_THREADS', 'OMP_NUM_THREADS')}
    result = subprocess.run([sys.executable, '-c', prelude + code], capture_output=True,
                            text=True, timeout=60, check=False, env={**clean, **env})
    assert result.returncode == 0, result
    value, threads = result.stdout.split()
    return value, int(threads)


def test_a_node_s_process_imports_blas_with_one_thread_unless_the_user_chose(tmp_path):
    """The entry sets ``OPENBLAS_NUM_THREADS=1`` before the node's import: NumPy and SciPy then
    start no worker threads (each spins ~0.1 s of CPU after it starts). A count the user set
    in any of the variables OpenBLAS reads is kept."""
    under_entry = 'from wip_control.tools.entry import run\nsys.exit(run("blas_victim:main"))'
    plain = 'import blas_victim\nsys.exit(blas_victim.main())'
    assert _blas_run(tmp_path, under_entry) == ('1', 1)
    if (os.cpu_count() or 1) > 1:  # the control: without the entry, workers start
        value, threads = _blas_run(tmp_path, plain)
        assert value == 'None' and threads > 1
        assert _blas_run(tmp_path, under_entry, OPENBLAS_NUM_THREADS='2')[1] > 1
    assert _blas_run(tmp_path, under_entry, OMP_NUM_THREADS='3')[0] == 'None'


def test_single_thread_blas_sets_the_count_only_where_none_is_set():
    from wip_control.tools.entry import BLAS_THREAD_VARIABLES, single_thread_blas
    env: dict[str, str] = {}
    assert single_thread_blas(env) and env == {'OPENBLAS_NUM_THREADS': '1'}
    for name in BLAS_THREAD_VARIABLES:
        env = {name: '4'}
        assert not single_thread_blas(env) and env == {name: '4'}
