"""evaluator_node in-process with the real replay_node and ecn_node: same metrics as offline.

All three nodes run in one SingleThreadedExecutor; ecn_node gets its parameters from a params
file addressed to its node name (its constructor takes no overrides).
"""

from __future__ import annotations

import json

from helpers.ros_env import wait_until
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
import yaml

from exo_controller.core.ecn_torch import make_network
from exo_controller.core.model_io import save_model
from exo_controller.ros.ecn_node import EcnNode
from exo_eval.core.bags import write_trial
from exo_eval.core.errors import InputFileError
from exo_eval.core.evaluate import evaluate_trials
from exo_eval.core.synthetic import synthetic_trial
from exo_eval.ros.evaluator_node import EvaluatorNode
from exo_eval.ros.replay_node import ReplayNode


@pytest.fixture
def setup(ros_domain, tmp_path):
    """A trial bag, a test network as models/ecn_level, rclpy with ecn_node's params file."""
    trial = synthetic_trial(duration_s=4.0, seed=5, nan_run=(120, 140))
    bag = write_trial(trial, tmp_path / 'bags' / 'trial')
    model_dir = save_model(tmp_path / 'models' / 'ecn_level', make_network(11), name='ecn_level',
                           terrain='level', training={'note': 'untrained test network'})
    params = tmp_path / 'ecn.yaml'
    params.write_text(yaml.safe_dump({'ecn_node': {'ros__parameters': {
        'model': str(model_dir), 'trigger': 'message', 'delay_s': 0.025}}}))
    rclpy.init(args=['--ros-args', '--params-file', str(params)])
    yield trial, bag, tmp_path
    for node in CREATED:
        node.destroy_node()  # no participant may outlive its test (stale TRANSIENT_LOCAL data)
    CREATED.clear()
    rclpy.try_shutdown()


CREATED: list = []


def make_nodes(bag, out_dir, rate=5.0, **evaluator_params):
    replay = ReplayNode(parameter_overrides=[
        Parameter('bag', value=str(bag)), Parameter('rate', value=rate),
        Parameter('wait_for_subscribers', value=2),
        Parameter('wait_for_moment_subscribers', value=1),
        Parameter('start_delay_s', value=0.3)])
    evaluator = EvaluatorNode(parameter_overrides=[
        Parameter('out_dir', value=str(out_dir)), Parameter('figures', value=False),
        *[Parameter(k, value=v) for k, v in evaluator_params.items()]])
    ecn = EcnNode()
    CREATED.extend([replay, ecn, evaluator])
    return replay, ecn, evaluator


def connected_executor(replay, ecn, evaluator) -> SingleThreadedExecutor:
    """Spin until the controller's command publisher reached the evaluator, then add replay."""
    executor = SingleThreadedExecutor()
    executor.add_node(ecn)
    executor.add_node(evaluator)
    wait_until(lambda: ecn.torque_pub.get_subscription_count() >= 1, 20.0,
               spin=lambda: executor.spin_once(timeout_sec=0.01), what='command subscription')
    executor.add_node(replay)
    return executor


def offline_record(trial, models_dir):
    result = evaluate_trials([trial], models_dir=models_dir, delays_s=[0.0], with_profiles=False)
    return result.records[0]


def test_ros_metrics_equal_offline(setup):
    """replay -> ecn_node -> evaluator gives the offline record's xcorr and power numbers."""
    trial, bag, tmp = setup
    # real time: in one executor on the shared CPUs, ecn_node's 50-deep input queue overflows
    # at a few times real time (see the report); equality is what is tested here
    replay, ecn, evaluator = make_nodes(bag, tmp / 'out', rate=1.0)
    executor = connected_executor(replay, ecn, evaluator)
    wait_until(lambda: evaluator.finished, 60.0,
               spin=lambda: executor.spin_once(timeout_sec=0.01), what='evaluation')
    executor.shutdown()
    assert evaluator.exit_code == 0
    doc = json.loads((tmp / 'out' / 'metrics.json').read_text())
    assert (tmp / 'out' / 'table1.md').is_file()
    rec = doc['trials'][0]
    counts = doc['inputs']['stream_counts']
    assert counts['samples'] == len(trial.time_s) and counts['missing_commands'] == 0
    assert doc['inputs']['incomplete_reasons'] == [] and rec['incomplete'] is False
    ref = offline_record(trial, tmp / 'models')
    assert (rec['subject'], rec['condition'], rec['model']) == \
        (ref['subject'], ref['condition'], ref['model'])
    for key, value in ref['xcorr'].items():
        assert rec['xcorr'][key] == pytest.approx(value, abs=0.02), key
    for joint in ('hip', 'knee'):
        for who in ('pred', 'gt'):
            assert rec['power'][joint][who]['MP'] == pytest.approx(
                ref['power'][joint][who]['MP'], abs=0.02)


def test_controller_dying_mid_run_marks_trial_incomplete(setup):
    """Commands stop halfway: metrics of what arrived, incomplete, reason given."""
    trial, bag, tmp = setup
    replay, ecn, evaluator = make_nodes(bag, tmp / 'out', rate=2.0)
    executor = connected_executor(replay, ecn, evaluator)
    half = len(trial.time_s) // 2
    wait_until(lambda: evaluator.aligner.n_commands >= half, 60.0,
               spin=lambda: executor.spin_once(timeout_sec=0.005), what='half the commands')
    executor.remove_node(ecn)
    CREATED.remove(ecn)
    ecn.destroy_node()  # the controller dies
    wait_until(lambda: evaluator.finished, 60.0,
               spin=lambda: executor.spin_once(timeout_sec=0.01), what='evaluation')
    executor.shutdown()
    doc = json.loads((tmp / 'out' / 'metrics.json').read_text())
    rec = doc['trials'][0]
    assert rec['incomplete'] is True
    assert any('controller stopped' in r for r in doc['inputs']['incomplete_reasons'])
    assert doc['inputs']['stream_counts']['samples'] == len(trial.time_s)
    assert 0.3 < rec['coverage'] < 0.8
    assert rec['xcorr']['hip_torque'] is not None


def test_shutdown_before_any_data_writes_nothing(setup):
    """No ground truth at all: exit code 1 and no metrics.json."""
    _, _, tmp = setup
    evaluator = EvaluatorNode(parameter_overrides=[Parameter('out_dir', value=str(tmp / 'o'))])
    CREATED.append(evaluator)
    evaluator.finish('shutdown')
    assert evaluator.exit_code == 1 and not (tmp / 'o' / 'metrics.json').exists()


def test_metadata_from_the_bag_parameter(setup):
    """With ``bag`` set, subject/condition/mass come from the bag; a bad bag names itself."""
    trial, bag, tmp = setup
    evaluator = EvaluatorNode(parameter_overrides=[Parameter('out_dir', value=str(tmp / 'o')),
                                                   Parameter('bag', value=str(bag))])
    CREATED.append(evaluator)
    assert evaluator.metadata == {'subject': trial.subject, 'condition': trial.condition,
                                  'speed_mps': trial.speed_mps, 'slope_deg': trial.slope_deg,
                                  'mass_kg': trial.mass_kg}
    with pytest.raises(InputFileError, match='missing_bag'):
        EvaluatorNode(parameter_overrides=[Parameter('out_dir', value=str(tmp / 'o')),
                                           Parameter('bag', value=str(tmp / 'missing_bag'))])


def test_device_joint_names_are_mapped(setup):
    """With joint_names set like ecn_node's, streams with device names reach the aligner."""
    import numpy as np
    from sensor_msgs.msg import JointState
    _, _, tmp = setup
    names = ['lh', 'rh', 'lk', 'rk']
    node = EvaluatorNode(parameter_overrides=[
        Parameter('out_dir', value=str(tmp / 'out')), Parameter('figures', value=False),
        Parameter('joint_names', value=names)])
    CREATED.append(node)
    msg = JointState()
    msg.header.stamp.sec = 1
    msg.name = ['rk', 'ankle', 'lh', 'lk', 'rh']  # any order, extra joints ignored
    msg.position = [0.4, 9.0, 0.1, 0.3, 0.2]
    msg.velocity = [4.0, 9.0, 1.0, 3.0, 2.0]
    node._on_joint_state(msg)
    assert node.aligner.n_joint_states == 1
    np.testing.assert_array_equal(node.mapper.select(msg.name, msg.position),
                                  [0.1, 0.2, 0.3, 0.4])
    contract = JointState()
    contract.name = ['hip_flexion_l', 'hip_flexion_r', 'knee_flexion_l', 'knee_flexion_r']
    contract.position = contract.velocity = [0.0] * 4
    node._on_joint_state(contract)  # the contract names are not this device's: dropped
    assert node.aligner.n_joint_states == 1


def test_bad_joint_names_refused(setup):
    from exo_eval.core.errors import ExoEvalError
    _, _, tmp = setup
    with pytest.raises(ExoEvalError, match='joint_names'):
        EvaluatorNode(parameter_overrides=[
            Parameter('out_dir', value=str(tmp / 'out')),
            Parameter('joint_names', value=['a', 'a', 'b', 'c'])])


def test_integer_for_a_double_parameter_is_accepted(setup):
    _, _, tmp = setup
    node = EvaluatorNode(parameter_overrides=[Parameter('out_dir', value=str(tmp / 'out')),
                                              Parameter('delay_s', value=0),
                                              Parameter('drain_s', value=2)])
    try:
        assert node.config.delay_s == 0.0 and node.config.drain_s == 2.0
    finally:
        node.destroy_node()
