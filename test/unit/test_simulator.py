"""The plant simulator core (:mod:`wip_sim.simulator`): integer-ns time, zero-order hold,
what it measures and when it has fallen."""

import math

import numpy as np
import pytest

from wip_sim.disturbances import DisturbanceParams
from wip_sim.integrate import plant_step
from wip_sim.kinematics import generalized_from_wheel_torques
from wip_sim.model import STATE_SIZE, TILT, VehicleParams
from wip_sim.simulator import InitialState, ns_to_s, s_to_ns, SimParams, Simulator


def make(**sim) -> Simulator:
    return Simulator(VehicleParams(), DisturbanceParams(), InitialState(), SimParams(**sim))


def test_time_is_an_integer_count_of_periods_converted_once():
    sim = make(control_period=1e-3)
    for _ in range(3001):
        sim.step(0.0, 0.0)
    assert sim.t_ns == 3001 * 1_000_000
    assert sim.t == ns_to_s(3_001_000_000) == 3.001  # no accumulated float error


def test_s_to_ns_rounds_and_inverts_ns_to_s():
    assert s_to_ns(0.1 + 0.2) == 300_000_000
    for k in (0, 1, 999, 10**12 + 7):
        assert s_to_ns(ns_to_s(k)) == k


def test_one_step_holds_the_torque_over_the_period():
    """Zero-order hold: one step equals plant_step from the same state with the same inputs."""
    sim = make(control_period=2e-3, substeps=4)
    x0 = list(sim.state)
    sim.step(3.0, -1.0)
    tau1, tau2 = generalized_from_wheel_torques(3.0, -1.0, sim.geometry)
    expected = plant_step(x0, tau1, tau2, 0.0, 2e-3, 4, sim.vehicle, sim.disturbance)
    np.testing.assert_array_equal(np.asarray(sim.state), np.asarray(expected))


def test_the_measurement_reports_the_torque_applied_over_the_last_period():
    sim = make()
    assert (sim.measurement().effort_l, sim.measurement().effort_r) == (0.0, 0.0)
    sim.step(1.25, -0.5)
    m = sim.measurement()
    assert (m.effort_l, m.effort_r) == (1.25, -0.5)
    assert m.tilt == sim.state[TILT]


def test_fallen_once_the_tilt_passes_the_limit():
    sim = make(fall_tilt=0.5)
    assert not sim.fallen
    sim.state[TILT] = 0.5
    assert not sim.fallen
    sim.state[TILT] = -0.5001
    assert sim.fallen


def test_steps_counts_whole_periods():
    assert SimParams(duration=5.0, control_period=1e-3).steps == 5000
    assert SimParams(duration=0.3, control_period=0.1).steps == 3


@pytest.mark.parametrize('kw, match', [
    (dict(control_period=0.0), 'control_period'),
    (dict(control_period=1.5e-10 + 1e-3), 'whole number of nanoseconds'),
    (dict(substeps=0), 'substeps'),
    (dict(duration=math.inf), 'duration'),
    (dict(pacing='fast'), 'pacing'),
    (dict(fall_tilt=math.pi / 2), 'fall_tilt'),
])
def test_bad_timing_is_rejected_naming_the_field(kw, match):
    with pytest.raises(ValueError, match=match):
        SimParams(**kw)


def test_initial_state_has_the_state_layout_and_rejects_an_impossible_tilt():
    assert len(InitialState().vector()) == STATE_SIZE
    with pytest.raises(ValueError, match='initial.tilt'):
        InitialState(tilt=2.0)
    with pytest.raises(ValueError, match='initial.v'):
        InitialState(v=math.nan)


def test_reset_upright_after_a_fall_keeps_time_going_and_position():
    """Issue 11: ``reset_upright`` stands a fallen vehicle up where it lies, one period later."""
    from wip_sim.disturbances import DisturbanceParams
    from wip_sim.model import OMEGA, TILT, TILT_RATE, V, VehicleParams, X, Y, YAW
    from wip_sim.simulator import InitialState, SimParams, Simulator
    sim = Simulator(VehicleParams(), DisturbanceParams(), InitialState(tilt=1.0, v=0.5),
                    SimParams())
    k = 0
    while not sim.fallen and k < 5000:
        sim.step(0.0, 0.0)
        k += 1
    assert sim.fallen
    before = list(sim.state)
    t_ns = sim.t_ns
    sim.reset_upright()
    assert not sim.fallen and sim.fall_reason == ''
    assert sim.t_ns == t_ns + sim.sim.period_ns
    for i in (TILT, TILT_RATE, V, OMEGA):
        assert sim.state[i] == 0.0
    for i in (X, Y, YAW):
        assert sim.state[i] == before[i]
    sim.step(0.0, 0.0)  # it moves again (a pendulum at rest upright stays nearly upright)
    assert abs(sim.state[TILT]) < 1e-2 and sim.step_index == k + 2
