"""``adaptive_controller`` and ``baseline_controller``: wheel torques from state and reference.

Both subscribe ``joint_states``; the adaptive controller pairs each state with the
``reference_model`` sample of the same stamp, the baseline (the Section VI model-based law) with
the ``tilt_reference`` sample. Each pair gives one ``wheel_torque_cmd`` ``[stamp, tau_left,
tau_right]`` (N*m, saturated at ``safety.torque_limit``) and one ``controller_state``. The
arithmetic is :class:`wip_control.core.stack.AdaptiveTorqueController` /
:class:`~wip_control.core.stack.BaselineTorqueController` (control law, wheel mapping,
supervision).

Supervision on top of the core's saturation and tilt fault (latched until ``~/reset_fault``):
a stale ``joint_states`` or reference gives ERROR and no torque (the plant's drives hold, then
balance), a lockstep wait only warns,
the plant's ``finished`` on ``/diagnostics`` ends the run (rules and reasons:
:class:`wip_control.core.watchdog.InputWatchdog`). Each ``joint_states`` must pass the time
and plausibility gates (:class:`wip_control.core.gates.JointStateGate`: stamps advance, no
restart on time going back, no state this vehicle cannot be in); states pair with references
by stamp, a repeated stamp gets the identical answer again
(:class:`wip_control.core.pairing.StampPairer`). Another publisher on an input topic is
reported (WARN). The FAULT on ``/diagnostics`` is the supervisor's latch itself, so it always
agrees with the torque sent.

The same wheel torques also go out bare on ``effort_commands`` (node parameter, default
``effort_controller/commands``, i.e. ``/wip/effort_controller/commands``; empty: off):
``[tau_left, tau_right]`` with no layout, as a ros2_control
``effort_controllers/JointGroupEffortController`` with ``joints: [left_wheel_joint,
right_wheel_joint]`` takes on its ``~/commands`` (a real robot's or a Gazebo model's wheel
efforts). The stamped ``wheel_torque_cmd`` stays what the plant applies.

Gains (``adaptive.*`` except ``theta0``; ``baseline`` gains and ``model_error``) and
``safety.*`` may change at run time; they are validated and applied with ``set_gains``.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from wip_control.core.config import AdaptiveConfig, BaselineConfig
from wip_control.core.counters import STALE_INPUTS
from wip_control.core.gates import (
    angle_pairs,
    JointStateGate,
    reference_verdict,
    ReferenceMotionGate,
)
from wip_control.core.pairing import Arrival, Pair, StampPairer
from wip_control.core.stack import (
    AdaptiveTorqueController,
    BaselineTorqueController,
    reference_floats_from_array,
    TrajectorySample,
)
from wip_control.core.watchdog import InputWatchdog, WatchAction
from wip_control.ros import codecs, diagnostics, errors, qos, spin
from wip_control.ros.node import StackNode
from wip_control.ros.params import extra_spec
from wip_control.wire.layouts import (
    CONTROLLER_STATE,
    CONTROLLER_STATE_LAYOUT,
    DIAGNOSTICS,
    JOINT_STATES,
    REFERENCE_MODEL,
    REFERENCE_MODEL_LAYOUT,
    TILT_REFERENCE,
    TILT_REFERENCE_LAYOUT,
    WHEEL_TORQUE_CMD,
    WHEEL_TORQUE_LAYOUT,
)
from wip_sim.kinematics import Measurement
from wip_sim.simulator import ns_to_s, s_to_ns

PLANT_NODE = 'plant'  # the node whose 'finished' diagnostics ends the run (same namespace)

ADAPTIVE_WRITABLE = ('adaptive.K', 'adaptive.gamma_theta', 'adaptive.gamma_z',
                     'adaptive.switching', 'adaptive.boundary_width', 'adaptive.theta_deadzone',
                     'adaptive.theta_leakage', 'adaptive.theta_max', 'safety.')
BASELINE_WRITABLE = ('baseline.k11', 'baseline.k12', 'baseline.k31', 'baseline.k32',
                     'baseline.model_error', 'baseline.compensate_disturbance', 'safety.')
#: The published torque, controller-state and bare effort bytes of one stamp.
Answer = tuple[bytes, bytes, bytes]
EFFORT_COMMANDS = 'effort_controller/commands'
EXTRA = (
    extra_spec('effort_commands', EFFORT_COMMANDS, 'topic of the bare [tau_left, tau_right] '
               'wheel efforts for a ros2_control JointGroupEffortController (relative names in '
               'the namespace); empty: not published'),
)


class ControllerNode(StackNode):
    """A torque controller node; ``kind`` is ``'adaptive'`` or ``'baseline'``."""

    def __init__(self, kind: str, **kwargs: Any) -> None:
        if kind not in ('adaptive', 'baseline'):
            raise ValueError(f'kind must be adaptive or baseline, got {kind!r}')
        self.kind = kind
        adaptive = kind == 'adaptive'
        super().__init__(f'{kind}_controller', AdaptiveConfig if adaptive else BaselineConfig,
                         writable=ADAPTIVE_WRITABLE if adaptive else BASELINE_WRITABLE,
                         extra=EXTRA, **kwargs)
        self.core = self._make_core()
        self.ref_topic = REFERENCE_MODEL if adaptive else TILT_REFERENCE
        self._joints = codecs.JointStateCodec()
        self._ref = codecs.ArrayCodec(REFERENCE_MODEL_LAYOUT if adaptive
                                      else TILT_REFERENCE_LAYOUT)
        self._torque = codecs.ArrayCodec(WHEEL_TORQUE_LAYOUT)
        self._cstate = codecs.ArrayCodec(CONTROLLER_STATE_LAYOUT)
        self.torque_pub = self.create_publisher(Float64MultiArray, WHEEL_TORQUE_CMD,
                                                qos.STATE_PUB_QOS)
        self.state_pub = self.create_publisher(Float64MultiArray, CONTROLLER_STATE,
                                               qos.STATE_PUB_QOS)
        effort_topic = str(self.params.value('effort_commands')).strip()
        self._effort = codecs.BareArrayCodec(2)
        self.effort_pub = None
        if effort_topic:
            try:
                self.effort_pub = self.create_publisher(Float64MultiArray, effort_topic,
                                                        qos.STATE_PUB_QOS)
            except Exception as exc:  # rclpy's invalid-name exceptions have no common base
                raise errors.StartupError(f'{self.get_fully_qualified_name()}: '
                                          f'effort_commands {effort_topic!r} is not a valid '
                                          f'topic name: {exc}') from None
        self.state_sub = self.single_source(self.create_subscription(
            JointState, JOINT_STATES, self._on_state, qos.STATE_QOS, raw=True))
        self.ref_sub = self.single_source(self.create_subscription(
            Float64MultiArray, self.ref_topic, self._on_ref, qos.STATE_QOS, raw=True))
        self.gate = JointStateGate(s_to_ns(self.cfg.plausibility.stamp_horizon),
                                   self.cfg.plausibility)
        ref_layout = REFERENCE_MODEL_LAYOUT if adaptive else TILT_REFERENCE_LAYOUT
        self.ref_motion = ReferenceMotionGate(angle_pairs(ref_layout.names),
                                              self.cfg.plausibility)
        self.create_service(Trigger, '~/reset_fault', self._on_reset_fault)
        self.offer_reset(self._reset)
        # The plant reports the end of its run on /diagnostics ('finished'): after that, no
        # state is expected and its absence is not a stale input.
        self.plant_name = f'{self.get_namespace().rstrip("/")}/{PLANT_NODE}'
        self.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_diagnostics,
                                 qos.DIAGNOSTICS_QOS)
        self.pairer: StampPairer[Measurement, tuple[float, ...], Answer] = StampPairer()
        self.watch = InputWatchdog(self.cfg.safety.state_timeout, JOINT_STATES, self.ref_topic,
                                   time.monotonic())
        self.fault_logged = False
        self.saturated = 0
        self.watchdog = self.every(self.cfg.safety.state_timeout / 4.0, self._watchdog)
        self.get_logger().info(f'configuration:\n{self.params.describe()}')

    def _make_core(self) -> AdaptiveTorqueController | BaselineTorqueController:
        if self.kind == 'adaptive':
            return AdaptiveTorqueController(self.cfg)
        return BaselineTorqueController(self.cfg)

    def on_config_change(self, cfg: Any, changed: list[str]) -> None:
        self.cfg = cfg
        self.core.cfg = cfg
        self.core.set_gains(cfg.adaptive if self.kind == 'adaptive' else cfg.baseline)
        self.core.supervisor.params = cfg.safety
        self.watch.timeout = cfg.safety.state_timeout
        self.watchdog.reset(cfg.safety.state_timeout / 4.0)

    def ready(self) -> bool:
        return self.state_sub.get_publisher_count() > 0 and \
            self.ref_sub.get_publisher_count() > 0 and \
            self.torque_pub.get_subscription_count() > 0

    def _reset(self) -> str:
        """``~/reset``: a fresh core (adaptive estimates, fault latch), gates, pairing and
        input watchdog, as at start; gains stay as set."""
        self.core = self._make_core()
        self.gate = JointStateGate(s_to_ns(self.cfg.plausibility.stamp_horizon),
                                   self.cfg.plausibility)
        self.ref_motion = ReferenceMotionGate(self.ref_motion.pairs, self.cfg.plausibility)
        self.pairer = StampPairer()
        self.watch = InputWatchdog(self.cfg.safety.state_timeout, JOINT_STATES, self.ref_topic,
                                   time.monotonic())
        self.fault_logged = False
        return 'adaptive state, fault latch, gates and pairing restart from the next state'

    def _on_reset_fault(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        was = self.core.supervisor.fault
        self.core.supervisor.reset()
        response.success = True
        response.message = 'fault cleared' if was else 'no fault was latched'
        self.fault_logged = False
        self.get_logger().info(response.message)
        self.diagnostics_changed()
        return response

    # -- inputs --
    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == self.plant_name:
                finished = diagnostics.status_values(status).get('finished') == 'true'
                if self.watch.set_run_finished(finished):
                    self.diagnostics_changed()

    def _on_state(self, buf: bytes) -> None:
        decoded = self.decode_or_reject(self._joints.decode, buf, JOINT_STATES)
        if decoded is None or not self.admit_state(self.gate, *decoded, JOINT_STATES):
            return
        self.watch.state_arrived(time.monotonic())
        got = self.pairer.offer_state(*decoded)
        if got.arrival is Arrival.REPEAT:  # a republished state: answer it again, identically
            self._publish(got.answer)
            return
        if got.pair is not None:
            self._compute(got.pair)

    def _on_ref(self, buf: bytes) -> None:
        values = self.decode_or_reject(self._ref.decode, buf, self.ref_topic)
        if values is None:
            return
        t_ns = codecs.stamp_ns_of(values)
        reason = reference_verdict(t_ns, values, self.pairer.answered_ns, self.pairer.latest_ns,
                                   self.cfg.plausibility)
        if reason is None and t_ns != self.pairer.answered_ns:  # a repeat is the pairer's
            reason = self.ref_motion.check(t_ns, values)
        if reason is not None:
            self.reject(self.ref_topic, reason)
            return
        if t_ns != self.pairer.answered_ns:
            self.ref_motion.commit(t_ns, values)
        pair = self.pairer.offer_reference(t_ns, values)
        if pair is not None:
            self._compute(pair)

    def _publish(self, answer: Answer) -> None:
        self.torque_pub.publish(answer[0])
        self._publish_rest(answer)

    def _publish_rest(self, answer: Answer) -> None:
        """What follows the torque: ``controller_state`` and the bare efforts."""
        self.state_pub.publish(answer[1])
        if self.effort_pub is not None:
            self.effort_pub.publish(answer[2])

    def _compute(self, pair: Pair[Measurement, tuple[float, ...]]) -> None:
        t, meas, ref = ns_to_s(pair.stamp_ns), pair.state, pair.reference
        if self.kind == 'adaptive':
            out = self.core.step(t, meas, reference_floats_from_array(ref))
        else:
            out = self.core.step(t, meas, TrajectorySample(*ref))
        torque = self._torque.encode((out.stamp, out.tau_left, out.tau_right))
        self.torque_pub.publish(torque)  # the plant waits for it: first, before the rest
        answer = (torque, self._cstate.encode(out), self._effort.encode((out.tau_left,
                                                                          out.tau_right)))
        self._publish_rest(answer)
        self.pairer.answered(pair.stamp_ns, answer)
        was_stale = self.watch.answered(time.monotonic())
        if out.saturated:
            self.saturated += 1
        if was_stale is not None:
            self.get_logger().info(f'inputs fresh again after stale {was_stale}')
            self.diagnostics_changed()
        if out.fault and not self.fault_logged:
            self.fault_logged = True
            self.get_logger().error(f'FAULT: |tilt| = {abs(meas.tilt):.3f} rad beyond '
                                    f'safety.tilt_limit = {self.cfg.safety.tilt_limit} rad; '
                                    'zero torque until ~/reset_fault')
            self.diagnostics_changed()

    # -- supervision --
    def _watchdog(self, late: float) -> None:
        decision = self.watch.check(time.monotonic(), self.pairer.latest_ns,
                                    self.pairer.answered_ns, len(self.pairer.states))
        if decision.action is WatchAction.WAIT:
            self.warn_throttled('wait', f'waiting {decision.waited:.2f} s for {self.ref_topic} '
                                f'stamped {ns_to_s(decision.stamp_ns):.6f}')
        if decision.action is not WatchAction.STALE:
            return
        if decision.newly_stale:
            self.counters[STALE_INPUTS] += 1
            self.get_logger().error(f'{decision.stale} stale (no fresh input for '
                                    f'{self.watch.timeout} s): no torque until it is fresh '
                                    "(the plant's drives take over)")
            self.diagnostics_changed()

    def status(self) -> tuple[int, str, dict[str, Any]]:
        stale = self.watch.stale
        fault = self.core.supervisor.fault  # the latch that decides the torque sent
        values = {'fault': fault, 'saturated_steps': self.saturated,
                  'stale_input': stale or ''}
        if fault:
            return diagnostics.ERROR, 'FAULT: tilt beyond safety.tilt_limit, zero torque ' \
                '(call ~/reset_fault)', values
        if stale is not None:
            return diagnostics.ERROR, f'{stale} stale: no torque (the drives take over)', values
        if self.pairer.latest_ns is None:
            return diagnostics.OK, 'waiting for joint_states', values
        if self.watch.run_finished:
            return diagnostics.OK, 'run finished (plant reports finished)', values
        return diagnostics.OK, 'running', values


def main_adaptive(args: list[str] | None = None) -> int:
    return spin.node_main(lambda: ControllerNode('adaptive'), args)


def main_baseline(args: list[str] | None = None) -> int:
    return spin.node_main(lambda: ControllerNode('baseline'), args)


if __name__ == '__main__':
    sys.exit(main_baseline() if 'baseline' in sys.argv[1:2] else main_adaptive())
