"""ecn_node in-process with real rclpy: parameters, validation, message-mode output."""

import os
import resource

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from exo_controller.core.ecn_torch import make_network
from exo_controller.core.errors import ConfigError, ModelError
from exo_controller.core.features import JOINT_NAMES
from exo_controller.core.model_io import save_model
from exo_controller.core.ecn_params import ECN_NODE_SPEC
from exo_controller.ros.ecn_node import EcnNode, RELIABLE_DEPTH
from exo_controller.ros.node_main import set_process_scheduling
from helpers.ros_env import wait_until


@pytest.fixture
def model_dir(tmp_path):
    return save_model(tmp_path / 'ecn_test', make_network(3), name='ecn_test', terrain='level',
                      training={'note': 'test network, untrained'})


def make_node(**params):
    return EcnNode(parameter_overrides=[Parameter(k, value=v) for k, v in params.items()])


def test_parameters_declared_with_descriptions(rclpy_init, model_dir):
    node = make_node(model=str(model_dir))
    try:
        for spec in ECN_NODE_SPEC.params:
            descriptor = node.describe_parameter(spec.name)
            assert descriptor.description == spec.description, spec.name
            assert descriptor.read_only is not spec.runtime, spec.name
        assert node.config.controller.delay_s == 0.025
        assert node.config.trigger == 'timer'
    finally:
        node.destroy_node()


@pytest.mark.parametrize('params, error, text', [
    ({'trigger': 'sometimes'}, ConfigError, "'trigger'"),
    ({'rate_hz': 0.0}, ConfigError, "'rate_hz'"),
    ({'delay_s': -0.1}, ConfigError, "'delay_s'"),
    ({'joint_names': ['a', 'b']}, ConfigError, "'joint_names'"),
    ({'model': '/nonexistent/model'}, ModelError, '/nonexistent/model'),
    ({'slew_rate_nm_s': -1.0}, ConfigError, "'slew_rate_nm_s'.*>= 0"),
    ({'rate_hz': 'fast'}, ConfigError, "'rate_hz'.*a number, not str"),
    ({'trigger': 3}, ConfigError, "'trigger'.*a string, not int"),
    ({'realtime_priority': 100}, ConfigError, "'realtime_priority'"),
])
def test_bad_parameters_refuse_to_start(rclpy_init, model_dir, params, error, text):
    with pytest.raises(error, match=text):
        make_node(**{'model': str(model_dir), **params})


def test_realtime_priority_puts_every_thread_on_sched_fifo(rclpy_init, model_dir):
    permitted = os.geteuid() == 0 or resource.getrlimit(resource.RLIMIT_RTPRIO)[0] >= 1
    node = make_node(model=str(model_dir), realtime_priority=1)
    try:
        policies = {os.sched_getscheduler(int(tid)) for tid in os.listdir('/proc/self/task')}
        # not permitted: the node warns and keeps the normal scheduler
        assert policies == ({os.SCHED_FIFO} if permitted else {os.SCHED_OTHER})
    finally:
        set_process_scheduling(0)
        node.destroy_node()
    assert {os.sched_getscheduler(int(tid)) for tid in os.listdir('/proc/self/task')} == \
        {os.SCHED_OTHER}


def test_reliable_input_queue_holds_a_fast_replay(rclpy_init, model_dir):
    node = make_node(model=str(model_dir), trigger='message', sensor_qos='reliable')
    try:
        (sub,) = [s for s in node.subscriptions if s.topic_name == '/joint_states']
        assert sub.qos_profile.depth == RELIABLE_DEPTH >= 2000  # a 20 s trial at 100 Hz
        assert sub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
        assert node.torque_pub.qos_profile.depth == RELIABLE_DEPTH
    finally:
        node.destroy_node()


def test_message_mode_publishes_one_command_per_sample(rclpy_init, model_dir):
    node = make_node(model=str(model_dir), trigger='message', sensor_qos='reliable')
    probe = rclpy.create_node('probe')
    qos = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
    pub = probe.create_publisher(JointState, 'joint_states', qos)
    got = []
    probe.create_subscription(JointState, 'exo/torque_command', got.append, qos)
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(probe)
    try:
        wait_until(lambda: probe.count_subscribers('joint_states') >= 1 and
                   probe.count_publishers('exo/torque_command') >= 1, 20,
                   spin=lambda: executor.spin_once(timeout_sec=0.01), what='discovery')
        for k in range(10):
            msg = JointState(name=list(JOINT_NAMES), position=[0.2, -0.1, 0.5, 0.3],
                             velocity=[0.0] * 4)
            msg.header.stamp.sec, msg.header.stamp.nanosec = 2, k * 10_000_000
            pub.publish(msg)
            for _ in range(20):
                executor.spin_once(timeout_sec=0.005)
        wait_until(lambda: len([m for m in got if m.header.stamp.sec == 2]) >= 10, 10,
                   spin=lambda: executor.spin_once(timeout_sec=0.01), what='commands')
    finally:
        executor.shutdown()
        probe.destroy_node()
        node.destroy_node()
    # the watchdog may publish one stale zero (stamped with the clock) before the first input
    got = [m for m in got if m.header.stamp.sec == 2]
    assert len(got) == 10
    efforts = np.array([m.effort for m in got])
    assert not efforts[:3].any()            # warming up: 3 samples
    assert np.abs(efforts[3:]).max() > 0    # ECN output from the 4th sample on
    assert np.abs(efforts).max() <= 50.0
    assert got[9].header.stamp.nanosec == 90_000_000


def test_use_sim_time_drives_clock_and_watchdog(rclpy_init, model_dir):
    from rosgraph_msgs.msg import Clock

    node = make_node(model=str(model_dir), trigger='message', use_sim_time=True)
    probe = rclpy.create_node('clock_probe')
    clock_pub = probe.create_publisher(Clock, '/clock', 10)
    got = []
    probe.create_subscription(JointState, 'exo/torque_command', got.append, 10)
    executor = rclpy.executors.SingleThreadedExecutor()
    executor.add_node(node)
    executor.add_node(probe)
    try:
        wait_until(lambda: probe.count_subscribers('/clock') >= 1 and
                   probe.count_publishers('exo/torque_command') >= 1, 20,
                   spin=lambda: executor.spin_once(timeout_sec=0.01), what='discovery')
        for k in range(60):  # 0.6 s of simulated time from t = 1000 s, no joint states
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = 1000, k * 10_000_000
            clock_pub.publish(msg)
            for _ in range(5):
                executor.spin_once(timeout_sec=0.002)
        wait_until(lambda: len(got) >= 1, 10,
                   spin=lambda: executor.spin_once(timeout_sec=0.01), what='watchdog zero')
    finally:
        executor.shutdown()
        probe.destroy_node()
        node.destroy_node()
    # the watchdog ran on simulated time and stamped its zero with the simulated clock
    assert got[0].header.stamp.sec == 1000
    assert not any(got[0].effort)


def test_integers_for_double_parameters_are_accepted(rclpy_init, model_dir):
    node = make_node(model=str(model_dir), rate_hz=100, watchdog_s=1, slew_rate_nm_s=20,
                     max_torque_nm=30)
    try:
        assert node.config.rate_hz == 100.0 and node.config.controller.watchdog_s == 1.0
        assert node.config.controller.slew_rate_nm_s == 20.0
        assert node.config.controller.max_torque_nm == 30.0
    finally:
        node.destroy_node()


def test_delay_table_of_tune_delay_sets_the_output_delay(rclpy_init, model_dir, tmp_path):
    """The table exo-eval tune-delay writes is what ecn_node loads (format shared)."""
    import json

    from exo_eval.core.delay_tuning import tune
    recs = [{'condition': 'incline_5', 'subject': 'A', 'model': 'ecn_incline_5',
             'model_role': 'matched', 'delay_s': d,
             'power': {'hip': {'pred': {'MP': mp}}, 'knee': {'pred': {'MP': 0.0}}}}
            for d, mp in ((0.0, 0.1), (0.08, 0.4), (0.15, 0.2))]
    table = tmp_path / 'delay_table.json'
    table.write_text(json.dumps(tune(recs)))
    node = make_node(model=str(model_dir), delay_table=str(table), condition='incline_5')
    try:
        assert node.config.controller.output_delay_s == pytest.approx(0.08)
    finally:
        node.destroy_node()
    with pytest.raises(ConfigError, match="'condition'.*incline_5"):
        make_node(model=str(model_dir), delay_table=str(table), condition='level_1.2')
