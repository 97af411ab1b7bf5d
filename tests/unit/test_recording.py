"""BagRecorder segments: closed files are readable at any moment, close merges them into one."""

from __future__ import annotations

import json
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
import pytest
from rosbags.rosbag2 import Reader
from rosbags.typesys import get_typestore, Stores
import yaml

from exo_eval.core.bags import CUSTOM_DATA_KEY as TRIAL_KEY, read_trial, write_trial
from exo_eval.core.errors import OutputExistsError
from exo_eval.core.recording import BagRecorder, CUSTOM_DATA_KEY, OPEN_DIR, RecordingError
from exo_eval.core.synthetic import synthetic_trial

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
STRING = 'std_msgs/msg/String'


class FakeClock:
    """Monotonic clock the test advances by hand, s."""

    def __init__(self) -> None:
        self.now_s = 0.0

    def __call__(self) -> float:
        return self.now_s


def string_cdr(text: str) -> bytes:
    return bytes(TYPESTORE.serialize_cdr(TYPESTORE.types[STRING](data=text), STRING))


def by_rosbags(bag: Path) -> list[str]:
    with Reader(bag) as reader:
        return [TYPESTORE.deserialize_cdr(raw, c.msgtype).data for c, _, raw in reader.messages()]


def by_mcap(bag: Path) -> list[str]:
    """Every message of the MCAP files metadata.yaml lists, in file order, by the mcap reader."""
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    found = []
    for name in info['relative_file_paths']:
        with open(bag / name, 'rb') as handle:
            reader = make_reader(handle, decoder_factories=[DecoderFactory()])
            assert reader.get_summary() is not None, name  # a complete file: summary + footer
            found += [m.data for _, _, _, m in reader.iter_decoded_messages()]
    return found


def record(bag: Path, clock: FakeClock, n: int, period_s: float, **kwargs) -> BagRecorder:
    """n String messages 'm<i>', one every period_s of fake time."""
    rec = BagRecorder(bag, clock=clock, **kwargs)
    rec.add_topic('/chatter', STRING)
    for i in range(n):
        rec.write('/chatter', string_cdr(f'm{i}'), 1_000_000_000 + i * 10_000_000, i + 1)
        clock.now_s += period_s
    return rec


def test_an_abandoned_recorder_leaves_every_closed_segment_readable(tmp_path):
    """No close (as after SIGKILL): both readers see all messages but the open segment's."""
    clock = FakeClock()
    rec = record(tmp_path / 'bag', clock, n=250, period_s=0.01, segment_s=0.5)
    # 2.5 s of messages in 0.5 s segments: 4 closed, the 5th still open
    assert len(rec.files) == 4
    found = by_rosbags(tmp_path / 'bag')
    assert by_mcap(tmp_path / 'bag') == found
    # everything older than segment_s (messages 0-200, t <= 2.0 s) is in; the open part is not
    assert found == [f'm{i}' for i in range(len(found))]
    assert 201 <= len(found) < 250
    counts = json.loads(yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']['custom_data'][CUSTOM_DATA_KEY])
    assert counts['topics']['/chatter']['received'] >= 200


def test_a_quiet_topic_is_closed_into_a_file_by_tick(tmp_path):
    """Messages stop: tick() closes the segment once it is segment_s old, not before."""
    clock = FakeClock()
    rec = record(tmp_path / 'bag', clock, n=10, period_s=0.01, segment_s=0.5)
    assert rec.files == [] and not rec.tick()
    clock.now_s = 0.49
    assert not rec.tick() and rec.files == []
    clock.now_s = 0.5
    assert rec.tick() and len(rec.files) == 1
    assert by_rosbags(tmp_path / 'bag') == by_mcap(tmp_path / 'bag') == [
        f'm{i}' for i in range(10)]
    clock.now_s = 5.0
    rec.tick()  # an empty segment makes no file
    assert len(rec.files) == 1


def test_close_merges_the_segments_into_one_file(tmp_path):
    """Closed bag: one MCAP named after the bag, every message, counts, no hidden folder."""
    clock = FakeClock()
    rec = record(tmp_path / 'bag', clock, n=230, period_s=0.01, segment_s=0.5)
    rec.close()
    rec.close()  # idempotent
    bag = tmp_path / 'bag'
    assert sorted(p.name for p in bag.iterdir()) == ['bag.mcap', 'metadata.yaml']
    expected = [f'm{i}' for i in range(230)]
    assert by_rosbags(bag) == by_mcap(bag) == expected
    info = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert info['message_count'] == 230
    assert json.loads(info['custom_data'][CUSTOM_DATA_KEY])['received'] == 230
    with pytest.raises(RecordingError, match='closed'):
        rec.write('/chatter', string_cdr('late'), 5_000_000_000)


def test_without_merge_the_split_bag_stays_and_reads_whole(tmp_path):
    """merge_on_close=False: the segments stay (a rosbag2 split bag), all messages listed."""
    clock = FakeClock()
    rec = record(tmp_path / 'bag', clock, n=120, period_s=0.01, segment_s=0.5,
                 merge_on_close=False)
    rec.close()
    assert len(rec.files) == 3
    assert not (tmp_path / 'bag' / OPEN_DIR).exists()
    assert by_rosbags(tmp_path / 'bag') == by_mcap(tmp_path / 'bag') == [
        f'm{i}' for i in range(120)]


def test_nothing_recorded_still_closes_a_valid_empty_bag(tmp_path):
    rec = BagRecorder(tmp_path / 'bag', clock=FakeClock())
    rec.close()
    assert by_rosbags(tmp_path / 'bag') == by_mcap(tmp_path / 'bag') == []


def test_refuses_an_existing_folder_and_a_bad_segment_length(tmp_path):
    (tmp_path / 'there').mkdir()
    with pytest.raises(OutputExistsError):
        BagRecorder(tmp_path / 'there')
    with pytest.raises(RecordingError, match='segment_s'):
        BagRecorder(tmp_path / 'new', segment_s=0.0)
    assert not (tmp_path / 'new').exists()


def test_bags_reader_reads_a_trial_recorded_as_a_split_bag(tmp_path):
    """exo_eval.core.bags.read_trial on a several-file bag: same trial as the original."""
    trial = synthetic_trial(duration_s=2.0, seed=3)
    source = write_trial(trial, tmp_path / 'source')
    clock = FakeClock()
    rec = BagRecorder(tmp_path / 'split', clock=clock, segment_s=0.5, merge_on_close=False)
    with Reader(source) as reader:
        for conn in reader.connections:
            rec.add_topic(conn.topic, conn.msgtype)
        for conn, log_ns, raw in reader.messages():
            rec.write(conn.topic, raw, log_ns)
            clock.now_s += 0.005
    rec.close()
    assert len(rec.files) >= 2
    # a trial bag carries its trial metadata; give the recorded one the source's
    meta_file = tmp_path / 'split' / 'metadata.yaml'
    doc = yaml.safe_load(meta_file.read_text())
    source_custom = yaml.safe_load((source / 'metadata.yaml').read_text())[
        'rosbag2_bagfile_information']['custom_data']
    doc['rosbag2_bagfile_information']['custom_data'][TRIAL_KEY] = source_custom[TRIAL_KEY]
    meta_file.write_text(yaml.safe_dump(doc))
    back = read_trial(tmp_path / 'split')
    assert back.time_s.tolist() == trial.time_s.tolist()
    assert back.angle_rad.tolist() == trial.angle_rad.tolist()
