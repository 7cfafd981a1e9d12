"""``adaptive_controller`` and ``baseline_controller``: wheel torques from state and reference.

Both subscribe ``joint_states``; the adaptive controller pairs each state with the
``reference_model`` sample of the same stamp, the baseline (the Section VI model-based law) with
the ``tilt_reference`` sample. Each pair gives one ``wheel_torque_cmd`` ``[stamp, tau_left,
tau_right]`` (N*m, saturated at ``safety.torque_limit``) and one ``controller_state``. The
arithmetic is :class:`wip_control.core.stack.AdaptiveTorqueController` /
:class:`~wip_control.core.stack.BaselineTorqueController` (control law, wheel mapping,
supervision).

Supervision on top of the core's saturation and tilt fault (latched until ``~/reset_fault``):

* stale state: no ``joint_states`` for ``safety.state_timeout`` (wall) after the last one was
  answered -> ERROR and zero torque, repeated while stale as long as a ``joint_states``
  publisher is still matched (a hung or killed plant; a plant that ended its run and left the
  graph cleanly gets no zero-torque stream); once the plant reports ``finished`` on
  ``/diagnostics`` and every state was answered, silence is the end of the run, not a stale
  input (so a recorded run holds exactly one torque per step);
* stale reference: states keep arriving but no torque was computed for ``safety.state_timeout``
  (no matching reference) -> zero torque and ERROR. When only the newest state waits (lockstep:
  the plant waits for this very answer) it only warns, so a slow moment on a busy machine never
  changes a lockstep run.

Gains (``adaptive.*`` except ``theta0``; ``baseline`` gains and ``model_error``) and
``safety.*`` may change at run time; they are validated and applied with ``set_gains``.
"""

from __future__ import annotations

from collections import OrderedDict
import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from wip_control.core.config import AdaptiveConfig, BaselineConfig
from wip_control.core.stack import (
    AdaptiveTorqueController,
    BaselineTorqueController,
    reference_from_array,
    TrajectorySample,
)
from wip_control.ros import codecs, diagnostics, errors, qos, spin
from wip_control.ros.node import StackNode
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
from wip_sim.simulator import ns_to_s

PENDING_MAX = 64  # unanswered states / early references kept for pairing
PLANT_NODE = 'plant'  # the node whose 'finished' diagnostics ends the run (same namespace)

ADAPTIVE_WRITABLE = ('adaptive.K', 'adaptive.gamma_theta', 'adaptive.gamma_z',
                     'adaptive.switching', 'adaptive.boundary_width', 'adaptive.theta_deadzone',
                     'adaptive.theta_leakage', 'adaptive.theta_max', 'safety.')
BASELINE_WRITABLE = ('baseline.k11', 'baseline.k12', 'baseline.k31', 'baseline.k32',
                     'baseline.model_error', 'baseline.compensate_disturbance', 'safety.')


class ControllerNode(StackNode):
    """A torque controller node; ``kind`` is ``'adaptive'`` or ``'baseline'``."""

    def __init__(self, kind: str, **kwargs: Any) -> None:
        if kind not in ('adaptive', 'baseline'):
            raise ValueError(f'kind must be adaptive or baseline, got {kind!r}')
        self.kind = kind
        adaptive = kind == 'adaptive'
        super().__init__(f'{kind}_controller', AdaptiveConfig if adaptive else BaselineConfig,
                         writable=ADAPTIVE_WRITABLE if adaptive else BASELINE_WRITABLE,
                         **kwargs)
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
        self.state_sub = self.create_subscription(JointState, JOINT_STATES, self._on_state,
                                                  qos.STATE_QOS, raw=True)
        self.ref_sub = self.create_subscription(Float64MultiArray, self.ref_topic, self._on_ref,
                                                qos.STATE_QOS, raw=True)
        self.create_service(Trigger, '~/reset_fault', self._on_reset_fault)
        # The plant reports the end of its run on /diagnostics ('finished'): after that, no
        # state is expected and its absence is not a stale input.
        self.plant_name = f'{self.get_namespace().rstrip("/")}/{PLANT_NODE}'
        self.run_finished = False
        self.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_diagnostics,
                                 qos.DIAGNOSTICS_QOS)
        # Pairing by stamp (integer ns): state -> (measurement, wall arrival time).
        self.states: OrderedDict[int, tuple[Measurement, float]] = OrderedDict()
        self.refs: OrderedDict[int, tuple[float, ...]] = OrderedDict()
        self.last: tuple[int, bytes, bytes] | None = None  # answered stamp, torque, state bytes
        self.latest_ns: int | None = None
        self.latest_wall = 0.0
        self.last_answer_wall = time.monotonic()
        self.stale: str | None = None
        self.fault = False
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
        self.watchdog.reset(cfg.safety.state_timeout / 4.0)

    def ready(self) -> bool:
        return self.state_sub.get_publisher_count() > 0 and \
            self.ref_sub.get_publisher_count() > 0 and \
            self.torque_pub.get_subscription_count() > 0

    def _on_reset_fault(self, request: Trigger.Request, response: Trigger.Response) -> Any:
        was = self.core.supervisor.fault
        self.core.supervisor.reset()
        self.fault = False
        response.success = True
        response.message = 'fault cleared' if was else 'no fault was latched'
        self.get_logger().info(response.message)
        self.diagnostics_changed()
        return response

    # -- inputs --
    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == self.plant_name:
                finished = diagnostics.status_values(status).get('finished') == 'true'
                if finished != self.run_finished:
                    self.run_finished = finished
                    self.diagnostics_changed()

    def _on_state(self, buf: bytes) -> None:
        try:
            t_ns, meas = self._joints.decode(buf)
        except errors.InputError as exc:
            self.reject(JOINT_STATES, str(exc))
            return
        now = time.monotonic()
        last = self.last
        if last is not None:
            if t_ns == last[0]:  # a republished state: answer it again, identically
                self.latest_wall = now
                self.torque_pub.publish(last[1])
                self.state_pub.publish(last[2])
                return
            if t_ns < last[0]:
                self.get_logger().warning('joint_states time went back (a new run?): '
                                          'restarting the controller')
                self.core = self._make_core()
                self.states.clear()
                self.refs.clear()
                self.last = None
        self.latest_ns = t_ns
        self.latest_wall = now
        ref = self.refs.pop(t_ns, None)
        if ref is not None:
            self._compute(t_ns, meas, ref)
            return
        self.states[t_ns] = (meas, now)
        if len(self.states) > PENDING_MAX:
            self.states.popitem(last=False)

    def _on_ref(self, buf: bytes) -> None:
        try:
            values = self._ref.decode(buf)
        except errors.InputError as exc:
            self.reject(self.ref_topic, str(exc))
            return
        t_ns = codecs.stamp_ns_of(values)
        if self.last is not None and t_ns <= self.last[0]:
            return  # the answer to this stamp is out already (a repeated reference)
        entry = self.states.pop(t_ns, None)
        if entry is None:
            self.refs[t_ns] = values
            if len(self.refs) > PENDING_MAX:
                self.refs.popitem(last=False)
            return
        self._compute(t_ns, entry[0], values)

    def _compute(self, t_ns: int, meas: Measurement, ref: tuple[float, ...]) -> None:
        t = ns_to_s(t_ns)
        if self.kind == 'adaptive':
            out = self.core.step(t, meas, reference_from_array(ref)[1])
        else:
            out = self.core.step(t, meas, TrajectorySample(*ref))
        torque = self._torque.encode((out.stamp, out.tau_left, out.tau_right))
        state = self._cstate.encode(out)
        self.torque_pub.publish(torque)
        self.state_pub.publish(state)
        self.last = (t_ns, torque, state)
        self.last_answer_wall = time.monotonic()
        for old in [k for k in self.states if k < t_ns]:  # never answered (realtime skips)
            del self.states[old]
        if out.saturated:
            self.saturated += 1
        if self.stale is not None:
            self.get_logger().info(f'inputs fresh again after stale {self.stale}')
            self.stale = None
            self.diagnostics_changed()
        if out.fault and not self.fault:
            self.fault = True
            self.get_logger().error(f'FAULT: |tilt| = {abs(meas.tilt):.3f} rad beyond '
                                    f'safety.tilt_limit = {self.cfg.safety.tilt_limit} rad; '
                                    'zero torque until ~/reset_fault')
            self.diagnostics_changed()

    # -- supervision --
    def _watchdog(self, late: float) -> None:
        if self.latest_ns is None:
            return  # nothing received yet: waiting, not stale
        if self.run_finished and self.last is not None and self.last[0] == self.latest_ns:
            return  # the plant ended its run and every state was answered
        now = time.monotonic()
        timeout = self.cfg.safety.state_timeout
        waiting = self.last is None or self.latest_ns > self.last[0]  # newest state unanswered
        stale = None
        if not waiting and now - self.latest_wall > timeout:
            stale = JOINT_STATES
        elif waiting and now - self.last_answer_wall > timeout:
            if len(self.states) > 1:  # the plant moved on while we had no reference
                stale = self.ref_topic
            else:  # lockstep: the plant waits for this answer; slow, not stale
                self.warn_throttled('wait', f'waiting {now - self.last_answer_wall:.2f} s for '
                                    f'{self.ref_topic} stamped {ns_to_s(self.latest_ns):.6f}')
        if stale is None:
            return
        if self.stale != stale:
            self.stale = stale
            self.counters['stale_inputs'] += 1
            self.get_logger().error(f'{stale} stale (no fresh input for {timeout} s): '
                                    'publishing zero torque')
            self.diagnostics_changed()
        if stale == JOINT_STATES and self.state_sub.get_publisher_count() == 0:
            # The plant left the graph cleanly (end of a run): nobody to command, so no
            # zero-torque stream; a plant that hangs or was killed is still matched (its DDS
            # lease outlives it) and gets zero torque every watchdog period.
            return
        self.torque_pub.publish(self._torque.encode((ns_to_s(self.latest_ns), 0.0, 0.0)))

    def status(self) -> tuple[int, str, dict[str, Any]]:
        values = {'fault': self.fault, 'saturated_steps': self.saturated,
                  'stale_input': self.stale or ''}
        if self.fault:
            return diagnostics.ERROR, 'FAULT: tilt beyond safety.tilt_limit, zero torque ' \
                '(call ~/reset_fault)', values
        if self.stale is not None:
            return diagnostics.ERROR, f'{self.stale} stale: zero torque', values
        if self.latest_ns is None:
            return diagnostics.OK, 'waiting for joint_states', values
        if self.run_finished:
            return diagnostics.OK, 'run finished (plant reports finished)', values
        return diagnostics.OK, 'running', values


def main_adaptive(args: list[str] | None = None) -> int:
    return spin.node_main(lambda: ControllerNode('adaptive'), args)


def main_baseline(args: list[str] | None = None) -> int:
    return spin.node_main(lambda: ControllerNode('baseline'), args)


if __name__ == '__main__':
    sys.exit(main_baseline() if 'baseline' in sys.argv[1:2] else main_adaptive())
