"""Names of the counters every node reports on ``/diagnostics`` (the one definition).

Each is a ``KeyValue`` key of the node's ``DiagnosticStatus``, an integer that only grows:

* :data:`MESSAGES_REJECTED`: received messages rejected by shape or plausibility checks;
* :data:`STALE_INPUTS`: times an input became stale (``joint_states`` or the reference on a
  controller, ``cmd_vel`` on the trajectory generator);
* :data:`LOCKSTEP_MISSES`: lockstep periods whose torque did not arrive within
  ``lockstep_timeout`` (the plant republished the state);
* :data:`OVERRUNS`: realtime ticks later than one control period (the plant).

The nodes, :mod:`wip_control.ros.diagnostics`, the bringup report, benchmarks and tests import
these names; none spells the strings again.
"""

from __future__ import annotations

from typing import Final

MESSAGES_REJECTED: Final = 'messages_rejected'
STALE_INPUTS: Final = 'stale_inputs'
LOCKSTEP_MISSES: Final = 'lockstep_misses'
OVERRUNS: Final = 'overruns'
#: Every counter, in the order the diagnostics report them.
COUNTERS: Final[tuple[str, ...]] = (MESSAGES_REJECTED, STALE_INPUTS, LOCKSTEP_MISSES, OVERRUNS)
