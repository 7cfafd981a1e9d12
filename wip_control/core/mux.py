"""Velocity-command multiplexer of the trajectory generator (twist_mux's rule, on sim time).

Several ``Twist`` sources may command the vehicle: any teleop on ``cmd_vel`` (``ros2 topic
pub``, teleop_twist_keyboard, a navigation stack) and the scenario's scripted profile that the
``command`` node publishes on ``command/cmd_vel``. As in twist_mux, each source has a priority
and a timeout; at every state the generator follows the highest-priority source whose latest
command is younger than its timeout. A teleop therefore overrides the scripted profile while
it publishes and hands back to it (or, without a scripted profile, to a ramp to zero) once it
has been silent for its timeout. With no live source at all the command is *stale* (the
shaper ramps it to zero), as with one source before.

Why the mux sits in the generator, the one consumer of ``cmd_vel``, and not in a node that
forwards to ``cmd_vel``: the user-facing input must stay ``/wip/cmd_vel`` (every teleop
publishes there), so a forwarder would have to publish onto the topic it listens to; in the
consumer the choice is made once per state, on the generator's sim clock, with no extra hop, and
it works the same when the scripted command is left out. In lockstep with no teleop the only
live source is the scripted one, so a run is the same as with a single source.

Times are sim time in seconds (float); the mux is pure and never raises on a command.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

from wip_control.core.watchdog import Freshness

Command = tuple[float, float]  # (v [m/s], omega [rad/s])


class MuxSource(NamedTuple):
    """One command source: its name (the topic), priority (higher wins), timeout (s)."""

    name: str
    priority: int
    timeout: float


class CommandMux:
    """Latest command per source and the choice among them (see the module docstring).

    Attributes
    ----------
    active : str or None
        The source followed at the latest :meth:`check`, ``None`` when none was live.
    stale : bool
        No source was live at the latest :meth:`check` (stale until a first command is seen).
    """

    def __init__(self, sources: Sequence[MuxSource]) -> None:
        names = [s.name for s in sources]
        if not names or len(set(names)) != len(names):
            raise ValueError(f'mux sources must be distinct and at least one, got {names}')
        self.sources = sorted(sources, key=lambda s: -s.priority)
        self.latest: dict[str, tuple[Command, float]] = {}
        self.active: str | None = None
        self.stale = True
        self._followed: Command = (0.0, 0.0)

    @property
    def command(self) -> Command | None:
        """The latest command of any source (``None`` before the first)."""
        if not self.latest:
            return None
        return max(self.latest.values(), key=lambda c: c[1])[0]

    def set_timeout(self, name: str, timeout: float) -> None:
        """Change the timeout (s) of source ``name``."""
        self.sources = [s._replace(timeout=timeout) if s.name == name else s
                        for s in self.sources]

    def receive(self, name: str, command: Command, t: float) -> bool:
        """Command ``(v, omega)`` of source ``name`` arrived at sim time ``t`` (s); returns
        whether it is the first command of any source. An unknown source raises ``KeyError``."""
        if name not in {s.name for s in self.sources}:
            raise KeyError(f'unknown command source {name!r}')
        first = not self.latest
        self.latest[name] = (command, t)
        return first

    def live(self, t: float) -> list[str]:
        """Sources whose latest command at sim time ``t`` is younger than their timeout,
        highest priority first."""
        out = []
        for source in self.sources:
            got = self.latest.get(source.name)
            if got is not None and t - got[1] <= source.timeout:
                out.append(source.name)
        return out

    def check(self, t: float) -> Freshness:
        """Choose the source at sim time ``t`` (s) of a state; how staleness changed."""
        live = self.live(t)
        self.active = live[0] if live else None
        if self.active is not None:
            self._followed = self.latest[self.active][0]
        stale = self.active is None
        was, self.stale = self.stale, stale
        if stale and not was:
            return Freshness.BECAME_STALE
        if was and not stale:
            return Freshness.BECAME_FRESH
        return Freshness.UNCHANGED

    def current(self) -> Command:
        """``(v, omega)`` to apply: the chosen source's latest command; when stale, the last one
        followed (the shaper ramps a stale command to zero); zero before any."""
        return self._followed
