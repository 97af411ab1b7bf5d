"""Trial bags: one rosbag2 folder (metadata.yaml version 9, MCAP storage) per trial.

Layout (contract, see README):

=========================  ==============================  =====================================
topic                      type                            content
=========================  ==============================  =====================================
``joint_states``           sensor_msgs/msg/JointState      name = JOINT_NAMES, position (rad),
                                                           velocity (rad/s), effort empty
``biomech/joint_moments``  sensor_msgs/msg/JointState      name = JOINT_NAMES, effort = biological
                                                           moment (N*m/kg), NaN where masked
=========================  ==============================  =====================================

Both topics carry one message per 100 Hz sample; ``header.stamp`` and the bag log time are
``START_NS + round(time_s * 1e9)``. All values follow the project sign convention
(flexion-positive). The trial metadata is JSON under :data:`CUSTOM_DATA_KEY` in the bag's
``custom_data`` (metadata.yaml); rosbags also copies metadata.yaml into the MCAP file's
``rosbag2`` metadata record (key ``serialized_metadata``), so an MCAP-only tool sees it too.

Pure core: serialization through the rosbags typestore, no rclpy.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import tempfile
from pathlib import Path
from functools import lru_cache
from typing import Any, TYPE_CHECKING

import numpy as np
import yaml

from exo_controller.core.features import JOINT_NAMES, N_JOINTS, SAMPLE_PERIOD_NS, SAMPLE_RATE_HZ
from exo_controller.core.stamps import split_ns, stamp_to_ns
from exo_eval.core.cdr_joint_state import decode_uniform, decode_uniform_array
from exo_eval.core.errors import InputFileError, OutputExistsError
from exo_eval.core.mcap_scan import scan_channels
from exo_eval.core.trial import Trial

if TYPE_CHECKING:
    from rosbags.rosbag2 import Reader

#: Topic of the joint kinematics (relative name, contract).
JOINT_STATES_TOPIC = 'joint_states'
#: Topic of the ground-truth biological moments (relative name, contract).
MOMENTS_TOPIC = 'biomech/joint_moments'
#: Message type of both topics.
JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
#: Stamp of the first sample in ns (1 s, so that no stamp is 0, which ROS tools read as unset).
START_NS = 1_000_000_000
#: Key of the trial metadata JSON in metadata.yaml ``custom_data``.
CUSTOM_DATA_KEY = 'exo_eval.trial'
#: Version of the metadata JSON schema written by :func:`write_trial`.
SCHEMA = 'exo_eval.trial/1'
#: Units of the bag layout (stored in every bag).
UNITS: dict[str, str] = {
    'time': 's (stamp = START_NS + time_s * 1e9 ns)',
    'joint_states.position': 'rad',
    'joint_states.velocity': 'rad/s',
    'biomech/joint_moments.effort': 'N*m/kg (biological moment per kg body mass)',
}
#: Sign convention of the bag layout (stored in every bag).
SIGNS = ('flexion-positive: hip and knee angles, velocities and moments are positive in '
         'flexion (a positive moment is a flexor moment)')

#: libyaml's loader when PyYAML has it (about 20x faster on metadata.yaml), else the Python one.
_YAML_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


@lru_cache(maxsize=1)
def _typestore():
    """Return rosbags' ROS 2 Jazzy type store, built on first use.

    Only writing and the general reader need it; a plain trial bag is read without it (and
    without importing rosbags, a noticeable share of a short command's start-up).
    """
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


def stamps_ns(time_s: np.ndarray) -> np.ndarray:
    """Integer-ns stamps of trial times: ``START_NS + round(time_s * 1e9)``."""
    return START_NS + np.round(np.asarray(time_s, dtype=float) * 1e9).astype(np.int64)


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f'metadata value {obj!r} of type {type(obj).__name__} is not JSON')


def masked_summary(trial: Trial) -> dict[str, int]:
    """Masked (invalid) sample count per joint name."""
    return {name: int(np.count_nonzero(~trial.valid[:, j])) for j, name in enumerate(JOINT_NAMES)}


def trial_metadata_json(trial: Trial) -> str:
    """Build the JSON document :func:`write_trial` stores under :data:`CUSTOM_DATA_KEY`."""
    doc = {
        'schema': SCHEMA,
        'subject': trial.subject,
        'condition': trial.condition,
        'environment': trial.environment,
        'speed_mps': trial.speed_mps,
        'slope_deg': trial.slope_deg,
        'mass_kg': trial.mass_kg,
        'sample_rate_hz': SAMPLE_RATE_HZ,
        'n_samples': int(len(trial.time_s)),
        'duration_s': float(trial.time_s[-1] - trial.time_s[0]) if len(trial.time_s) else 0.0,
        'joint_names': list(JOINT_NAMES),
        'start_ns': START_NS,
        'topics': {JOINT_STATES_TOPIC: JOINT_STATE_TYPE, MOMENTS_TOPIC: JOINT_STATE_TYPE},
        'units': UNITS,
        'signs': SIGNS,
        'masked_samples': masked_summary(trial),
        'metadata': trial.metadata,
    }
    return json.dumps(doc, default=_json_default, sort_keys=True)


def _validate_for_writing(trial: Trial) -> None:
    n = len(trial.time_s)
    if n < 2:
        raise ValueError(f'trial {trial.subject}/{trial.condition}: needs >= 2 samples, has {n}')
    period_ns = np.diff(stamps_ns(trial.time_s))
    if np.any(period_ns != SAMPLE_PERIOD_NS):
        raise ValueError(f'trial {trial.subject}/{trial.condition}: time_s is not a 100 Hz grid '
                         f'(periods {np.unique(period_ns)[:5].tolist()} ns)')
    if not (math.isfinite(trial.mass_kg) and trial.mass_kg > 0):
        raise ValueError(f'trial {trial.subject}/{trial.condition}: mass_kg must be > 0, '
                         f'is {trial.mass_kg!r}')


def _joint_state(stamp_ns: int, position: np.ndarray, velocity: np.ndarray,
                 effort: np.ndarray) -> bytes:
    sec, nanosec = split_ns(stamp_ns)
    store = _typestore()
    types = store.types
    header = types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id='')
    msg = types[JOINT_STATE_TYPE](header=header, name=list(JOINT_NAMES), position=position,
                                  velocity=velocity, effort=effort)
    return bytes(store.serialize_cdr(msg, JOINT_STATE_TYPE))


def write_trial(trial: Trial, path: str | Path) -> Path:
    """Write ``trial`` as a rosbag2 MCAP folder at ``path`` (which must not exist).

    Atomic: the bag is written into a hidden temporary sibling folder and renamed at the end;
    on any error the temporary folder is removed, so no half-written bag is ever visible.
    Moments are written NaN wherever ``trial.valid`` is False (:func:`read_trial` recovers
    ``valid`` as ``isfinite(moment)``).

    :returns: the bag folder.
    :raises OutputExistsError: ``path`` exists.
    :raises ValueError: the trial is not a 100 Hz grid, has < 2 samples or a non-positive mass.
    """
    path = Path(path)
    if path.exists():
        raise OutputExistsError(path)
    _validate_for_writing(trial)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_parent = Path(tempfile.mkdtemp(prefix=f'.{path.name}.tmp-', dir=path.parent))
    try:
        tmp = tmp_parent / path.name
        stamps = stamps_ns(trial.time_s)
        moment = np.where(trial.valid, trial.moment_nm_kg, np.nan).astype(np.float64)
        angle = np.ascontiguousarray(trial.angle_rad, dtype=np.float64)
        velocity = np.ascontiguousarray(trial.velocity_rad_s, dtype=np.float64)
        empty = np.zeros(0, dtype=np.float64)
        from rosbags.rosbag2 import StoragePlugin, Writer
        writer = Writer(tmp, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.set_custom_data(CUSTOM_DATA_KEY, trial_metadata_json(trial))
        with writer:
            conn_js = writer.add_connection(JOINT_STATES_TOPIC, JOINT_STATE_TYPE,
                                            typestore=_typestore())
            conn_mo = writer.add_connection(MOMENTS_TOPIC, JOINT_STATE_TYPE,
                                            typestore=_typestore())
            for i, stamp in enumerate(stamps.tolist()):
                writer.write(conn_js, stamp, _joint_state(stamp, angle[i], velocity[i], empty))
                writer.write(conn_mo, stamp, _joint_state(stamp, empty, empty, moment[i]))
        # The bag's files are named after the folder; renaming the folder keeps them valid
        # because metadata.yaml stores relative file names.
        os.rename(tmp, path)
    finally:
        shutil.rmtree(tmp_parent, ignore_errors=True)
    return path


def _read_metadata_yaml(path: Path) -> dict:
    meta_file = path / 'metadata.yaml'
    if not path.is_dir():
        raise InputFileError(path, 'not a bag folder (a rosbag2 bag is a folder with '
                                   'metadata.yaml)')
    if not meta_file.is_file():
        raise InputFileError(meta_file, 'missing: not a rosbag2 bag folder')
    text = meta_file.read_text(encoding='utf8')
    try:
        try:
            doc = yaml.load(text, Loader=_YAML_LOADER)
        except yaml.YAMLError:
            doc = yaml.safe_load(text)  # the pure-Python loader's message names the problem
        info = doc['rosbag2_bagfile_information']
    except (yaml.YAMLError, KeyError, TypeError) as exc:
        raise InputFileError(meta_file, f'not a rosbag2 metadata file ({exc})') from None
    return info


def read_trial_metadata(path: str | Path) -> dict:
    """Return the trial metadata JSON of a bag, from metadata.yaml only (cheap, no MCAP read).

    :returns: the dict written by :func:`write_trial` (keys ``subject``, ``condition``,
        ``mass_kg``, ``speed_mps``, ``slope_deg``, ``units``, ``signs``, ``masked_samples``,
        ``metadata``, ...).
    :raises InputFileError: no bag folder, or a bag without exo_eval trial metadata.
    """
    path = Path(path)
    return _trial_metadata(path, _read_metadata_yaml(path))


def _trial_metadata(path: Path, info: dict) -> dict:
    custom = info.get('custom_data') or {}
    if CUSTOM_DATA_KEY not in custom:
        raise InputFileError(path / 'metadata.yaml', 'not an exo_eval trial bag: custom_data '
                             'has no trial metadata', column=f'custom_data.{CUSTOM_DATA_KEY}',
                             expected='JSON trial metadata', found=sorted(custom))
    try:
        doc = json.loads(custom[CUSTOM_DATA_KEY])
    except json.JSONDecodeError as exc:
        raise InputFileError(path / 'metadata.yaml', f'trial metadata is not JSON ({exc})',
                             column=f'custom_data.{CUSTOM_DATA_KEY}') from None
    if not isinstance(doc, dict) or doc.get('schema') != SCHEMA:
        raise InputFileError(path / 'metadata.yaml', 'unknown trial metadata schema',
                             column=f'custom_data.{CUSTOM_DATA_KEY}.schema', expected=SCHEMA,
                             found=doc.get('schema') if isinstance(doc, dict) else doc)
    return doc


def _decode_topic(reader: Reader, path: Path, topic: str,
                  field: str) -> tuple[np.ndarray, np.ndarray]:
    conns = [c for c in reader.connections if c.topic == topic]
    if not conns:
        raise InputFileError(path, 'bag lacks a required topic', column=topic,
                             expected=JOINT_STATE_TYPE,
                             found=sorted({c.topic for c in reader.connections}))
    if conns[0].msgtype != JOINT_STATE_TYPE:
        raise InputFileError(path, 'topic has the wrong type', column=topic,
                             expected=JOINT_STATE_TYPE, found=conns[0].msgtype)
    raws = [raw for _conn, _log_ns, raw in reader.messages(connections=conns)]
    batch = decode_uniform(raws)
    if batch is not None and batch.names == JOINT_NAMES:
        values = getattr(batch, field)
        if values.shape[1] == N_JOINTS and (field != 'position'
                                            or batch.velocity.shape[1] == N_JOINTS):
            data = np.stack([values, batch.velocity]) if field == 'position' else values
            return batch.stamps_ns, data
    # another layout or a bad message: per-message decoding (and its error messages)
    stamps: list[int] = []
    rows: list[np.ndarray] = []
    velocities: list[np.ndarray] = []
    for raw in raws:
        msg = _typestore().deserialize_cdr(raw, JOINT_STATE_TYPE)
        if tuple(msg.name) != JOINT_NAMES:
            raise InputFileError(path, 'unexpected joint names', column=f'{topic}.name',
                                 expected=list(JOINT_NAMES), found=list(msg.name))
        values = getattr(msg, field)
        if len(values) != N_JOINTS or (field == 'position' and len(msg.velocity) != N_JOINTS):
            raise InputFileError(path, 'wrong number of values', column=f'{topic}.{field}',
                                 expected=N_JOINTS, found=len(values))
        stamps.append(stamp_to_ns(msg.header.stamp))
        rows.append(values)
        if field == 'position':
            velocities.append(msg.velocity)
    if not rows:
        raise InputFileError(path, 'topic has no messages', column=topic)
    data = np.array(rows, dtype=np.float64)
    if field == 'position':
        data = np.stack([data, np.array(velocities, dtype=np.float64)])
    return np.array(stamps, dtype=np.int64), data


def read_trial(path: str | Path) -> Trial:
    """Read a bag written by :func:`write_trial` back into a :class:`Trial` (bit-exact arrays).

    ``time_s = (stamp - START_NS) / 1e9``; ``valid = isfinite(moment)``.

    :raises InputFileError: naming the bag when it is not a folder, lacks metadata.yaml, the
        trial metadata or a topic, is truncated or corrupt, or its two topics disagree in
        stamps.
    """
    path = Path(path)
    info = _read_metadata_yaml(path)
    doc = _trial_metadata(path, info)
    fast = _read_plain_mcap(path, info)
    if fast is not None:
        js_stamps, kin, mo_stamps, moment = fast
    else:
        js_stamps, kin, mo_stamps, moment = _read_with_rosbags(path)
    return _trial_from_arrays(path, doc, js_stamps, kin, mo_stamps, moment)


def _read_plain_mcap(path: Path, info: dict) -> tuple[np.ndarray, ...] | None:
    """(js stamps, kinematics (2, N, 4), moment stamps, moments (N, 4)) of a plain trial bag.

    The plain case is what :func:`write_trial` writes: one uncompressed MCAP file, both topics
    as sensor_msgs/JointState in CDR with one layout each and the joint names of the contract.
    Anything else returns None (the general reader then decides, with its error messages).
    """
    try:
        if (info['version'] > 9 or info['storage_identifier'] != 'mcap'
                or (info.get('compression_mode') or 'none').lower() != 'none'
                or len(info['relative_file_paths']) != 1):
            return None
        info['duration']['nanoseconds'], info['starting_time']['nanoseconds_since_epoch']
        info['message_count']  # keys the general reader requires: it names what is missing
        topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
        for t in topics.values():
            if t['topic_metadata'].get('serialization_format') != 'cdr':
                return None
        file = path / Path(info['relative_file_paths'][0]).name
    except (KeyError, TypeError, AttributeError):
        return None
    if not file.is_file():
        return None
    channels = scan_channels(file)
    if channels is None:
        return None
    out = []
    for topic, field in ((JOINT_STATES_TOPIC, 'position'), (MOMENTS_TOPIC, 'effort')):
        block = channels.get(topic)
        meta = topics.get(topic)
        if (block is None or meta is None or block.schema_name != JOINT_STATE_TYPE
                or meta['topic_metadata'].get('type') != JOINT_STATE_TYPE
                or meta.get('message_count') != len(block.log_time_ns)):
            return None
        batch = decode_uniform_array(block.payload)
        if batch is None or batch.names != JOINT_NAMES:
            return None
        values = getattr(batch, field)
        if values.shape[1] != N_JOINTS or (field == 'position'
                                           and batch.velocity.shape[1] != N_JOINTS):
            return None
        out += [batch.stamps_ns,
                np.stack([values, batch.velocity]) if field == 'position' else values]
    return tuple(out)


def _read_with_rosbags(path: Path) -> tuple[np.ndarray, ...]:
    """:func:`_read_plain_mcap`'s arrays through the rosbags reader (any bag it can read)."""
    from rosbags.rosbag2 import Reader
    try:
        with Reader(path) as reader:
            js_stamps, kin = _decode_topic(reader, path, JOINT_STATES_TOPIC, 'position')
            mo_stamps, moment = _decode_topic(reader, path, MOMENTS_TOPIC, 'effort')
    except InputFileError:
        raise
    except Exception as exc:  # rosbags raises several types for truncated or foreign files
        raise InputFileError(path, f'cannot read bag ({type(exc).__name__}: {exc})') from None
    return js_stamps, kin, mo_stamps, moment


def _trial_from_arrays(path: Path, doc: dict, js_stamps: np.ndarray, kin: np.ndarray,
                       mo_stamps: np.ndarray, moment: np.ndarray) -> Trial:
    if not np.array_equal(js_stamps, mo_stamps):
        raise InputFileError(path, 'topics have different stamps', column=MOMENTS_TOPIC,
                             expected=f'{len(js_stamps)} stamps equal to {JOINT_STATES_TOPIC}',
                             found=f'{len(mo_stamps)} stamps')
    if doc.get('n_samples') not in (None, len(js_stamps)):
        raise InputFileError(path, 'message count differs from the metadata (truncated bag?)',
                             column=JOINT_STATES_TOPIC, expected=doc['n_samples'],
                             found=len(js_stamps))
    time_s = (js_stamps - START_NS) / 1e9
    try:
        return Trial(subject=doc['subject'], condition=doc['condition'],
                     speed_mps=doc['speed_mps'], slope_deg=doc['slope_deg'],
                     mass_kg=doc['mass_kg'], time_s=time_s, angle_rad=kin[0],
                     velocity_rad_s=kin[1], moment_nm_kg=moment, valid=np.isfinite(moment),
                     metadata=doc.get('metadata', {}))
    except KeyError as exc:
        raise InputFileError(path / 'metadata.yaml', 'trial metadata lacks a field',
                             column=f'custom_data.{CUSTOM_DATA_KEY}.{exc.args[0]}') from None
    except ValueError as exc:
        raise InputFileError(path / 'metadata.yaml', f'invalid trial metadata ({exc})',
                             column=f'custom_data.{CUSTOM_DATA_KEY}') from None


def is_bag(path: str | Path) -> bool:
    """Tell whether ``path`` is a folder with a ``metadata.yaml``."""
    return (Path(path) / 'metadata.yaml').is_file()


def find_bags(path: str | Path) -> list[Path]:
    """``[path]`` when it is a bag folder, else every bag folder below it, sorted.

    Hidden folders (names starting with ``.``, e.g. the temporary folders of an interrupted
    :func:`write_trial`) are skipped. May return an empty list.

    :raises InputFileError: ``path`` does not exist or is a plain file.
    """
    path = Path(path)
    if is_bag(path):
        return [path]
    if not path.is_dir():
        raise InputFileError(path, 'no such bag or folder' if not path.exists() else
                             'not a bag folder or a folder of bags')
    found = []
    for meta in path.rglob('metadata.yaml'):
        rel = meta.parent.relative_to(path)
        if any(part.startswith('.') for part in rel.parts):
            continue
        found.append(meta.parent)
    return sorted(found)
