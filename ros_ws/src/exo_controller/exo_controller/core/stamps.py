"""ROS time stamps <-> integer nanoseconds, in one place.

A stamp is anything with integer fields ``sec`` and ``nanosec`` (builtin_interfaces/msg/Time
of rclpy or of the rosbags typestore, ``rosgraph_msgs/Clock.clock``); the time it stands for
is ``sec * 1e9 + nanosec`` ns with ``0 <= nanosec < 1e9`` (a time before the epoch has a
negative ``sec``). Integer arithmetic throughout: no float rounding at 1e18 ns.
"""

from __future__ import annotations

from typing import Any

#: Nanoseconds per second.
NS_PER_S = 1_000_000_000


def stamp_to_ns(stamp: Any) -> int:
    """Return the time of ``stamp`` (``.sec``, ``.nanosec``) in integer ns."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def split_ns(stamp_ns: int) -> tuple[int, int]:
    """Return ``(sec, nanosec)`` of a time in ns (an int or numpy integer), ``0 <= nanosec < 1e9``.

    A float is truncated by ``int()`` first; beyond about 2**53 ns (104 days) it has already
    lost nanoseconds, so pass integers.
    """
    return divmod(int(stamp_ns), NS_PER_S)


def set_stamp_ns(stamp: Any, stamp_ns: int) -> None:
    """Write the time ``stamp_ns`` (integer ns) into ``stamp.sec`` and ``stamp.nanosec``."""
    stamp.sec, stamp.nanosec = split_ns(stamp_ns)
