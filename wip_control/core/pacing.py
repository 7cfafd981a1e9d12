"""Run logic of the plant node: start gating, lockstep waiting, realtime timing statistics.

Times are floats in seconds of wall time (``time.monotonic`` in the node) unless named
``*_ns`` (integer nanoseconds of sim time, the stamps). No clock is read here: the node passes
``now``.

* :class:`StartGate`: which nodes reported ready on ``/diagnostics``, what the start still
  waits for, and whether to start, wait or give up after ``start_timeout``.
* :class:`LockstepGate`: the stamp of the state that awaits its torque; a torque of another
  stamp is ignored (counted), no torque within ``lockstep_timeout`` is a miss.
* :class:`RealtimeStats`: per-tick lateness (period jitter), overruns and command age, kept
  over a bounded window, and their percentiles.
* :class:`RunClock` and :func:`run_summary`: wall time of the run, steps/s, real-time factor.
"""

from __future__ import annotations

import enum
from typing import Any

import numpy as np

JITTER_WINDOW = 20000  # realtime ticks kept for the jitter percentiles


def node_fqn(name: str, namespace: str) -> str:
    """Fully qualified name of node ``name`` (absolute, or relative to ``namespace``)."""
    return name if name.startswith('/') else f'{namespace.rstrip("/")}/{name}'


class StartDecision(enum.Enum):
    """What the plant does about its start on one watchdog tick."""

    WAIT = 'wait'  # something is missing, the deadline is not passed
    START = 'start'  # nothing is missing
    GIVE_UP = 'give_up'  # something is still missing after the deadline: exit 1


class StartGate:
    """Readiness of the nodes the plant waits for, and the start decision.

    Parameters
    ----------
    wait_for : list of str
        Node names (absolute, or relative to ``namespace``) that must report ``ready``.
    namespace : str
        The plant's namespace.
    deadline : float
        Wall time (s) after which a start that still misses something gives up.
    """

    def __init__(self, wait_for: list[str], namespace: str, deadline: float) -> None:
        self.wait_for = [node_fqn(n, namespace) for n in wait_for if n]
        self.deadline = deadline
        self.ready_nodes: dict[str, bool] = {}

    def report(self, name: str, ready: bool) -> None:
        """Node ``name`` (fully qualified) reported ``ready`` on ``/diagnostics``."""
        self.ready_nodes[name] = ready

    def missing(self, graph: list[str]) -> list[str]:
        """What the start waits for: ``graph`` (missing matches, named) and unready nodes."""
        return graph + [f'{n} ready' for n in self.wait_for if not self.ready_nodes.get(n, False)]

    def decide(self, now: float, missing: list[str]) -> StartDecision:
        """Start when nothing is ``missing``; give up once ``now`` (s) is past the deadline."""
        if not missing:
            return StartDecision.START
        return StartDecision.GIVE_UP if now > self.deadline else StartDecision.WAIT


class LockstepGate:
    """The state that awaits its torque (lockstep pacing).

    Attributes
    ----------
    pending_ns : int or None
        Stamp (ns) of the state published and not yet answered; ``None`` before the start,
        while stepping and after the end.
    published_at : float
        Wall time (s) of the latest (re)publication of that state.
    ignored : int
        Torques that answered no pending state (repeated answers to a republished state,
        strays).
    """

    def __init__(self) -> None:
        self.pending_ns: int | None = None
        self.published_at = 0.0
        self.ignored = 0

    def published(self, t_ns: int, now: float) -> None:
        """The state stamped ``t_ns`` (ns) was published at wall time ``now`` (s)."""
        self.pending_ns = t_ns
        self.published_at = now

    def republished(self, now: float) -> None:
        """The pending state was published again at wall time ``now`` (s)."""
        self.published_at = now

    def accept(self, t_ns: int) -> bool:
        """A torque stamped ``t_ns`` (ns) arrived: whether it is the awaited one (then step).

        Any other torque is counted in :attr:`ignored`.
        """
        if self.pending_ns is None or t_ns != self.pending_ns:
            self.ignored += 1
            return False
        self.pending_ns = None
        return True

    def missed(self, now: float, timeout: float) -> bool:
        """Whether the awaited torque is later than ``timeout`` (s) at wall time ``now`` (s)."""
        return self.pending_ns is not None and now - self.published_at > timeout


class RealtimeStats:
    """Lateness of the realtime ticks and age of the applied commands.

    Parameters
    ----------
    period : float
        Control period ``Tc`` (s); a tick later than this is an overrun.
    window : int
        Ticks kept; beyond it the oldest half is dropped.
    """

    def __init__(self, period: float, window: int = JITTER_WINDOW) -> None:
        self.period = period
        self.window = window
        self.late: list[float] = []
        self.age_ns: list[int] = []
        self.period_ns = round(period * 1e9)
        self.max_late = 0.0  # over the whole run (the lists keep a window)
        self.max_age_ns = 0

    def tick(self, late: float, t_ns: int, command_ns: int | None) -> bool:
        """A tick ``late`` s after its due time at plant time ``t_ns`` (ns), applying the
        command stamped ``command_ns`` (ns; ``None``: no command yet). Returns whether it is an
        overrun."""
        self.late.append(late)
        self.max_late = max(self.max_late, late)
        if command_ns is not None:
            age = t_ns - command_ns
            self.age_ns.append(age)
            self.max_age_ns = max(self.max_age_ns, age)
        if len(self.late) > self.window:
            del self.late[:self.window // 2]
            del self.age_ns[:self.window // 2]
        return late > self.period

    def summary(self) -> dict[str, float]:
        """Jitter p50/p99 (us) and command age p50/p99 (ms, and control periods) of the kept
        ticks, and their maxima over the whole run, if any.

        The command age is plant time minus the stamp of the torque applied: 0 when the chain
        answered state k before the tick that steps from k (the torque of k is applied from k,
        as in lockstep), one period when the answer missed that tick, and each further period
        is a tick that held an older torque.
        """
        out: dict[str, float] = {}
        if self.late:
            late = np.asarray(self.late) * 1e6
            out.update(jitter_p50_us=round(float(np.percentile(late, 50)), 1),
                       jitter_p99_us=round(float(np.percentile(late, 99)), 1),
                       jitter_max_us=round(self.max_late * 1e6, 1))
        if self.age_ns:
            age = np.asarray(self.age_ns) * 1e-6
            period_ms = self.period_ns * 1e-6
            p50, p99 = (float(np.percentile(age, q)) for q in (50, 99))
            out.update(cmd_age_p50_ms=round(p50, 3), cmd_age_p99_ms=round(p99, 3),
                       cmd_age_max_ms=round(self.max_age_ns * 1e-6, 3),
                       cmd_age_p99_periods=round(p99 / period_ms, 1),
                       cmd_age_max_periods=round(self.max_age_ns * 1e-6 / period_ms, 1))
        return out


class RunClock:
    """Wall times (s) of the start and the end of a run."""

    def __init__(self) -> None:
        self.started_at: float | None = None
        self.finished_at: float | None = None

    def start(self, now: float) -> None:
        self.started_at = now

    def finish(self, now: float) -> None:
        self.finished_at = now

    def wall(self, now: float) -> float:
        """Wall time (s) of the run until its end or ``now``; 0 before the start."""
        if self.started_at is None:
            return 0.0
        end = self.finished_at if self.finished_at is not None else now
        return max(end - self.started_at, 1e-9)


def run_summary(step: int, steps_total: int, finished: bool, fell: bool, pacing: str,
                wall: float, sim_t: float) -> dict[str, Any]:
    """Progress of a run: steps done, wall time (s), steps/s and real-time factor.

    ``wall`` is 0 before the start (then the rates are 0); ``sim_t`` is the plant time (s).
    """
    return {
        'step': step, 'steps_total': steps_total, 'finished': finished, 'fell': fell,
        'pacing': pacing, 'wall_s': round(wall, 4),
        'steps_per_s': round(step / wall, 1) if wall else 0.0,
        'rtf': round(sim_t / wall, 4) if wall else 0.0,
    }


def realtime_torque_verdict(t_ns: int, latest_ns: int | None, plant_ns: int) -> str | None:
    """Why a realtime torque stamped ``t_ns`` is not applied (None: apply it).

    A torque is computed from a published state, so its stamp (integer ns of plant time) is
    never later than the plant's time ``plant_ns``; and the newest torque wins, so a stamp
    earlier than the one applied now (``latest_ns``) is stale. Equal stamps are a repeated
    answer and harmless.
    """
    if t_ns > plant_ns:
        return (f'stamp {t_ns * 1e-9:.9f} s is later than the plant time '
                f'{plant_ns * 1e-9:.9f} s (no such state was published)')
    if latest_ns is not None and t_ns < latest_ns:
        return (f'stamp {t_ns * 1e-9:.9f} s is older than the torque applied now '
                f'({latest_ns * 1e-9:.9f} s)')
    return None
