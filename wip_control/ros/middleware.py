"""The Fast DDS writer profile of the stack's processes (``config/fastdds_writer.xml``).

Every process of the stack (the nodes, the recorder, the player, bringup, ``wip-graph``) calls
:func:`use_writer_profile` before ``rclpy.init``. It points ``FASTRTPS_DEFAULT_PROFILES_FILE``
(the variable Fast DDS 2.x of Jazzy reads when its first participant is made) at the packaged
profile, whose one change from the defaults is a 10 ms NACK suppression duration (the file says
why: one thread wake-up fewer per reader per message). It changes nothing when:

* the environment already names a profile file (``FASTRTPS_DEFAULT_PROFILES_FILE`` or
  ``FASTDDS_DEFAULT_PROFILES_FILE``): the user's middleware configuration wins, whole;
* ``RMW_IMPLEMENTATION`` names another middleware than ``rmw_fastrtps_cpp``;
* ``WIP_FASTDDS_PROFILE`` is ``off`` (or ``0``, ``false``, ``no``);
* the packaged file cannot be found (then the Fast DDS defaults apply, as without it).

The variable is set in the process's own environment, so the processes it starts inherit it.
"""

from __future__ import annotations

from collections.abc import MutableMapping
import os
from pathlib import Path

PROFILE_NAME = 'fastdds_writer.xml'
PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
SWITCH = 'WIP_FASTDDS_PROFILE'
FASTRTPS_RMW = 'rmw_fastrtps_cpp'
_OFF = ('off', '0', 'false', 'no')


def profile_path() -> Path | None:
    """The packaged writer profile, or ``None`` if it is not installed."""
    from wip_control.core.config import ConfigError, packaged_config
    try:
        return packaged_config(PROFILE_NAME)
    except (ConfigError, OSError):
        return None


def use_writer_profile(environ: MutableMapping[str, str] | None = None) -> str | None:
    """Point Fast DDS at the stack's writer profile unless the environment says otherwise
    (see the module docstring). Returns the profile path now in effect for this process (the
    user's own file, the packaged one), or ``None`` when Fast DDS keeps its defaults."""
    env = os.environ if environ is None else environ
    for name in PROFILE_VARIABLES:
        if env.get(name):
            return env[name]
    if env.get(SWITCH, '').strip().lower() in _OFF:
        return None
    rmw = env.get('RMW_IMPLEMENTATION', '').strip()
    if rmw and rmw != FASTRTPS_RMW:
        return None
    path = profile_path()
    if path is None:
        return None
    env[PROFILE_VARIABLES[0]] = str(path)
    return str(path)
