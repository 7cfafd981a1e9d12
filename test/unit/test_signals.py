"""The one messages -> signals assembler: the core row (:mod:`wip_control.core.signals`) and
the wire assembler (:mod:`wip_control.wire.signals`), pure (arrays serialized by the pure
walker's encoder, no rclpy)."""

from __future__ import annotations

from dataclasses import replace
import math

import numpy as np
import pytest

from wip_control.core.closed_loop import run_sampled
from wip_control.core.config import load_config, packaged_config
from wip_control.core.signals import plant_state, SignalRow, SIGNALS, step_signals
from wip_control.core.stack import (
    AdaptiveTorqueController,
    ReferenceGenerator,
    TorqueOutput,
    TrajectoryGenerator,
    TrajectorySample,
)
from wip_control.wire import cdr
from wip_control.wire.layouts import (
    CONTROLLER_STATE,
    CONTROLLER_STATE_LAYOUT,
    JOINT_STATES,
    ODOM,
    TILT_REFERENCE,
    TILT_REFERENCE_LAYOUT,
)
from wip_control.wire.signals import OdomSample, SignalAssembler, stamp_ns, yaw_from_quaternion
from wip_sim.kinematics import body_state, Geometry, Measurement
from wip_sim.model import STATE_NAMES
from wip_sim.simulator import Simulator

GEOMETRY = Geometry(R=0.5, d=1.0)


def test_signal_names_are_the_run_signals_in_their_order():
    assert SIGNALS == ('t',) + STATE_NAMES + (
        'yaw_d', 'yaw_rate_d', 'tilt_d', 'tilt_rate_d', 'tilt_acc_d', 'x_d', 'v_d', 'x_r',
        'v_r', 'w_norm', 'z_yaw', 'z_tilt', 'theta_hat_0', 'theta_hat_1', 'theta_hat_2',
        'theta_hat_3', 'tau1', 'tau2', 'tau_left', 'tau_right', 'cmd_v', 'cmd_omega')


def _traj(t: float, k: int = 0) -> TrajectorySample:
    return TrajectorySample._make([t] + [100.0 * k + i + 0.5 for i in range(1, 18)])


def _out(t: float, k: int = 0) -> TorqueOutput:
    return TorqueOutput._make([t] + [-100.0 * k - i - 0.25 for i in range(1, 17)])


def test_step_row_takes_every_signal_from_the_field_of_the_same_name():
    body, x, y = plant_state([float(i + 1) for i in range(len(STATE_NAMES))])
    row = step_signals(0.5, body, x, y, _traj(0.5), _out(0.5))
    assert row.t == 0.5
    for name in STATE_NAMES:
        assert getattr(row, name) == STATE_NAMES.index(name) + 1.0, name
    traj, out = _traj(0.5), _out(0.5)
    for name in SIGNALS[len(STATE_NAMES) + 1:]:
        source = traj if name in TrajectorySample._fields else out
        assert getattr(row, name) == getattr(source, name), name


def _meas(k: int) -> Measurement:
    return Measurement(0.1 * k, 0.3 * k, 1.0 + k, -1.0 - k, 0.01 * k, -0.02 * k, 0.5, -0.5)


def _arrays(t: float, k: int) -> tuple[bytes, bytes]:
    return (cdr.encode(TILT_REFERENCE_LAYOUT.labels, _traj(t, k)),
            cdr.encode(CONTROLLER_STATE_LAYOUT.labels, _out(t, k)))


def _clean_run(n: int = 5) -> SignalAssembler:
    asm = SignalAssembler(GEOMETRY)
    for k in range(n):
        t_ns = k * 2_000_000
        asm.add_joint_state(t_ns, _meas(k))
        asm.add_odom(t_ns, OdomSample(k + 0.5, -k - 0.5, 0.0, 0.0, 0.0))
        tr, cs = _arrays(t_ns / 1e9, k)
        assert asm.add_array(TILT_REFERENCE, tr) and asm.add_array(CONTROLLER_STATE, cs)
    return asm


def test_assembler_joins_by_stamp_into_the_core_rows():
    steps = _clean_run().result()
    assert steps.t_ns.tolist() == [k * 2_000_000 for k in range(5)]
    assert steps.incomplete == 0 and not any(steps.rejected.values())
    for k in range(5):
        t = k * 0.002
        expected = step_signals(t, body_state(_meas(k), GEOMETRY), k + 0.5, -k - 0.5,
                                _traj(t, k), _out(t, k))
        assert SignalRow._make(steps.signals[n][k] for n in SIGNALS) == expected
    assert steps.torque[:, 1].tolist() == [_out(0, k).tau_left for k in range(5)]
    assert steps.joints.shape == (5, 8) and steps.odom.shape == (5, 5)


def test_nan_stamped_and_malformed_messages_are_counted_not_raised():
    asm = _clean_run()
    good_tr, good_cs = _arrays(0.002, 1)
    bad = [
        cdr.encode(TILT_REFERENCE_LAYOUT.labels, [math.nan] + list(_traj(0, 9))[1:]),
        cdr.encode(TILT_REFERENCE_LAYOUT.labels, [math.inf] + list(_traj(0, 9))[1:]),
        cdr.encode(TILT_REFERENCE_LAYOUT.labels, [1e300] + list(_traj(0, 9))[1:]),
        good_tr[:-3],                                               # truncated
        b'\x00\x01\x00\x00' + bytes(range(40)),                     # garbage
        cdr.encode(CONTROLLER_STATE_LAYOUT.labels, _out(0.002, 9)),  # another layout
        cdr.encode(TILT_REFERENCE_LAYOUT.labels[:-1], _traj(0.002, 9)[:-1]),  # short
        b'',
    ]
    for buf in bad:
        assert asm.add_array(TILT_REFERENCE, buf) is False
    assert asm.add_values(CONTROLLER_STATE, ()) is False
    # A later duplicate of a stamp does not replace the first message.
    assert asm.add_array(TILT_REFERENCE, _arrays(0.002, 9)[0])
    asm.add_joint_state(10 * 2_000_000, _meas(10))  # a state nothing answered
    steps = asm.result()
    assert steps.rejected == {JOINT_STATES: 0, ODOM: 0, TILT_REFERENCE: len(bad),
                              CONTROLLER_STATE: 1}
    assert steps.incomplete == 1
    clean = _clean_run().result()
    for name in SIGNALS:
        assert np.array_equal(steps.signals[name], clean.signals[name]), name


def test_a_run_without_odometry_keeps_its_steps_with_nan_position():
    asm = SignalAssembler(GEOMETRY, odom=False)
    tr, cs = _arrays(0.0, 0)
    asm.add_joint_state(0, _meas(0))
    asm.add_array(TILT_REFERENCE, tr)
    asm.add_array(CONTROLLER_STATE, cs)
    steps = asm.result()
    assert steps.t_ns.tolist() == [0]
    assert math.isnan(steps.signals['x'][0]) and math.isnan(steps.signals['y'][0])
    assert SignalAssembler(GEOMETRY).result().signals['t'].shape == (0,)


def test_stamps_and_heading_helpers():
    assert stamp_ns(0.002) == 2_000_000 and stamp_ns(-0.0) == 0
    assert stamp_ns(math.nan) is None and stamp_ns(1e300) is None
    half = 0.5 * -3.0
    assert yaw_from_quaternion(0.0, 0.0, math.sin(half), math.cos(half)) == \
        pytest.approx(-3.0, abs=1e-15)


def test_in_process_loop_through_the_wire_assembler_equals_run_sampled():
    """The stack cores stepped as in ``run_sampled``, their outputs serialized as the nodes'
    arrays and re-assembled from the 'messages': the signals equal ``run_sampled``'s, bit
    for bit except yaw, s, omega, v (rebuilt from the wheel angles: two roundings, so 1e-12
    absolute is ~1e4 times the rounding and far below anything physical)."""
    cfg = load_config(packaged_config('paper.yaml'))
    duration = 0.2
    ref = run_sampled(cfg, 'adaptive', duration=duration)
    p = cfg.plant
    sim = Simulator(p.vehicle, p.disturbance, p.initial, replace(p.sim, duration=duration))
    traj = TrajectoryGenerator(cfg.trajectory_generator)
    ref_gen = ReferenceGenerator(cfg.reference_model)
    ctrl = AdaptiveTorqueController(cfg.adaptive_controller)
    geometry = Geometry(R=p.vehicle.R, d=p.vehicle.d)
    asm = SignalAssembler(geometry)
    for k in range(sim.sim.steps + 1):
        t, meas, x = sim.t, sim.measurement(), sim.state
        v_cmd, w_cmd = cfg.command.profile(t)
        ts = traj.step(t, meas, v_cmd, w_cmd, False)
        out = ctrl.step(t, meas, ref_gen.step(ts))
        t_ns = sim.t_ns
        asm.add_joint_state(t_ns, meas)
        asm.add_odom(t_ns, OdomSample(x[6], x[7], x[0], x[4], x[3]))
        asm.add_array(TILT_REFERENCE, cdr.encode(TILT_REFERENCE_LAYOUT.labels, ts))
        asm.add_array(CONTROLLER_STATE, cdr.encode(CONTROLLER_STATE_LAYOUT.labels, out))
        if k < sim.sim.steps:
            sim.step(out.tau_left, out.tau_right)
    steps = asm.result()
    assert len(steps.t_ns) == len(ref.signals['t']) == sim.sim.steps + 1
    for name in SIGNALS:
        if name in ('yaw', 's', 'omega', 'v'):
            np.testing.assert_allclose(steps.signals[name], ref.signals[name], rtol=0,
                                       atol=1e-12)
        else:
            assert np.array_equal(steps.signals[name], ref.signals[name]), name
