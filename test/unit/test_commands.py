"""Command profiles and shaping (:mod:`wip_control.core.commands`) against their closed forms."""

import math

import pytest

from wip_control.core.commands import CommandProfile, CommandShaper, ShapingParams

DT = 1e-3


def run(shaper: CommandShaper, v: float, omega: float, t_end: float, stale: bool = False,
        t0: float = 0.0):
    out = None
    n = round((t_end - t0) / DT)
    for k in range(n + 1):
        out = shaper.step(t0 + k * DT, v, omega, stale)
    return out


def test_step_profile_holds_each_value_until_the_next_time():
    p = CommandProfile(times=(0.0, 1.0, 2.0), v=(0.0, 0.5, -0.2), omega=(0.1, 0.0, 0.3))
    assert p(0.5) == (0.0, 0.1)
    assert p(1.0) == (0.5, 0.0)
    assert p(1.999) == (0.5, 0.0)
    assert p(10.0) == (-0.2, 0.3)


def test_linear_profile_interpolates_and_holds_the_ends():
    p = CommandProfile(times=(0.0, 2.0), v=(0.0, 1.0), omega=(0.0, -0.4), interpolation='linear')
    assert p(0.5) == pytest.approx((0.25, -0.1))
    assert p(5.0) == pytest.approx((1.0, -0.4))


@pytest.mark.parametrize('kw, match', [
    (dict(times=(0.0, 1.0), v=(0.0,), omega=(0.0, 0.0)), 'same length'),
    (dict(times=(0.0, 0.0), v=(0.0, 0.0), omega=(0.0, 0.0)), 'strictly increasing'),
    (dict(times=(0.0,), v=(math.nan,), omega=(0.0,)), r'profile.v\[0\]'),
    (dict(interpolation='cubic'), 'interpolation'),
])
def test_bad_profiles_are_rejected_naming_the_field(kw, match):
    with pytest.raises(ValueError, match=match):
        CommandProfile(**kw)


def test_unshaped_command_is_used_as_is_and_yaw_integrates_the_rate():
    """The paper: v_d = v_cmd, omega_d = omega_cmd, zeta1d = yaw0 + omega t (Euler is exact)."""
    shaper = CommandShaper(ShapingParams(enabled=False, yaw0=0.2))
    out = run(shaper, 0.3, -0.05, 2.0)
    assert (out.v_d, out.yaw_rate_d, out.a_d, out.yaw_acc_d) == (0.3, -0.05, 0.0, 0.0)
    assert out.yaw_d == pytest.approx(0.2 - 0.05 * 2.0, abs=1e-12)
    assert out.x_d == pytest.approx(0.3 * 2.0, abs=1e-12)


def test_shaped_acceleration_never_exceeds_its_limit_and_the_lag_converges():
    p = ShapingParams(enabled=True, time_constant=0.1, accel_limit=0.3)
    shaper = CommandShaper(p)
    peak = 0.0
    for k in range(6001):
        out = shaper.step(k * DT, 1.0, 0.0)
        peak = max(peak, abs(out.a_d))
        if k == 1000:  # rate limited: v_d = 0.3 t while far from the command
            assert out.v_d == pytest.approx(0.3, rel=1e-2)
    assert peak <= 0.3 + 1e-12
    assert out.v_d == pytest.approx(1.0, abs=1e-6)  # settled long after ~3.3 s + 5 lag times


def test_a_stale_command_ramps_to_zero_at_stale_accel_even_unshaped():
    p = ShapingParams(enabled=False, stale_accel=0.5, time_constant=0.1)
    shaper = CommandShaper(p)
    run(shaper, 1.0, 0.0, 0.5)
    out = run(shaper, 1.0, 0.0, 1.0, stale=True, t0=0.5 + DT)
    assert out.a_d == pytest.approx(-0.5)  # still on the ramp: 1.0 - 0.5 * 0.5 s = 0.75 m/s
    assert out.v_d == pytest.approx(0.75, abs=2e-3)
    out = run(shaper, 1.0, 0.0, 4.0, stale=True, t0=1.0 + DT)
    assert out.v_d == pytest.approx(0.0, abs=1e-6)


def test_time_going_back_is_an_error():
    shaper = CommandShaper(ShapingParams())
    shaper.step(1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match='backwards'):
        shaper.step(0.5, 0.0, 0.0)


@pytest.mark.parametrize('field', ['time_constant', 'accel_limit', 'yaw_accel_limit',
                                   'stale_accel'])
def test_bad_shaping_limits_are_rejected_naming_the_field(field):
    with pytest.raises(ValueError, match=field):
        ShapingParams(**{field: 0.0})
    with pytest.raises(ValueError, match=field):
        ShapingParams(**{field: math.inf})


def test_the_limiter_clamps_velocities_in_every_configuration_and_counts():
    from wip_control.core.commands import CommandLimiter, CommandLimits
    lim = CommandLimiter(CommandLimits(v_max=1.0, omega_max=0.5), rate_limited=False)
    assert lim.apply(0.0, 0.3, -0.2) == (0.3, -0.2, False)
    assert lim.apply(0.001, 1e9, -1e308) == (1.0, -0.5, True)  # finite but absurd
    assert lim.clamped_count == 1


def test_the_limiter_bounds_the_rate_of_change_when_shaping_is_off():
    from wip_control.core.commands import CommandLimiter, CommandLimits
    lim = CommandLimiter(CommandLimits(v_max=2.0, accel_max=0.5, yaw_accel_max=1.0),
                         rate_limited=True)
    assert lim.apply(0.0, 0.0, 0.0).v == 0.0  # the first command is taken as it is
    out = lim.apply(0.1, 1.0, -1.0)  # a step: 0.5 m/s^2 and 1 rad/s^2 over 0.1 s
    assert out.v == pytest.approx(0.05) and out.omega == pytest.approx(-0.1) and out.clamped
    v = out.v
    for k in range(2, 40):
        v = lim.apply(0.1 * k, 1.0, -1.0).v
    assert v == pytest.approx(1.0)  # reached after 2 s, then held exactly
    assert not lim.apply(4.0, 1.0, -1.0).clamped


@pytest.mark.parametrize('field', ['v_max', 'omega_max', 'accel_max', 'yaw_accel_max'])
def test_limits_must_be_finite_and_positive(field):
    from wip_control.core.commands import CommandLimits
    with pytest.raises(ValueError, match=field):
        CommandLimits(**{field: math.inf})
