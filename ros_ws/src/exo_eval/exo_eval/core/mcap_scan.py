"""One pass over an MCAP file: the message payloads of each channel as one ``numpy`` block.

A trial bag's MCAP file is small (about 1 MB) and written in log-time order; reading it with a
general reader costs a Python object per message and record. :func:`scan_channels` walks the
records once (``struct`` on a ``bytes`` buffer, no per-record copies) and returns, per channel,
the log times and the payloads as an ``(M, S)`` uint8 array when all of a channel's payloads
have the same length ``S`` (the case of a trial bag: every JointState of a topic has the same
layout).

It answers only for the plain case and returns ``None`` otherwise, so that the caller falls
back to the general reader (and its error messages): a file that does not start with the MCAP
magic, a compressed chunk, a record that runs past the end, a channel without a schema, a
channel whose log times go backwards in file order (the general reader sorts by log time;
in order, file order is that order) or whose payload lengths differ.

Record layout (MCAP specification): ``uint8 opcode, uint64 length, content``. Content of
Schema (0x03): ``uint16 id, string name, string encoding, bytes data``; Channel (0x04):
``uint16 id, uint16 schema_id, string topic, ...``; Message (0x05): ``uint16 channel_id,
uint32 sequence, uint64 log_time, uint64 publish_time, payload``; Chunk (0x06): ``uint64
start, uint64 end, uint64 uncompressed_size, uint32 crc, string compression, uint64 size,
records``; DataEnd (0x0F) closes the data section. Strings are ``uint32 length`` + UTF-8,
little-endian throughout.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import struct

import numpy as np

MAGIC = b'\x89MCAP0\r\n'
_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_DATA_END = 0x03, 0x04, 0x05, 0x06, 0x0F
_RECORD_HEAD = struct.Struct('<BQ')
_MESSAGE_HEAD = struct.Struct('<HIQQ')  # channel_id, sequence, log_time, publish_time
_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_CHUNK_HEAD = struct.Struct('<QQQI')  # start, end, uncompressed size, crc


@dataclass(frozen=True)
class ChannelMessages:
    """Messages of one channel in log-time order.

    :param topic: the channel's topic name.
    :param schema_name: message type, e.g. ``sensor_msgs/msg/JointState``.
    :param log_time_ns: (M,) int64 log times, ns.
    :param payload: (M, S) uint8 serialized messages (M may be 0, then S is 0).
    """

    topic: str
    schema_name: str
    log_time_ns: np.ndarray
    payload: np.ndarray


class _Unusual(Exception):
    """The file is not the plain case: the caller uses the general reader."""


def _string(buf: bytes, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    end = pos + 4 + n
    if end > len(buf):
        raise _Unusual
    return buf[pos + 4:end].decode('utf-8'), end


class _Messages:
    """Positions of one channel's messages in file order: payload offset, length, log time."""

    def __init__(self) -> None:
        self.offsets: list[int] = []
        self.lengths: list[int] = []
        self.log_times: list[int] = []
        self._parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def add_run(self, offsets: np.ndarray, lengths: np.ndarray, log_times: np.ndarray) -> None:
        """Append many messages at once (after those added one by one so far)."""
        self._flush()
        self._parts.append((offsets, lengths, log_times))

    def _flush(self) -> None:
        if self.offsets:
            self._parts.append((np.array(self.offsets, np.int64),
                                np.array(self.lengths, np.int64),
                                np.array(self.log_times, np.uint64).astype(np.int64)))
            self.offsets, self.lengths, self.log_times = [], [], []

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(offsets, lengths, log times) as int64 arrays."""
        self._flush()
        if not self._parts:
            return (np.zeros(0, np.int64),) * 3
        return tuple(np.concatenate([part[k] for part in self._parts]) for k in range(3))


#: Longest repeating group of message records :meth:`_Scan.run` looks for (e.g. 2: one message
#: of each of two topics per sample, written alternately).
_MAX_PERIOD_RECORDS = 4


class _Scan:
    """Accumulates schemas, channels and message positions while walking the records."""

    def __init__(self, buf: bytes) -> None:
        self.buf = buf
        self.data = np.frombuffer(buf, dtype=np.uint8)
        self.schemas: dict[int, str] = {}
        self.channels: dict[int, tuple[str, int]] = {}
        self.messages: dict[int, _Messages] = {}

    def _channel(self, channel_id: int) -> _Messages:
        entry = self.messages.get(channel_id)
        if entry is None:
            entry = self.messages[channel_id] = _Messages()
        return entry

    def records(self, pos: int, end: int, top_level: bool) -> bool:
        """Walk the records of ``buf[pos:end]``; True when DataEnd was reached (top level)."""
        buf = self.buf
        head, msg_head = _RECORD_HEAD.unpack_from, _MESSAGE_HEAD.unpack_from
        run_checked_at = -1
        while pos < end:
            if pos + 9 > end:
                raise _Unusual
            op, length = head(buf, pos)
            if op == _OP_MESSAGE and pos > run_checked_at:
                # one try per stretch of messages; a stretch that breaks the pattern goes on
                # record by record
                run_checked_at = pos
                after_run = self._run(pos, end)
                if after_run != pos:
                    pos = run_checked_at = after_run
                    continue
            body = pos + 9
            pos = body + length
            if pos > end:
                raise _Unusual
            if op == _OP_MESSAGE:
                if length < 22:
                    raise _Unusual
                channel_id, _seq, log_time, _pub = msg_head(buf, body)
                entry = self._channel(channel_id)
                entry.offsets.append(body + 22)
                entry.lengths.append(length - 22)
                entry.log_times.append(log_time)
            elif op == _OP_CHUNK and top_level:
                self._chunk(body, pos)
            elif op == _OP_SCHEMA:
                (schema_id,) = _U16.unpack_from(buf, body)
                self.schemas[schema_id] = _string(buf, body + 2)[0]
            elif op == _OP_CHANNEL:
                channel_id, schema_id = struct.unpack_from('<HH', buf, body)
                self.channels[channel_id] = (_string(buf, body + 4)[0], schema_id)
            elif op == _OP_DATA_END and top_level:
                return True
        return False

    def _run(self, pos: int, end: int) -> int:
        """Take a repeating group of message records starting at ``pos`` in one step.

        The first few records fix a group of K messages (channel and length of each) of P
        bytes; every later group is checked at its expected offsets with numpy (opcode,
        length, channel). Walking record by record from ``pos`` lands on exactly those
        offsets while the check holds, so the result is the same. Returns where the groups
        end (``pos`` when there is no repeating group).
        """
        buf = self.buf
        head: list[tuple[int, int, int]] = []  # (offset, record length, channel) of messages
        at = pos
        while len(head) < 2 * _MAX_PERIOD_RECORDS and at + 11 <= end:
            op, length = _RECORD_HEAD.unpack_from(buf, at)
            if op != _OP_MESSAGE or length < 22 or at + 9 + length > end:
                break
            head.append((at, length, _U16.unpack_from(buf, at + 9)[0]))
            at += 9 + length
        for k in range(1, _MAX_PERIOD_RECORDS + 1):
            if len(head) >= 2 * k and all(head[j][1:] == head[j + k][1:] for j in range(k)):
                break
        else:
            return pos
        group = head[:k]
        period = sum(9 + length for _, length, _ in group)
        n_groups = (end - pos) // period
        if n_groups < 2:
            return pos
        good = np.ones(n_groups, dtype=bool)
        log_times = []
        for offset, length, channel_id in group:
            good &= self._strided(offset, n_groups, period, 1, '<u1') == _OP_MESSAGE
            good &= self._strided(offset + 1, n_groups, period, 8, '<u8') == length
            good &= self._strided(offset + 9, n_groups, period, 2, '<u2') == channel_id
            log_times.append(self._strided(offset + 15, n_groups, period, 8, '<u8'))
        n_good = n_groups if good.all() else int(np.argmin(good))
        if n_good < 2:
            return pos
        steps = np.arange(n_good, dtype=np.int64) * period
        for (offset, length, channel_id), times in zip(group, log_times):
            self._channel(channel_id).add_run(offset + 9 + 22 + steps,
                                              np.full(n_good, length - 22, np.int64),
                                              times[:n_good].astype(np.int64))
        return pos + n_good * period

    def _strided(self, start: int, count: int, step: int, size: int, dtype: str) -> np.ndarray:
        """(count,) values of ``dtype`` (``size`` bytes) at ``start + i * step`` of the file."""
        rows = np.lib.stride_tricks.as_strided(self.data[start:], shape=(count, size),
                                               strides=(step, 1), writeable=False)
        return np.ascontiguousarray(rows).view(dtype).reshape(count)

    def _chunk(self, body: int, end: int) -> None:
        _start, _end, size, _crc = _CHUNK_HEAD.unpack_from(self.buf, body)
        compression, pos = _string(self.buf, body + 28)
        if compression:
            raise _Unusual
        (n_records,) = struct.unpack_from('<Q', self.buf, pos)
        pos += 8
        if n_records != size or pos + n_records > end:
            raise _Unusual
        self.records(pos, pos + n_records, top_level=False)


def _channel_block(scan: _Scan, channel_id: int) -> ChannelMessages:
    topic, schema_id = scan.channels[channel_id]
    if schema_id not in scan.schemas:
        raise _Unusual
    entry = scan.messages.get(channel_id, _Messages())
    offsets, lengths, times = entry.arrays()
    if len(times) and np.any(np.diff(times) < 0):
        raise _Unusual
    if not len(offsets):
        return ChannelMessages(topic, scan.schemas[schema_id], times, np.zeros((0, 0), np.uint8))
    size = int(lengths[0])
    if np.any(lengths != size):
        raise _Unusual
    steps = np.diff(offsets)
    if len(steps) and np.all(steps == steps[0]) and steps[0] > 0:
        # evenly spaced (the usual case): one strided copy instead of a gather
        payload = np.lib.stride_tricks.as_strided(
            scan.data[offsets[0]:], shape=(len(offsets), size), strides=(int(steps[0]), 1),
            writeable=False).copy()
    else:
        payload = scan.data[offsets[:, None] + np.arange(size, dtype=np.int64)]
    return ChannelMessages(topic, scan.schemas[schema_id], times, payload)


def scan_channels(path: str | Path) -> dict[str, ChannelMessages] | None:
    """Every channel of the MCAP file at ``path`` by topic, or None when not the plain case.

    :raises OSError: the file cannot be read.
    """
    buf = Path(path).read_bytes()
    if buf[:8] != MAGIC:
        return None
    scan = _Scan(buf)
    try:
        if not scan.records(8, len(buf) - 8, top_level=True):
            return None  # no DataEnd: truncated
        topics = {}
        for channel_id in scan.channels:
            block = _channel_block(scan, channel_id)
            if block.topic in topics:
                return None  # one topic on two channels: leave it to the general reader
            topics[block.topic] = block
    except (_Unusual, struct.error, UnicodeDecodeError):
        return None
    if set(scan.messages) - set(scan.channels):
        return None  # a message of an undeclared channel
    return topics
