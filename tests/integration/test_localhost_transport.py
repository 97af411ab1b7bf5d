"""The LOCALHOST claim: with env.sh's defaults no participant outside loopback exchanges data.

A "remote" peer is a Fast DDS participant whose only transport is UDPv4 bound to a non-loopback
address of this host (as a machine on the network would be), told where to look (initial peers
on that address and on 127.0.0.1) and with discovery range SUBNET. The target is a probe started
with the environment ``. ./env.sh`` gives when the user set nothing. Three phases:

1. control: the remote peer does exchange messages with a target that has no transport profile
   (only ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``): the peer works, the claim needs more;
2. a loopback peer with the env defaults exchanges messages with the default target;
3. the remote peer, given 3x the time phase 1 needed (at least 10 s), gets nothing from the
   default target, and the target nothing from it.

Skipped when this host has no non-loopback IPv4 address.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import signal
import socket
import subprocess
import sys

import pytest

from helpers.ros_env import ros_env

ROOT = Path(__file__).resolve().parents[2]
PROBE = Path(__file__).resolve().parents[1] / 'helpers' / 'dds_probe.py'
PROFILE_VARS = ('FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
ENOUGH = 20

REMOTE_PROFILE = """<?xml version="1.0" encoding="UTF-8"?>
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>remote_udp</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList><address>{address}</address></interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="remote" is_default_profile="true">
      <rtps>
        <userTransports><transport_id>remote_udp</transport_id></userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <initialPeersList>
            <locator><udpv4><address>{address}</address></udpv4></locator>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
"""


def non_loopback_ipv4() -> str | None:
    """An IPv4 address of this host outside 127/8 (from ``ip``, else a UDP socket's source)."""
    try:
        out = subprocess.run(['ip', '-4', '-o', 'addr', 'show', 'scope', 'global'],
                             capture_output=True, text=True, timeout=10).stdout
        for line in out.splitlines():
            address = line.split(' inet ')[1].split('/')[0]
            if not address.startswith('127.'):
                return address
    except (OSError, IndexError, subprocess.SubprocessError):
        pass
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        try:
            sock.connect(('192.0.2.1', 9))  # no packet is sent: only picks a source address
            address = sock.getsockname()[0]
        except OSError:
            return None
    return None if address.startswith(('127.', '0.')) else address


def env_sh_defaults(domain_id: int) -> dict[str, str]:
    """The environment ``. ./env.sh`` gives a user who set no discovery range or profile."""
    base = {k: v for k, v in os.environ.items()
            if k not in PROFILE_VARS + ('ROS_AUTOMATIC_DISCOVERY_RANGE',)}
    dump = subprocess.run(['bash', '-c', f'. "{ROOT}/env.sh" && env -0'], env=base,
                          capture_output=True, timeout=60, check=True).stdout
    env = dict(item.split('=', 1) for item in dump.decode().split('\0') if '=' in item)
    return ros_env(domain_id, {k: env[k] for k in PROFILE_VARS + (
        'ROS_AUTOMATIC_DISCOVERY_RANGE',) if k in env})


def start(name: str, listen: list[str], env: dict[str, str], *, until: int = 0,
          timeout_s: float = 120.0) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, str(PROBE), name, '--listen', *listen,
                             '--until', str(until), '--timeout-s', str(timeout_s)], env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)


def result(proc: subprocess.Popen, timeout_s: float) -> dict:
    """The probe's JSON line (after it ended by itself)."""
    out, _ = proc.communicate(timeout=timeout_s)
    lines = [line for line in out.splitlines() if line.startswith('{')]
    assert lines, out
    return json.loads(lines[-1])


def stopped(proc: subprocess.Popen) -> dict:
    """SIGINT the probe and return its JSON line."""
    os.killpg(proc.pid, signal.SIGINT)
    return result(proc, 30.0)


@pytest.mark.slow
def test_a_non_loopback_peer_cannot_reach_a_node_with_the_env_defaults(ros_domain, tmp_path):
    address = non_loopback_ipv4()
    if address is None:
        pytest.skip('this host has no non-loopback IPv4 address')
    defaults = env_sh_defaults(ros_domain)
    assert defaults['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert Path(defaults['FASTRTPS_DEFAULT_PROFILES_FILE']).is_file()
    profile = tmp_path / 'remote.xml'
    profile.write_text(REMOTE_PROFILE.format(address=address))
    remote_env = ros_env(ros_domain, {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
                                      'FASTRTPS_DEFAULT_PROFILES_FILE': str(profile),
                                      'FASTDDS_DEFAULT_PROFILES_FILE': str(profile)})
    no_profile = {k: v for k, v in defaults.items() if k not in PROFILE_VARS}
    procs: list[subprocess.Popen] = []
    try:
        # 1. control: LOCALHOST discovery range alone does not keep the remote peer out
        target = start('target', ['remote'], no_profile)
        procs.append(target)
        remote = start('remote', ['target'], remote_env, until=ENOUGH, timeout_s=60.0)
        procs.append(remote)
        control = result(remote, 90.0)
        control_target = stopped(target)
        assert control['received']['target'] >= ENOUGH, control
        assert control_target['received']['remote'] >= 1, control_target
        window_s = max(10.0, 3 * control['first_s']['target'])

        # 2. and 3. the env defaults: loopback works, the remote peer gets nothing
        target = start('target', ['loopback', 'remote'], defaults)
        procs.append(target)
        loopback = result(start('loopback', ['target'], defaults, until=ENOUGH,
                                timeout_s=60.0), 90.0)
        remote = result(start('remote', ['target'], remote_env, timeout_s=window_s),
                        window_s + 60.0)
        seen = stopped(target)
    finally:
        for proc in procs:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
    print(f'remote peer on {address}: control (LOCALHOST range only) got '
          f"{control['received']['target']} messages, first after {control['first_s']['target']}"
          f" s; with env defaults it got {remote['received']['target']} in {window_s:.1f} s and "
          f"sent {seen['received']['remote']}; loopback peer got "
          f"{loopback['received']['target']}, sent {seen['received']['loopback']}")
    assert loopback['received']['target'] >= ENOUGH, loopback
    assert seen['received']['loopback'] >= 1, seen
    assert remote['received']['target'] == 0, remote
    assert seen['received']['remote'] == 0, seen
    assert remote['matched'] == 0, remote
