"""Wheel kinematics and the input map (:mod:`wip_sim.kinematics`): inverse pairs, the
closed-form cases and virtual work (the input map must conserve power)."""

import math

import numpy as np
import pytest

from wip_sim.kinematics import (
    body_from_wheel,
    body_state,
    generalized_from_wheel_torques,
    Geometry,
    measure,
    wheel_from_body,
    wheel_torques_from_generalized,
)
from wip_sim.model import OMEGA, S, STATE_SIZE, TILT, TILT_RATE, V, YAW

G = Geometry(R=0.5, d=1.0)


def test_equal_wheel_torques_push_forward_and_opposite_ones_turn():
    tau1, tau2 = generalized_from_wheel_torques(3.0, 3.0, G)
    assert tau1 == 0.0 and tau2 == pytest.approx(2 * 3.0 / G.R)
    tau1, tau2 = generalized_from_wheel_torques(-3.0, 3.0, G)
    assert tau2 == 0.0 and tau1 == pytest.approx(G.d * 3.0 / G.R)  # d (tau_r - tau_l) / 2R


def test_torque_maps_are_inverse():
    rng = np.random.default_rng(1)
    for tau_l, tau_r in rng.normal(0, 50, (20, 2)):
        back = wheel_torques_from_generalized(*generalized_from_wheel_torques(tau_l, tau_r, G), G)
        assert back == pytest.approx((tau_l, tau_r), rel=1e-12, abs=1e-12)


def test_body_and_wheel_coordinates_are_inverse():
    rng = np.random.default_rng(2)
    g = Geometry(R=0.3, d=0.7)
    for yaw, s in rng.normal(0, 3, (20, 2)):
        assert body_from_wheel(*wheel_from_body(yaw, s, g), g) == pytest.approx((yaw, s))


def test_the_input_map_conserves_power():
    """Virtual work: tau_l w_l + tau_r w_r = tau1 omega + tau2 v for any torques and rates."""
    rng = np.random.default_rng(3)
    for tau_l, tau_r, omega, v in rng.normal(0, 5, (20, 4)):
        w_l, w_r = wheel_from_body(omega, v, G)
        tau1, tau2 = generalized_from_wheel_torques(tau_l, tau_r, G)
        assert tau_l * w_l + tau_r * w_r == pytest.approx(tau1 * omega + tau2 * v, rel=1e-12)


def test_measure_then_body_state_gives_back_the_plant_state():
    rng = np.random.default_rng(4)
    x = rng.normal(0, 1, STATE_SIZE)
    m = measure(x, 1.5, -2.5, G)
    b = body_state(m, G)
    assert (b.yaw, b.s, b.tilt, b.omega, b.v, b.tilt_rate) == pytest.approx(
        (x[YAW], x[S], x[TILT], x[OMEGA], x[V], x[TILT_RATE]), rel=1e-12)
    assert (m.effort_l, m.effort_r) == (1.5, -2.5)


@pytest.mark.parametrize('field, value', [('R', 0.0), ('d', -1.0), ('R', math.inf),
                                          ('d', math.nan)])
def test_bad_geometry_is_rejected_naming_the_field(field, value):
    with pytest.raises(ValueError, match=f'geometry.{field}'):
        Geometry(**{field: value})
