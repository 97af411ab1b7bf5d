"""`ros2 param` of the project front end against ecn_node started with `ros2 run`."""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import subprocess
import sys

import pytest

from helpers.ros_env import NodeProcess, ros_env, wait_until

ROOT = Path(__file__).resolve().parents[2]
FRONTEND = ROOT / 'bin' / 'ros2-frontend' / 'ros2'


def ros2(env, *args, timeout_s=90):
    """Run the front end (never a real ros2cli) with ``args``; the finished process."""
    return subprocess.run([sys.executable, str(FRONTEND), *args], env=env, capture_output=True,
                          text=True, timeout=timeout_s)


@pytest.fixture
def ecn_node(tmp_path, ros_domain):
    if shutil.which('ros2') is None:
        pytest.skip('no ros2 on PATH (source env.sh)')
    env = ros_env(ros_domain)
    node = NodeProcess('exo_controller', 'ecn_node', env=env, log_path=tmp_path / 'ecn.log')
    try:
        # the first call waits for the node's start (torch import, model preload)
        first = ros2(env, 'param', 'get', '/ecn_node', 'model', '--timeout', '60')
        assert first.returncode == 0, first.stderr + node.output()
        assert first.stdout == 'String value is: ecn_level\n'
        yield env, node
    finally:
        node.stop()


def test_param_set_switches_the_running_model(ecn_node):
    env, node = ecn_node
    done = ros2(env, 'param', 'set', '/ecn_node', 'model', 'ecn_incline_5')
    assert (done.returncode, done.stdout) == (0, 'Set parameter successful\n'), done.stderr
    got = ros2(env, 'param', 'get', '/ecn_node', 'model', '--hide-type')
    assert got.stdout == 'ecn_incline_5\n'
    wait_until(lambda: "switching to model 'ecn_incline_5'" in node.output(), 10,
               what='the switch in the node log')
    assert node.returncode is None


def test_param_refusals_and_errors_like_ros2cli(ecn_node):
    env, _ = ecn_node
    bad = ros2(env, 'param', 'set', '/ecn_node', 'model', 'ecn_nonexistent')
    assert bad.returncode == 0 and bad.stdout == ''
    assert bad.stderr.startswith('Setting parameter failed: ') and 'ecn_nonexistent' in bad.stderr
    ro = ros2(env, 'param', 'set', '/ecn_node', 'rate_hz', '50.0')
    assert 'read-only' in ro.stderr
    # YAML value parsing: 1 is an integer, accepted for the double delay_s
    two = ros2(env, 'param', 'set', '/ecn_node', 'delay_s', '0', 'slew_rate_nm_s', '-1.0')
    assert two.stdout == 'delay_s: Set parameter successful\n', two.stderr
    assert two.stderr.startswith('slew_rate_nm_s: Setting parameter failed: ')
    missing = ros2(env, 'param', 'get', '/no_such_node', 'model', '--timeout', '1')
    assert (missing.returncode, missing.stderr) == (1, 'Node not found\n')


def test_param_list_and_describe(ecn_node):
    env, _ = ecn_node
    listed = ros2(env, 'param', 'list', '/ecn_node')
    assert listed.returncode == 0
    names = listed.stdout.splitlines()
    assert '  model' in names and '  switch_blend_s' in names and names == sorted(names)
    typed = ros2(env, 'param', 'list', '/ecn_node', '--param-type')
    assert '  max_torque_nm (type: double)' in typed.stdout.splitlines()
    described = ros2(env, 'param', 'describe', '/ecn_node', 'max_torque_nm').stdout
    assert described.splitlines()[:2] == ['Parameter name: max_torque_nm', '  Type: double']
    assert '    Min value: 0.0\n    Max value: 200.0\n' in described
    assert '    Additional constraints: 0 < max_torque_nm <= 200 N*m' in described
    assert 'Read only' not in described
    assert '    Read only: true' in ros2(env, 'param', 'describe', 'ecn_node', 'rate_hz').stdout


def test_usage_error_without_a_verb():
    env = dict(os.environ)
    result = ros2(env, 'param', timeout_s=30)
    assert result.returncode == 2
