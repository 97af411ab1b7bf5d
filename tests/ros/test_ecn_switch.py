"""ecn_node switches models while running, through the standard SetParameters service."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import rclpy
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from exo_controller.core.features import build_feature_windows, JOINT_NAMES
from exo_controller.core.model_io import default_models_dir, load_model
from exo_controller.core.model_switch import blend_sequences, TorqueSource
from exo_controller.ros.ecn_node import EcnNode
from helpers.kinematics import schwartz_kinematics
from helpers.messages import joint_state, stamp_ns_of
from helpers.ros_env import wait_until

SWITCH_AT = 150
BLEND_S = 0.1


class Rig:
    """ecn_node (message mode) and a probe that feeds it gait and calls its services."""

    def __init__(self, **params):
        overrides = {'model': 'ecn_level', 'trigger': 'message', 'sensor_qos': 'reliable',
                     **params}
        self.node = EcnNode(parameter_overrides=[Parameter(k, value=v)
                                                 for k, v in overrides.items()])
        self.probe = rclpy.create_node('probe')
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.pub = self.probe.create_publisher(JointState, 'joint_states', qos)
        self.got: list[JointState] = []
        self.probe.create_subscription(JointState, 'exo/torque_command', self.got.append, qos)
        self.client = self.probe.create_client(SetParameters, '/ecn_node/set_parameters')
        self.executor = rclpy.executors.SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.executor.add_node(self.probe)
        wait_until(lambda: self.probe.count_subscribers('joint_states') >= 1
                   and self.probe.count_publishers('exo/torque_command') >= 1
                   and self.client.service_is_ready(), 60, spin=self.spin, what='discovery')
        _, self.angle, self.velocity = schwartz_kinematics(5.0)

    def spin(self):
        self.executor.spin_once(timeout_sec=0.005)

    def feed(self, start: int, stop: int) -> None:
        for k in range(start, stop):
            self.pub.publish(joint_state(k * 10_000_000, JOINT_NAMES, self.angle[k],
                                         self.velocity[k]))
            self.spin()
        wait_until(lambda: len(self._by_sample()) >= stop, 60, spin=self.spin,
                   what='commands')

    def _by_sample(self) -> dict[int, list[float]]:
        # commands of the input stamped k * 10 ms; a watchdog zero carries the node clock
        n = len(self.angle)
        return {stamp_ns_of(m) // 10_000_000: list(m.effort) for m in self.got
                if stamp_ns_of(m) < n * 10_000_000}

    def set(self, **values):
        """Call SetParameters; return the results (one per parameter)."""
        request = SetParameters.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in values.items()])
        future = self.client.call_async(request)
        wait_until(future.done, 60, spin=self.spin, what='set_parameters')
        return future.result().results

    def torques(self) -> np.ndarray:
        """(N, 4) commanded torque for input sample k, N*m (NaN where none arrived)."""
        out = np.full((len(self.angle), 4), np.nan)
        for k, effort in self._by_sample().items():
            out[k] = effort
        return out

    def close(self):
        self.executor.shutdown()
        self.probe.destroy_node()
        self.node.destroy_node()


@pytest.fixture
def rig(rclpy_init):
    made = []

    def make(**params):
        made.append(Rig(**params))
        return made[-1]
    yield make
    for r in made:
        r.close()


def _offline(rig, names):
    kin = build_feature_windows(rig.angle, rig.velocity, 0.025)[:, :-1]
    return [TorqueSource(n, load_model(n).numpy_net, 0.025, 50.0).torque_nm(kin) for n in names]


def test_set_model_crossfades_to_the_new_model(rig):
    r = rig(switch_blend_s=BLEND_S)
    n = len(r.angle)
    r.feed(0, SWITCH_AT)
    [result] = r.set(model='ecn_incline_5')
    assert result.successful, result.reason
    r.feed(SWITCH_AT, n)
    out = r.torques()
    old, new = _offline(r, ['ecn_level', 'ecn_incline_5'])
    np.testing.assert_allclose(out[3:SWITCH_AT], old[3:SWITCH_AT], rtol=0, atol=1e-9)
    expected = blend_sequences(old[SWITCH_AT:], new[SWITCH_AT:], 0.01, BLEND_S)
    np.testing.assert_allclose(out[SWITCH_AT:], expected, rtol=0, atol=1e-9)
    done = SWITCH_AT + int(np.flatnonzero((expected == new[SWITCH_AT:]).all(axis=1))[0])
    assert done - SWITCH_AT >= 10                         # never faster than switch_blend_s
    np.testing.assert_allclose(out[done:], new[done:], rtol=0, atol=1e-6)
    # no per-period change during the blend exceeds the larger of the models' own changes
    seg = slice(SWITCH_AT, done + 1)
    bound = np.maximum(np.abs(np.diff(old[seg], axis=0)), np.abs(np.diff(new[seg], axis=0)))
    assert (np.abs(np.diff(out[seg], axis=0)) <= bound + 1e-9).all()
    print(f'blend over after {done - SWITCH_AT} periods; largest |node - offline new| after it '
          f'{np.abs(out[done:] - new[done:]).max():.2e} N*m; smallest margin to the bound '
          f'{(bound - np.abs(np.diff(out[seg], axis=0))).min():.2e} N*m')
    assert r.node.get_parameter('model').value == 'ecn_incline_5'
    assert r.node.controller.model_name == 'ecn_incline_5'
    # a preloaded model: the executor was held for well under a 10 ms period
    print(f'set_parameters held the executor {r.node.last_set_parameters_s * 1e3:.3f} ms')


@pytest.mark.parametrize('values, words', [
    ({'model': 'ecn_nonexistent'}, 'ecn_nonexistent'),
    ({'delay_s': 2.0}, 'out of range|0 <= delay_s <= 1'),
    ({'max_torque_nm': 'strong'}, 'a number, not str'),
    ({'slew_rate_nm_s': -5.0}, 'slew_rate_nm_s >= 0'),
    ({'rate_hz': 50.0}, 'read-only'),
])
def test_bad_values_are_refused_and_the_output_goes_on(rig, values, words):
    import re
    r = rig()
    r.feed(0, SWITCH_AT)
    [result] = r.set(**values)
    assert not result.successful
    assert re.search(words, result.reason), result.reason
    r.feed(SWITCH_AT, 250)
    [old] = _offline(r, ['ecn_level'])
    np.testing.assert_allclose(r.torques()[3:250], old[3:250], rtol=0, atol=1e-9)
    assert r.node.get_parameter('model').value == 'ecn_level'


def test_a_corrupt_model_is_refused_naming_the_file(rig, tmp_path):
    folder = tmp_path / 'ecn_broken'
    shutil.copytree(default_models_dir() / 'ecn_incline_5', folder)
    weights = folder / 'weights.safetensors'
    weights.write_bytes(weights.read_bytes()[:-8] + b'\0' * 8)
    r = rig()
    [result] = r.set(model=str(folder))
    assert not result.successful and 'ecn_broken' in result.reason, result.reason
    assert r.node.controller.model_name == 'ecn_level'


def test_an_unseen_folder_is_loaded_and_validated_on_set(rig, tmp_path):
    folder = tmp_path / 'ecn_copy'
    shutil.copytree(default_models_dir() / 'ecn_decline_5', folder)
    r = rig(switch_blend_s=0.0)
    loads = r.node.models.loads
    [result] = r.set(model=str(folder))
    assert result.successful, result.reason
    assert r.node.models.loads == loads + 1
    print(f'loading an unseen model held the executor '
          f'{r.node.last_set_parameters_s * 1e3:.3f} ms')


def test_model_auto_runs_the_selector_like_the_offline_path(rig, tmp_path):
    from exo_controller.core.terrain_selector import (DEFAULT_MODEL_NAMES, SelectionConfig,
                                                      STRIDE_FEATURES, save_selector)
    from exo_eval.core.auto_select import predict_auto_nm_arrays
    from exo_controller.core.terrain_selector import TerrainSelector
    folder = tmp_path / 'models'
    folder.mkdir()
    for name in DEFAULT_MODEL_NAMES:
        (folder / name).symlink_to(default_models_dir() / name)
    n_features = len(STRIDE_FEATURES)
    bias = np.where(np.array(DEFAULT_MODEL_NAMES) == 'ecn_incline_5', 10.0, 0.0)
    save_selector(folder / 'terrain_selector', model_names=DEFAULT_MODEL_NAMES,
                  mean=np.zeros(n_features), scale=np.ones(n_features),
                  layers=[(np.zeros((5, n_features)), bias)],
                  config=SelectionConfig(hysteresis_strides=2), training={'command': 'test'})
    r = rig(model='auto', models_dir=str(folder))
    assert r.node.controller.model_name == 'ecn_level'
    offline = predict_auto_nm_arrays(TerrainSelector.from_folder(folder / 'terrain_selector'),
                                     {n: load_model(folder / n) for n in DEFAULT_MODEL_NAMES},
                                     r.angle, r.velocity)
    assert offline.switches == 1
    stop = offline.switch_samples[0] + 60
    r.feed(0, stop)
    np.testing.assert_allclose(r.torques()[3:stop], offline.torque_nm[3:stop], rtol=0, atol=1e-6)
    assert r.node.controller.model_name == 'ecn_incline_5'


def test_model_auto_without_a_selector_is_refused(rig, tmp_path):
    folder = tmp_path / 'models'
    folder.mkdir()
    (folder / 'ecn_level').symlink_to(default_models_dir() / 'ecn_level')
    r = rig(models_dir=str(folder))
    [result] = r.set(model='auto')
    assert not result.successful and 'terrain_selector' in result.reason, result.reason
    assert r.node.controller.model_name == 'ecn_level'


def test_model_auto_at_start_without_a_selector_stops_the_node(rclpy_init, tmp_path):
    from exo_controller.core.errors import ModelError
    folder = tmp_path / 'models'
    folder.mkdir()
    with pytest.raises(ModelError, match='terrain_selector'):
        EcnNode(parameter_overrides=[Parameter('model', value='auto'),
                                     Parameter('models_dir', value=str(folder))])
