"""ecn_node's publish path: reused messages carry exactly each command; the node clock.

The node writes every command into one preallocated JointState (and Float64MultiArray) in
place. These tests check that what arrives over ROS is, command for command, the stamp and the
bit pattern of the torque the controller returned (a reused buffer that leaked an earlier
command, or a rounding on the way, would show), that the messages look as a freshly built one
did (names, empty position/velocity, empty frame_id), and that the node clock read per sample
is the ROS clock: simulated time under use_sim_time, system time otherwise.
"""

import time

import numpy as np
import pytest
import rclpy
from rclpy.clock import ClockType
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.time import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from exo_controller.core.controller import Status, TorqueCommand
from exo_controller.core.features import N_JOINTS
from exo_controller.ros.ecn_node import CommandOutbox, EcnNode
from helpers.ros_env import wait_until

DEVICE_NAMES = ['L_hip', 'R_hip', 'L_knee', 'R_knee']
N_SAMPLES = 40
STAMP0_NS = 7_000_000_000


def bits(values) -> np.ndarray:
    return np.asarray(values, dtype=np.float64).view(np.uint64)


def gait_sample(k: int) -> JointState:
    """Sample ``k`` of a 1 Hz stride at 100 Hz stamps, in JOINT_NAMES order, device names."""
    t = k * 0.01
    phase = 2 * np.pi * t + np.array([0.0, np.pi, 0.3, np.pi + 0.3])
    angle = np.array([0.4, 0.4, 0.5, 0.5]) * np.sin(phase) + np.array([0.0, 0.0, 0.6, 0.6])
    velocity = 2 * np.pi * np.array([0.4, 0.4, 0.5, 0.5]) * np.cos(phase)
    msg = JointState(name=list(DEVICE_NAMES), position=angle.tolist(),
                     velocity=velocity.tolist())
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(STAMP0_NS + k * 10_000_000,
                                                            1_000_000_000)
    return msg


def make_node(models_dir, **params) -> EcnNode:
    params = {'model': str(models_dir / 'ecn_level'), 'joint_names': DEVICE_NAMES, **params}
    return EcnNode(parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def test_outbox_rewrites_the_same_messages_with_each_command():
    outbox = CommandOutbox(DEVICE_NAMES, commands=True)
    torque_msg, commands_msg = outbox.torque_msg, outbox.commands_msg
    effort, data = torque_msg.effort, commands_msg.data
    rng = np.random.default_rng(5)
    commands = [TorqueCommand(123_456_789_012, rng.normal(0.0, 20.0, N_JOINTS), Status.OK),
                TorqueCommand(-1_500_000_000, np.array([-0.0, 5e-324, -50.0, 1 / 3]),
                              Status.OK),
                TorqueCommand(2**62 + 7, np.zeros(N_JOINTS), Status.BAD_INPUT)]
    for command in commands:
        outbox.write(command)
        expected = JointState()
        expected.header.stamp.sec, expected.header.stamp.nanosec = divmod(
            command.stamp_ns, 1_000_000_000)
        expected.name = list(DEVICE_NAMES)
        expected.effort = command.torque_nm.tolist()
        assert torque_msg == expected
        np.testing.assert_array_equal(bits(torque_msg.effort), bits(command.torque_nm))
        np.testing.assert_array_equal(bits(commands_msg.data), bits(command.torque_nm))
        # the same objects every time: nothing is rebuilt per command
        assert outbox.torque_msg is torque_msg and torque_msg.effort is effort
        assert outbox.commands_msg is commands_msg and commands_msg.data is data
    assert torque_msg.header.frame_id == '' and len(torque_msg.position) == 0
    assert len(torque_msg.velocity) == 0 and commands_msg.layout == Float64MultiArray().layout


def test_outbox_without_commands_topic_has_no_commands_message():
    outbox = CommandOutbox(DEVICE_NAMES, commands=False)
    outbox.write(TorqueCommand(10, np.array([1.0, 2.0, 3.0, 4.0]), Status.OK))
    assert outbox.commands_msg is None
    assert list(outbox.torque_msg.effort) == [1.0, 2.0, 3.0, 4.0]


def test_outbox_refuses_a_command_of_the_wrong_size():
    outbox = CommandOutbox(DEVICE_NAMES, commands=False)
    with pytest.raises(ValueError):
        outbox.write(TorqueCommand(10, np.zeros(N_JOINTS + 1), Status.OK))


def test_published_messages_carry_each_command_bit_for_bit(rclpy_init, untrained_models_dir):
    node = make_node(untrained_models_dir, trigger='message', sensor_qos='reliable',
                     commands_topic='exo/commands')
    returned = []
    step = node.controller.step

    def recording_step(*args):
        command = step(*args)
        returned.append(command)
        return command

    node.controller.step = recording_step
    probe = rclpy.create_node('publish_probe')
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pub = probe.create_publisher(JointState, 'joint_states', qos)
    torques, datas = [], []
    probe.create_subscription(JointState, 'exo/torque_command', torques.append, qos)
    probe.create_subscription(Float64MultiArray, 'exo/commands', datas.append, qos)
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(probe)
    try:
        wait_until(lambda: probe.count_subscribers('joint_states') >= 1
                   and probe.count_publishers('exo/torque_command') >= 1
                   and probe.count_publishers('exo/commands') >= 1
                   and node.torque_pub.get_subscription_count() >= 1
                   and node.commands_pub.get_subscription_count() >= 1, 20,
                   spin=lambda: executor.spin_once(timeout_sec=0.01), what='discovery')
        for k in range(N_SAMPLES):
            pub.publish(gait_sample(k))
            for _ in range(5):
                executor.spin_once(timeout_sec=0.002)
        wait_until(lambda: len(returned) >= N_SAMPLES and len(datas) >= len(torques)
                   and len([m for m in torques if m.header.stamp.sec >= 7]) >= N_SAMPLES, 20,
                   spin=lambda: executor.spin_once(timeout_sec=0.01), what='commands')
    finally:
        executor.shutdown()
        probe.destroy_node()
        node.destroy_node()
    assert len(returned) == N_SAMPLES
    assert len(datas) == len(torques)  # one Float64MultiArray per JointState, same order
    # the watchdog may publish one stale zero (stamped with the clock) before the first input
    pairs = [(m, d) for m, d in zip(torques, datas) if m.header.stamp.sec >= 7]
    assert len(pairs) == N_SAMPLES
    outputs = np.array([c.torque_nm for c in returned])
    assert np.abs(outputs[3:]).min(axis=0).max() > 0 and len({*outputs[3:, 0]}) > 30
    for k, ((msg, data), command) in enumerate(zip(pairs, returned)):
        assert command.stamp_ns == STAMP0_NS + k * 10_000_000
        assert msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec == \
            command.stamp_ns, f'sample {k}'
        assert list(msg.name) == DEVICE_NAMES and msg.header.frame_id == ''
        assert len(msg.position) == 0 and len(msg.velocity) == 0
        np.testing.assert_array_equal(bits(msg.effort), bits(command.torque_nm),
                                      err_msg=f'sample {k}')
        np.testing.assert_array_equal(bits(data.data), bits(command.torque_nm),
                                      err_msg=f'sample {k}')


def test_node_clock_is_simulated_time_under_use_sim_time(rclpy_init, untrained_models_dir):
    node = make_node(untrained_models_dir, trigger='message', use_sim_time=True)
    try:
        for now_ns in (1_000_000_000_123, 5, 2**62 + 1):
            node.get_clock().set_ros_time_override(Time(nanoseconds=now_ns,
                                                        clock_type=ClockType.ROS_TIME))
            assert node._now_ns() == now_ns == node.get_clock().now().nanoseconds
    finally:
        node.destroy_node()


def test_node_clock_is_system_time_without_use_sim_time(rclpy_init, untrained_models_dir):
    node = make_node(untrained_models_dir, trigger='message')
    try:
        before_ns = time.time_ns()
        now_ns = node._now_ns()
        after_ns = time.time_ns()
        assert before_ns <= now_ns <= after_ns
        assert isinstance(now_ns, int)
    finally:
        node.destroy_node()
