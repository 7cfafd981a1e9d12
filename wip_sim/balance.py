"""The drives' own balance loop: what keeps the vehicle up when its controller is gone.

Self-balancing vehicles run a balance loop on the motor board, below the application
controller, for exactly this case. :class:`BalanceLoop` is that loop for the simulated drives:
a linear-quadratic regulator designed once on the model linearised upright at rest
(:func:`wip_sim.model.accelerations`, central differences), acting on the plant's own state
(the drive's encoders and IMU):

* forward and tilt: state ``[v, alpha, alpha_dot]`` (m/s, rad, rad/s), input ``tau2`` (N):
  the vehicle comes to rest upright (its position is not held: it stops where it is);
* yaw: state ``omega`` (rad/s), input ``tau1`` (N*m): the turning stops.

It is used by :class:`wip_sim.actuator.MotorDrive` when the command watchdog fires with
``timeout_action: balance`` (the default): a dead or hung controller no longer knocks the
vehicle over, and the plant reports the timeout as an ERROR until fresh commands return.
The design point is the nominal vehicle; the loop is a safe stop, not a tracking controller.
"""

from __future__ import annotations

import numpy as np

from wip_sim.kinematics import Geometry, wheel_torques_from_generalized
from wip_sim.model import accelerations, OMEGA, TILT, TILT_RATE, V, VehicleParams

#: LQR weights: velocity error (m/s)^-2, tilt (rad)^-2, tilt rate (rad/s)^-2 and the force
#: (N)^-2; yaw rate (rad/s)^-2 and yaw moment (N*m)^-2. A slow, well-damped stop that keeps
#: the torque small for the deviations a running vehicle has.
Q_FORWARD = np.diag([100.0, 100.0, 1.0])
R_FORWARD = np.array([[0.01]])
Q_YAW = 1.0
R_YAW = 0.01
_EPS = 1e-6


def linearised_forward(p: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of ``[v, alpha, alpha_dot]`` with input ``tau2`` at rest upright."""
    zero = (0.0, 0.0, 0.0)

    def f(v: float, alpha: float, alpha_dot: float, tau2: float) -> np.ndarray:
        _, v_dot, alpha_ddot = accelerations(alpha, 0.0, v, alpha_dot, 0.0, tau2, zero, p)
        return np.array([v_dot, alpha_dot, alpha_ddot])

    A = np.zeros((3, 3))
    for i in range(3):
        up, down = [0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0]
        up[i], down[i] = _EPS, -_EPS
        A[:, i] = (f(*up) - f(*down)) / (2 * _EPS)
    B = ((f(0.0, 0.0, 0.0, _EPS) - f(0.0, 0.0, 0.0, -_EPS)) / (2 * _EPS)).reshape(3, 1)
    return A, B


def yaw_gain(p: VehicleParams) -> float:
    """Scalar LQR gain of ``omega_dot = tau1 / d11`` (upright: ``K = sqrt(Q / R)``)."""
    zero = (0.0, 0.0, 0.0)
    b = (accelerations(0.0, 0.0, 0.0, 0.0, _EPS, 0.0, zero, p)[0]
         - accelerations(0.0, 0.0, 0.0, 0.0, -_EPS, 0.0, zero, p)[0]) / (2 * _EPS)
    # Riccati of a pure integrator x_dot = b u: P = sqrt(Q R) / |b|, K = b P / R = sqrt(Q/R).
    return float(np.sign(b) * np.sqrt(Q_YAW / R_YAW))


class BalanceLoop:
    """State feedback of the drives (see the module docstring)."""

    def __init__(self, p: VehicleParams) -> None:
        # Imported here: a process that never solves this does not load SciPy.
        from scipy.linalg import solve_continuous_are

        A, B = linearised_forward(p)
        P = solve_continuous_are(A, B, Q_FORWARD, R_FORWARD)
        self.K_forward = (np.linalg.solve(R_FORWARD, B.T @ P)).ravel()  # tau2 = -K x
        self.k_yaw = yaw_gain(p)
        self.closed_loop_poles = np.linalg.eigvals(A - B @ self.K_forward.reshape(1, 3))
        self.geometry = Geometry(R=p.R, d=p.d)

    def torques(self, x: list[float] | np.ndarray) -> tuple[float, float]:
        """Wheel torques ``(tau_l, tau_r)`` (N*m) for plant state ``x``."""
        k = self.K_forward
        tau2 = -(k[0] * x[V] + k[1] * x[TILT] + k[2] * x[TILT_RATE])
        tau1 = -self.k_yaw * x[OMEGA]
        return wheel_torques_from_generalized(float(tau1), float(tau2), self.geometry)
