"""``wip-plot``: the paper's Figs 5-10 and the metrics table from recorded bags (no rclpy).

    wip-plot BAG [BAG ...] --out DIR [--names NAME ...] [--config FILE]

Each bag is turned into the same signals as the in-process loop (:data:`closed_loop.SIGNALS`):
``joint_states`` gives yaw, forward displacement and their rates through the wheel kinematics
(the controllers' own reconstruction), ``odom`` the ground track, ``tilt_reference`` the
desired trajectory and generator internals, ``controller_state`` the controller internals and
torques. Rows are matched by stamp (every message of one control step carries the stamp of the
state it was computed from); steps missing any of those topics are left out. Vehicle geometry
and the fall limit come from the run parameters stored in the bag (``--config`` otherwise).
Metrics: :func:`wip_control.core.metrics.compute_metrics`, the same as ``wip-paper``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
import tempfile
from typing import Any

import numpy as np

from wip_control.bag.metadata import BagError
from wip_control.bag.reader import BagReader, float_array_fields
from wip_control.core.closed_loop import SIGNALS
from wip_control.core.config import ConfigError, load_config, StackConfig
from wip_control.core.metrics import compute_metrics, format_table, markdown_table
from wip_control.wire.layouts import (
    CONTROLLER_STATE_LAYOUT,
    JOINT_NAMES,
    JOINT_STATES,
    ODOM,
    TILT_REFERENCE_LAYOUT,
)
from wip_sim.kinematics import body_from_wheel

RUN_PARAMETERS_KEY = 'wip_control.run_parameters'


def _namespace(reader: BagReader) -> str:
    for name in reader.topics:
        if name.endswith('/' + JOINT_STATES):
            return name[:-len(JOINT_STATES) - 1]
    raise BagError(f'{reader.path}: no */{JOINT_STATES} topic; topics: {sorted(reader.topics)}')


def run_config(reader: BagReader, fallback: str | Path | None = None) -> StackConfig:
    """The run's configuration: parameters stored in the bag, else ``fallback``."""
    text = ''
    if reader.metadata is not None:
        text = reader.metadata.custom_data.get(RUN_PARAMETERS_KEY, '')
    if text:
        with tempfile.NamedTemporaryFile('w', suffix='.yaml', delete=False) as f:
            f.write(text)
        try:  # node-level ROS parameters (e.g. the plant's autostart) are not the model's
            return load_config(f.name, strict=False)
        finally:
            Path(f.name).unlink()
    if fallback is not None:
        return load_config(fallback)
    raise BagError(f'{reader.path}: the bag stores no run parameters; pass --config')


def _by_label(fields: dict[str, np.ndarray], layout) -> dict[str, np.ndarray]:
    out = {}
    for f in layout.fields:
        if f.label not in fields:
            raise BagError(f'{layout.topic}: no field labelled {f.label!r}; '
                           f'labels are {list(fields)}')
        out[f.name] = fields[f.label]
    return out


def _stamp_ns(seconds: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(seconds) * 1e9).astype(np.int64)


def bag_signals(path: str | Path, config: str | Path | None = None
                ) -> tuple[dict[str, np.ndarray], bool, StackConfig]:
    """Signals of one recorded run (:data:`SIGNALS` names), whether it fell, and its config."""
    with BagReader(path) as reader:
        cfg = run_config(reader, config)
        ns = _namespace(reader)
        geometry = cfg.trajectory_generator.geometry  # what the controllers reconstruct with
        js_t, js_rows = [], []
        for m in reader.decoded([f'{ns}/{JOINT_STATES}']):
            msg = m.message
            names = list(msg.name)
            try:
                idx = [names.index(j) for j in JOINT_NAMES]
            except ValueError:
                raise BagError(f'{ns}/{JOINT_STATES}: joints {names}, expected '
                               f'{list(JOINT_NAMES)}') from None
            pl, pr, pt = (msg.position[i] for i in idx)
            wl, wr, wt = (msg.velocity[i] for i in idx)
            yaw, s = body_from_wheel(pl, pr, geometry)
            omega, v = body_from_wheel(wl, wr, geometry)
            js_t.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            js_rows.append((yaw, s, pt, omega, v, wt))
        odom_t, odom_xy = [], []
        if f'{ns}/{ODOM}' in reader.topics:
            for m in reader.decoded([f'{ns}/{ODOM}']):
                msg = m.message
                odom_t.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
                odom_xy.append((msg.pose.pose.position.x, msg.pose.pose.position.y))
        traj = _by_label(float_array_fields(reader, f'{ns}/{TILT_REFERENCE_LAYOUT.topic}'),
                         TILT_REFERENCE_LAYOUT)
        ctrl = _by_label(float_array_fields(reader, f'{ns}/{CONTROLLER_STATE_LAYOUT.topic}'),
                         CONTROLLER_STATE_LAYOUT)
    if not js_rows:
        raise BagError(f'{path}: no {JOINT_STATES} messages')
    # Match every topic to the joint_states stamps (integer ns: exact).
    js_ns = np.asarray(js_t, dtype=np.int64)
    order = np.argsort(js_ns, kind='stable')
    js_ns = js_ns[order]
    js = np.asarray(js_rows)[order]
    keep = np.ones(len(js_ns), dtype=bool)

    def align(stamps_ns: np.ndarray) -> np.ndarray:
        pos = {int(s): i for i, s in enumerate(stamps_ns)}  # last one wins on a duplicate
        idx = np.array([pos.get(int(s), -1) for s in js_ns])
        keep[idx < 0] = False
        return idx

    i_traj = align(_stamp_ns(traj['stamp']))
    i_ctrl = align(_stamp_ns(ctrl['stamp']))
    i_odom = align(np.asarray(odom_t, dtype=np.int64)) if odom_t else None
    sig: dict[str, np.ndarray] = {'t': js_ns / 1e9}
    for j, name in enumerate(('yaw', 's', 'tilt', 'omega', 'v', 'tilt_rate')):
        sig[name] = js[:, j]
    xy = np.asarray(odom_xy) if odom_xy else None
    sig['x'] = xy[i_odom, 0] if xy is not None else np.full(len(js_ns), np.nan)
    sig['y'] = xy[i_odom, 1] if xy is not None else np.full(len(js_ns), np.nan)
    for name in ('yaw_d', 'yaw_rate_d', 'tilt_d', 'tilt_rate_d', 'tilt_acc_d', 'x_d', 'v_d',
                 'x_r', 'v_r', 'w_norm', 'cmd_v', 'cmd_omega'):
        sig[name] = traj[name][i_traj]
    for name in ('z_yaw', 'z_tilt', 'theta_hat_0', 'theta_hat_1', 'theta_hat_2',
                 'theta_hat_3', 'tau1', 'tau2', 'tau_left', 'tau_right'):
        sig[name] = ctrl[name][i_ctrl]
    if i_odom is not None:
        keep &= i_odom >= 0
    signals = {k: sig[k][keep] for k in SIGNALS}
    fell = bool(np.any(np.abs(signals['tilt']) > cfg.plant.sim.fall_tilt))
    return signals, fell, cfg


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='wip-plot', description=__doc__.splitlines()[0])
    ap.add_argument('bags', nargs='+', type=Path, help='bag directories (or .mcap files)')
    ap.add_argument('--out', type=Path, required=True, help='directory for PNG, JSON, Markdown')
    ap.add_argument('--names', nargs='*', default=None,
                    help='legend names, one per bag (default: the bag directory names)')
    ap.add_argument('--config', default=None,
                    help='parameters YAML for bags that store none')
    args = ap.parse_args(argv)
    names = args.names or [b.name for b in args.bags]
    if len(names) != len(args.bags):
        ap.error(f'{len(names)} names for {len(args.bags)} bags')
    if len(set(names)) != len(names):
        ap.error(f'run names must differ: {names}')
    runs: dict[str, dict[str, np.ndarray]] = {}
    metrics: dict[str, dict[str, Any]] = {}
    try:
        for name, bag in zip(names, args.bags):
            signals, fell, _ = bag_signals(bag, args.config)
            runs[name] = signals
            metrics[name] = compute_metrics(signals, fell)
    except (BagError, ConfigError) as exc:
        print(f'wip-plot: {exc}', file=sys.stderr)
        return 2
    from wip_control.tools.figures import plot_runs
    paths = plot_runs(runs, args.out, title_suffix='from bag')
    (args.out / 'metrics.json').write_text(json.dumps(metrics, indent=2, sort_keys=True) + '\n')
    (args.out / 'metrics.md').write_text(markdown_table(metrics) + '\n')
    print(format_table(metrics))
    print(f'figures: {", ".join(str(p) for p in paths)}')
    print(f'metrics: {args.out / "metrics.json"}, {args.out / "metrics.md"}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
