"""``reference_model``: the finite-horizon LQR reference model (eqs 23-37).

Subscribes ``tilt_reference``; for each sample publishes one ``reference_model``
(:data:`~wip_control.wire.layouts.REFERENCE_MODEL_LAYOUT`) with the same stamp; a repeated stamp
gets the identical answer again (:class:`wip_control.core.pairing.AnswerCache`), an earlier
one or one too far ahead is rejected and counted (:class:`wip_control.core.gates.StampGate`:
time never goes back within a run). The arithmetic is
:meth:`wip_control.core.stack.ReferenceGenerator.step_array` (the values of
:func:`wip_control.core.stack.reference_to_array` of its ``step``).
Every parameter is read-only: the Riccati tables are computed once at start.
"""

from __future__ import annotations

import sys
from typing import Any

from std_msgs.msg import Float64MultiArray

from wip_control.core.config import ReferenceConfig
from wip_control.core.gates import (
    angle_pairs,
    beyond_reference_max,
    ReferenceMotionGate,
    Stamp,
    StampGate,
)
from wip_control.core.pairing import AnswerCache, Arrival
from wip_control.core.stack import ReferenceGenerator, TrajectorySample
from wip_control.ros import codecs, qos, spin
from wip_control.ros.node import StackNode
from wip_control.wire.layouts import (
    REFERENCE_MODEL,
    REFERENCE_MODEL_LAYOUT,
    TILT_REFERENCE,
    TILT_REFERENCE_LAYOUT,
)
from wip_sim.simulator import ns_to_s, s_to_ns


class ReferenceNode(StackNode):
    """The reference-model node (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('reference_model', ReferenceConfig, **kwargs)
        self.core = ReferenceGenerator(self.cfg)
        self._in = codecs.ArrayCodec(TILT_REFERENCE_LAYOUT)
        self._out = codecs.ArrayCodec(REFERENCE_MODEL_LAYOUT)
        self.pub = self.create_publisher(Float64MultiArray, REFERENCE_MODEL, qos.STATE_PUB_QOS)
        self.sub = self.single_source(self.create_subscription(
            Float64MultiArray, TILT_REFERENCE, self._on_traj, qos.STATE_QOS, raw=True))
        self.stamps = StampGate(s_to_ns(self.cfg.plausibility.stamp_horizon))
        self.motion = ReferenceMotionGate(angle_pairs(TILT_REFERENCE_LAYOUT.names),
                                          self.cfg.plausibility)
        self.answers: AnswerCache[bytes] = AnswerCache()
        self.offer_reset(self._reset)
        self.get_logger().info(f'configuration:\n{self.params.describe()}')

    def _reset(self) -> str:
        self.motion = ReferenceMotionGate(angle_pairs(TILT_REFERENCE_LAYOUT.names),
                                          self.cfg.plausibility)
        self.answers = AnswerCache()
        return 'motion history cleared (the model itself has no state)'

    def ready(self) -> bool:
        return self.sub.get_publisher_count() > 0 and self.pub.get_subscription_count() > 0

    def _on_traj(self, buf: bytes) -> None:
        values = self.decode_or_reject(self._in.decode, buf, TILT_REFERENCE)
        if values is None:
            return
        t_ns = codecs.stamp_ns_of(values)
        arrival = self.answers.arrival(t_ns)
        if arrival is Arrival.REPEAT:  # a repeated sample: answer it again, identically
            self.pub.publish(self.answers.answer)
            return
        verdict = self.stamps.check(t_ns, self.clock_ns())
        if verdict is not Stamp.NEW:
            self.reject(TILT_REFERENCE, f'stamp {ns_to_s(t_ns):.9f} s: {verdict.value} '
                        '(stamps advance; never a restart)')
            return
        reason = beyond_reference_max(values, self.cfg.plausibility) or \
            self.motion.check(t_ns, values)
        if reason is not None:
            self.reject(TILT_REFERENCE, reason)
            return
        self.stamps.commit(t_ns)
        self.motion.commit(t_ns, values)
        sample = TrajectorySample(*values)
        data = self._out.encode(self.core.step_array(sample))
        self.pub.publish(data)
        self.answers.store(t_ns, data)


def main(args: list[str] | None = None) -> int:
    return spin.node_main(ReferenceNode, args)


if __name__ == '__main__':
    sys.exit(main())
