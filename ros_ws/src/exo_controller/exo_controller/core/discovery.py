"""Safe ROS discovery default, applied by every node before ``rclpy.init``.

Unless the user has chosen a range (``ROS_AUTOMATIC_DISCOVERY_RANGE`` set) the nodes discover
peers on this machine only (``LOCALHOST``): a torque-commanding node must not be reachable from
the network by accident. Opt out by exporting ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET``.

The range alone only limits where Fast DDS looks for peers; its sockets still listen on every
interface. With the LOCALHOST range and no Fast DDS profile of the user's own, the nodes also
use the project's loopback/shared-memory profile (``config/fastdds_localhost.xml``, the one
``env.sh`` sets; docs/security.md), so a node started without ``env.sh`` is restricted too.
"""

from __future__ import annotations

import os
from pathlib import Path

DISCOVERY_VARIABLE = 'ROS_AUTOMATIC_DISCOVERY_RANGE'
SAFE_DEFAULT = 'LOCALHOST'
#: Fast DDS 2.x reads the first name, 3.x the second.
PROFILE_VARIABLES = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
PROFILE_RELPATH = Path('config') / 'fastdds_localhost.xml'


def localhost_profile(environ: dict | None = None) -> Path | None:
    """Return the project's loopback transport profile, or None when it is absent.

    Searched as ``$EXO_REPO_ROOT/config/fastdds_localhost.xml``, then in ``config/`` of every
    parent folder of this module (source and symlink installs).
    """
    env = os.environ if environ is None else environ
    candidates = []
    if env.get('EXO_REPO_ROOT'):
        candidates.append(Path(env['EXO_REPO_ROOT']) / PROFILE_RELPATH)
    for base in (Path(__file__).parent, Path(__file__).resolve().parent):
        candidates.extend(parent / PROFILE_RELPATH for parent in base.parents)
    return next((c for c in candidates if c.is_file()), None)


def apply_localhost_discovery_default(environ: dict | None = None) -> str:
    """Set the discovery range to LOCALHOST when unset; return the range in force.

    With LOCALHOST and neither profile variable set, both are pointed at
    :func:`localhost_profile` (when found).
    """
    env = os.environ if environ is None else environ
    if not env.get(DISCOVERY_VARIABLE):
        env[DISCOVERY_VARIABLE] = SAFE_DEFAULT
    if env[DISCOVERY_VARIABLE] == SAFE_DEFAULT and not any(env.get(v) for v in PROFILE_VARIABLES):
        profile = localhost_profile(env)
        if profile is not None:
            for variable in PROFILE_VARIABLES:
                env[variable] = str(profile)
    return env[DISCOVERY_VARIABLE]
