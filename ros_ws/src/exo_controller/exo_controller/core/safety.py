"""Torque safety: clamp, slew limit, and the delay line for delayed output.

Guarantees (tested): every torque leaving :class:`~exo_controller.core.controller.EcnController`
is finite and within ``[-max_torque_nm, max_torque_nm]``; with a slew limit the change between
two commands is at most ``slew_rate_nm_s * dt``.
"""

from __future__ import annotations

from collections import deque
import math

import numpy as np


def clamp_torque(torque_nm: np.ndarray, max_torque_nm: float) -> np.ndarray:
    """Clamp (..., 4) torques to +/-max_torque_nm; non-finite entries become 0."""
    torque = np.where(np.isfinite(torque_nm), torque_nm, 0.0)
    return np.clip(torque, -max_torque_nm, max_torque_nm)


def clamp_torque_values(normalized: list[float], max_torque_nm: float) -> list[float]:
    """:func:`clamp_torque` of ``normalized * max_torque_nm`` for a few Python floats.

    Bit-identical to the array version (IEEE multiply, then the same comparisons; non-finite
    becomes +0.0, a -0.0 stays -0.0), without numpy's per-call overhead for 4 values.
    """
    low = -max_torque_nm
    out = []
    for value in normalized:
        torque = value * max_torque_nm
        if not math.isfinite(torque):
            torque = 0.0
        elif torque > max_torque_nm:
            torque = max_torque_nm
        elif torque < low:
            torque = low
        out.append(torque)
    return out


def slew_limit(previous_nm: np.ndarray, target_nm: np.ndarray, dt_s: float,
               slew_rate_nm_s: float | None) -> np.ndarray:
    """Limit the change from ``previous_nm`` to ``target_nm`` to ``slew_rate_nm_s * dt_s``.

    ``slew_rate_nm_s`` of None or 0 disables the limit; ``dt_s <= 0`` keeps ``previous_nm``.
    """
    if not slew_rate_nm_s:
        return np.asarray(target_nm, dtype=np.float64)
    step = slew_rate_nm_s * max(dt_s, 0.0)
    return previous_nm + np.clip(target_nm - previous_nm, -step, step)


class DelayLine:
    """Hold (stamp_ns, value) items and release them ``delay_ns`` later.

    Used for the ``output_delay_s`` experiment: a command computed at stamp t is published when
    the clock reaches t + delay. The clock is the input stamp, which may jump: the controller
    clears the line on every restart of its history (a jump beyond ``max_gap_s`` either way),
    on bad input and on a stale input, so an item is only ever released on the clock it was
    queued on.
    """

    def __init__(self, delay_s: float) -> None:
        if delay_s < 0:
            raise ValueError(f'delay must be >= 0 s, found {delay_s}')
        self.delay_ns = int(round(delay_s * 1e9))
        #: the queue, oldest first; read it, change it through the methods
        self.items: deque = deque()

    def push(self, stamp_ns: int, value) -> None:
        """Queue ``value`` computed at ``stamp_ns``."""
        self.items.append((int(stamp_ns), value))

    def pop_due(self, now_ns: int):
        """Return the newest item due at ``now_ns`` (older due items are discarded), or None."""
        items = self.items
        due = None
        while items and items[0][0] + self.delay_ns <= now_ns:
            due = items.popleft()
        return due

    def clear(self) -> None:
        """Drop everything queued."""
        self.items.clear()
