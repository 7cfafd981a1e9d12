"""The plant simulator core: state, integer-nanosecond time, zero-order-hold stepping.

Time is kept as an integer number of nanoseconds (``t_ns = k * control_period_ns``) and
converted with :func:`ns_to_s`, the same conversion the ROS nodes apply to message stamps, so
the in-process loop and the node graph see bit-identical times.
"""

from __future__ import annotations

from dataclasses import dataclass

from wip_sim.disturbances import DisturbanceParams
from wip_sim.fields import check_fields, HALF_PI, param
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

    yaw: float = param(-3.0, unit='rad')
    s: float = param(0.0, unit='m')
    tilt: float = param(0.0, unit='rad', lo=-HALF_PI, hi=HALF_PI, lo_open=True, hi_open=True)
    omega: float = param(0.0, unit='rad/s')
    v: float = param(0.084, unit='m/s')
    tilt_rate: float = param(0.0, unit='rad/s')
    x: float = param(0.0, unit='m')
    y: float = param(0.0, unit='m')

    def __post_init__(self) -> None:
        check_fields(self, 'initial')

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

    control_period: float = param(1e-3, unit='s', lo=1e-5, hi=0.1)
    substeps: int = param(1, unit='1', lo=1, hi=1000)
    duration: float = param(5.0, unit='s', lo=0.0, lo_open=True)
    pacing: str = param('lockstep', unit='', choices=PACING)
    fall_tilt: float = param(1.2, unit='rad', lo=0.0, hi=HALF_PI, lo_open=True, hi_open=True)
    continuous_step: float = param(0.0, unit='s', lo=0.0)

    def __post_init__(self) -> None:
        check_fields(self, 'sim')
        if abs(self.control_period * 1e9 - round(self.control_period * 1e9)) > 1e-3:
            raise ValueError('sim.control_period must be a whole number of nanoseconds, '
                             f'got {self.control_period!r}')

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
