"""Recorder core: serialized messages in, a rosbag2 MCAP bag and per-topic counts out.

No rclpy here: the node hands over the CDR bytes it received (``raw=True`` subscriptions), the
type name and the publisher's sequence number; this module writes them into a rosbag2
(version 9) MCAP bag and keeps the counts.

What "lost" means: DDS numbers every sample a writer publishes (``publication_sequence_number``,
1, 2, 3, ...). A jump from n to n + k (k > 1) between two received samples of one topic counts
k - 1 lost messages. Samples published before the recorder subscribed (first sequence number
seen > 1) are reported separately as ``missed_before_start``, not as lost. Losses after the last
received sample are invisible to the recorder (compare ``received`` with the publisher's own
count). The count is exact for one publisher per topic; when sequence numbers go backwards
(a second publisher, or a restarted one) the topic is flagged ``lost_exact=False``.

Crash safety: an MCAP writer keeps the open chunk in memory and writes the file's summary only
when the file is closed, so a recorder that dies (SIGKILL, power loss) would lose everything
still open.
:class:`BagRecorder` therefore writes the bag as a rosbag2 split bag of short *segments*: every
``segment_s`` (0.5 s by default, checked on each write and on :meth:`BagRecorder.tick`) the open
segment is closed into a complete MCAP file ``<bag>_<k>.mcap`` and ``metadata.yaml`` is replaced
atomically to list every closed file. A killed recorder loses only the open segment (at most
``segment_s`` plus one tick of data); what is left is a valid bag for rosbags, ``ros2 bag`` and
the mcap reader, file by file. The open segment is written in the hidden folder ``.open/`` of
the bag (ignored by readers; a killed recorder leaves it behind with an incomplete file).
Segments are written with the mcap library and metadata.yaml as JSON while recording (both
cheap to redo twice a second; see :func:`_replace_metadata`).
:meth:`BagRecorder.close` (callers close in ``finally``) closes the last segment and, by default,
merges the segments into the one file ``<bag>.mcap``; the merge switches
``metadata.yaml`` atomically, so a kill during the merge leaves either bag, never a broken one.
"""

from __future__ import annotations

import json
import os
import shutil
import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

from mcap.reader import make_reader
from mcap.writer import CompressionType, Writer as McapWriter
from rosbags.typesys import get_typestore, Stores
import yaml

from exo_eval.core.errors import ExoEvalError, OutputExistsError

#: Key in the bag's custom_data holding the recorder's per-topic counts (JSON).
CUSTOM_DATA_KEY = 'exo_eval.recorder'
#: Default segment length, s: the most a killed recorder loses (plus one tick).
DEFAULT_SEGMENT_S = 0.5
#: Hidden folder inside the bag that holds the segment being written.
OPEN_DIR = '.open'
# libyaml when PyYAML has it
_YAML_DUMPER = getattr(yaml, 'CSafeDumper', yaml.SafeDumper)


class RecordingError(ExoEvalError):
    """A topic cannot be recorded (unknown type) or the bag cannot be written."""


@dataclass
class TopicStats:
    """Counts of one recorded topic.

    :param topic: fully qualified topic name as stored in the bag.
    :param msgtype: ROS type, e.g. ``sensor_msgs/msg/JointState``.
    :param received: messages written to the bag.
    :param lost: sequence-number gaps between received messages (see module doc).
    :param missed_before_start: messages the publisher sent before the first one received.
    :param lost_exact: False once sequence numbers went backwards (several publishers).
    """

    topic: str
    msgtype: str
    received: int = 0
    lost: int = 0
    missed_before_start: int = 0
    lost_exact: bool = True
    _last_seq: int | None = None

    def count(self, sequence_number: int | None) -> None:
        """Count one received message with the publisher's sequence number (None: unknown)."""
        self.received += 1
        if not sequence_number or sequence_number < 0:
            return
        if self._last_seq is None:
            self.missed_before_start = sequence_number - 1
        elif sequence_number > self._last_seq:
            self.lost += sequence_number - self._last_seq - 1
        else:
            self.lost_exact = False
        self._last_seq = sequence_number

    def as_dict(self) -> dict:
        """Public fields as a JSON-ready dict."""
        data = asdict(self)
        data.pop('_last_seq')
        return data


def _replace_metadata(bag: Path, info: dict, *, final: bool = True) -> None:
    """Write ``bag/metadata.yaml`` atomically (a reader sees the old or the new file).

    ``final=False`` (while recording) writes it as JSON, which is YAML too: the metadata grows
    by one file entry per segment and is rewritten on every segment, and the C JSON encoder
    stays cheap where a YAML dump of a long recording's metadata takes seconds. The bag left by
    :meth:`BagRecorder.close` has block-style YAML.
    """
    doc = {'rosbag2_bagfile_information': info}
    text = (yaml.dump(doc, Dumper=_YAML_DUMPER, default_flow_style=False, sort_keys=False)
            if final else json.dumps(doc) + '\n')
    tmp = bag / 'metadata.yaml.tmp'
    tmp.write_text(text, encoding='utf8')
    os.replace(tmp, bag / 'metadata.yaml')


def split_bag_info(files: list[dict], topics: list[dict], custom_data: dict[str, str]) -> dict:
    """metadata.yaml content (rosbag2 version 9, MCAP) of a bag made of the closed ``files``.

    :param files: ``files`` entries (path, starting_time, duration, message_count) in time
        order; may be empty (a bag with no file yet).
    :param topics: ``topics_with_message_count`` entries, counts over all ``files``.
    """
    start = min((f['starting_time']['nanoseconds_since_epoch'] for f in files), default=0)
    end = max((f['starting_time']['nanoseconds_since_epoch'] + f['duration']['nanoseconds']
               for f in files), default=0)
    return {
        'version': 9,
        'storage_identifier': 'mcap',
        'relative_file_paths': [f['path'] for f in files],
        'duration': {'nanoseconds': max(0, end - start)},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(f['message_count'] for f in files),
        'topics_with_message_count': topics,
        'compression_format': '',
        'compression_mode': '',
        'files': files,
        'custom_data': dict(custom_data) or None,
        'ros_distro': 'jazzy',
    }


class _Segment:
    """One MCAP file of a bag, written with the mcap library.

    No YAML and no rosbags metadata: cheap to open and close twice a second. Schemas are the
    typestore's ``ros2msg`` definitions.
    """

    def __init__(self, path: Path, definitions: dict[str, tuple[str, str]]) -> None:
        self.path = path
        self._definitions = definitions
        self._handle = open(path, 'xb')
        self._writer = McapWriter(self._handle, compression=CompressionType.NONE)
        self._writer.start(profile='ros2', library='exo_eval recorder')
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self.start_ns: int | None = None
        self.end_ns = 0

    def add(self, topic: str, msgtype: str) -> None:
        if msgtype not in self._schemas:
            self._schemas[msgtype] = self._writer.register_schema(
                msgtype, 'ros2msg', self._definitions[msgtype][0].encode())
        self._channels[topic] = self._writer.register_channel(
            topic, 'cdr', self._schemas[msgtype], {'offered_qos_profiles': '[]'})
        self.counts[topic] = 0

    def write(self, topic: str, data: bytes, log_time_ns: int) -> None:
        self._writer.add_message(self._channels[topic], log_time_ns, data, log_time_ns)
        self.counts[topic] += 1
        self.start_ns = log_time_ns if self.start_ns is None else min(self.start_ns, log_time_ns)
        self.end_ns = max(self.end_ns, log_time_ns)

    @property
    def count(self) -> int:
        return sum(self.counts.values())

    def close(self) -> None:
        self._writer.finish()
        self._handle.close()


class BagRecorder:
    """Write raw CDR messages to a new rosbag2 (version 9) MCAP bag, in crash-safe segments.

    See the module doc for the file layout. Not thread-safe: call from one thread.

    :param path: bag folder to create; must not exist.
    :param segment_s: the open segment is closed once it is this old (wall time, s, > 0): the
        most data a killed recorder loses, plus the period of :meth:`tick`.
    :param merge_on_close: :meth:`close` merges the segments into one file ``<bag>.mcap``.
    :param clock: monotonic clock in s (tests inject one).
    :raises OutputExistsError: ``path`` exists.
    :raises RecordingError: the folder cannot be created, or ``segment_s`` is not > 0.
    """

    def __init__(self, path: str | Path, *, segment_s: float = DEFAULT_SEGMENT_S,
                 merge_on_close: bool = True,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.path = Path(path)
        if not segment_s > 0:
            raise RecordingError(f'segment_s must be > 0 s, is {segment_s!r}')
        if self.path.exists():
            raise OutputExistsError(self.path)
        try:
            (self.path / OPEN_DIR).mkdir(parents=True)
        except OSError as exc:
            raise RecordingError(f'{self.path}: cannot create bag: {exc}') from exc
        self._typestore = get_typestore(Stores.ROS2_JAZZY)
        self.segment_s = float(segment_s)
        self.merge_on_close = merge_on_close
        self._clock = clock
        self._types: dict[str, str] = {}
        self._definitions: dict[str, tuple[str, str]] = {}  # msgtype -> (msgdef, rihs01)
        self._files: list[dict] = []
        self._topic_counts: dict[str, int] = {}
        self._index = 0
        self.stats: dict[str, TopicStats] = {}
        self.closed = False
        self._open_segment()

    @property
    def files(self) -> list[Path]:
        """The closed MCAP files the bag's metadata.yaml lists now."""
        return [self.path / f['path'] for f in self._files]

    def _open_segment(self) -> None:
        name = f'{self.path.name}_{self._index}.mcap'
        try:
            self._segment = _Segment(self.path / OPEN_DIR / name, self._definitions)
        except OSError as exc:
            raise RecordingError(f'{self.path}: cannot create bag segment: {exc}') from exc
        for topic, msgtype in self._types.items():
            self._segment.add(topic, msgtype)
        self._segment_opened = self._clock()

    def _topics(self) -> list[dict]:
        return [{'topic_metadata': {'name': topic, 'type': msgtype,
                                    'serialization_format': 'cdr', 'offered_qos_profiles': [],
                                    'type_description_hash': self._definitions[msgtype][1]},
                 'message_count': self._topic_counts.get(topic, 0)}
                for topic, msgtype in self._types.items()]

    def _close_segment(self, *, keep_empty: bool) -> None:
        """Close the open segment, move it into the bag and relist metadata.yaml.

        An empty segment is dropped, unless ``keep_empty`` and the bag has no file yet (a bag
        needs one).
        """
        segment = self._segment
        segment.close()
        if segment.count or (keep_empty and not self._files):
            os.rename(segment.path, self.path / segment.path.name)
            start = segment.start_ns or 0
            self._files.append({'path': segment.path.name,
                                'starting_time': {'nanoseconds_since_epoch': start},
                                'duration': {'nanoseconds': max(0, segment.end_ns - start)},
                                'message_count': segment.count})
            for topic, n in segment.counts.items():
                self._topic_counts[topic] = self._topic_counts.get(topic, 0) + n
        else:
            segment.path.unlink()
        if self._files:  # also on a dropped empty last segment: fresh counts
            _replace_metadata(self.path, split_bag_info(self._files, self._topics(),
                                                        self._custom_data()),
                              final=keep_empty)
        self._index += 1

    def _custom_data(self) -> dict[str, str]:
        return {CUSTOM_DATA_KEY: json.dumps(self.summary())}

    def tick(self) -> bool:
        """Rotate the segment when it is ``segment_s`` old; True when it did.

        Call periodically (the node: every ``segment_s / 5``) so that data is closed into a file
        even when messages stop arriving.
        """
        if self.closed or self._clock() - self._segment_opened < self.segment_s:
            return False
        if self._segment.count:
            self._close_segment(keep_empty=False)
            self._open_segment()
        else:  # nothing to lose: restart the age of the empty segment instead of a new file
            self._segment_opened = self._clock()
        return True

    def add_topic(self, topic: str, msgtype: str) -> None:
        """Register ``topic`` with its type (message definition from the Jazzy typestore).

        :raises RecordingError: the type is unknown to the typestore.
        """
        if topic in self._types:
            return
        if msgtype not in self._typestore.fielddefs:
            raise RecordingError(f'{topic}: type {msgtype} has no message definition in the '
                                 'ROS 2 Jazzy typestore; cannot record it')
        if msgtype not in self._definitions:
            msgdef, _ = self._typestore.generate_msgdef(msgtype, ros_version=2)
            self._definitions[msgtype] = (msgdef, self._typestore.hash_rihs01(msgtype))
        self._types[topic] = msgtype
        self._segment.add(topic, msgtype)
        self.stats[topic] = TopicStats(topic, msgtype)

    def write(self, topic: str, data: bytes, log_time_ns: int,
              sequence_number: int | None = None) -> None:
        """Append one serialized message received at ``log_time_ns`` (ns since epoch).

        May close the segment (see :meth:`tick`). :raises RecordingError: on a closed bag.
        """
        if self.closed:
            raise RecordingError(f'{self.path}: bag is closed')
        self._segment.write(topic, data, int(log_time_ns))
        self.stats[topic].count(sequence_number)
        self.tick()

    @property
    def total_received(self) -> int:
        """Messages written, all topics."""
        return sum(s.received for s in self.stats.values())

    @property
    def total_lost(self) -> int:
        """Sequence gaps, all topics."""
        return sum(s.lost for s in self.stats.values())

    def summary(self) -> dict:
        """Per-topic counts, JSON-ready (also stored in the bag's custom_data)."""
        return {'bag': str(self.path), 'received': self.total_received, 'lost': self.total_lost,
                'topics': {t: s.as_dict() for t, s in self.stats.items()}}

    def summary_line(self) -> str:
        """One line: total and per-topic received/lost."""
        parts = ', '.join(f'{t} {s.received} (lost {s.lost}'
                          f"{'' if s.lost_exact else ', approx.'})"
                          for t, s in self.stats.items())
        return (f'{self.total_received} messages, {self.total_lost} lost, to {self.path}'
                + (f': {parts}' if parts else ': no topic seen'))

    def close(self) -> dict:
        """Close the last segment, merge (see ``merge_on_close``), store the counts; idempotent.

        The counts go into custom_data of metadata.yaml (and of the merged file).
        """
        if not self.closed:
            self.closed = True
            self._close_segment(keep_empty=True)
            if self.merge_on_close and len(self._files) > 1:
                self._merge()
            shutil.rmtree(self.path / OPEN_DIR, ignore_errors=True)
        return self.summary()

    def _merge(self) -> None:
        """Copy every segment into ``<bag>.mcap``, switch metadata.yaml, delete the segments.

        Messages are copied as bytes with the mcap library; the file also carries the bag's
        metadata as an MCAP ``rosbag2`` metadata record, as rosbag2 and rosbags write it. Until
        metadata.yaml is switched the split bag stays valid, so a kill during the merge loses
        nothing; the segments are deleted only after the switch.
        """
        name = f'{self.path.name}.mcap'
        work = self.path / OPEN_DIR / name
        segments = self.files
        first = self._files[0]['starting_time']['nanoseconds_since_epoch']
        last = max(f['starting_time']['nanoseconds_since_epoch'] + f['duration']['nanoseconds']
                   for f in self._files)
        merged_file = {'path': name, 'starting_time': {'nanoseconds_since_epoch': first},
                       'duration': {'nanoseconds': last - first},
                       'message_count': sum(f['message_count'] for f in self._files)}
        info = split_bag_info([merged_file], self._topics(), self._custom_data())
        with open(work, 'xb') as handle:
            writer = McapWriter(handle, compression=CompressionType.NONE)
            writer.start(profile='ros2', library='exo_eval recorder')
            schema_ids: dict[str, int] = {}
            channel_ids: dict[str, int] = {}
            for segment in segments:
                with open(segment, 'rb') as source:
                    for schema, channel, message in make_reader(source).iter_messages(
                            log_time_order=False):
                        if schema.name not in schema_ids:
                            schema_ids[schema.name] = writer.register_schema(
                                schema.name, schema.encoding, schema.data)
                        if channel.topic not in channel_ids:
                            channel_ids[channel.topic] = writer.register_channel(
                                channel.topic, channel.message_encoding,
                                schema_ids[schema.name], channel.metadata)
                        writer.add_message(channel_ids[channel.topic], message.log_time,
                                           message.data, message.publish_time)
            writer.add_metadata('rosbag2', {'serialized_metadata': yaml.dump(
                info, Dumper=_YAML_DUMPER, default_flow_style=False, sort_keys=False)})
            writer.finish()
        os.rename(work, self.path / name)
        self._files = [merged_file]
        _replace_metadata(self.path, info)
        for segment in segments:
            segment.unlink()
