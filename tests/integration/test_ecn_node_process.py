"""ecn_node started with `ros2 run`: published torques equal the core's offline output."""

from __future__ import annotations

import signal

import numpy as np
import pytest
import rclpy
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from exo_controller.core.controller import ControllerConfig, EcnController, JointSample
from exo_controller.core.ecn_torch import make_network
from exo_controller.core.features import JOINT_NAMES
from exo_controller.core.model_io import load_model, save_model
from exo_controller.core.stamps import stamp_to_ns
from helpers.kinematics import schwartz_kinematics
from helpers.messages import joint_state
from helpers.ros_env import NodeProcess, ros_env, wait_for_subscribers, wait_until

START_NS = 5_000_000_000


@pytest.fixture
def model_dir(tmp_path):
    return save_model(tmp_path / 'models' / 'ecn_test', make_network(11), name='ecn_test',
                      terrain='level', training={'note': 'test network, untrained'})


class Probe:
    """In-process publisher of joint_states and recorder of the controller's outputs."""

    def __init__(self):
        self.node = rclpy.create_node('probe')
        reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.node.create_publisher(JointState, 'joint_states', reliable)
        self.torques: list[JointState] = []
        self.commands: list[Float64MultiArray] = []
        self.node.create_subscription(JointState, 'exo/torque_command', self.torques.append,
                                      reliable)
        self.node.create_subscription(Float64MultiArray, 'exo_controller/commands',
                                      self.commands.append, reliable)

    def spin(self, duration_s=0.0):
        end = self.node.get_clock().now().nanoseconds + duration_s * 1e9
        rclpy.spin_once(self.node, timeout_sec=0.005)
        while self.node.get_clock().now().nanoseconds < end:
            rclpy.spin_once(self.node, timeout_sec=0.005)

    def wait_torque_publisher(self):
        wait_until(lambda: self.node.count_publishers('exo/torque_command') >= 1, 30,
                   spin=self.spin, what='ecn_node publisher')

    def handshake(self, names=JOINT_NAMES):
        """Publish warm-up samples until a command comes back, so both links are matched.

        Warm-up stamps lie 4 s before START_NS: the gap restarts the controller's history, so
        the measured sequence starts from a fresh controller, like the offline reference.
        """
        self.wait_torque_publisher()
        wait_for_subscribers(self.node, 'joint_states', timeout_s=30)
        k = 0

        def reply():
            nonlocal k
            self.pub.publish(joint_state(1_000_000_000 + k * 10_000_000, names, [0.1] * 4,
                                         [0.0] * 4))
            k += 1
            self.spin(0.02)
            return len(self.torques) > 0
        wait_until(reply, 30, what='a first torque command')
        self.spin(0.3)
        self.torques.clear()
        self.commands.clear()

    def close(self):
        self.node.destroy_node()


@pytest.fixture
def probe(rclpy_init):
    p = Probe()
    yield p
    p.close()


def start_ecn(tmp_path, ros_domain, **params):
    return NodeProcess('exo_controller', 'ecn_node', env=ros_env(ros_domain),
                       log_path=tmp_path / 'ecn_node.log', params=params)


def test_message_mode_matches_offline_core(tmp_path, ros_domain, probe, model_dir):
    _, angle, velocity = schwartz_kinematics(3.0)
    node = start_ecn(tmp_path, ros_domain, model=str(model_dir), trigger='message',
                     sensor_qos='reliable', commands_topic='exo_controller/commands')
    try:
        probe.handshake()
        for k in range(len(angle)):
            probe.pub.publish(joint_state(START_NS + k * 10_000_000, JOINT_NAMES, angle[k],
                                          velocity[k]))
            # 100 Hz, as recorded; draining the probe's readers keeps up with Fast DDS'
            # data-sharing delivery (samples a reader has not taken in time are overwritten)
            probe.spin(0.01)
        wait_until(lambda: len(probe.torques) >= len(angle), 20, spin=probe.spin,
                   what=f'all torque commands (have {len(probe.torques)})')
    finally:
        code = node.stop(signal.SIGINT)
    assert code == 0, node.output()
    offline = EcnController(load_model(model_dir).numpy_net, ControllerConfig())
    expected = {}
    for k in range(len(angle)):
        cmd = offline.step(JointSample(START_NS + k * 10_000_000, angle[k], velocity[k]))
        expected[cmd.stamp_ns] = cmd.torque_nm
    got = {stamp_to_ns(m.header.stamp): np.array(m.effort)
           for m in probe.torques}
    # a watchdog zero (input stalled > watchdog_s on a loaded machine) carries the node's clock
    # as its stamp, far from the input stamps: it is zero and not a reply to an input
    watchdog = {s for s in got if s > 10 ** 15}
    assert all(not got[s].any() for s in watchdog)
    got = {s: t for s, t in got.items() if s not in watchdog}
    assert set(got) == set(expected)
    worst = max(float(np.max(np.abs(got[s] - expected[s]))) for s in expected)
    assert worst <= 1e-6
    assert max(float(np.max(np.abs(t))) for t in got.values()) > 0.1  # not all zero
    assert probe.torques[0].name == list(JOINT_NAMES)
    assert len(probe.commands) == len(probe.torques)  # watchdog zeros go to both topics
    np.testing.assert_allclose(probe.commands[-1].data, probe.torques[-1].effort)


def test_timer_mode_rate_watchdog_and_mapping(tmp_path, ros_domain, probe, model_dir):
    device = ['L_hip', 'R_hip', 'L_knee', 'R_knee']
    _, angle, velocity = schwartz_kinematics(2.0)
    node = start_ecn(tmp_path, ros_domain, model=str(model_dir), trigger='timer', rate_hz=100.0,
                     joint_names=device, watchdog_s=0.1)
    try:
        probe.handshake(device)
        probe.spin(0.3)  # watchdog zeroes the warm-up command
        probe.torques.clear()
        t0 = probe.node.get_clock().now().nanoseconds
        for k in range(len(angle)):
            probe.pub.publish(joint_state(START_NS + k * 10_000_000, device, angle[k],
                                          velocity[k]))
            probe.spin(0.01)
        n_live = len(probe.torques)
        span_s = (probe.node.get_clock().now().nanoseconds - t0) * 1e-9
        probe.spin(0.5)  # input stopped: the watchdog must zero the command
    finally:
        code = node.stop(signal.SIGINT)
    assert code == 0, node.output()
    rate = n_live / span_s
    assert 80.0 <= rate <= 120.0, rate  # statistical: mean rate over ~2 s
    live = [m for m in probe.torques[:n_live] if any(m.effort)]
    assert len(live) > 0.5 * n_live
    assert probe.torques[-1].name == device
    assert not any(probe.torques[-1].effort)


def test_missing_joints_give_zero_torque_and_one_warning(tmp_path, ros_domain, probe, model_dir):
    node = start_ecn(tmp_path, ros_domain, model=str(model_dir), trigger='message',
                     sensor_qos='reliable')
    try:
        probe.handshake()
        for k in range(20):
            probe.pub.publish(joint_state(START_NS + k * 10_000_000, JOINT_NAMES[:2],
                                          [0.1, 0.2], [0.0, 0.0]))
            probe.spin(0.01)
        wait_until(lambda: len(probe.torques) >= 20, 20, spin=probe.spin, what='commands')
        assert node.returncode is None  # still running
    finally:
        node.stop(signal.SIGINT)
    assert all(not any(m.effort) for m in probe.torques)
    assert node.output().count('lacks') == 1


@pytest.mark.parametrize('problem', ['missing', 'corrupt'])
def test_bad_model_exits_nonzero_naming_the_file(tmp_path, ros_domain, model_dir, problem):
    if problem == 'missing':
        target = tmp_path / 'no_such_model'
    else:
        (model_dir / 'weights.safetensors').write_bytes(b'\0' * 64)
        target = model_dir
    node = start_ecn(tmp_path, ros_domain, model=str(target))
    code = node.wait(60)
    assert code != 0
    out = node.output()
    assert str(target) in out
    assert 'Traceback' not in out


def test_integer_parameters_start_and_a_misspelt_one_is_named(tmp_path, ros_domain, model_dir):
    node = start_ecn(tmp_path, ros_domain, model=str(model_dir), rate_hz=100, watchdog_s=1,
                     watchdg_s=0.5)
    try:
        wait_until(lambda: "model 'ecn_test'" in node.output() or node.returncode is not None,
                   60, what='ecn_node start')
        out = node.output()
        assert node.returncode is None, out
        assert 'rate=100.0 Hz' in out, out
        assert "'watchdg_s' is not a parameter of ecn_node" in out, out
        assert "did you mean 'watchdog_s'?" in out, out
    finally:
        assert node.stop(signal.SIGINT) == 0, node.output()


@pytest.mark.parametrize('params, words', [
    ({'slew_rate_nm_s': -1.0}, ["'slew_rate_nm_s'", '>= 0']),
    ({'rate_hz': 'fast'}, ["'rate_hz'", 'a number, not str']),
])
def test_bad_parameter_exits_2_without_traceback(tmp_path, ros_domain, model_dir, params, words):
    node = start_ecn(tmp_path, ros_domain, model=str(model_dir), **params)
    code = node.wait(60)
    out = node.output()
    assert code == 2, out
    assert 'ecn_node: cannot start' in out and 'Traceback' not in out, out
    for word in words:
        assert word in out, out
