"""Actuation delay of the exo torque, resolved to the physics step.

A command issued at control time t is applied from the first physics step that starts at or
after ``t + delay_s`` (so the effective delay is ``delay_s`` rounded UP to a whole physics step:
25 ms with 2 ms physics steps acts as 26 ms; 20 and 30 ms are exact). Before the first command
is due, the applied torque is zero.
"""

from __future__ import annotations

from collections import deque
import math

import numpy as np

from exo_sim.core.errors import ConfigError


def effective_delay_s(delay_s: float, physics_dt_s: float) -> float:
    """Delay actually realised: ``delay_s`` rounded up to whole physics steps, s.

    :raises ConfigError: negative delay or non-positive step.
    """
    if delay_s < 0 or not physics_dt_s > 0:
        raise ConfigError(f'delay_s must be >= 0 and physics_dt_s > 0, got {delay_s}, '
                          f'{physics_dt_s}')
    return math.ceil(delay_s / physics_dt_s - 1e-9) * physics_dt_s


class DelayLine:
    """Time-stamped delay line of a vector signal.

    ``push(t, x)`` at issue time t; ``value_at(tau)`` is the newest x with
    ``t + delay <= tau`` (zeros if none). Times in s, non-decreasing.
    """

    def __init__(self, delay_s: float, physics_dt_s: float, width: int) -> None:
        if width < 1:
            raise ConfigError(f'width must be >= 1, got {width}')
        self.delay_s = effective_delay_s(delay_s, physics_dt_s)
        self.width = width
        self._queue: deque[tuple[float, np.ndarray]] = deque()
        self._current = np.zeros(width)

    def reset(self) -> None:
        """Forget all commands (zeros)."""
        self._queue.clear()
        self._current = np.zeros(self.width)

    def push(self, issue_time_s: float, value: np.ndarray) -> None:
        """Add a command issued at ``issue_time_s``."""
        self._queue.append((issue_time_s + self.delay_s, np.array(value, dtype=float)))

    def value_at(self, time_s: float) -> np.ndarray:
        """Command in effect at ``time_s`` (a copy); drops commands that were superseded."""
        while self._queue and self._queue[0][0] <= time_s + 1e-9:
            self._current = self._queue.popleft()[1]
        return self._current.copy()
