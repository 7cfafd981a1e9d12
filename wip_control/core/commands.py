"""Velocity commands: scenario profiles and command shaping.

A :class:`CommandProfile` gives the commanded forward velocity ``v`` (m/s) and yaw rate
``omega`` (rad/s) as a function of time (piecewise constant or piecewise linear). The
:class:`CommandShaper` turns the latest command into the desired trajectory of the yaw and
forward DOFs (``zeta1d``, ``zeta2d`` and their derivatives) that the trajectory generator and the
reference model use. With shaping enabled it is a first-order lag with rate limits::

    v_d_dot = clip((v_cmd - v_d) / time_constant, -accel_limit, accel_limit)

(the same for ``omega_d``), so the desired acceleration is bounded; ``zeta2d`` and ``zeta1d``
integrate ``v_d`` and ``omega_d``. With shaping disabled (the paper) the command is used as is.
A stale command (older than the timeout) is replaced by zero and ramped down with
``stale_accel`` even when shaping is disabled.

Before shaping, :class:`CommandLimiter` bounds what any ``cmd_vel`` publisher can ask for, as
diff_drive_controller's speed limiter does, in every configuration: ``|v| <= v_max``,
``|omega| <= omega_max`` always, and the rate of change of the command by ``accel_max`` and
``yaw_accel_max`` when shaping is disabled (with shaping enabled the shaper's own acceleration
limits bound the desired motion). Every clamped command is counted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np

from wip_sim.fields import check_fields, param

INTERPOLATION = ('step', 'linear')


@dataclass(frozen=True)
class CommandProfile:
    """Commanded ``(v, omega)`` at the listed times (s), held or interpolated in between.

    Section VI: ``v = 0`` and ``omega = -0.05 rad/s`` (the desired yaw ``-0.05 t``) from t = 0.
    """

    #: Lists that must keep equal lengths: a ROS node accepts a change to some of them and
    #: applies it once all agree (``ros2 param load`` sets parameters one at a time).
    SAME_LENGTH: ClassVar[tuple[str, ...]] = ('times', 'v', 'omega')

    times: tuple[float, ...] = param((0.0,), unit='s', min_length=1)
    v: tuple[float, ...] = param((0.0,), unit='m/s', min_length=1)
    omega: tuple[float, ...] = param((-0.05,), unit='rad/s', min_length=1)
    interpolation: str = param('step', unit='', choices=INTERPOLATION)

    def __post_init__(self) -> None:
        check_fields(self, 'profile')
        times = self.times
        if not (len(times) == len(self.v) == len(self.omega)):
            raise ValueError('profile.times, profile.v and profile.omega must have the same '
                             f'length, got {len(times)}, {len(self.v)}, {len(self.omega)}')
        if any(b <= a for a, b in zip(times, times[1:])):
            raise ValueError(f'profile.times must be strictly increasing, got {times}')

    def __call__(self, t: float) -> tuple[float, float]:
        """Commanded ``(v, omega)`` at time ``t``."""
        if self.interpolation == 'linear':
            return (float(np.interp(t, self.times, self.v)),
                    float(np.interp(t, self.times, self.omega)))
        i = 0
        for k, tk in enumerate(self.times):
            if tk <= t:
                i = k
            else:
                break
        return self.v[i], self.omega[i]


@dataclass(frozen=True)
class ShapingParams:
    """Command shaping and the desired trajectory's initial values.

    Parameters
    ----------
    enabled : bool
        Rate-limited lag on the command (False: the paper, commands used as is).
    time_constant : float
        Lag time constant, s.
    accel_limit : float
        Bound on ``v_d_dot``, m/s^2.
    yaw_accel_limit : float
        Bound on ``omega_d_dot``, rad/s^2.
    stale_accel : float
        Ramp rate towards zero of ``v_d`` when the command is stale, m/s^2 (the yaw rate ramps
        at ``stale_accel / 0.5 m``, i.e. the same for a wheel at 0.5 m).
    yaw0 : float
        Initial desired yaw ``zeta1d(0)``, rad (paper: 0, desired yaw ``-0.05 t``).
    """

    enabled: bool = param(False, unit='')
    time_constant: float = param(0.1, unit='s', lo=0.0, lo_open=True)
    accel_limit: float = param(0.3, unit='m/s^2', lo=0.0, lo_open=True)
    yaw_accel_limit: float = param(0.5, unit='rad/s^2', lo=0.0, lo_open=True)
    stale_accel: float = param(0.5, unit='m/s^2', lo=0.0, lo_open=True)
    yaw0: float = param(0.0, unit='rad')

    def __post_init__(self) -> None:
        check_fields(self, 'shaping')


@dataclass(frozen=True)
class CommandLimits:
    """Bounds on the command any ``cmd_vel`` publisher can give (the speed limiter).

    Parameters
    ----------
    v_max : float
        Largest forward velocity command magnitude, m/s.
    omega_max : float
        Largest yaw-rate command magnitude, rad/s.
    accel_max : float
        Largest rate of change of the forward velocity command, m/s^2 (shaping disabled).
    yaw_accel_max : float
        Largest rate of change of the yaw-rate command, rad/s^2 (shaping disabled).
    """

    v_max: float = param(1.0, unit='m/s', lo=0.0, lo_open=True)
    omega_max: float = param(1.0, unit='rad/s', lo=0.0, lo_open=True)
    accel_max: float = param(0.5, unit='m/s^2', lo=0.0, lo_open=True)
    yaw_accel_max: float = param(1.0, unit='rad/s^2', lo=0.0, lo_open=True)

    def __post_init__(self) -> None:
        check_fields(self, 'limits')


class LimitedCommand(NamedTuple):
    v: float       # m/s
    omega: float   # rad/s
    clamped: bool  # the command was changed


def _clip(value: float, bound: float) -> float:
    return bound if value > bound else (-bound if value < -bound else value)


class CommandLimiter:
    """Velocity clamps and (optionally) acceleration limits on the raw command, counted.

    The first command (after clamping) is taken as it is: there is no previous one to ramp
    from, as :class:`CommandShaper` starts at the first command too.
    """

    def __init__(self, limits: CommandLimits, rate_limited: bool) -> None:
        self.limits = limits
        self.rate_limited = rate_limited
        self.clamped_count = 0
        self._prev: tuple[float, float, float] | None = None  # t, v, omega

    def apply(self, t: float, v: float, omega: float) -> LimitedCommand:
        """The command at time ``t`` (s) that the stack may follow."""
        lim = self.limits
        out_v, out_w = _clip(v, lim.v_max), _clip(omega, lim.omega_max)
        if self.rate_limited and self._prev is not None:
            t0, v0, w0 = self._prev
            dt = max(t - t0, 0.0)
            out_v = v0 + _clip(out_v - v0, lim.accel_max * dt)
            out_w = w0 + _clip(out_w - w0, lim.yaw_accel_max * dt)
        self._prev = (t, out_v, out_w)
        clamped = out_v != v or out_w != omega
        if clamped:
            self.clamped_count += 1
        return LimitedCommand(out_v, out_w, clamped)


class DesiredMotion(NamedTuple):
    """Desired yaw and forward motion at one instant."""

    yaw_d: float       # zeta1d, rad
    yaw_rate_d: float  # rad/s
    yaw_acc_d: float   # rad/s^2
    x_d: float         # zeta2d, m
    v_d: float         # m/s
    a_d: float         # m/s^2


# Shaper state: [v_d, omega_d, x_d, yaw_d].
V_D, OMEGA_D, X_D, YAW_D = range(4)
STATE_SIZE = 4


def _lag(target: float, value: float, tc: float, limit: float) -> float:
    rate = (target - value) / tc
    return limit if rate > limit else (-limit if rate < -limit else rate)


def shaper_law(state: np.ndarray | list[float], v_cmd: float, omega_cmd: float, stale: bool,
               p: ShapingParams) -> tuple[DesiredMotion, list[float]]:
    """Desired motion and state derivative for the latest command (pure).

    When shaping is disabled and the command is fresh, the outputs equal the command and
    the state's velocity entries are not used (their derivative drives them to the command
    instantly in :meth:`CommandShaper.step`).
    """
    v_d, w_d, x_d, yaw_d = state[V_D], state[OMEGA_D], state[X_D], state[YAW_D]
    if stale:
        v_cmd = 0.0
        omega_cmd = 0.0
    if p.enabled or stale:
        if p.enabled:
            a = _lag(v_cmd, v_d, p.time_constant, p.accel_limit)
            b = _lag(omega_cmd, w_d, p.time_constant, p.yaw_accel_limit)
        else:
            a = _lag(v_cmd, v_d, p.time_constant, p.stale_accel)
            b = _lag(omega_cmd, w_d, p.time_constant, p.stale_accel / 0.5)
        out = DesiredMotion(yaw_d, w_d, b, x_d, v_d, a)
        return out, [a, b, v_d, w_d]
    out = DesiredMotion(yaw_d, omega_cmd, 0.0, x_d, v_cmd, 0.0)
    return out, [0.0, 0.0, v_cmd, omega_cmd]


class CommandShaper:
    """Sampled command shaping (explicit Euler between calls, like the other cores)."""

    def __init__(self, params: ShapingParams, x0: float = 0.0, v0: float = 0.0,
                 omega0: float = 0.0) -> None:
        self.params = params
        self.state = [v0 if params.enabled else 0.0, omega0 if params.enabled else 0.0,
                      x0, params.yaw0]
        self._t_prev: float | None = None
        self._dot_prev = [0.0] * STATE_SIZE

    def step(self, t: float, v_cmd: float, omega_cmd: float,
             stale: bool = False) -> DesiredMotion:
        """Advance to ``t`` (s) and return the desired motion for the latest command."""
        if self._t_prev is not None:
            dt = t - self._t_prev
            if dt < 0.0:
                raise ValueError(f'time went backwards: {t} < {self._t_prev}')
            self.state = [s + dt * d for s, d in zip(self.state, self._dot_prev)]
        out, dot = shaper_law(self.state, v_cmd, omega_cmd, stale, self.params)
        if not (self.params.enabled or stale):
            # Unshaped: the held velocities are the command (start point of a stale ramp).
            self.state[V_D] = out.v_d
            self.state[OMEGA_D] = out.yaw_rate_d
        self._t_prev = t
        self._dot_prev = dot
        return out
