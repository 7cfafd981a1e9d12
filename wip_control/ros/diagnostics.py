"""``/diagnostics``: levels, message building and reading.

The counters every node reports are named once in :mod:`wip_control.core.counters`.
"""

from __future__ import annotations

from collections.abc import Mapping
import math
import os
from typing import Any

from builtin_interfaces.msg import Time as TimeMsg
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

#: s: the steady ``/diagnostics`` period of every node (~1 Hz, like diagnostic_updater; a
#: change is published at once besides). ``WIP_DIAGNOSTICS_PERIOD`` overrides it (a test knob:
#: the fault suite waits for every node's report after each case).
PERIOD = 1.0
PERIOD_ENV = 'WIP_DIAGNOSTICS_PERIOD'
PERIOD_RANGE = (0.05, 60.0)

OK = 0
WARN = 1
ERROR = 2
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', 3: 'STALE'}


def diagnostic_array(stamp: TimeMsg, name: str, hardware_id: str, level: int, message: str,
                     values: dict[str, Any]) -> DiagnosticArray:
    status = DiagnosticStatus(level=bytes([level]), name=name, message=message,
                              hardware_id=hardware_id,
                              values=[KeyValue(key=k, value=_kv(v)) for k, v in values.items()])
    arr = DiagnosticArray()
    arr.header.stamp = stamp
    arr.status = [status]
    return arr


def _kv(value: Any) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return f'{value:.6g}'
    return str(value)


def status_values(status: DiagnosticStatus) -> dict[str, str]:
    """``{key: value}`` of a DiagnosticStatus."""
    return {kv.key: kv.value for kv in status.values}


def status_level(status: DiagnosticStatus) -> int:
    lvl = status.level
    return lvl[0] if isinstance(lvl, (bytes, bytearray)) else int(lvl)


def period_from_environment(environ: Mapping[str, str] | None = None) -> float:
    """The steady diagnostics period (s): :data:`PERIOD`, or ``WIP_DIAGNOSTICS_PERIOD``.

    Raises ``ValueError`` naming the variable for a value that is not a number within
    :data:`PERIOD_RANGE`.
    """
    text = (os.environ if environ is None else environ).get(PERIOD_ENV, '').strip()
    if not text:
        return PERIOD
    lo, hi = PERIOD_RANGE
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not lo <= value <= hi:
        raise ValueError(f'{PERIOD_ENV}={text!r}: must be a number of seconds in [{lo}, {hi}]')
    return value
