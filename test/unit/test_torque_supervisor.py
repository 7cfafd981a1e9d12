"""Torque supervisor (:mod:`wip_control.core.safety`): saturation, the tilt fault latch and the
non-finite guard, each checked against what the docstring promises."""

import math

import pytest

from wip_control.core.safety import SafetyParams, TorqueSupervisor


def supervisor(**kw) -> TorqueSupervisor:
    return TorqueSupervisor(SafetyParams(**kw))


def test_torques_inside_the_limit_pass_unchanged():
    s = supervisor(torque_limit=10.0)
    out = s.apply(3.0, -9.99, 0.1)
    assert (out.tau_l, out.tau_r, out.saturated, out.fault) == (3.0, -9.99, False, False)
    assert s.saturation_count == 0


def test_each_wheel_saturates_at_the_limit_and_is_counted():
    s = supervisor(torque_limit=10.0)
    out = s.apply(25.0, -40.0, 0.0)
    assert (out.tau_l, out.tau_r) == (10.0, -10.0)
    assert out.saturated and not out.fault
    out = s.apply(25.0, 1.0, 0.0)  # one wheel only
    assert (out.tau_l, out.tau_r) == (10.0, 1.0)
    assert s.saturation_count == 2


def test_an_infinite_limit_never_saturates():
    out = supervisor().apply(1e12, -1e12, 0.0)
    assert (out.tau_l, out.tau_r, out.saturated) == (1e12, -1e12, False)


def test_tilt_beyond_the_limit_latches_zero_torque_until_reset():
    s = supervisor(tilt_limit=1.0)
    assert not s.apply(5.0, 5.0, 0.99).fault
    out = s.apply(5.0, 5.0, -1.01)
    assert out.fault and (out.tau_l, out.tau_r) == (0.0, 0.0)
    out = s.apply(5.0, 5.0, 0.0)  # upright again: still latched
    assert out.fault and (out.tau_l, out.tau_r) == (0.0, 0.0)
    s.reset()
    out = s.apply(5.0, 5.0, 0.0)
    assert not out.fault and (out.tau_l, out.tau_r) == (5.0, 5.0)


@pytest.mark.parametrize('tilt', [math.nan, math.inf, -math.inf])
def test_a_non_finite_tilt_latches_the_fault(tilt):
    s = supervisor()
    out = s.apply(1.0, 1.0, tilt)
    assert out.fault and (out.tau_l, out.tau_r) == (0.0, 0.0)


@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_a_non_finite_torque_becomes_zero_and_is_counted_without_a_fault(bad):
    s = supervisor(torque_limit=10.0)
    out = s.apply(bad, 2.0, 0.0)
    assert (out.tau_l, out.tau_r, out.fault) == (0.0, 0.0, False)
    assert s.nonfinite_count == 1
    assert s.apply(2.0, 2.0, 0.0).tau_l == 2.0  # the next good torque passes


@pytest.mark.parametrize('field, value', [
    ('torque_limit', 0.0), ('torque_limit', -1.0), ('torque_limit', math.nan),
    ('tilt_limit', 0.0), ('tilt_limit', math.pi / 2), ('tilt_limit', math.nan),
    ('state_timeout', 0.0), ('state_timeout', math.inf),
])
def test_bad_limits_are_rejected_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        SafetyParams(**{field: value})
