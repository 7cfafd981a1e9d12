"""Input gates of the nodes: what a well-formed message must also satisfy to be believed.

Shape checks (finite values, lengths, labels, joint names) happen when a message is decoded.
These gates are the next layers of the defence in depth (DESIGN.md "Safety and bad input"):

* :class:`StampGate` -- **time**: per source, stamps (integer ns of plant time) must advance. A
  stamp equal to the last accepted one is a *repeat* (lockstep republishes a state whose answer
  was lost; the node answers it from its cache); an earlier stamp is *past* and a stamp more
  than ``horizon`` ahead of both the last accepted stamp and the node's clock is *future*: both
  are rejected and counted. Time going back is never a reset: a new run is a new process, or
  an explicit :meth:`StampGate.reset`.
* :class:`StateGate` -- **plausibility** of a ``joint_states`` measurement: the tilt stays
  away from the model's singularity at pi/2, rates stay within what the vehicle can do, and
  between two accepted states the motion is consistent with bounded accelerations over the
  plant time that elapsed: a rate changes by at most ``acc_max dt``, and a position by the
  mean of the two rates times ``dt`` give or take ``acc_max dt^2 / 2`` (the mean of the two
  one-sided Taylor bounds). A wheel position of 1e308, a tilt of 1.3 rad one period after 0.0,
  or a copy of the plant's state with its tilt shifted by 0.02 rad (detectable at 1 ms: the
  bound is 5e-5 rad) is not a state of this vehicle, whoever sent it.

Pure: integer nanoseconds and floats in, a verdict out; the nodes count and report rejections.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
import enum
import math

from wip_sim.fields import check_fields, HALF_PI, param
from wip_sim.kinematics import Measurement


class Stamp(enum.Enum):
    """Verdict of :meth:`StampGate.check`."""

    NEW = 'new'        # accept: later than the last accepted stamp, not too far ahead
    REPEAT = 'repeat'  # the last accepted stamp again: answer from the cache
    PAST = 'past'      # reject: earlier than the last accepted stamp
    FUTURE = 'future'  # reject: too far ahead


class StampGate:
    """Monotonic stamps of one source, with a bound on how far ahead a stamp may be.

    Parameters
    ----------
    horizon_ns : int
        Largest admissible step ahead, ns of plant time: of the last accepted stamp, or of the
        node's own clock (``/clock``) when that is later. Before anything was accepted and
        while the clock reads 0, stamps up to ``horizon_ns`` are accepted (a run starts at 0).
    """

    def __init__(self, horizon_ns: int) -> None:
        if horizon_ns <= 0:
            raise ValueError(f'horizon_ns must be > 0, got {horizon_ns}')
        self.horizon_ns = horizon_ns
        self.last_ns: int | None = None
        self.rejected_past = 0
        self.rejected_future = 0

    def check(self, t_ns: int, clock_ns: int = 0) -> Stamp:
        """Verdict for stamp ``t_ns`` (rejections are counted); :meth:`commit` accepts it."""
        last = self.last_ns
        if last is not None:
            if t_ns == last:
                return Stamp.REPEAT
            if t_ns < last:
                self.rejected_past += 1
                return Stamp.PAST
        reference = max(last if last is not None else 0, clock_ns)
        if t_ns - reference > self.horizon_ns:
            self.rejected_future += 1
            return Stamp.FUTURE
        return Stamp.NEW

    def commit(self, t_ns: int) -> None:
        """Accept ``t_ns`` (a NEW stamp whose message passed every other check)."""
        self.last_ns = t_ns

    def reset(self) -> None:
        """Forget the last stamp (an explicit new-run event, never a stamp going back)."""
        self.last_ns = None


@dataclass(frozen=True)
class PlausibilityParams:
    """What a ``joint_states`` measurement of this vehicle can be.

    Parameters
    ----------
    tilt_max : float
        Largest believable ``|tilt|``, rad (< pi/2, where the model is singular). Keep it above
        the plant's ``sim.fall_tilt`` and the controllers' ``safety.tilt_limit``: a real fall
        must still be seen (and answered with the tilt fault); a rejected state of the real
        plant stalls a lockstep run (the plant waits and counts misses).
    tilt_rate_max : float
        Largest believable ``|tilt_rate|``, rad/s.
    wheel_rate_max : float
        Largest believable wheel rate magnitude, rad/s.
    wheel_angle_max : float
        Largest believable wheel angle magnitude, rad (1e6 rad is 500 km at R = 0.5 m).
    effort_max : float
        Largest believable reported wheel torque magnitude, N*m.
    tilt_acc_max : float
        Largest believable tilt acceleration, rad/s^2 (the Section VI vehicle reaches ~4 with
        200 N*m per wheel; 100 leaves a wide margin for other vehicles and conventions).
    wheel_acc_max : float
        Largest believable wheel angular acceleration, rad/s^2 (Section VI: ~35).
    yaw_rate_max : float
        Largest believable desired yaw rate, rad/s (commands are limited to 1).
    yaw_acc_max : float
        Largest believable desired yaw acceleration, rad/s^2.
    stamp_horizon : float
        Largest step ahead of a stamp over the last accepted one and the node's clock, s
        (:class:`StampGate`).
    reference_max : float
        Largest believable magnitude of any element but the stamp of a reference array
        (``tilt_reference``, ``reference_model``: angles, rates, gains, forces; the largest in
        a run of this project are gains of ~1e3), in the element's unit.
    """

    tilt_max: float = param(1.56, unit='rad', lo=0.0, hi=HALF_PI, lo_open=True, hi_open=True)
    tilt_rate_max: float = param(20.0, unit='rad/s', lo=0.0, lo_open=True)
    wheel_rate_max: float = param(200.0, unit='rad/s', lo=0.0, lo_open=True)
    wheel_angle_max: float = param(1e6, unit='rad', lo=0.0, lo_open=True)
    effort_max: float = param(1e4, unit='N*m', lo=0.0, lo_open=True)
    tilt_acc_max: float = param(100.0, unit='rad/s^2', lo=0.0, lo_open=True)
    wheel_acc_max: float = param(500.0, unit='rad/s^2', lo=0.0, lo_open=True)
    yaw_rate_max: float = param(10.0, unit='rad/s', lo=0.0, lo_open=True)
    yaw_acc_max: float = param(100.0, unit='rad/s^2', lo=0.0, lo_open=True)
    stamp_horizon: float = param(0.5, unit='s', lo=0.0, lo_open=True)
    reference_max: float = param(1e6, unit='1', lo=0.0, lo_open=True)

    def __post_init__(self) -> None:
        check_fields(self, 'plausibility')


#: Slack of the jump test on top of rate x elapsed time: rounding of the stamps and the
#: integration within one period (rad).
JUMP_SLACK = 1e-6


class StateGate:
    """Bounds and jumps of consecutive ``joint_states`` measurements of one source."""

    def __init__(self, params: PlausibilityParams) -> None:
        self.params = params
        self.last: tuple[int, Measurement] | None = None
        self.rejected = 0

    def check(self, t_ns: int, m: Measurement) -> str | None:
        """``None`` if ``m`` at ``t_ns`` is believable, else the reason it is not (counted);
        :meth:`commit` makes a believed state the reference for the next one."""
        reason = self._bounds(m) or self._jump(t_ns, m)
        if reason is not None:
            self.rejected += 1
        return reason

    def commit(self, t_ns: int, m: Measurement) -> None:
        self.last = (t_ns, m)

    def reset(self) -> None:
        """Forget the reference state (an explicit reset of the vehicle)."""
        self.last = None

    def _bounds(self, m: Measurement) -> str | None:
        p = self.params
        if not abs(m.tilt) <= p.tilt_max:
            return f'tilt {m.tilt:.4g} rad beyond plausibility.tilt_max = {p.tilt_max}'
        if not abs(m.tilt_rate) <= p.tilt_rate_max:
            return (f'tilt rate {m.tilt_rate:.4g} rad/s beyond plausibility.tilt_rate_max = '
                    f'{p.tilt_rate_max}')
        # Spelled out field by field (no getattr loop): this runs on every state of every node.
        if not (abs(m.wheel_vel_l) <= p.wheel_rate_max and abs(m.wheel_vel_r) <= p.wheel_rate_max
                and abs(m.wheel_pos_l) <= p.wheel_angle_max
                and abs(m.wheel_pos_r) <= p.wheel_angle_max
                and abs(m.effort_l) <= p.effort_max and abs(m.effort_r) <= p.effort_max):
            return self._bound_reason(m)
        return None

    def _bound_reason(self, m: Measurement) -> str | None:
        """The reason for the first wheel field beyond its bound (in field order)."""
        p = self.params
        for name, bound, what, unit in (
                ('wheel_vel_l', p.wheel_rate_max, 'wheel_rate_max', 'rad/s'),
                ('wheel_vel_r', p.wheel_rate_max, 'wheel_rate_max', 'rad/s'),
                ('wheel_pos_l', p.wheel_angle_max, 'wheel_angle_max', 'rad'),
                ('wheel_pos_r', p.wheel_angle_max, 'wheel_angle_max', 'rad'),
                ('effort_l', p.effort_max, 'effort_max', 'N*m'),
                ('effort_r', p.effort_max, 'effort_max', 'N*m')):
            v = getattr(m, name)
            if not abs(v) <= bound:
                return f'{name} {v:.4g} {unit} beyond plausibility.{what}'
        return None

    def _jump(self, t_ns: int, m: Measurement) -> str | None:
        if self.last is None:
            return None
        t0, m0 = self.last
        dt = (t_ns - t0) * 1e-9
        if dt <= 0.0:
            return None  # repeats and order are the stamp gate's business
        p = self.params
        return (motion_reason('tilt', m0.tilt, m0.tilt_rate, m.tilt, m.tilt_rate, dt,
                              p.tilt_rate_max, p.tilt_acc_max)
                or motion_reason('wheel_pos_l', m0.wheel_pos_l, m0.wheel_vel_l, m.wheel_pos_l,
                                 m.wheel_vel_l, dt, p.wheel_rate_max, p.wheel_acc_max)
                or motion_reason('wheel_pos_r', m0.wheel_pos_r, m0.wheel_vel_r, m.wheel_pos_r,
                                 m.wheel_vel_r, dt, p.wheel_rate_max, p.wheel_acc_max))


def motion_reason(name: str, x0: float, w0: float, x1: float, w1: float, dt: float,
                  rate_max: float, acc_max: float) -> str | None:
    """Why a position ``x0 -> x1`` with rates ``w0 -> w1`` over ``dt`` s is not a motion with
    ``|rate| <= rate_max`` and ``|acceleration| <= acc_max`` (None: it can be one)."""
    change = x1 - x0
    if not abs(change) <= rate_max * dt + JUMP_SLACK:
        return (f'{name} moved {abs(change):.4g} in {dt:.4g} s: faster than this vehicle can '
                f'({rate_max} per s)')
    if not abs(w1 - w0) <= acc_max * dt + JUMP_SLACK:
        return (f'the rate of {name} changed by {abs(w1 - w0):.4g} in {dt:.4g} s: beyond '
                f'the acceleration bound {acc_max}')
    expected = 0.5 * (w0 + w1) * dt
    if not abs(change - expected) <= 0.5 * acc_max * dt * dt + JUMP_SLACK:
        return (f'{name} moved {change:.6g} in {dt:.4g} s where its rates give '
                f'{expected:.6g}: not a motion of this vehicle')
    return None


def angle_pairs(names: Sequence[str]) -> list[tuple[str, int, int]]:
    """The (angle, rate) index pairs of a reference layout's field ``names`` (yaw and tilt)."""
    return [(a, names.index(a), names.index(r))
            for a, r in (('yaw_d', 'yaw_rate_d'), ('tilt_d', 'tilt_rate_d'))]


class ReferenceMotionGate:
    """The desired yaw and tilt of consecutive reference arrays must be a smooth motion.

    A generator integrates its outputs (the shaper and the AGICT step explicitly), so between
    two samples of one source ``yaw_d``/``tilt_d`` move by the mean of their rates times the
    elapsed time, give or take ``acc_max dt^2 / 2``; a copy of the real sample with a shifted
    angle is not. ``pairs`` are the (angle, rate) element indices of the array's layout.
    """

    def __init__(self, pairs: Sequence[tuple[str, int, int]],
                 params: PlausibilityParams) -> None:
        self.pairs = tuple(pairs)
        self.params = params
        self.last: tuple[int, Sequence[float]] | None = None

    def check(self, t_ns: int, values: Sequence[float]) -> str | None:
        """None if the sample can follow the last accepted one, else why not. One source
        sends each stamp once, in order: an earlier stamp, or a different sample under the
        last accepted stamp, comes from somebody else."""
        if self.last is None:
            return None
        t0, v0 = self.last
        if t_ns < t0:
            return f'stamp {t_ns * 1e-9:.9f} s is before the last accepted {t0 * 1e-9:.9f} s'
        if t_ns == t0:
            return None if tuple(values) == v0 else \
                'a different sample under an already accepted stamp'
        dt = (t_ns - t0) * 1e-9
        p = self.params
        for name, i_pos, i_rate in self.pairs:
            rate, acc = (p.tilt_rate_max, p.tilt_acc_max) if name.startswith('tilt') else \
                (p.yaw_rate_max, p.yaw_acc_max)
            reason = motion_reason(name, v0[i_pos], v0[i_rate], values[i_pos], values[i_rate],
                                   dt, rate, acc)
            if reason is not None:
                return reason
        return None

    def commit(self, t_ns: int, values: Sequence[float]) -> None:
        self.last = (t_ns, tuple(values))


class JointStateGate:
    """Both gates for one consumer of ``joint_states``: :meth:`admit` says whether to use it.

    A NEW stamp must pass the plausibility gate; a REPEAT is admitted only when it is the very
    state already accepted (lockstep republishes identical states: a different state under a
    known stamp comes from somebody else).
    """

    def __init__(self, horizon_ns: int, params: PlausibilityParams) -> None:
        self.stamps = StampGate(horizon_ns)
        self.states = StateGate(params)

    def admit(self, t_ns: int, m: Measurement, clock_ns: int = 0) -> str | None:
        """``None`` to use the state (new, or an identical repeat), else why not."""
        verdict = self.stamps.check(t_ns, clock_ns)
        if verdict is Stamp.PAST:
            return (f'stamp {t_ns * 1e-9:.9f} s is before the last accepted '
                    f'{self.stamps.last_ns * 1e-9:.9f} s (time never goes back within a run)')
        if verdict is Stamp.FUTURE:
            return (f'stamp {t_ns * 1e-9:.9f} s is more than '
                    f'{self.stamps.horizon_ns * 1e-9:g} s ahead')
        if verdict is Stamp.REPEAT:
            last = self.states.last
            if last is not None and last[1] != m:
                self.states.rejected += 1
                return 'a different state under an already accepted stamp'
            return None
        reason = self.states.check(t_ns, m)
        if reason is None:
            self.stamps.commit(t_ns)
            self.states.commit(t_ns, m)
        return reason

    @property
    def rejected(self) -> int:
        return self.stamps.rejected_past + self.stamps.rejected_future + self.states.rejected

    def reset(self) -> None:
        """An explicit reset of the vehicle (new run): forget stamps and the reference state."""
        self.stamps.reset()
        self.states.reset()


def reference_verdict(t_ns: int, values: Sequence[float], answered_ns: int | None,
                      latest_ns: int | None, params: PlausibilityParams) -> str | None:
    """Why a reference array stamped ``t_ns`` is not used (None: pair it with its state).

    A reference answers a state: its stamp is never before the last answer (a stamp equal to
    it is a repeat, which the pairer drops silently), nor more than ``stamp_horizon`` ahead of
    the newest state; and no element but the stamp is beyond ``reference_max``.
    """
    if answered_ns is not None and t_ns < answered_ns:
        return f'stamp {t_ns * 1e-9:.9f} s is before the last answer {answered_ns * 1e-9:.9f} s'
    if t_ns - (latest_ns or 0) > params.stamp_horizon * 1e9:
        return (f'stamp {t_ns * 1e-9:.9f} s is more than {params.stamp_horizon:g} s ahead of '
                'the newest state')
    return beyond_reference_max(values, params)


def beyond_reference_max(values: Sequence[float], params: PlausibilityParams) -> str | None:
    """Why a reference array's values are not believable (None: they are), the stamp apart."""
    bound = params.reference_max
    rest = values[1:]
    if max(map(abs, rest), default=0.0) <= bound and math.isfinite(sum(rest)):
        return None  # the common case at C speed; a NaN makes the sum NaN
    for i, v in enumerate(rest, start=1):
        if not abs(v) <= bound:
            return f'element {i} = {v:.4g} beyond plausibility.reference_max = {bound:g}'
    return None
