"""A bounded CPU load: busy processes for a fixed time, started and stopped by the caller.

The realtime load test and ``bench/realtime_soak.py`` run the realtime graph beside
:class:`CpuLoad`: ``workers`` processes that each spin on the CPU for ``duty`` of every 10 ms
and end by themselves after ``seconds`` (so a killed test leaves nothing behind for long).
Leaving the ``with`` block stops every worker by its PID and reads the CPU time each one used
(``cpu_s``), so a test can check that the load was really there.

    with CpuLoad(workers=2, seconds=120) as load:
        ...  # the run under load
    print(load.cpu_s)
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from types import TracebackType

from wip_control.tools import processes

#: The worker: busy for duty x 10 ms, asleep for the rest, until its time is up.
WORKER = """
import sys, time
end = time.monotonic() + float(sys.argv[1])
busy = 0.01 * float(sys.argv[2])
while time.monotonic() < end:
    t0 = time.monotonic()
    while time.monotonic() - t0 < busy:
        pass
    if busy < 0.01:
        time.sleep(0.01 - busy)
"""


def process_cpu_seconds(pid: int) -> float | None:
    """User + system CPU time (s) of a running process, None once it is gone."""
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


class CpuLoad:
    """``workers`` busy processes for at most ``seconds`` (see the module docstring).

    Parameters
    ----------
    workers : int
        Number of processes (each can take one core).
    seconds : float
        Each worker ends by itself after this much wall time.
    duty : float
        Busy fraction of each 10 ms, in (0, 1].
    """

    def __init__(self, workers: int, seconds: float, duty: float = 1.0) -> None:
        if workers < 0:
            raise ValueError(f'workers must be >= 0, got {workers}')
        if not 0.0 < duty <= 1.0:
            raise ValueError(f'duty must be in (0, 1], got {duty}')
        if not 0.0 < seconds < float('inf'):
            raise ValueError(f'seconds must be finite and > 0, got {seconds}')
        self.workers, self.seconds, self.duty = workers, seconds, duty
        self.procs: list[subprocess.Popen[bytes]] = []
        self.cpu_s: list[float] = []  # per worker, read when stopped
        self.alive_at_stop = 0  # workers still running when the block ended
        self.started = 0.0
        self.stopped = 0.0

    def __enter__(self) -> CpuLoad:
        self.started = time.monotonic()
        for _ in range(self.workers):
            self.procs.append(processes.start(
                [sys.executable, '-c', WORKER, repr(self.seconds), repr(self.duty)],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()

    def stop(self) -> None:
        """Stop every worker (SIGTERM, then SIGKILL after 2 s) and record its CPU time."""
        self.stopped = time.monotonic()
        for proc in self.procs:
            cpu = process_cpu_seconds(proc.pid) if proc.poll() is None else None
            if cpu is not None:
                self.alive_at_stop += 1
            self.cpu_s.append(cpu or 0.0)
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)
        for proc in self.procs:
            try:
                proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        self.procs = []

    @property
    def share(self) -> float:
        """Mean CPU share of one worker while it ran (CPU s / wall s), 0 before the end."""
        wall = self.stopped - self.started
        if not self.cpu_s or wall <= 0:
            return 0.0
        return sum(self.cpu_s) / len(self.cpu_s) / wall
