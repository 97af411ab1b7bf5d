"""env.sh and the Fast DDS transport profile: set by default, never over the user's choice."""

from __future__ import annotations

import os
from pathlib import Path
import subprocess

import pytest

ROOT = Path(__file__).resolve().parents[2]
PROFILE = str(ROOT / 'config' / 'fastdds_localhost.xml')
VARS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE',
        'ROS_AUTOMATIC_DISCOVERY_RANGE')


def sourced(script: str) -> dict[str, str | None]:
    """VARS after running ``script`` (bash, set -e) in a shell that had none of them."""
    env = {k: v for k, v in os.environ.items() if k not in VARS}
    out = subprocess.run(['bash', '-c', f'set -e; cd "{ROOT}"; {script}; env -0'], env=env,
                         capture_output=True, timeout=60, check=True).stdout.decode()
    found = dict(item.split('=', 1) for item in out.split('\0') if '=' in item)
    return {k: found.get(k) for k in VARS}


@pytest.mark.parametrize('script, expected', [
    ('. ./env.sh', (PROFILE, PROFILE, 'LOCALHOST')),
    ('. ./env.sh; . ./env.sh', (PROFILE, PROFILE, 'LOCALHOST')),
    ('export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET; . ./env.sh', (None, None, 'SUBNET')),
    ('. ./env.sh; export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET; . ./env.sh',
     (None, None, 'SUBNET')),
    ('export FASTRTPS_DEFAULT_PROFILES_FILE=/mine.xml; . ./env.sh',
     ('/mine.xml', None, 'LOCALHOST')),
], ids=['default', 'twice', 'subnet', 'opt_out_after_source', 'users_profile'])
def test_env_sh_profile(script, expected):
    assert tuple(sourced(script).values()) == expected


def test_profile_binds_udp_to_loopback_only():
    text = Path(PROFILE).read_text()
    assert '<address>127.0.0.1</address>' in text
    assert '<useBuiltinTransports>false</useBuiltinTransports>' in text
    assert 'is_default_profile="true"' in text
