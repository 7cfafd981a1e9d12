"""Model-based comparison controller of Section VI (computed torque with PD gains).

With model coefficients (hats) from :func:`wip_sim.model.coefficients` evaluated on the
controller's model of the vehicle (masses and inertias scaled by ``1 + model_error``)::

    tau1 = d11^ zeta1d_ddot + c11^ omega + c13^ alpha_dot - k11 (omega - zeta1d_dot)
           - k12 (zeta1 - zeta1d)
    -tau2 = m22^ zeta3d_ddot - k31 (alpha_dot - zeta3d_dot) - k32 (alpha - zeta3d)
            + (d22^/d23^)(c31^ omega + g3^ + d3^) - c23^ alpha_dot - d2^

with ``m22 = (d22 d33 - d23^2)/d23``. With an exact model (and the disturbance known) the closed
loop is ``d11 e1_ddot + k11 e1_dot + k12 e1 = -d1_bar`` and
``m22 e3_ddot + k31 e3_dot + k32 e3 = 0`` (row 2 of eq 22). The printed ``tau2`` has the
feedback and model terms with the opposite sign of its feed-forward term; only the form above
gives the stated error dynamics (README, reproduction section). The printed ``tau1`` has no
disturbance term and its ``tau2`` has ``d2``, ``d3``: ``compensate_disturbance`` follows that
(the controller then uses its own copy of the disturbance model).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

from wip_sim.disturbances import DisturbanceParams, generalized_disturbance
from wip_sim.fields import check_fields, param
from wip_sim.model import coefficients, VehicleParams


@dataclass(frozen=True)
class BaselineParams:
    """Gains and model of the model-based controller (Section VI: all gains 12.0, 10 % error).

    Parameters
    ----------
    k11, k12 : float
        Yaw damping (N*m*s/rad) and stiffness (N*m/rad).
    k31, k32 : float
        Tilt damping and stiffness.
    model_error : float
        Relative error of the model's masses and inertias (0.1: 10 % too large), > -1.
    model : VehicleParams
        The nominal model (the true vehicle in the paper's comparison).
    compensate_disturbance : bool
        Use the disturbance model in ``tau2`` as printed.
    disturbance : DisturbanceParams
        The controller's disturbance model.
    """

    k11: float = param(12.0, unit='N*m*s/rad', lo=0.0)
    k12: float = param(12.0, unit='N*m/rad', lo=0.0)
    k31: float = param(12.0, unit='N*m*s/rad', lo=0.0)
    k32: float = param(12.0, unit='N*m/rad', lo=0.0)
    model_error: float = param(0.0, unit='1', lo=-1.0, lo_open=True)
    model: VehicleParams = field(default_factory=VehicleParams)
    compensate_disturbance: bool = param(True, unit='')
    disturbance: DisturbanceParams = field(default_factory=DisturbanceParams)

    def __post_init__(self) -> None:
        check_fields(self, 'baseline')

    @property
    def controller_model(self) -> VehicleParams:
        """The model the controller uses: masses and inertias times ``1 + model_error``."""
        k = 1.0 + self.model_error
        return self.model.scaled(mass=k, inertia=k)


class BaselineOutput(NamedTuple):
    tau1: float  # yaw moment, N*m
    tau2: float  # forward force, N
    e: tuple[float, float]  # [yaw error, tilt error], rad


class BaselineController:
    """Stateless computed-torque law; :meth:`step` mirrors the adaptive controller's API."""

    def __init__(self, params: BaselineParams) -> None:
        self.params = params
        self._model = params.controller_model

    def step(self, t: float, yaw: float, tilt: float, omega: float, tilt_rate: float,
             yaw_d: float, yaw_rate_d: float, yaw_acc_d: float, tilt_d: float,
             tilt_rate_d: float, tilt_acc_d: float) -> BaselineOutput:
        """Torques at time ``t`` for the measured and desired yaw/tilt (rad, rad/s, rad/s^2)."""
        p = self.params
        c = coefficients(tilt, tilt_rate, omega, self._model)
        e1 = yaw - yaw_d
        e3 = tilt - tilt_d
        tau1 = (c.d11 * yaw_acc_d + c.c11 * omega + c.c13 * tilt_rate
                - p.k11 * (omega - yaw_rate_d) - p.k12 * e1)
        if p.compensate_disturbance:
            fd = generalized_disturbance(t, yaw, p.disturbance)
        else:
            fd = (0.0, 0.0, 0.0)
        m22 = (c.d22 * c.d33 - c.d23 * c.d23) / c.d23
        minus_tau2 = (m22 * tilt_acc_d - p.k31 * (tilt_rate - tilt_rate_d) - p.k32 * e3
                      + c.d22 / c.d23 * (c.c31 * omega + c.g3 + fd[2]) - c.c23 * tilt_rate
                      - fd[1])
        return BaselineOutput(tau1, -minus_tau2, (e1, e3))
