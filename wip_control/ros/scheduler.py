"""Periodic tasks polled by the spin loop (pure: no rclpy; the clock is a callable).

Why the spin loop schedules them itself: ``rclpy.experimental.EventsExecutor`` timers misbehave
in this build (a 20 ms sim-time timer fired every ~13 ms, wall timers drift under load).
"""

from __future__ import annotations

from collections.abc import Callable


class Periodic:
    """A task run by :func:`run_nodes` every ``period`` seconds of wall or sim time.

    The callback receives its lateness (s, >= 0). Late by more than a period, the schedule is
    re-anchored at the current time (periods are skipped, never run in a burst).
    """

    def __init__(self, period: float, callback: Callable[[float], None],
                 clock: Callable[[], float]) -> None:
        if not period > 0.0:
            raise ValueError(f'period must be > 0, got {period}')
        self.period = period
        self.callback = callback
        self.clock = clock
        self.due = clock() + period
        self.enabled = True

    def reset(self, period: float | None = None) -> None:
        if period is not None:
            self.period = period
        self.due = self.clock() + self.period

    def poll(self) -> None:
        now = self.clock()
        if now + self.period < self.due:  # the clock jumped back (a new sim run): re-anchor
            self.due = now + self.period
            return
        if now < self.due:
            return
        late = now - self.due
        self.due = now + self.period if late > self.period else self.due + self.period
        self.callback(late)
