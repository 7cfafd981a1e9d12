"""The paper's Figs 5-10 from run signals (no rclpy; matplotlib with the Agg backend).

Each run is a dict of equally long arrays named as :data:`wip_control.core.signals.SIGNALS`
(``t``, ``yaw``, ``yaw_d``, ...). Several runs are overlaid on each figure, as the paper
compares the adaptive controller with the model-based baseline.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

FIGURES = {
    'fig5_yaw': 'Fig. 5: yaw angle',
    'fig6_tilt': 'Fig. 6: tilt angle',
    'fig7_velocity': 'Fig. 7: forward velocity',
    'fig8_estimates': 'Fig. 8: parameter estimates',
    'fig9_torques': 'Fig. 9: control torques',
    'fig10_ground_track': 'Fig. 10: ground track',
}


def _pyplot():
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def _finite(a: np.ndarray) -> bool:
    return bool(np.any(np.isfinite(a)))


def plot_runs(runs: dict[str, dict[str, np.ndarray]], out_dir: str | Path,
              title_suffix: str = '') -> list[Path]:
    """Write the six figures as PNG into ``out_dir``; returns their paths."""
    plt = _pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    colors = plt.rcParams['axes.prop_cycle'].by_key()['color']
    suffix = f' ({title_suffix})' if title_suffix else ''

    def save(fig, key: str) -> None:
        fig.suptitle(FIGURES[key] + suffix)
        fig.tight_layout()
        path = out / f'{key}.png'
        fig.savefig(path, dpi=110)
        plt.close(fig)
        paths.append(path)

    first = next(iter(runs.values()))

    # Fig. 5: yaw and desired yaw.
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(first['t'], first['yaw_d'], 'k--', lw=1.2, label='desired yaw')
    for (name, s), c in zip(runs.items(), colors):
        ax.plot(s['t'], s['yaw'], color=c, label=name)
    ax.set_xlabel('time [s]')
    ax.set_ylabel('yaw angle [rad]')
    ax.grid(True, alpha=0.3)
    ax.legend()
    save(fig, 'fig5_yaw')

    # Fig. 6: tilt and generated tilt reference.
    fig, ax = plt.subplots(figsize=(7, 4))
    for (name, s), c in zip(runs.items(), colors):
        ax.plot(s['t'], s['tilt'], color=c, label=f'{name}: tilt')
        ax.plot(s['t'], s['tilt_d'], color=c, ls='--', lw=1.0,
                label=f'{name}: reference (AGICT)')
    ax.set_xlabel('time [s]')
    ax.set_ylabel('tilt angle [rad]')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    save(fig, 'fig6_tilt')

    # Fig. 7: forward velocity.
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.plot(first['t'], first['v_d'], 'k--', lw=1.2, label='desired velocity')
    for (name, s), c in zip(runs.items(), colors):
        ax.plot(s['t'], s['v'], color=c, label=name)
    ax.set_xlabel('time [s]')
    ax.set_ylabel('forward velocity [m/s]')
    ax.grid(True, alpha=0.3)
    ax.legend()
    save(fig, 'fig7_velocity')

    # Fig. 8: Theta_hat (adaptive runs) and |W_hat| (every run).
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for (name, s), c in zip(runs.items(), colors):
        if _finite(s['theta_hat_0']):
            for i, ls in enumerate(('-', '--', '-.', ':')):
                a1.plot(s['t'], s[f'theta_hat_{i}'], color=c, ls=ls,
                        label=f'{name}: theta_hat[{i}]')
        a2.plot(s['t'], s['w_norm'], color=c, label=name)
    a1.set_ylabel('Theta_hat [1]')
    a1.grid(True, alpha=0.3)
    if a1.lines:
        a1.legend(fontsize=7, ncol=2)
    else:
        a1.text(0.5, 0.5, 'no adaptive run', ha='center', transform=a1.transAxes)
    a2.set_ylabel('|W_hat| (HONN) [1]')
    a2.set_xlabel('time [s]')
    a2.grid(True, alpha=0.3)
    a2.legend()
    save(fig, 'fig8_estimates')

    # Fig. 9: generalised torques.
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for (name, s), c in zip(runs.items(), colors):
        a1.plot(s['t'], s['tau1'], color=c, lw=0.8, label=name)
        a2.plot(s['t'], s['tau2'], color=c, lw=0.8, label=name)
    a1.set_ylabel('tau1 (yaw moment) [N*m]')
    a2.set_ylabel('tau2 (forward force) [N]')
    a2.set_xlabel('time [s]')
    for a in (a1, a2):
        a.grid(True, alpha=0.3)
        a.legend()
    save(fig, 'fig9_torques')

    # Fig. 10: ground track.
    fig, ax = plt.subplots(figsize=(6, 6))
    for (name, s), c in zip(runs.items(), colors):
        ax.plot(s['x'], s['y'], color=c, label=name)
        ax.plot(s['x'][:1], s['y'][:1], 'o', color=c)
    ax.set_xlabel('x [m]')
    ax.set_ylabel('y [m]')
    ax.axis('equal')
    ax.grid(True, alpha=0.3)
    ax.legend()
    save(fig, 'fig10_ground_track')
    return paths
