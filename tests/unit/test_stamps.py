"""Stamp helpers: integer ns <-> (sec, nanosec), exact at large times and before the epoch."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from exo_controller.core.stamps import NS_PER_S, set_stamp_ns, split_ns, stamp_to_ns


def test_round_trip_is_exact_for_large_and_negative_times():
    for ns in (0, 1, 999_999_999, 1_000_000_000, 1_765_000_000_123_456_789, -1, -1_500_000_000):
        stamp = SimpleNamespace(sec=0, nanosec=0)
        set_stamp_ns(stamp, ns)
        assert 0 <= stamp.nanosec < NS_PER_S
        assert stamp_to_ns(stamp) == ns


def test_split_takes_numpy_integers_and_matches_divmod():
    assert split_ns(np.int64(5_010_000_000)) == (5, 10_000_000)
    assert split_ns(-1) == (-1, 999_999_999)
    sec, nanosec = split_ns(np.int64(2**62))
    assert isinstance(sec, int) and sec * NS_PER_S + nanosec == 2**62


def test_ros_time_message():
    from builtin_interfaces.msg import Time
    stamp = Time()
    set_stamp_ns(stamp, 1_234_567_890_123)
    assert (stamp.sec, stamp.nanosec) == (1234, 567_890_123)
    assert stamp_to_ns(stamp) == 1_234_567_890_123
