"""An independent plain-rclpy node for the graph tests (uses nothing of wip_control).

``probe.py observe OUT.json [--ns /wip] [--name topic_probe]``
    Subscribes (deserialized messages, default reliable QoS) to every documented topic and
    rewrites OUT.json every 0.2 s with what it saw: per topic the type, the message count and the
    details of the first message (joint names, array labels and length, frames); the latest
    ``/diagnostics`` status of every node; every controller torque (``controller_state``
    tau_left / tau_right) and every ``wheel_torque_cmd`` with its wall receive time; the
    controller's diagnostic levels over time. It reports itself ready on ``/diagnostics`` (name
    ``<ns>/<name>``) once every subscription has a publisher, so the plant's
    ``wait_for_nodes`` can wait for it.

``probe.py setparam OUT.json --node NAME --set name=yaml_value [--set ...]``
    Sets each parameter of node ``<ns>/NAME`` in turn through its parameter service and writes
    ``[{"name", "successful", "reason"}, ...]`` and the values read back afterwards.

``probe.py inject OUT.json [--ns /wip] [--repeat N]``
    Publishes malformed messages on every input topic of the stack (NaN, inf, wrong array
    length, wrong labels, unknown and missing joint names), ``N`` rounds, and writes what it sent
    per topic to OUT.json.
"""

from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

TOPICS = {
    'cmd_vel': Twist, 'command/cmd_vel': Twist,
    'effort_controller/commands': Float64MultiArray, 'joint_states': JointState, 'odom': Odometry,
    'tilt_reference': Float64MultiArray, 'reference_model': Float64MultiArray,
    'wheel_torque_cmd': Float64MultiArray, 'controller_state': Float64MultiArray,
    '/clock': Clock, '/diagnostics': DiagnosticArray,
}
QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)


def type_name(cls: type) -> str:
    module = cls.__module__.split('.')
    return f'{module[0]}/msg/{cls.__name__}'


def write_json(path: Path, doc: object) -> None:
    tmp = path.with_suffix('.tmp')
    tmp.write_text(json.dumps(doc, indent=1, sort_keys=True, allow_nan=True))
    os.replace(tmp, path)


class Observer(Node):
    def __init__(self, out: Path, ns: str, name: str, topics: list[str]) -> None:
        super().__init__(name, namespace=ns)
        self.out = out
        self.doc: dict = {'ready': False, 'topics': {}, 'diagnostics': {}, 'torques': [],
                          'efforts': [],
                          'tilt_stale': None,
                          'controller_torques': [], 'controller_levels': [], 'clock': []}
        self.subs = {}
        for topic in topics:
            cls = TOPICS[topic]
            self.subs[topic] = self.create_subscription(
                cls, topic, lambda msg, t=topic: self.on_msg(t, msg), QOS)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', QOS)
        self.create_timer(0.2, self.tick)

    def tick(self) -> None:
        ready = all(s.get_publisher_count() > 0 for s in self.subs.values())
        self.doc['ready'] = ready
        status = DiagnosticStatus(level=bytes([0]), name=self.get_fully_qualified_name(),
                                  message='probe', values=[KeyValue(key='ready',
                                                                    value=str(ready).lower())])
        self.diag_pub.publish(DiagnosticArray(status=[status]))
        write_json(self.out, self.doc)

    def on_msg(self, topic: str, msg: object) -> None:
        now = time.monotonic()
        entry = self.doc['topics'].setdefault(topic, {'type': type_name(type(msg)), 'count': 0})
        entry['count'] += 1
        if entry['count'] == 1:
            entry['first'] = self.details(msg)
        if topic == 'wheel_torque_cmd':
            self.doc['torques'].append([now, *[float(v) for v in msg.data]])
            del self.doc['torques'][:-3000]
        elif topic == 'effort_controller/commands':
            self.doc['efforts'].append([now, *[float(v) for v in msg.data]])
            del self.doc['efforts'][:-3000]
        elif topic == 'controller_state':
            labels = [d.label for d in msg.layout.dim]
            data = list(msg.data)
            row = [now] + [data[labels.index(f'{n} [N*m]')] for n in ('tau_left', 'tau_right')]
            self.doc['controller_torques'].append(row)
            del self.doc['controller_torques'][:-3000]
        elif topic == 'tilt_reference':
            labels = [d.label for d in msg.layout.dim]
            if 'cmd_stale [1]' in labels and len(msg.data) == len(labels):
                self.doc['tilt_stale'] = float(msg.data[labels.index('cmd_stale [1]')])
        elif topic == '/clock':
            self.doc['clock'].append(msg.clock.sec * 10**9 + msg.clock.nanosec)
            del self.doc['clock'][:-50]
        elif topic == '/diagnostics':
            for st in msg.status:
                level = st.level[0] if isinstance(st.level, bytes) else int(st.level)
                self.doc['diagnostics'][st.name] = {
                    'level': level, 'message': st.message, 'hardware_id': st.hardware_id,
                    'values': {kv.key: kv.value for kv in st.values}, 't': now}
                if st.name.endswith('_controller'):
                    self.doc['controller_levels'].append([now, level, st.message])

    @staticmethod
    def details(msg: object) -> dict:
        if isinstance(msg, JointState):
            return {'name': list(msg.name), 'position': len(msg.position),
                    'velocity': len(msg.velocity), 'effort': len(msg.effort),
                    'frame_id': msg.header.frame_id}
        if isinstance(msg, Float64MultiArray):
            return {'labels': [d.label for d in msg.layout.dim],
                    'sizes': [d.size for d in msg.layout.dim], 'length': len(msg.data),
                    'first': float(msg.data[0]) if len(msg.data) else None}
        if isinstance(msg, Odometry):
            return {'frame_id': msg.header.frame_id, 'child_frame_id': msg.child_frame_id}
        if isinstance(msg, Twist):
            return {'v': msg.linear.x, 'omega': msg.angular.z}
        return {}


def array(labels: list[str], data: list[float]) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=lab, size=1, stride=1) for lab in labels]
    msg.data = data
    return msg


def bad_messages() -> dict[str, list[tuple[str, object]]]:
    """Malformed messages per input topic: (what is wrong, message)."""
    names = ['left_wheel_joint', 'right_wheel_joint', 'tilt_joint']

    def joints(name: list[str], pos: list[float], vel: list[float]) -> JointState:
        msg = JointState(name=name, position=pos, velocity=vel, effort=[0.0] * len(name))
        msg.header.stamp.sec = 1
        return msg

    from wip_control.wire import layouts  # the documented labels, for values that are wrong
    nan, inf = math.nan, math.inf
    tilt_labels = list(layouts.TILT_REFERENCE_LAYOUT.labels)
    ref_labels = list(layouts.REFERENCE_MODEL_LAYOUT.labels)
    torque_labels = list(layouts.WHEEL_TORQUE_LAYOUT.labels)
    renamed = ['stamp [s]'] + [f'x{i} [1]' for i in range(26)]
    return {
        'joint_states': [
            ('nan position', joints(names, [nan, 0.0, 0.0], [0.0] * 3)),
            ('inf velocity', joints(names, [0.0] * 3, [0.0, inf, 0.0])),
            ('unknown joint names', joints(['a', 'b', 'c'], [0.0] * 3, [0.0] * 3)),
            ('missing joint', joints(names[:2], [0.0] * 2, [0.0] * 2)),
            ('wrong length', JointState(name=names, position=[0.0] * 2, velocity=[0.0] * 3)),
        ],
        'cmd_vel': [
            ('nan v', Twist()), ('inf omega', Twist()),
        ],
        'command/cmd_vel': [
            ('nan v', Twist()), ('inf omega', Twist()),
        ],
        'tilt_reference': [
            ('wrong length', array(tilt_labels[:5], [0.0] * 5)),
            ('wrong labels', array(renamed[:18], [0.0] * 18)),
            ('nan', array(tilt_labels, [1.0] + [nan] * 17)),
        ],
        'reference_model': [
            ('wrong length', array(ref_labels[:5], [0.0] * 5)),
            ('wrong labels', array(renamed, [0.0] * 27)),
            ('inf', array(ref_labels, [1.0] + [inf] * 26)),
        ],
        'wheel_torque_cmd': [
            ('nan torque', array(torque_labels, [0.0, nan, 0.0])),
            ('wrong length', array(torque_labels[:2], [0.0, 1.0])),
            ('wrong labels', array(['a [s]', 'b [N*m]', 'c [N*m]'], [0.0, 1.0, 1.0])),
        ],
    }


def subscribers(controller: str) -> dict[str, int]:
    """Matched subscribers each injected topic must have (stack nodes + the observer)."""
    # cmd_vel (the teleop input) has the generator only: the observer watches the scripted
    # command/cmd_vel.
    cmd = {'cmd_vel': 1, 'command/cmd_vel': 2}
    if controller == 'adaptive':
        return {'joint_states': 3, **cmd, 'tilt_reference': 2, 'reference_model': 2,
                'wheel_torque_cmd': 2}
    return {'joint_states': 3, **cmd, 'tilt_reference': 2, 'wheel_torque_cmd': 2}


def inject(node: Node, executor: SingleThreadedExecutor, out: Path, repeat: int,
           controller: str) -> None:
    need = subscribers(controller)
    msgs = {t: m for t, m in bad_messages().items() if t in need}
    if 'cmd_vel' not in msgs:
        raise SystemExit('inject: cmd_vel missing')
    for topic in ('cmd_vel', 'command/cmd_vel'):
        msgs[topic][0][1].linear.x = math.nan
        msgs[topic][1][1].angular.z = math.inf
    pubs = {t: node.create_publisher(TOPICS[t], t, QOS) for t in msgs}
    deadline = time.monotonic() + 30.0
    while not all(p.get_subscription_count() >= need[t] for t, p in pubs.items()):
        if time.monotonic() > deadline:
            missing = [t for t, p in pubs.items() if p.get_subscription_count() < need[t]]
            raise SystemExit(f'inject: no subscriber on {missing}')
        executor.spin_once(timeout_sec=0.05)
    time.sleep(0.5)  # both ends matched: let the subscribers' side settle as well
    sent: dict[str, int] = {t: 0 for t in msgs}
    # Paced, one message every 30 ms: the stack's subscriptions keep only the newest 10
    # samples (realtime semantics), so a burst next to the 1 kHz state stream could be dropped
    # before it is even looked at.
    for _ in range(repeat):
        for topic, items in msgs.items():
            for _what, msg in items:
                pubs[topic].publish(msg)
                sent[topic] += 1
                executor.spin_once(timeout_sec=0.03)
    for pub in pubs.values():
        pub.wait_for_all_acked()
    write_json(out, {'sent': sent, 'kinds': {t: [w for w, _ in v] for t, v in msgs.items()}})


def set_parameters(node: Node, executor: SingleThreadedExecutor, out: Path, target: str,
                   assignments: list[str]) -> None:
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient
    import yaml
    client = AsyncParameterClient(node, target)
    if not client.wait_for_services(timeout_sec=30.0):
        raise SystemExit(f'setparam: no parameter services of {target}')

    def wait(future):
        deadline = time.monotonic() + 30.0
        while not future.done():
            if time.monotonic() > deadline:
                raise SystemExit('setparam: no answer')
            executor.spin_once(timeout_sec=0.05)
        return future.result()

    results = []
    names = []
    for text in assignments:
        name, value = text.split('=', 1)
        names.append(name)
        param = Parameter(name, value=yaml.safe_load(value))
        res = wait(client.set_parameters([param])).results[0]
        results.append({'name': name, 'successful': res.successful, 'reason': res.reason})
    values = wait(client.get_parameters(names)).values
    got = {}
    for name, v in zip(names, values, strict=True):
        got[name] = list(v.double_array_value) if v.type == 8 else v.double_value
    write_json(out, {'results': results, 'values': got})


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument('mode', choices=('observe', 'inject', 'setparam'))
    ap.add_argument('--node', default='')
    ap.add_argument('--set', dest='assignments', action='append', default=[])
    ap.add_argument('out', type=Path)
    ap.add_argument('--ns', default='/wip')
    ap.add_argument('--name', default='topic_probe')
    ap.add_argument('--repeat', type=int, default=2)
    ap.add_argument('--controller', default='adaptive')
    ap.add_argument('--topics', default=','.join(TOPICS))
    args, ros_args = ap.parse_known_args()
    rclpy.init(args=[sys.argv[0], *ros_args])
    executor = SingleThreadedExecutor()
    node: Node | None = None
    try:
        if args.mode == 'observe':
            node = Observer(args.out, args.ns, args.name, args.topics.split(','))
            executor.add_node(node)
            executor.spin()
        elif args.mode == 'setparam':
            node = Node('param_setter', namespace=args.ns)
            executor.add_node(node)
            set_parameters(node, executor, args.out, f'{args.ns}/{args.node}',
                           args.assignments)
        else:
            node = Node('bad_input_injector', namespace=args.ns)
            executor.add_node(node)
            inject(node, executor, args.out, args.repeat, args.controller)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if isinstance(node, Observer):
            write_json(node.out, node.doc)
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
