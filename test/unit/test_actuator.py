"""Motor drives (:mod:`wip_sim.actuator`) and the simulator that applies them: no command can
raise in the integrator, absurd torques stop at the drive, a dead commander meets the watchdog."""

import math

import pytest

from wip_sim.actuator import DriveParams, MotorDrive
from wip_sim.disturbances import DisturbanceParams
from wip_sim.model import OMEGA, TILT, V, VehicleParams
from wip_sim.simulator import InitialState, SimParams, Simulator

MS = 1_000_000  # ns


def test_commands_inside_the_limit_pass_and_outside_are_clamped_and_counted():
    drive = MotorDrive(DriveParams(torque_limit=50.0))
    out = drive.limit(10.0, -49.0)
    assert (out.tau_l, out.tau_r, out.limited) == (10.0, -49.0, False)
    out = drive.limit(1e308, -1000.0)
    assert (out.tau_l, out.tau_r, out.limited) == (50.0, -50.0, True)
    assert drive.limited_count == 1


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_a_non_finite_command_is_refused_and_the_last_output_kept(bad):
    drive = MotorDrive(DriveParams())
    drive.limit(3.0, 4.0)
    out = drive.limit(bad, 1.0)
    assert (out.tau_l, out.tau_r, out.refused) == (3.0, 4.0, True)
    assert drive.refused_count == 1


def test_the_watchdog_zeroes_a_stale_command_after_the_timeout():
    drive = MotorDrive(DriveParams(hold_periods=50, timeout_action='zero'), period_ns=MS)
    assert drive.watchdog(5.0, 5.0, 50 * MS).tau_l == 5.0  # exactly at the timeout: fresh
    out = drive.watchdog(5.0, 5.0, 51 * MS)
    assert out.timed_out and (out.tau_l, out.tau_r) == (0.0, 0.0)
    assert drive.timeout_count == 1
    assert drive.watchdog(2.0, 2.0, 1 * MS).tau_l == 2.0  # a fresh command again


def test_the_hold_action_keeps_the_last_applied_torque():
    drive = MotorDrive(DriveParams(hold_periods=50, timeout_action='hold'), period_ns=MS)
    drive.watchdog(7.0, -7.0, 0)
    out = drive.watchdog(99.0, 99.0, 60 * MS)
    assert out.timed_out and (out.tau_l, out.tau_r) == (7.0, -7.0)


def test_the_hold_is_counted_in_control_periods():
    # The same 50 periods are 0.1 s at Tc = 2 ms: a command 80 ms old is still applied there,
    # and is stale at Tc = 1 ms.
    params = DriveParams(hold_periods=50, timeout_action='zero')
    assert not MotorDrive(params, period_ns=2 * MS).watchdog(5.0, 5.0, 80 * MS).timed_out
    assert MotorDrive(params, period_ns=MS).watchdog(5.0, 5.0, 80 * MS).timed_out


def test_no_command_yet_is_a_zero_command_not_a_timeout():
    drive = MotorDrive(DriveParams())
    out = drive.watchdog(5.0, 5.0, None)
    assert (out.tau_l, out.tau_r, out.timed_out) == (0.0, 0.0, False)


@pytest.mark.parametrize('kw, match', [(dict(torque_limit=math.inf), 'torque_limit'),
                                       (dict(torque_limit=0.0), 'torque_limit'),
                                       (dict(hold_periods=0), 'hold_periods'),
                                       (dict(timeout_action='brake'), 'timeout_action')])
def test_bad_drive_parameters_are_rejected_naming_the_field(kw, match):
    with pytest.raises(ValueError, match=match):
        DriveParams(**kw)


def simulator(**drive) -> Simulator:
    return Simulator(VehicleParams(), DisturbanceParams(), InitialState(), SimParams(),
                     DriveParams(**drive))


def test_the_simulator_applies_the_drive_limit_and_never_raises():
    sim = simulator(torque_limit=80.0)
    for tau in (1e308, -1e308, math.nan, math.inf):
        sim.step(tau, tau)  # the paper: 1e308 made math.sin raise in the model
    assert max(abs(v) for v in sim.applied) <= 80.0
    assert all(math.isfinite(v) for v in sim.state)
    assert sim.drive.limited_count == 2 and sim.drive.refused_count == 2


def test_a_non_finite_tilt_is_a_fall_with_its_reason():
    sim = simulator()
    assert not sim.fallen and sim.fall_reason == ''
    sim.state[TILT] = math.nan
    assert sim.fallen
    assert 'non-finite' in sim.fall_reason


def test_a_model_that_cannot_be_integrated_ends_the_run_as_a_fall():
    sim = simulator()
    sim.state[OMEGA] = 1e200  # upright, but omega^2 overflows: the accelerations are not finite
    assert not sim.fallen
    sim.step(0.0, 0.0)
    assert sim.fallen
    assert 'non-finite state' in sim.fall_reason or 'could not be integrated' in sim.fall_reason
    frozen = list(sim.state)
    sim.step(1.0, 1.0)  # a fallen simulator no longer moves, and still does not raise
    assert sim.state == frozen and sim.step_index == 2


def test_with_its_controller_gone_the_balance_loop_keeps_the_vehicle_up():
    """A dead controller (its last torque stamped at t = 0, never renewed): after the
    watchdog's timeout the drives' balance loop holds the vehicle upright and stops it, with
    the Section VI disturbances acting; 'zero' (safe torque off) lets it fall."""
    def run(action: str) -> Simulator:
        sim = Simulator(VehicleParams(), DisturbanceParams(),
                        InitialState(tilt=0.03, v=0.3, omega=0.2), SimParams(duration=20.0),
                        DriveParams(timeout_action=action))
        sim.tail = []
        for k in range(20_000):  # 20 s at 1 ms
            sim.step(5.0, 5.0, command_age_ns=k * MS)  # a last torque that grows stale
            if k >= 15_000:
                sim.tail.append((sim.state[TILT], sim.state[V]))
            if sim.fallen:
                break
        return sim
    kept = run('balance')
    assert not kept.fallen
    # the last 5 s: upright and stopped, up to the ripple the disturbances leave (~0.07 m/s)
    assert max(abs(t) for t, _ in kept.tail) < 0.01
    assert max(abs(v) for _, v in kept.tail) < 0.1
    assert abs(kept.state[OMEGA]) < 1e-3
    assert kept.drive.timed_out and kept.drive.timeout_count > 19_000
    assert run('zero').fallen


def test_the_balance_loop_is_stable_on_the_linearised_model():
    from wip_sim.balance import BalanceLoop
    loop = BalanceLoop(VehicleParams())
    assert all(p.real < 0 for p in loop.closed_loop_poles)
    assert loop.k_yaw > 0  # tau1 = -k omega opposes the turning


def test_a_command_far_beyond_any_drive_is_not_believed():
    from wip_sim.actuator import implausible_command
    p = DriveParams(torque_limit=200.0, command_max=2000.0)
    assert implausible_command(150.0, -1999.0, p) is None  # clamped by the drive, believed
    assert 'command_max' in implausible_command(1e9, 0.0, p)
    assert implausible_command(0.0, math.nan, p) is not None
