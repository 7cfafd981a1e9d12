"""Run metrics (the table of ``wip-paper``), computed from time series alone.

The same function serves the in-process loop and the figures tool (which rebuilds the series
from a bag), so both report identical numbers for identical data.

Definitions (SI units; ``None`` where a time is never reached):

* ``yaw_error_final``: ``|yaw(T) - yaw_d(T)|`` at the last sample, rad;
* ``yaw_rms``: RMS of ``yaw - yaw_d`` over the run, rad;
* ``tilt_rms``: RMS of the tilt ``alpha``, rad;
* ``v_final``: forward velocity at the last sample, m/s;
* ``t_v_below_0p01``: first time ``|v| < 0.01`` m/s, s;
* ``tau1_max``, ``tau2_max``: largest ``|tau1|`` (N*m) and ``|tau2|`` (N) applied;
* ``t_z_converged``: first time after which ``max_i |z_i| < Z_TOL`` holds to the end, s
  (``None`` for controllers without ``z``);
* ``fell``: the tilt passed the fall limit.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

Z_TOL = 0.01  # rad/s: "z reaches ~0"; several boundary-layer widths (eps = 3e-3) above zero.
METRIC_KEYS = ('yaw_error_final', 'yaw_rms', 'tilt_rms', 'v_final', 't_v_below_0p01',
               'tau1_max', 'tau2_max', 't_z_converged', 'fell')


def _first_time(t: np.ndarray, mask: np.ndarray) -> float | None:
    idx = np.flatnonzero(mask)
    return float(t[idx[0]]) if idx.size else None


def settled_time(t: np.ndarray, ok: np.ndarray) -> float | None:
    """First time after which ``ok`` holds until the end (None if it fails at the end)."""
    if ok.size == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return float(t[0]) if bad.size == 0 else float(t[bad[-1] + 1])


def compute_metrics(signals: dict[str, np.ndarray], fell: bool) -> dict[str, Any]:
    """Metrics of one run from its signals (``t``, ``yaw``, ``yaw_d``, ``tilt``, ``v``,
    ``tau1``, ``tau2``, ``z_yaw``, ``z_tilt``)."""
    t = np.asarray(signals['t'], dtype=float)
    e_yaw = np.asarray(signals['yaw'], dtype=float) - np.asarray(signals['yaw_d'], dtype=float)
    tilt = np.asarray(signals['tilt'], dtype=float)
    v = np.asarray(signals['v'], dtype=float)
    z = np.vstack([np.asarray(signals['z_yaw'], dtype=float),
                   np.asarray(signals['z_tilt'], dtype=float)])
    has_z = bool(np.all(np.isfinite(z)))

    def rms(a: np.ndarray) -> float:
        return float(math.sqrt(float(np.mean(a * a))))

    return {
        'yaw_error_final': float(abs(e_yaw[-1])),
        'yaw_rms': rms(e_yaw),
        'tilt_rms': rms(tilt),
        'v_final': float(v[-1]),
        't_v_below_0p01': _first_time(t, np.abs(v) < 0.01),
        'tau1_max': float(np.max(np.abs(signals['tau1']))),
        'tau2_max': float(np.max(np.abs(signals['tau2']))),
        't_z_converged': settled_time(t, np.max(np.abs(z), axis=0) < Z_TOL) if has_z else None,
        'fell': bool(fell),
    }


HEADERS = ('run', 'yaw err(T) rad', 'yaw rms rad', 'tilt rms rad', 'v(T) m/s', 't|v|<0.01 s',
           'max|tau1| Nm', 'max|tau2| N', 't z~0 s', 'fell')


def _cell(v: Any) -> str:
    if v is None:
        return '-'
    if isinstance(v, bool):
        return 'yes' if v else 'no'
    if isinstance(v, float):
        return f'{v:.4g}'
    return str(v)


def _rows(results: dict[str, dict[str, Any]]) -> list[list[str]]:
    return [[name] + [_cell(m[k]) for k in METRIC_KEYS] for name, m in results.items()]


def format_table(results: dict[str, dict[str, Any]]) -> str:
    """Plain-text table: one row per run, the columns of :data:`METRIC_KEYS`."""
    rows = _rows(results)
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(HEADERS)]
    lines = ['  '.join(h.ljust(w) for h, w in zip(HEADERS, widths)),
             '  '.join('-' * w for w in widths)]
    lines += ['  '.join(c.ljust(w) for c, w in zip(r, widths)) for r in rows]
    return '\n'.join(lines)


def markdown_table(results: dict[str, dict[str, Any]]) -> str:
    """The same table in Markdown."""
    lines = ['| ' + ' | '.join(HEADERS) + ' |', '|' + '---|' * len(HEADERS)]
    lines += ['| ' + ' | '.join(r) + ' |' for r in _rows(results)]
    return '\n'.join(lines)
