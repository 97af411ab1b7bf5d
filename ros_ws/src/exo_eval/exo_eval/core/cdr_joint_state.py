"""Vectorized decoding of many ``sensor_msgs/msg/JointState`` CDR messages of one layout.

A trial bag holds thousands of JointState messages that differ only in their stamps and
numbers: same frame_id, same joint names, same array lengths, hence the same byte length and
the same byte offsets. :func:`decode_uniform` parses the layout of the first message (plain
CDR, little-endian, as rosbags and the ROS 2 middleware write it), checks that every message
has that length and the same bytes outside the stamps and the value arrays, and then reads all
stamps and arrays with one ``numpy`` view each. Any difference (another layout, big-endian
data, names that change) returns ``None`` and the caller falls back to the per-message
deserializer, so the result is always the one rosbags would give (tested bit for bit).

Layout (CDR, offsets relative to the payload after the 4-byte encapsulation header; every
primitive aligned to its size): ``int32 sec, uint32 nanosec, string frame_id``, ``uint32 n,
n x string name``, then three ``uint32 n, (align 8) n x float64`` arrays position, velocity,
effort. A string is ``uint32 length`` (including the terminating NUL) and its bytes.
"""

from __future__ import annotations

from dataclasses import dataclass
import struct
from typing import Sequence

import numpy as np

from exo_controller.core.stamps import NS_PER_S

_ENCAPSULATION_CDR_LE = b'\x00\x01'
_HEADER_BYTES = 4


@dataclass(frozen=True)
class JointStateBatch:
    """Decoded messages: stamps (M,) int64 ns, names, and (M, n) float64 arrays per field."""

    stamps_ns: np.ndarray
    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


def _align(offset: int, size: int) -> int:
    return offset + (-offset % size)


def _layout(raw: bytes) -> tuple[tuple[str, ...], list[tuple[int, int]]] | None:
    """Names and (offset, count) of position, velocity, effort in ``raw``; None if unusual."""
    if raw[:2] != _ENCAPSULATION_CDR_LE:
        return None
    body = memoryview(raw)[_HEADER_BYTES:]
    try:
        pos = 8  # sec, nanosec
        (n_frame,) = struct.unpack_from('<I', body, pos)
        pos += 4 + n_frame
        pos = _align(pos, 4)
        (n_names,) = struct.unpack_from('<I', body, pos)
        pos += 4
        names = []
        for _ in range(n_names):
            pos = _align(pos, 4)
            (n_chars,) = struct.unpack_from('<I', body, pos)
            pos += 4
            names.append(bytes(body[pos:pos + n_chars - 1]).decode('utf-8'))
            pos += n_chars
        arrays = []
        for _ in range(3):
            pos = _align(pos, 4)
            (count,) = struct.unpack_from('<I', body, pos)
            pos += 4
            if count:
                pos = _align(pos, 8)
            arrays.append((_HEADER_BYTES + pos, count))
            pos += 8 * count
    except (struct.error, UnicodeDecodeError):
        return None
    if _HEADER_BYTES + pos != len(raw):
        return None
    return tuple(names), arrays


def decode_uniform(raws: Sequence[bytes]) -> JointStateBatch | None:
    """Decode messages that share one layout; None when they do not (use the slow path).

    :param raws: serialized JointState messages (CDR with encapsulation header).
    :returns: stamps in ns and the three value arrays, or None.
    """
    if not raws:
        return None
    size = len(raws[0])
    if any(len(r) != size for r in raws):
        return None
    return decode_uniform_array(np.frombuffer(b''.join(raws), dtype=np.uint8).reshape(
        len(raws), size))


def decode_uniform_array(data: np.ndarray) -> JointStateBatch | None:
    """:func:`decode_uniform` of messages given as one (M, S) uint8 array, one message a row.

    :returns: the decoded batch, or None when the rows do not share one layout (or M is 0).
    """
    if data.ndim != 2 or data.shape[0] == 0:
        return None
    layout = _layout(data[0].tobytes())
    if layout is None:
        return None
    names, arrays = layout
    # the bytes between the stamp and the value arrays must be the same in every message
    variable = sorted([(_HEADER_BYTES, _HEADER_BYTES + 8)]
                      + [(offset, offset + 8 * count) for offset, count in arrays])
    fixed_from = 0
    for start, stop in variable + [(data.shape[1], data.shape[1])]:
        if start > fixed_from and not (data[:, fixed_from:start]
                                       == data[0, fixed_from:start]).all():
            return None
        fixed_from = max(fixed_from, stop)
    n = data.shape[0]
    stamp = data[:, _HEADER_BYTES:_HEADER_BYTES + 8].copy().view('<i4')
    sec = stamp[:, 0].astype(np.int64)
    nanosec = stamp[:, 1].view(np.uint32).astype(np.int64)
    values = []
    for offset, count in arrays:
        block = data[:, offset:offset + 8 * count].copy()
        values.append(block.view('<f8').astype(np.float64).reshape(n, count))
    return JointStateBatch(stamps_ns=sec * NS_PER_S + nanosec, names=names,
                           position=values[0], velocity=values[1], effort=values[2])
