"""The wheel motor drives: what the plant does with a torque command before it reaches the model.

A real drive never applies what it is sent as is. :class:`MotorDrive` models the two behaviours
of an industrial servo drive that protect the vehicle from its commander:

* **torque limit** (a current limit): each wheel's command is clamped to
  ``+-torque_limit`` N*m, and a non-finite command is refused (the previous output is kept);
  both are counted;
* **command watchdog**, counted in control periods: the torque's stamp is the state it was
  computed from, so its age is plant time minus that stamp. Up to ``hold_periods`` periods the
  drive applies the newest command it has (it *holds* it through short gaps: in realtime
  pacing an age of one or two periods is normal, a busy machine adds a few more); beyond,
  it applies ``timeout_action``: ``'balance'`` (the default: the drives' own
  balance loop, :class:`wip_sim.balance.BalanceLoop`, brings the vehicle to rest upright, as
  the motor board of a self-balancing vehicle does), ``'zero'`` (safe torque off: the wheels
  go free and an inverted pendulum falls) or ``'hold'`` (keep the last torque). The watchdog
  acts in realtime pacing only: in lockstep the plant never steps without the torque of the
  step.

Pure (no ROS): the simulator applies :meth:`MotorDrive.limit` to every command, the plant node
feeds the watchdog with plant time, both in integer nanoseconds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import math
from typing import NamedTuple

from wip_sim.balance import BalanceLoop
from wip_sim.fields import check_fields, param
from wip_sim.model import VehicleParams

TIMEOUT_ACTIONS = ('balance', 'zero', 'hold')


@dataclass(frozen=True)
class DriveParams:
    """Motor drive limits of the plant.

    Parameters
    ----------
    torque_limit : float
        Per-wheel torque limit of the drives, N*m (finite: every drive has one). The Section VI
        runs stay below ~40 N*m per wheel and ``config/default.yaml`` limits its controller to
        150; 200 N*m leaves every controller of this project its authority (the drive never
        changes one of its runs) and stops absurd commands (1e3..1e308 N*m) at the drive.
    hold_periods : int
        Control periods a command may age before the watchdog acts (realtime pacing). 50: 0.1 s
        at Tc = 2 ms, well inside the tilt's unstable time constant (~0.3 s), so a held
        torque bridges a gap without a fall; far above the ages of a loaded realtime graph
        (README, Realtime).
    timeout_action : str
        ``'balance'`` (the drives' balance loop), ``'zero'`` (safe torque off) or ``'hold'``
        (keep the last torque).
    command_max : float
        A command beyond this magnitude (N*m) is not believed at all (rejected and counted by
        the plant, :func:`implausible_command`) rather than clamped: no controller of a drive
        with this limit sends it, and in lockstep a rejected torque lets the real answer to the
        step through.
    """

    torque_limit: float = param(200.0, unit='N*m', lo=0.0, lo_open=True)
    hold_periods: int = param(50, unit='periods', lo=1, hi=100_000)
    timeout_action: str = param('balance', unit='', choices=TIMEOUT_ACTIONS)
    command_max: float = param(2000.0, unit='N*m', lo=0.0, lo_open=True)

    def __post_init__(self) -> None:
        check_fields(self, 'drive')

    def hold_ns(self, period_ns: int) -> int:
        """The longest command age (ns) the drive still applies at control period
        ``period_ns``."""
        return self.hold_periods * period_ns


class DriveOutput(NamedTuple):
    """The torques a drive applies, N*m, and why they may differ from the command."""

    tau_l: float
    tau_r: float
    limited: bool    # clamped to the torque limit
    refused: bool    # the command was not finite: the previous output was kept
    timed_out: bool  # the watchdog acted


def implausible_command(tau_l: float, tau_r: float, params: DriveParams) -> str | None:
    """Why a wheel torque command (N*m) is not believed (None: the drive applies it, clamped)."""
    for tau in (tau_l, tau_r):
        if not abs(tau) <= params.command_max:  # NaN too
            return (f'wheel torque {tau:.4g} N*m beyond drive.command_max = '
                    f'{params.command_max:g}')
    return None


def clamp_torques(tau_l: float, tau_r: float, limit: float) -> tuple[float, float, bool]:
    """Both wheel torques (N*m) clamped to ``+-limit``, and whether either changed."""
    out_l = min(max(tau_l, -limit), limit)
    out_r = min(max(tau_r, -limit), limit)
    return out_l, out_r, out_l != tau_l or out_r != tau_r


class MotorDrive:
    """Both wheel drives: torque limit, non-finite guard and the command watchdog."""

    def __init__(self, params: DriveParams, vehicle: VehicleParams | None = None,
                 period_ns: int = 1_000_000) -> None:
        self.params = params
        self.period_ns = period_ns
        self.hold_ns = params.hold_ns(period_ns)
        self.balance = BalanceLoop(vehicle or VehicleParams()) \
            if params.timeout_action == 'balance' else None
        self.last = (0.0, 0.0)
        self.limited_count = 0
        self.refused_count = 0
        self.timeout_count = 0  # commands replaced by the watchdog's action
        self.timed_out = False  # the watchdog acted on the last command

    def limit(self, tau_l: float, tau_r: float) -> DriveOutput:
        """What the drives apply for command ``(tau_l, tau_r)`` (N*m); counts what it changed."""
        if not (math.isfinite(tau_l) and math.isfinite(tau_r)):
            self.refused_count += 1
            return DriveOutput(self.last[0], self.last[1], False, True, False)
        out_l, out_r, limited = clamp_torques(tau_l, tau_r, self.params.torque_limit)
        if limited:
            self.limited_count += 1
        self.last = (out_l, out_r)
        return DriveOutput(out_l, out_r, limited, False, False)

    def watchdog(self, tau_l: float, tau_r: float, age_ns: int | None,
                 state: Sequence[float] | None = None) -> DriveOutput:
        """:meth:`limit`, or the timeout action when the command is ``age_ns`` ns old.

        ``age_ns`` is plant time minus the command's stamp (None: no command yet, which the
        drive treats as a zero command that is never stale; the realtime plant node passes
        the age since the run's first state instead, so that a controller that never answers
        times out too); ``state`` is the plant state the balance loop acts on.
        """
        self.timed_out = age_ns is not None and age_ns > self.hold_ns
        if age_ns is None:
            return self.limit(0.0, 0.0)
        if self.timed_out:
            self.timeout_count += 1
            if self.balance is not None and state is not None:
                out = self.limit(*self.balance.torques(state))
                return out._replace(timed_out=True)
            if self.params.timeout_action != 'hold':
                self.last = (0.0, 0.0)
            return DriveOutput(self.last[0], self.last[1], False, False, True)
        return self.limit(tau_l, tau_r)
