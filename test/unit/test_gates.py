"""Input gates (:mod:`wip_control.core.gates`): time and plausibility, fed stamps and values."""

import math

import pytest

from wip_control.core.gates import (
    JointStateGate,
    PlausibilityParams,
    Stamp,
    StampGate,
    StateGate,
)
from wip_sim.kinematics import Measurement

MS = 1_000_000


def accept(gate: StampGate, t_ns: int, clock_ns: int = 0) -> Stamp:
    verdict = gate.check(t_ns, clock_ns)
    if verdict is Stamp.NEW:
        gate.commit(t_ns)
    return verdict


def test_stamps_must_advance_and_a_repeat_is_recognised():
    gate = StampGate(horizon_ns=100 * MS)
    assert accept(gate, 0) is Stamp.NEW
    assert accept(gate, 1 * MS) is Stamp.NEW
    assert gate.check(1 * MS) is Stamp.REPEAT
    assert gate.check(0) is Stamp.PAST  # time going back is rejected, never a restart
    assert gate.last_ns == 1 * MS and gate.rejected_past == 1


def test_a_stamp_too_far_ahead_is_rejected_and_does_not_move_the_gate():
    gate = StampGate(horizon_ns=100 * MS)
    accept(gate, 5 * MS)
    assert gate.check(5 * MS + 10_000 * MS) is Stamp.FUTURE  # +10 s
    assert gate.check(10**6 * 10**9) is Stamp.FUTURE  # +1e6 s
    assert accept(gate, 6 * MS) is Stamp.NEW  # the real stream goes on
    assert gate.rejected_future == 2


def test_the_first_stamp_is_bounded_by_the_clock():
    gate = StampGate(horizon_ns=100 * MS)
    assert gate.check(10**15) is Stamp.FUTURE  # an impostor's first word is not believed
    assert gate.check(30_000 * MS, clock_ns=29_990 * MS) is Stamp.NEW  # a node started mid-run


def test_reset_is_the_only_way_back():
    gate = StampGate(horizon_ns=100 * MS)
    accept(gate, 50 * MS)
    assert gate.check(0) is Stamp.PAST
    gate.reset()
    assert gate.check(0) is Stamp.NEW


def meas(**kw) -> Measurement:
    values = dict(wheel_pos_l=0.0, wheel_pos_r=0.0, wheel_vel_l=0.0, wheel_vel_r=0.0, tilt=0.0,
                  tilt_rate=0.0, effort_l=0.0, effort_r=0.0)
    values.update(kw)
    return Measurement(**values)


@pytest.mark.parametrize('kw', [dict(tilt=1.561), dict(tilt=-1.57), dict(tilt_rate=25.0),
                                dict(wheel_vel_l=-300.0), dict(wheel_pos_r=1e308),
                                dict(effort_l=2e4), dict(tilt=math.nan)])
def test_states_beyond_the_bounds_are_rejected_with_a_reason(kw):
    gate = StateGate(PlausibilityParams())
    reason = gate.check(0, meas(**kw))
    assert reason is not None and list(kw)[0].split('_')[0] in reason
    assert gate.rejected == 1 and gate.last is None


def test_a_jump_the_vehicle_cannot_make_in_the_elapsed_time_is_rejected():
    gate = StateGate(PlausibilityParams(tilt_rate_max=20.0, wheel_rate_max=200.0,
                                        tilt_acc_max=100.0))
    assert gate.check(0, meas(tilt=0.0)) is None
    gate.commit(0, meas(tilt=0.0))
    assert 'tilt moved' in gate.check(1 * MS, meas(tilt=1.3))  # 1300 rad/s
    assert 'wheel_pos_l moved' in gate.check(1 * MS, meas(wheel_pos_l=5.0))
    assert 'rate of tilt changed' in gate.check(1 * MS, meas(tilt_rate=1.0))  # 1000 rad/s^2
    # the same tilt is believable when enough time has passed, at a consistent rate:
    # 0.45 rad in 0.1 s while the rate goes 0 -> 9 rad/s (90 rad/s^2)
    assert gate.check(100 * MS, meas(tilt=0.45, tilt_rate=9.0)) is None


def test_a_copy_of_the_state_with_a_shifted_tilt_is_not_the_vehicles_motion():
    """The plausible-but-false publisher: the real next state with its tilt shifted (0.02 rad
    is beyond the rate bound already; 0.005 rad is caught by the consistency of the rates)."""
    gate = StateGate(PlausibilityParams())
    rate = 0.5  # rad/s, constant: tilt = rate t
    gate.commit(0, meas(tilt=0.0, tilt_rate=rate))
    real = meas(tilt=rate * 1e-3, tilt_rate=rate)
    assert 'faster than' in gate.check(1 * MS, real._replace(tilt=real.tilt + 0.02))
    reason = gate.check(1 * MS, real._replace(tilt=real.tilt + 0.005))
    assert reason is not None and 'not a motion' in reason
    assert gate.check(1 * MS, real) is None


def test_a_real_motion_at_the_rate_limit_passes():
    gate = StateGate(PlausibilityParams(tilt_rate_max=20.0))
    tilt = 0.0
    for k in range(50):
        assert gate.check(k * MS, meas(tilt=tilt, tilt_rate=19.9)) is None
        gate.commit(k * MS, meas(tilt=tilt, tilt_rate=19.9))
        tilt += 19.9e-3


def test_plausibility_limits_are_validated():
    with pytest.raises(ValueError, match='tilt_max'):
        PlausibilityParams(tilt_max=math.pi / 2)
    with pytest.raises(ValueError, match='wheel_rate_max'):
        PlausibilityParams(wheel_rate_max=math.inf)


def test_joint_state_gate_admits_new_states_and_identical_repeats_only():
    gate = JointStateGate(100 * MS, PlausibilityParams())

    def state(k: int, shift: float = 0.0) -> Measurement:  # tilt = 1 rad/s * t
        return meas(tilt=k * 1e-3 + shift, tilt_rate=1.0)
    assert gate.admit(0, state(0)) is None
    assert gate.admit(1 * MS, state(1)) is None
    assert gate.admit(1 * MS, state(1)) is None  # lockstep republished it
    assert 'different state' in gate.admit(1 * MS, state(1, 1e-9))  # somebody else's
    assert 'before the last accepted' in gate.admit(0, state(0))  # stamp 0: never a restart
    assert 'ahead' in gate.admit(10**15, state(1))
    assert 'tilt moved' in gate.admit(2 * MS, meas(tilt=1.3))
    # a rejected state moves nothing: the real next state is still accepted
    assert gate.admit(2 * MS, state(2)) is None
    assert gate.rejected == 4
    gate.reset()
    assert gate.admit(0, meas()) is None


def test_a_reference_must_answer_a_state_and_stay_in_bounds():
    from wip_control.core.gates import reference_verdict
    p = PlausibilityParams(stamp_horizon=0.5, reference_max=1e6)
    ok = [0.01, 0.1, -0.2, 3.0]
    assert reference_verdict(10 * MS, [0.01, *ok[1:]], 9 * MS, 10 * MS, p) is None
    assert reference_verdict(9 * MS, ok, 9 * MS, 10 * MS, p) is None  # a repeat: the pairer's
    assert 'before the last answer' in reference_verdict(8 * MS, ok, 9 * MS, 10 * MS, p)
    assert 'ahead of the newest state' in reference_verdict(10 * MS + 10**10, ok, 9 * MS,
                                                            10 * MS, p)
    assert 'element 2' in reference_verdict(10 * MS, [0.01, 0.1, 1e308, 0.0], 9 * MS, 10 * MS,
                                            p)


def test_reference_bound_names_the_first_element_beyond_it_nan_and_inf_included():
    """The bound check has a fast path for the common case (every element within): a NaN,
    an infinity or one element just beyond the bound, anywhere and of either sign, still gets
    the element-by-element reason; the stamp (element 0) is not bounded."""
    from wip_control.core.gates import beyond_reference_max
    p = PlausibilityParams(reference_max=10.0)
    base = [1e9] + [(-1.0) ** i * 0.5 * i for i in range(1, 20)]  # within: |v| <= 9.5
    assert beyond_reference_max(base, p) is None
    assert beyond_reference_max([0.0], p) is None  # a stamp alone
    assert beyond_reference_max([0.0, 10.0, -10.0], p) is None  # the bound itself is within
    for i in (1, 7, 19):
        for bad in (10.000001, -10.5, math.inf, -math.inf, math.nan):
            values = list(base)
            values[i] = bad
            reason = beyond_reference_max(values, p)
            assert reason is not None and reason.startswith(f'element {i} = '), (i, bad, reason)
    values = list(base)
    values[3], values[12] = math.nan, 50.0
    assert beyond_reference_max(values, p).startswith('element 3 = ')  # the first one


def test_reference_motion_gate_rejects_a_shifted_copy_of_the_generator_output():
    from wip_control.core.gates import angle_pairs, ReferenceMotionGate
    from wip_control.wire.layouts import TILT_REFERENCE_LAYOUT
    names = TILT_REFERENCE_LAYOUT.names
    gate = ReferenceMotionGate(angle_pairs(names), PlausibilityParams())

    def sample(k: int, shift: float = 0.0) -> list[float]:
        """Explicit Euler, as the generator: tilt_d(k+1) = tilt_d(k) + dt tilt_rate_d(k)."""
        v = dict.fromkeys(names, 0.0)
        v.update(stamp=k * 1e-3, tilt_rate_d=0.01 * k, tilt_d=0.01 * 1e-3 * k * (k - 1) / 2
                 + shift, yaw_rate_d=-0.05, yaw_d=-0.05e-3 * k)
        return [v[n] for n in names]
    for k in range(5):
        assert gate.check(k * MS, sample(k)) is None
        gate.commit(k * MS, sample(k))
    assert 'tilt_d' in gate.check(5 * MS, sample(5, shift=0.005))
    assert gate.check(5 * MS, sample(5)) is None
    # under the last accepted stamp only the identical sample (a repeat) is believed
    assert gate.check(4 * MS, sample(4)) is None
    assert 'different sample' in gate.check(4 * MS, sample(4, shift=0.02))
    assert 'before the last accepted' in gate.check(3 * MS, sample(3))
