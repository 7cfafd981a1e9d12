"""Input watchdogs of the nodes: stale inputs, measured on wall or sim time (floats, s).

* :class:`InputWatchdog` (the controllers, wall time, ``timeout`` = ``safety.state_timeout``):

  - stale state: no ``joint_states`` for ``timeout`` after the last one was answered -> ERROR;
    once the plant reports ``finished`` and every state was answered, silence is the end of the
    run, not a stale input;
  - stale reference: states keep arriving but nothing was answered for ``timeout`` (no
    matching reference) -> ERROR. When only the newest state waits (lockstep: the plant waits
    for this very answer) it only warns, so a slow moment on a busy machine never changes a
    lockstep run;
  - silent while waiting: the newest state waits *and* no state at all (new or repeated) has
    arrived for ``silence`` -> the state is stale (ERROR). A lockstep plant that waits
    republishes its state every ``lockstep_timeout`` (1 s by default), so a live one is never
    silent that long; a plant that is gone (a dropped network link: the state arrived, its
    reference from the other host did not) is, whatever the pacing.

  A stale controller publishes nothing (it used to publish zero torque, which drops an inverted
  pendulum, and in lockstep stepped the plant with it): the plant's drives bridge the gap by
  holding the last torque for ``drive.hold_periods`` control periods and then run their
  balance loop (:mod:`wip_sim.actuator`); in lockstep the plant waits and counts misses.
* :class:`CommandWatchdog` (the trajectory generator, sim time): ``cmd_vel`` older than
  ``timeout`` is stale (ramped to zero by the shaper).

Each returns a decision; the node acts on it (logs, counts, publishes).
"""

from __future__ import annotations

import enum
from typing import NamedTuple


class WatchAction(enum.Enum):
    """What the controller node does on a watchdog tick."""

    NONE = 'none'  # nothing to do: nothing received yet, fresh, or the run is over
    WAIT = 'wait'  # lockstep: the newest state waits for its reference; warn (throttled)
    STALE = 'stale'  # an input is stale: ERROR (and no torque: the drives take over)


class WatchDecision(NamedTuple):
    """Result of :meth:`InputWatchdog.check`.

    Attributes
    ----------
    action : WatchAction
    stamp_ns : int
        With ``WAIT`` and ``STALE``: stamp (ns) of the newest state received.
    stale : str or None
        With ``STALE``: the name of the stale input (the state or the reference topic).
    newly_stale : bool
        With ``STALE``: the input was not stale at the previous tick (count it, log, report).
    waited : float
        With ``WAIT``: wall time (s) since the last answer.
    """

    action: WatchAction
    stamp_ns: int = 0
    stale: str | None = None
    newly_stale: bool = False
    waited: float = 0.0


NOTHING = WatchDecision(WatchAction.NONE)

#: s wall: a waiting controller that receives no state at all for this long reports the state
#: stale (3x the default ``plant.lockstep_timeout``, after which a waiting lockstep plant
#: republishes its state).
WAIT_SILENCE = 3.0


class InputWatchdog:
    """Staleness of a controller's two inputs, on the wall clock (s).

    Parameters
    ----------
    timeout : float
        ``safety.state_timeout`` (s, wall).
    state_name, reference_name : str
        Names of the two inputs (their topics), reported as :attr:`stale`.
    now : float
        Wall time (s) at construction: the first answer is awaited from then on.
    silence : float
        Wall time (s) without any state while the newest one waits after which the state is
        stale (default :data:`WAIT_SILENCE`; more than the plant's ``lockstep_timeout``).

    Attributes
    ----------
    stale : str or None
        The input that is stale now, ``None`` while fresh.
    run_finished : bool
        The plant reported the end of its run.
    latest_wall : float
        Wall time (s) of the latest state (also a repeated one).
    last_answer_wall : float
        Wall time (s) of the latest answer.
    """

    def __init__(self, timeout: float, state_name: str, reference_name: str,
                 now: float, silence: float | None = None) -> None:
        self.timeout = timeout
        self.silence = WAIT_SILENCE if silence is None else silence
        self.state_name = state_name
        self.reference_name = reference_name
        self.stale: str | None = None
        self.run_finished = False
        self.latest_wall = 0.0
        self.last_answer_wall = now

    def state_arrived(self, now: float) -> None:
        """A state arrived at wall time ``now`` (s)."""
        self.latest_wall = now

    def answered(self, now: float) -> str | None:
        """An answer went out at wall time ``now`` (s); returns the input fresh again, if any."""
        self.last_answer_wall = now
        was, self.stale = self.stale, None
        return was

    def set_run_finished(self, finished: bool) -> bool:
        """The plant reports ``finished``; returns whether that changed."""
        changed = finished != self.run_finished
        self.run_finished = finished
        return changed

    def check(self, now: float, latest_ns: int | None, answered_ns: int | None,
              pending_states: int) -> WatchDecision:
        """The decision of one watchdog tick.

        Parameters
        ----------
        now : float
            Wall time (s).
        latest_ns : int or None
            Stamp (ns) of the newest state received, ``None`` before the first.
        answered_ns : int or None
            Stamp (ns) of the last answer, ``None`` before the first.
        pending_states : int
            Unanswered states held for pairing (more than one: the plant moved on).
        """
        if latest_ns is None:
            return NOTHING  # nothing received yet: waiting, not stale
        if self.run_finished and answered_ns == latest_ns:
            return NOTHING  # the plant ended its run and every state was answered
        waiting = answered_ns is None or latest_ns > answered_ns  # newest state unanswered
        stale = None
        if not waiting and now - self.latest_wall > self.timeout:
            stale = self.state_name
        elif waiting and now - self.last_answer_wall > self.timeout:
            if pending_states > 1:  # the plant moved on while we had no reference
                stale = self.reference_name
            elif now - self.latest_wall > max(self.silence, self.timeout):
                stale = self.state_name  # waiting, and the plant fell silent: it is gone
            else:  # lockstep: the plant waits for this answer; slow, not stale
                return WatchDecision(WatchAction.WAIT, latest_ns,
                                     waited=now - self.last_answer_wall)
        if stale is None:
            return NOTHING
        newly = self.stale != stale
        self.stale = stale
        return WatchDecision(WatchAction.STALE, latest_ns, stale, newly)


class Freshness(enum.Enum):
    """A change of the command's staleness at one state."""

    UNCHANGED = 'unchanged'
    BECAME_STALE = 'became_stale'
    BECAME_FRESH = 'became_fresh'


class CommandWatchdog:
    """The latest velocity command and its staleness, on sim time (s).

    Parameters
    ----------
    timeout : float
        ``cmd_timeout`` (s): a command older than this (since its arrival) is stale.

    Attributes
    ----------
    command : tuple of float or None
        ``(v [m/s], omega [rad/s])`` of the latest command, ``None`` before the first.
    received_at : float
        Sim time (s) of its arrival.
    stale : bool
        Staleness at the latest :meth:`check` (stale until a first fresh command is seen).
    """

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self.command: tuple[float, float] | None = None
        self.received_at = 0.0
        self.stale = True

    def receive(self, command: tuple[float, float], t: float) -> bool:
        """A command ``(v, omega)`` arrived at sim time ``t`` (s); returns whether it is the first.
        """
        first = self.command is None
        self.command = command
        self.received_at = t
        return first

    def check(self, t: float) -> Freshness:
        """Staleness at sim time ``t`` (s) of a state, and how it changed since the last check."""
        stale = self.command is None or t - self.received_at > self.timeout
        was, self.stale = self.stale, stale
        if stale and not was:
            return Freshness.BECAME_STALE
        if was and not stale:
            return Freshness.BECAME_FRESH
        return Freshness.UNCHANGED

    def current(self) -> tuple[float, float]:
        """``(v, omega)`` to apply: the latest command, zero before the first."""
        return self.command if self.command is not None else (0.0, 0.0)
