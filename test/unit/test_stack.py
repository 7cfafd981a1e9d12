"""One-step cores of the nodes (:mod:`wip_control.core.stack`): the flattened reference, the
agreement of the cores' named tuples with the wire layouts (the checks that used to be
import-time asserts), and the supervised outputs."""

import dataclasses
import math

import numpy as np
import pytest

from wip_control.core.adaptive import reference_floats
from wip_control.core.config import AdaptiveConfig, BaselineConfig, ReferenceConfig
from wip_control.core.reference_model import ReferenceSample
from wip_control.core.safety import SafetyParams
from wip_control.core.stack import (
    AdaptiveTorqueController,
    BaselineTorqueController,
    REFERENCE_ARRAY_SIZE,
    reference_floats_from_array,
    reference_from_array,
    reference_to_array,
    ReferenceGenerator,
    TorqueOutput,
    TrajectorySample,
)
from wip_control.wire.layouts import (
    CONTROLLER_STATE_LAYOUT,
    REFERENCE_MODEL_LAYOUT,
    TILT_REFERENCE_LAYOUT,
)
from wip_sim.kinematics import Geometry, measure, wheel_torques_from_generalized
from wip_sim.model import STATE_SIZE, TILT


def distinct_sample() -> ReferenceSample:
    """Every element a different number, so a misplaced element cannot go unnoticed."""
    k = iter(range(1, 100))

    def arr(*shape):
        return np.array([float(next(k)) for _ in range(int(np.prod(shape)))]).reshape(shape)
    return ReferenceSample(arr(2), arr(2), arr(2), arr(2, 2), arr(2, 2), arr(2, 2), arr(2, 2),
                           arr(2), arr(2))


def test_core_tuples_name_the_wire_layout_fields_in_order():
    assert TrajectorySample._fields == TILT_REFERENCE_LAYOUT.names
    assert TorqueOutput._fields == CONTROLLER_STATE_LAYOUT.names
    assert REFERENCE_ARRAY_SIZE == len(REFERENCE_MODEL_LAYOUT)


def test_reference_array_puts_each_element_where_the_layout_names_it():
    ref = distinct_sample()
    a = reference_to_array(0.25, ref)
    lay = REFERENCE_MODEL_LAYOUT
    assert a[lay.index('stamp')] == 0.25
    assert a[lay.index('yaw_d')] == ref.xi_d[0] and a[lay.index('tilt_d')] == ref.xi_d[1]
    assert a[lay.index('tilt_acc_d')] == ref.xi_d_ddot[1]
    assert a[lay.index('M_d_01')] == ref.M_d[0, 1] and a[lay.index('K_r_10')] == ref.K_r[1, 0]
    assert a[lay.index('C_d_dot_11')] == ref.C_d_dot[1, 1]
    assert a[lay.index('F_eta_tilt')] == ref.F_eta[1] and a[lay.index('eta_yaw')] == ref.eta[0]


def test_reference_array_round_trips_exactly():
    ref = distinct_sample()
    stamp, back = reference_from_array(reference_to_array(1.5, ref))
    assert stamp == 1.5
    for name in ReferenceSample._fields:
        np.testing.assert_array_equal(getattr(back, name), getattr(ref, name))


def test_reference_floats_from_the_array_are_those_of_the_sample():
    """The controller node's path (floats straight from the wire array) reads the same values
    as the in-process path (arrays of a ReferenceSample), so the adaptive law gets equal
    inputs either way."""
    ref = distinct_sample()
    floats = reference_floats_from_array(reference_to_array(0.5, ref))
    assert floats == reference_floats(ref)
    assert (floats.r1, floats.rdd0, floats.m01, floats.k10, floats.d11, floats.eta1) == \
        (ref.xi_d[1], ref.xi_d_ddot[0], ref.M_d[0, 1], ref.K_r[1, 0], ref.C_d_dot[1, 1],
         ref.eta[1])
    with pytest.raises(ValueError, match='27'):
        reference_floats_from_array([0.0] * 28)


def test_reference_array_of_the_wrong_size_is_rejected():
    with pytest.raises(ValueError, match='27'):
        reference_from_array([0.0] * 26)


def trajectory(t: float = 0.0, **kw) -> TrajectorySample:
    values = dict.fromkeys(TrajectorySample._fields, 0.0)
    values.update(stamp=t, **kw)
    return TrajectorySample(**values)


def state(tilt: float = 0.02) -> np.ndarray:
    x = np.zeros(STATE_SIZE)
    x[TILT] = tilt
    return x


def test_baseline_output_is_the_law_mapped_to_wheels_with_no_adaptive_internals():
    cfg = BaselineConfig()
    core = BaselineTorqueController(cfg)
    out = core.step(0.0, measure(state(), 0.0, 0.0, cfg.geometry), trajectory(yaw_d=0.1))
    assert all(math.isnan(getattr(out, f)) for f in ('z_yaw', 'w_bar_tilt', 'theta_hat_3'))
    assert (out.tau_left, out.tau_right) == pytest.approx(
        wheel_torques_from_generalized(out.tau1, out.tau2, cfg.geometry), rel=1e-12)
    assert out.fault == 0.0 and out.saturated == 0.0


def test_adaptive_output_is_the_law_mapped_to_wheels():
    cfg = AdaptiveConfig()
    ref = ReferenceGenerator(ReferenceConfig()).step(trajectory(yaw_d=0.1))
    core = AdaptiveTorqueController(cfg)
    out = core.step(0.0, measure(state(), 0.0, 0.0, cfg.geometry), ref)
    assert all(math.isfinite(v) for v in out)
    assert (out.tau_left, out.tau_right) == pytest.approx(
        wheel_torques_from_generalized(out.tau1, out.tau2, cfg.geometry), rel=1e-12)
    assert [out.theta_hat_0, out.theta_hat_1, out.theta_hat_2, out.theta_hat_3] == \
        pytest.approx(list(cfg.adaptive.theta0))


def test_outputs_are_supervised_saturation_and_tilt_fault():
    cfg = BaselineConfig(safety=SafetyParams(torque_limit=0.5, tilt_limit=0.3),
                         geometry=Geometry())
    core = BaselineTorqueController(cfg)
    meas = measure(state(0.1), 0.0, 0.0, cfg.geometry)
    out = core.step(0.0, meas, trajectory(yaw_d=2.0))  # a large error: saturates
    assert out.saturated == 1.0 and max(abs(out.tau_left), abs(out.tau_right)) == 0.5
    out = core.step(0.001, measure(state(0.31), 0.0, 0.0, cfg.geometry), trajectory(0.001))
    assert out.fault == 1.0 and (out.tau_left, out.tau_right) == (0.0, 0.0)
    # the latch holds when the tilt is back, as the supervisor documents
    out = core.step(0.002, meas, trajectory(0.002))
    assert out.fault == 1.0


def test_set_gains_swaps_the_law_of_the_baseline():
    cfg = BaselineConfig()
    core = BaselineTorqueController(cfg)
    meas = measure(state(), 0.0, 0.0, cfg.geometry)
    before = core.step(0.0, meas, trajectory(yaw_d=0.1))
    core.set_gains(dataclasses.replace(cfg.baseline, k12=2.0 * cfg.baseline.k12))  # yaw error
    after = core.step(0.0, meas, trajectory(yaw_d=0.1))
    assert after.tau1 - before.tau1 == pytest.approx(cfg.baseline.k12 * 0.1)  # -k12 (0 - 0.1)


@pytest.mark.parametrize('mode,after', [('finite', 'restart'), ('finite', 'zero'),
                                        ('finite', 'algebraic'), ('receding', 'restart'),
                                        ('algebraic', 'restart')])
def test_the_nodes_flat_reference_is_the_flattened_sample_value_for_value(mode, after):
    """``step_array`` (the node's path, no arrays built) == ``reference_to_array(step)``,
    exactly, before, inside and after the horizon (gains interpolated, restarted, constant)."""
    cfg = ReferenceConfig()
    cfg = dataclasses.replace(cfg, lqr=dataclasses.replace(cfg.lqr, horizon_mode=mode,
                                                           after_tf=after))
    gen = ReferenceGenerator(cfg)
    rng = np.random.default_rng(12)
    tf = cfg.lqr.tf
    for t in [-0.5, 0.0, 1e-3, 0.37, tf / 2, tf - 1e-9, tf, tf + 0.123, 2.5 * tf]:
        y = rng.normal(size=6)
        traj = trajectory(float(t), yaw_d=y[0], tilt_d=y[1], yaw_rate_d=y[2],
                          tilt_rate_d=y[3], yaw_acc_d=y[4], tilt_acc_d=y[5])
        flat = gen.step_array(traj)
        assert flat == reference_to_array(traj.stamp, gen.step(traj)), t
        assert len(flat) == REFERENCE_ARRAY_SIZE and all(type(v) is float for v in flat)
