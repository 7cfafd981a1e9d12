"""Torque supervision shared by the controllers (in-process and in the nodes).

* Torques are saturated per wheel at ``torque_limit`` (N*m).
* A tilt beyond ``tilt_limit`` (rad) latches a FAULT: zero torque until :meth:`reset` (the
  model is singular at ``|alpha| = pi/2``; past the limit the vehicle is treated as fallen).
* A non-finite torque from a control law is replaced by zero and counted.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import NamedTuple

from wip_sim.actuator import clamp_torques
from wip_sim.fields import check_fields, HALF_PI, param


@dataclass(frozen=True)
class SafetyParams:
    """Limits of the torque supervisor and the state-staleness timeout.

    Parameters
    ----------
    torque_limit : float
        Per-wheel torque bound, N*m (inf: none, as in the paper).
    tilt_limit : float
        Tilt that latches the fault, rad (< pi/2).
    state_timeout : float
        Age after which the state is stale and the controller outputs zero torque, s (wall
        time in realtime pacing; lockstep never goes stale by construction).
    """

    torque_limit: float = param(math.inf, unit='N*m', lo=0.0, lo_open=True, inf='none')
    tilt_limit: float = param(1.2, unit='rad', lo=0.0, hi=HALF_PI, lo_open=True, hi_open=True)
    state_timeout: float = param(0.1, unit='s', lo=0.0, lo_open=True)

    def __post_init__(self) -> None:
        check_fields(self, 'safety')


class Supervised(NamedTuple):
    tau_l: float
    tau_r: float
    saturated: bool
    fault: bool


class TorqueSupervisor:
    """Saturation, tilt fault latch and non-finite guard for wheel torques."""

    def __init__(self, params: SafetyParams) -> None:
        self.params = params
        self.fault = False
        self.nonfinite_count = 0
        self.saturation_count = 0

    def reset(self) -> None:
        """Clear a latched fault."""
        self.fault = False

    def apply(self, tau_l: float, tau_r: float, tilt: float) -> Supervised:
        """Supervised wheel torques (N*m) for the law's output at measured tilt (rad)."""
        if not math.isfinite(tilt) or abs(tilt) > self.params.tilt_limit:
            self.fault = True
        if self.fault:
            return Supervised(0.0, 0.0, False, True)
        if not (math.isfinite(tau_l) and math.isfinite(tau_r)):
            self.nonfinite_count += 1
            return Supervised(0.0, 0.0, False, False)
        sat_l, sat_r, saturated = clamp_torques(tau_l, tau_r, self.params.torque_limit)
        if saturated:
            self.saturation_count += 1
        return Supervised(sat_l, sat_r, saturated, False)
