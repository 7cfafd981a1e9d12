"""The plant simulator core: state, integer-nanosecond time, zero-order-hold stepping.

Time is kept as an integer number of nanoseconds (``t_ns = k * control_period_ns``) and
converted with :func:`ns_to_s`, the same conversion the ROS nodes apply to message stamps, so
the in-process loop and the node graph see bit-identical times.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from wip_sim.actuator import DriveParams, MotorDrive
from wip_sim.disturbances import DisturbanceParams
from wip_sim.integrate import plant_step
from wip_sim.kinematics import generalized_from_wheel_torques, Geometry, measure, Measurement
from wip_sim.model import STATE_SIZE, TILT, VehicleParams

PACING = ('lockstep', 'realtime')


def ns_to_s(t_ns: int) -> float:
    """Seconds (float) from integer nanoseconds; the one conversion used everywhere."""
    return t_ns / 1e9


def s_to_ns(t: float) -> int:
    """Integer nanoseconds from seconds (rounded to the nearest ns)."""
    return int(round(t * 1e9))


@dataclass(frozen=True)
class InitialState:
    """Initial plant state (Section VI: yaw -3 rad, v 0.084 m/s, everything else 0)."""

    yaw: float = -3.0
    s: float = 0.0
    tilt: float = 0.0
    omega: float = 0.0
    v: float = 0.084
    tilt_rate: float = 0.0
    x: float = 0.0
    y: float = 0.0

    def __post_init__(self) -> None:
        for name in ('yaw', 's', 'tilt', 'omega', 'v', 'tilt_rate', 'x', 'y'):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                raise ValueError(f'initial.{name} must be a finite number, got {v!r}')
        if abs(self.tilt) >= math.pi / 2:
            raise ValueError(f'initial.tilt must be within (-pi/2, pi/2), got {self.tilt!r}')

    def vector(self) -> list[float]:
        return [self.yaw, self.s, self.tilt, self.omega, self.v, self.tilt_rate, self.x, self.y]


@dataclass(frozen=True)
class SimParams:
    """Simulation timing.

    Parameters
    ----------
    control_period : float
        ``Tc``: torque held over it, one state published per period, s.
    substeps : int
        RK4 steps per control period.
    duration : float
        Run length, s.
    pacing : str
        ``'lockstep'`` or ``'realtime'`` (ROS graph only; see DESIGN.md "Time").
    fall_tilt : float
        Tilt beyond which the vehicle has fallen and the run stops, rad.
    continuous_step : float
        RK4 step of the continuous closed-loop form (0: use ``control_period``), s.
    """

    control_period: float = 1e-3
    substeps: int = 1
    duration: float = 5.0
    pacing: str = 'lockstep'
    fall_tilt: float = 1.2
    continuous_step: float = 0.0

    def __post_init__(self) -> None:
        if not isinstance(self.control_period, (int, float)) or \
                not 1e-5 <= self.control_period <= 0.1:
            raise ValueError('sim.control_period must be in [1e-5, 0.1] s, '
                             f'got {self.control_period!r}')
        if abs(self.control_period * 1e9 - round(self.control_period * 1e9)) > 1e-3:
            raise ValueError('sim.control_period must be a whole number of nanoseconds, '
                             f'got {self.control_period!r}')
        if not isinstance(self.substeps, int) or isinstance(self.substeps, bool) \
                or self.substeps < 1:
            raise ValueError(f'sim.substeps must be an integer >= 1, got {self.substeps!r}')
        if not isinstance(self.duration, (int, float)) or not math.isfinite(self.duration) \
                or self.duration <= 0.0:
            raise ValueError(f'sim.duration must be finite and > 0, got {self.duration!r}')
        if self.pacing not in PACING:
            raise ValueError(f'sim.pacing must be one of {PACING}, got {self.pacing!r}')
        if not isinstance(self.fall_tilt, (int, float)) or \
                not 0.0 < self.fall_tilt < math.pi / 2:
            raise ValueError(f'sim.fall_tilt must be in (0, pi/2), got {self.fall_tilt!r}')
        if not isinstance(self.continuous_step, (int, float)) or self.continuous_step < 0.0 \
                or not math.isfinite(self.continuous_step):
            raise ValueError('sim.continuous_step must be finite and >= 0, '
                             f'got {self.continuous_step!r}')

    @property
    def period_ns(self) -> int:
        return s_to_ns(self.control_period)

    @property
    def steps(self) -> int:
        """Number of control periods in ``duration``."""
        return int(round(self.duration / self.control_period))


class Simulator:
    """The WIP plant with held wheel torques; owner of simulation time."""

    def __init__(self, vehicle: VehicleParams, disturbance: DisturbanceParams,
                 initial: InitialState, sim: SimParams,
                 drive: DriveParams | None = None) -> None:
        self.vehicle = vehicle
        self.disturbance = disturbance
        self.sim = sim
        self.geometry = Geometry(R=vehicle.R, d=vehicle.d)
        self.drive = MotorDrive(drive or DriveParams())
        self.state = initial.vector()
        if len(self.state) != STATE_SIZE:
            raise ValueError(f'initial state has {len(self.state)} elements, expected '
                             f'{STATE_SIZE}')
        self.step_index = 0
        self.applied = (0.0, 0.0)  # wheel torques applied over the last period, N*m
        self.failure: str | None = None  # why the model cannot go on (it counts as a fall)

    @property
    def t_ns(self) -> int:
        return self.step_index * self.sim.period_ns

    @property
    def t(self) -> float:
        return ns_to_s(self.t_ns)

    @property
    def fallen(self) -> bool:
        """The run is over: the tilt passed ``fall_tilt``, or the state is not finite (a NaN
        tilt compares false with any limit, so the test is written to catch it)."""
        return self.failure is not None or not abs(self.state[TILT]) <= self.sim.fall_tilt

    @property
    def fall_reason(self) -> str:
        """Why :attr:`fallen` holds ('' while it does not)."""
        if self.failure is not None:
            return self.failure
        tilt = self.state[TILT]
        if not math.isfinite(tilt):
            return f'non-finite tilt {tilt}'
        if abs(tilt) > self.sim.fall_tilt:
            return f'|tilt| = {abs(tilt):.3f} > fall_tilt = {self.sim.fall_tilt} rad'
        return ''

    def measurement(self) -> Measurement:
        """Joint measurement of the current state (what ``joint_states`` carries)."""
        return measure(self.state, self.applied[0], self.applied[1], self.geometry)

    def step(self, tau_l: float, tau_r: float, command_age_ns: int | None = 0) -> None:
        """Hold the wheel torques (N*m) over one control period and advance.

        The command goes through the motor drives first (:class:`wip_sim.actuator.MotorDrive`:
        torque limit, non-finite refusal and, for ``command_age_ns`` > the drive's timeout,
        the watchdog; None: no command received yet). No input raises: a model that cannot
        be integrated (or a state that is not finite) ends the run as a fall with its reason
        in :attr:`fall_reason`; a fallen simulator no longer moves.
        """
        out = self.drive.watchdog(tau_l, tau_r, command_age_ns)
        tau1, tau2 = generalized_from_wheel_torques(out.tau_l, out.tau_r, self.geometry)
        t0 = self.t
        dt = ns_to_s(self.t_ns + self.sim.period_ns) - t0
        if self.failure is None:
            try:
                state = plant_step(self.state, tau1, tau2, t0, dt, self.sim.substeps,
                                   self.vehicle, self.disturbance)
            except (ArithmeticError, ValueError) as exc:  # math domain error, overflow
                self.failure = f'the model could not be integrated at t = {t0:.4f} s: {exc}'
            else:
                if all(map(math.isfinite, state)):
                    self.state = state
                else:
                    self.failure = f'non-finite state at t = {t0 + dt:.4f} s'
        self.applied = (out.tau_l, out.tau_r)
        self.step_index += 1
