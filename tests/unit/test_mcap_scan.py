"""The one-pass MCAP scan: the same arrays as rosbags on trial bags, None for anything else."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

from exo_eval.core import bags
from exo_eval.core.mcap_scan import scan_channels
from exo_eval.core.synthetic import synthetic_trial


def _mcap(bag: Path) -> Path:
    return next(bag.glob('*.mcap'))


@pytest.fixture
def trial_bag(tmp_path) -> Path:
    return bags.write_trial(synthetic_trial(duration_s=3.0, seed=5), tmp_path / 'trial')


def test_trial_bag_arrays_equal_the_rosbags_reader(trial_bag):
    info = bags._read_metadata_yaml(trial_bag)
    fast = bags._read_plain_mcap(trial_bag, info)
    slow = bags._read_with_rosbags(trial_bag)
    assert fast is not None
    for a, b in zip(fast, slow, strict=True):
        assert a.dtype == b.dtype and a.shape == b.shape
        assert a.tobytes() == b.tobytes()  # bit for bit, NaN included


def test_channels_hold_every_message_in_log_time_order(trial_bag):
    channels = scan_channels(_mcap(trial_bag))
    assert set(channels) == {bags.JOINT_STATES_TOPIC, bags.MOMENTS_TOPIC}
    js = channels[bags.JOINT_STATES_TOPIC]
    assert js.schema_name == bags.JOINT_STATE_TYPE
    assert js.payload.shape[0] == 300 and js.payload.dtype == np.uint8
    np.testing.assert_array_equal(js.log_time_ns, bags.START_NS + np.arange(300) * 10_000_000)


def test_irregular_message_sizes_take_the_record_by_record_walk(tmp_path):
    store = get_typestore(Stores.ROS2_JAZZY)
    string = store.types['std_msgs/msg/String']
    path = tmp_path / 'strings'
    texts = ['a', 'bb', 'a', 'a', 'ccc', 'a', 'a', 'a', 'dd'] * 3
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('chatter', 'std_msgs/msg/String', typestore=store)
        for k, text in enumerate(texts):
            writer.write(conn, 1000 + k, bytes(store.serialize_cdr(string(data=text),
                                                                   'std_msgs/msg/String')))
    # payload lengths differ: the scan declines (the general reader takes over)
    assert scan_channels(_mcap(path)) is None
    with Writer(tmp_path / 'same', version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('chatter', 'std_msgs/msg/String', typestore=store)
        for k in range(7):
            writer.write(conn, 1000 + k, bytes(store.serialize_cdr(string(data='xy'),
                                                                   'std_msgs/msg/String')))
    channels = scan_channels(_mcap(tmp_path / 'same'))
    np.testing.assert_array_equal(channels['chatter'].log_time_ns, 1000 + np.arange(7))


def test_truncated_and_foreign_files_are_declined(trial_bag, tmp_path):
    data = _mcap(trial_bag).read_bytes()
    cut = tmp_path / 'cut.mcap'
    cut.write_bytes(data[:len(data) // 2])
    assert scan_channels(cut) is None
    other = tmp_path / 'other.mcap'
    other.write_bytes(b'not an mcap file at all')
    assert scan_channels(other) is None
    # and read_trial still reports a truncated bag as before (through the general reader)
    _mcap(trial_bag).write_bytes(data[:len(data) // 2])
    with pytest.raises(bags.InputFileError, match='trial'):
        bags.read_trial(trial_bag)


def test_out_of_order_log_times_are_declined(tmp_path):
    store = get_typestore(Stores.ROS2_JAZZY)
    string = store.types['std_msgs/msg/String']
    path = tmp_path / 'unordered'
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('chatter', 'std_msgs/msg/String', typestore=store)
        for stamp in (3000, 1000, 2000):
            writer.write(conn, stamp, bytes(store.serialize_cdr(string(data='xy'),
                                                                'std_msgs/msg/String')))
    assert scan_channels(_mcap(path)) is None
