"""sim_node and ecn_node started with `ros2 run`: closed loop over ROS.

Checks the contract rate of joint_states (mean >= 100 Hz within a small statistical margin),
that ecn_node's torque commands reach the simulator and are applied (the simulator's applied
exo torque equals commanded torques, after the actuation delay), the moment stream, and that a
bad setting stops sim_node at start with exit code 2 and a message.
"""

from __future__ import annotations

import signal
import time

import numpy as np
import pytest
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from exo_controller.core.ecn_torch import make_network
from exo_controller.core.model_io import save_model
from helpers.messages import stamp_ns_of
from helpers.ros_env import NodeProcess, ros_env, wait_for_publishers, wait_until

HIP_KNEE = ['hip_flexion_l', 'hip_flexion_r', 'knee_flexion_l', 'knee_flexion_r']


@pytest.fixture
def model_dir(tmp_path):
    return save_model(tmp_path / 'models' / 'ecn_test', make_network(5), name='ecn_test',
                      terrain='level', training={'note': 'test network, untrained'})


class Probe:
    """Records joint_states (receive times), torque commands and applied exo torques."""

    def __init__(self):
        self.node = rclpy.create_node('sim_probe')
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        # commands and applied torques are published reliably: a reliable reader gets every
        # one even when the test process spins late (best effort drops them under load)
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.joint_times: list[float] = []
        self.joints: list[JointState] = []
        self.moments: list[JointState] = []
        self.commands: list[JointState] = []
        self.applied: list[JointState] = []
        #: False after the window: only commands are still taken (see :meth:`drain_commands`)
        self.recording = True
        self.node.create_subscription(JointState, 'joint_states', self._on_joint, qos)
        self.node.create_subscription(JointState, 'biomech/joint_moments',
                                      self._recorder(self.moments), qos)
        self.node.create_subscription(JointState, 'exo/torque_command', self.commands.append,
                                      reliable)
        self.node.create_subscription(JointState, 'sim/exo_torque_applied',
                                      self._recorder(self.applied), reliable)

    def _recorder(self, target: list):
        return lambda msg: target.append(msg) if self.recording else None

    def _on_joint(self, msg):
        if self.recording:
            self.joint_times.append(time.monotonic())
            self.joints.append(msg)

    def spin(self, duration_s=0.0):
        end = time.monotonic() + duration_s
        rclpy.spin_once(self.node, timeout_sec=0.005)
        while time.monotonic() < end:
            rclpy.spin_once(self.node, timeout_sec=0.005)

    def clear(self):
        """Start the recording window; the commands are kept (see the matching check)."""
        for lst in (self.joint_times, self.joints, self.moments, self.applied):
            lst.clear()

    def drain_commands(self, timeout_s: float) -> None:
        """End the window, then take commands until one is as new as the last applied row.

        An applied row (sim time T) carries a command stamped at most T - delay, so every
        command it can carry has arrived once a command stamped >= T has. Commands of a lagging
        test process, or re-sent by the reliable transport, can still be queued at the window's
        end: without this the last applied rows match no command yet.
        """
        self.recording = False
        if not self.applied:
            return
        last_ns = stamp_ns_of(self.applied[-1])
        wait_until(lambda: self.commands and stamp_ns_of(self.commands[-1]) >= last_ns,
                   timeout_s, spin=lambda: self.spin(0.05),
                   what='commands up to the last applied row')


@pytest.fixture
def probe(rclpy_init):
    p = Probe()
    yield p
    p.node.destroy_node()


def test_closed_loop_with_ecn_node(tmp_path, ros_domain, probe, model_dir):
    env = ros_env(ros_domain)
    sim = NodeProcess('exo_sim', 'sim_node', env=env, log_path=tmp_path / 'sim_node.log',
                      params={'speed_mps': 1.2, 'actuation_delay_s': 0.03, 'seed': 1})
    ecn = NodeProcess('exo_controller', 'ecn_node', env=env, log_path=tmp_path / 'ecn.log',
                      params={'model': str(model_dir), 'trigger': 'timer', 'rate_hz': 100.0,
                              'delay_s': 0.025, 'max_torque_nm': 50.0, 'watchdog_s': 0.2})
    try:
        wait_for_publishers(probe.node, 'joint_states', timeout_s=60)
        wait_for_publishers(probe.node, 'exo/torque_command', timeout_s=60)
        wait_until(lambda: len(probe.applied) > 0 and any(
            abs(v) > 0 for m in probe.applied for v in m.effort), 60, spin=probe.spin,
            what='a nonzero applied exo torque')
        wait_until(lambda: len(probe.commands) > 0, 60, spin=probe.spin,
                   what='a torque command at the probe')
        probe.clear()
        probe.spin(5.0)
        probe.drain_commands(timeout_s=20.0)
        assert sim.returncode is None, sim.output()
        assert ecn.returncode is None, ecn.output()
    finally:
        code_ecn = ecn.stop(signal.SIGINT)
        code_sim = sim.stop(signal.SIGINT)
    assert code_sim == 0, sim.output()
    assert code_ecn == 0, ecn.output()

    # joint_states: contract names and rate (mean over the window; timer jitter is allowed,
    # a 3 % margin covers the window edges on a loaded 2-core machine).
    t = np.array(probe.joint_times)
    rate_hz = (len(t) - 1) / (t[-1] - t[0])
    assert rate_hz >= 97.0, f'joint_states mean rate {rate_hz:.1f} Hz'
    msg = probe.joints[-1]
    assert msg.name[:4] == HIP_KNEE
    assert len(msg.position) == len(msg.name) == len(msg.velocity)
    stamps = 1e-9 * np.array([stamp_ns_of(m) for m in probe.joints])
    steps = np.diff(stamps)
    assert np.all(steps > 0)
    assert np.median(steps) == pytest.approx(0.01, abs=1e-6)  # 100 Hz of simulated time

    # moments stream: N*m/kg, finite, not all zero
    eff = np.array([m.effort[:4] for m in probe.moments])
    assert eff.shape[0] > 100 and np.isfinite(eff).all() and np.abs(eff).max() > 0.05

    # commands arrive and are applied: every applied torque is one of the commanded vectors.
    # The command list is not cleared with the window: when the test process spins late, rows
    # of both topics queued before probe.clear() arrive after it, and an applied row of the
    # window may carry a command from just before it (measured: with a cleared command list
    # the first ~50 applied rows of a lagging run matched no command, 0.06-0.27 N*m off).
    # Only applied rows stamped after the probe's first command (plus the actuation delay) are
    # checked: the probe sees ecn_node's publisher before that publisher has matched the probe,
    # and a reliable, volatile writer sends nothing to a reader it has not matched yet (CI, a
    # loaded machine: the first command reached the probe 1.8 s after the simulator's first).
    assert len(probe.commands) > 100
    commanded = np.array([[dict(zip(m.name, m.effort))[j] for j in HIP_KNEE]
                          for m in probe.commands])
    applied = np.array([m.effort for m in probe.applied])
    applied_ns = np.array([stamp_ns_of(m) for m in probe.applied])
    nonzero = np.abs(applied).max(axis=1) > 0
    assert nonzero.sum() > 0.5 * len(applied)
    first_command_ns = stamp_ns_of(probe.commands[0])
    checkable = nonzero & (applied_ns >= first_command_ns + int(0.03e9))
    # the 10 skipped rows and the 90 % leave room for rows at the window's edges
    checked = applied[checkable][10:]
    assert len(checked) >= 200, (
        f'{len(checked)} applied rows after the first command '
        f'({first_command_ns / 1e9:.2f} s); applied stamps {applied_ns[0] / 1e9:.2f}-'
        f'{applied_ns[-1] / 1e9:.2f} s')
    matched = [np.min(np.abs(commanded - row).max(axis=1)) < 1e-6 for row in checked]
    unmatched = [i for i, ok in enumerate(matched) if not ok]
    assert np.mean(matched) >= 0.9, (
        f'{np.mean(matched):.3f} of {len(checked)} applied rows match one of '
        f'{len(probe.commands)} commands; unmatched rows {unmatched[:5]} ... {unmatched[-5:]}; '
        f'applied stamps {applied_ns[0] / 1e9:.2f}-{applied_ns[-1] / 1e9:.2f} s, commands '
        f'{first_command_ns / 1e9:.2f}-{stamp_ns_of(probe.commands[-1]) / 1e9:.2f} s')


@pytest.mark.parametrize('params, words', [
    ({'policy': '/no/such/policy'}, ['/no/such/policy']),
    ({'publish_clock': 'maybe'}, ['publish_clock', 'maybe']),
    ({'seed': -1}, ["'seed'", '0 <= seed', '-1']),
    ({'slope_deg': '.nan'}, ["'slope_deg'", 'finite', 'nan']),
    ({'actuation_delay_s': 1e6}, ["'actuation_delay_s'", '<= 1 s', '1000000.0']),
    ({'speed_mps': 'fast'}, ["'speed_mps'", 'a number', 'fast']),
    ({'seed': 1.5}, ["'seed'", 'an integer']),
])
def test_bad_setting_exits_2_and_says_why(tmp_path, ros_domain, params, words):
    sim = NodeProcess('exo_sim', 'sim_node', env=ros_env(ros_domain),
                      log_path=tmp_path / 'sim_node.log', params=params)
    try:
        code = sim.wait(60)
    finally:
        sim.stop(signal.SIGKILL)  # a node that accepted the setting must not outlive the test
    out = sim.output()
    assert code == 2, out
    assert 'sim_node: cannot start' in out, out
    for word in words:
        assert word in out, out
    assert 'Traceback' not in out


def test_real_time_factor_publishes_clock(tmp_path, ros_domain, rclpy_init):
    from rosgraph_msgs.msg import Clock
    node = rclpy.create_node('clock_probe')
    clocks: list[float] = []
    joints: list[float] = []
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
    node.create_subscription(Clock, '/clock', lambda m: clocks.append(
        m.clock.sec + 1e-9 * m.clock.nanosec), qos)
    node.create_subscription(JointState, 'joint_states',
                             lambda m: joints.append(time.monotonic()), qos)
    sim = NodeProcess('exo_sim', 'sim_node', env=ros_env(ros_domain),
                      log_path=tmp_path / 'sim_node.log',
                      params={'real_time_factor': 2.0, 'policy': 'none'})

    def spin(duration_s):
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.005)
    try:
        wait_until(lambda: len(clocks) > 10, 60, spin=lambda: spin(0.05), what='/clock')
        clocks.clear()
        joints.clear()
        spin(3.0)
    finally:
        code = sim.stop(signal.SIGINT)
        node.destroy_node()
    assert code == 0, sim.output()
    assert np.all(np.diff(clocks) > 0)
    sim_span = clocks[-1] - clocks[0]
    wall_rate = (len(joints) - 1) / (joints[-1] - joints[0])
    assert wall_rate > 150.0  # 2 x 100 Hz of simulated time, statistical
    assert sim_span == pytest.approx(2.0 * 3.0, rel=0.2)


def _publish_commands(node, pub, names, efforts, count):
    for _ in range(count):
        pub.publish(JointState(name=names, effort=efforts))
        rclpy.spin_once(node, timeout_sec=0.01)


def test_integer_settings_run_and_bad_commands_are_logged_per_problem(
        tmp_path, ros_domain, rclpy_init):
    node = rclpy.create_node('command_probe')
    pub = node.create_publisher(JointState, 'exo/torque_command',
                                QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE))
    # integers for double parameters, as ROS users type them; a misspelt one is named
    sim = NodeProcess('exo_sim', 'sim_node', env=ros_env(ros_domain),
                      log_path=tmp_path / 'sim_node.log',
                      params={'speed_mps': 1, 'real_time_factor': 1, 'policy': 'none',
                              'sped_mps': 2.0})
    joints = ['hip_flexion_l', 'hip_flexion_r', 'knee_flexion_l', 'knee_flexion_r']
    problems = [(joints[:3], [1.0] * 3, 'missing joints'),
                (joints + ['knee_flexion_r'], [1.0] * 5, 'more than once'),
                (joints, [1.0, float('nan'), 1.0, 1.0], 'non-finite')]
    try:
        wait_until(lambda: node.count_subscribers('exo/torque_command') >= 1, 60,
                   spin=lambda: rclpy.spin_once(node, timeout_sec=0.05), what='sim_node')
        assert 'speed 1.0 m/s' in sim.output(), sim.output()
        for names, efforts, _ in problems:
            _publish_commands(node, pub, names, efforts, 30)
            time.sleep(1.1)  # the log takes at most one line per second
        wait_until(lambda: problems[-1][2] in sim.output(), 10, what='the last problem logged')
    finally:
        code = sim.stop(signal.SIGINT)
        node.destroy_node()
    out = sim.output()
    assert code == 0, out
    for _, _, words in problems:
        assert out.count(words) == 1, out  # each distinct problem once, 30 commands each
    assert "'sped_mps' is not a parameter of sim_node" in out and "'speed_mps'?" in out
