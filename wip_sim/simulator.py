"""The plant simulator core: state, integer-nanosecond time, zero-order-hold stepping.

Time is kept as an integer number of nanoseconds (``t_ns = k * control_period_ns``) and
converted with :func:`ns_to_s`, the same conversion the ROS nodes apply to message stamps, so
the in-process loop and the node graph see bit-identical times.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from wip_sim.disturbances import DisturbanceParams
from wip_sim.integrate import plant_step
from wip_sim.kinematics import generalized_from_wheel_torques, Geometry, measure, Measurement
from wip_sim.model import STATE_SIZE, VehicleParams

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
                 initial: InitialState, sim: SimParams) -> None:
        self.vehicle = vehicle
        self.disturbance = disturbance
        self.sim = sim
        self.geometry = Geometry(R=vehicle.R, d=vehicle.d)
        self.state = initial.vector()
        assert len(self.state) == STATE_SIZE
        self.step_index = 0
        self.applied = (0.0, 0.0)  # wheel torques applied over the last period, N*m

    @property
    def t_ns(self) -> int:
        return self.step_index * self.sim.period_ns

    @property
    def t(self) -> float:
        return ns_to_s(self.t_ns)

    @property
    def fallen(self) -> bool:
        return abs(self.state[2]) > self.sim.fall_tilt

    def measurement(self) -> Measurement:
        """Joint measurement of the current state (what ``joint_states`` carries)."""
        return measure(self.state, self.applied[0], self.applied[1], self.geometry)

    def step(self, tau_l: float, tau_r: float) -> None:
        """Hold the wheel torques (N*m) over one control period and advance."""
        tau1, tau2 = generalized_from_wheel_torques(tau_l, tau_r, self.geometry)
        t0 = self.t
        dt = ns_to_s(self.t_ns + self.sim.period_ns) - t0
        self.state = plant_step(self.state, tau1, tau2, t0, dt, self.sim.substeps,
                                self.vehicle, self.disturbance)
        self.applied = (tau_l, tau_r)
        self.step_index += 1
