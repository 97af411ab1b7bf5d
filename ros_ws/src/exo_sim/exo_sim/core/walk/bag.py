"""Optional rosbag2 (MCAP) recording of a simulated walk (``exo-sim walk --bag``).

Topics (100 Hz, stamp = 1 s + simulated time): ``joint_states`` (hip_flexion_l/r,
knee_flexion_l/r: position rad, velocity rad/s), ``biomech/joint_moments`` (effort = biological
moment N*m/kg), ``exo/torque_applied`` (effort = applied exo torque N*m); all flexion-positive.
metadata.yaml ``custom_data['exo_sim.walk']`` holds the summary (without profiles) as JSON.
Written with ``Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)``; the path must not
exist.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import get_typestore, Stores

from exo_controller.core.stamps import split_ns
from exo_sim.core.errors import ExoSimError
from exo_sim.core.sim.model_builder import EXO_JOINTS, LEG_JOINTS
from exo_sim.core.walk.runner import StepRecord

START_NS = 1_000_000_000
CUSTOM_DATA_KEY = 'exo_sim.walk'
JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
_TS = get_typestore(Stores.ROS2_JAZZY)
_JointState = _TS.types[JOINT_STATE_TYPE]
_Header = _TS.types['std_msgs/msg/Header']
_Time = _TS.types['builtin_interfaces/msg/Time']
_HK = [LEG_JOINTS.index(j) for j in EXO_JOINTS]


def _msg(stamp_ns: int, position, velocity, effort) -> bytes:
    sec, nanosec = split_ns(stamp_ns)
    empty = np.zeros(0)
    msg = _JointState(header=_Header(stamp=_Time(sec=sec, nanosec=nanosec), frame_id=''),
                      name=list(EXO_JOINTS),
                      position=np.asarray(position if position is not None else empty, float),
                      velocity=np.asarray(velocity if velocity is not None else empty, float),
                      effort=np.asarray(effort if effort is not None else empty, float))
    return bytes(_TS.serialize_cdr(msg, JOINT_STATE_TYPE))


def write_walk_bag(path: str | Path, records: Sequence[StepRecord], *, body_mass_kg: float,
                   summary: dict) -> Path:
    """Write the walk as a rosbag2 MCAP folder at ``path``.

    :raises ExoSimError: ``path`` exists.
    """
    path = Path(path)
    if path.exists():
        raise ExoSimError(f'{path}: bag folder exists (rosbag2 writers need a new path)')
    meta = {k: v for k, v in summary.items() if k != 'profiles'}
    meta['units'] = {'joint_states': 'rad, rad/s', 'biomech/joint_moments': 'N*m/kg',
                     'exo/torque_applied': 'N*m', 'signs': 'flexion-positive'}
    writer = Writer(path, version=9, storage_plugin=StoragePlugin.MCAP)
    writer.set_custom_data(CUSTOM_DATA_KEY, json.dumps(meta, default=float))
    with writer:
        c_js = writer.add_connection('joint_states', JOINT_STATE_TYPE, typestore=_TS)
        c_mo = writer.add_connection('biomech/joint_moments', JOINT_STATE_TYPE, typestore=_TS)
        c_ex = writer.add_connection('exo/torque_applied', JOINT_STATE_TYPE, typestore=_TS)
        for r in records:
            t = START_NS + int(round(r.time_s * 1e9))
            writer.write(c_js, t, _msg(t, r.angle_rad[_HK], r.velocity_rad_s[_HK], None))
            writer.write(c_mo, t, _msg(t, None, None, r.bio_nm[_HK] / body_mass_kg))
            writer.write(c_ex, t, _msg(t, None, None, r.exo_nm))
    return path
