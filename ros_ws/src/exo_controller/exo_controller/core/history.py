"""A 4-sample, 100 Hz history of joint kinematics fed from inputs at any rate.

Behaviour (tested in tests/unit/test_history.py):

- Stamps are integer nanoseconds. The 100 Hz grid is anchored at the first accepted sample
  (grid point k at ``t0 + k * 10 ms``).
- An input at 100 Hz on the grid is stored as it is (bit-exact).
- Faster inputs (100-1000 Hz): every grid point crossed between the previous and the new sample
  gets the linear interpolation of the two; samples between grid points only update the
  interpolation base. A 1 kHz stream therefore yields exactly one history entry per 10 ms.
- Slower or jittery inputs: same interpolation, as long as the gap is at most ``max_gap_s``.
- Gaps longer than ``max_gap_s`` (default 50 ms): the history is cleared and re-anchored at the
  new sample; the controller commands zero torque until 4 samples have been collected again.
- Out-of-order or repeated stamps (``last - max_gap_s < stamp <= last``): the sample is dropped
  and counted in :attr:`KinematicsHistory.dropped_out_of_order`; the history is unchanged, and
  :meth:`KinematicsHistory.push` returns -1 so the caller knows nothing was accepted.
- A backward jump of more than ``max_gap_s`` (a clock reset, e.g. a replay restarting) is treated
  like a long gap: history cleared, grid re-anchored at the new sample. Both count in
  :attr:`KinematicsHistory.resets`; the controller then drops its queued (output-delayed)
  commands and warms up again, as at the start.
"""

from __future__ import annotations

import numpy as np

from exo_controller.core.features import (HISTORY_LEN, joint_values, N_JOINTS, N_WINDOW,
                                          SAMPLE_PERIOD_NS)

_PER_SAMPLE = N_WINDOW // HISTORY_LEN
_NEWEST = N_WINDOW - _PER_SAMPLE  # index of the newest sample's first entry


class KinematicsHistory:
    """Resample (angle, velocity) samples onto a 100 Hz grid and keep the last 4.

    The window is one (32,) float64 array in ECN feature order (oldest sample first; per sample
    joint by joint, angle then velocity), written through a memoryview: a new grid point is a
    memmove and 8 stores, with no numpy call (for 4 values per joint numpy's per-call overhead
    is larger than the arithmetic), and :meth:`write_window` is one array copy. The
    interpolation is the same IEEE-754 double arithmetic numpy does elementwise, so the values
    are bit-identical to an array version.

    :param max_gap_s: longest input gap bridged by interpolation, in s.
    :param window: where to keep the window: the first 32 entries of this contiguous float64
        array (e.g. the network's (33,) input, so the window needs no copy), or None for an own
        array. Its entries are only meaningful while :attr:`ready`.
    :raises ValueError: ``max_gap_s <= 0`` or an unusable ``window``.
    """

    def __init__(self, max_gap_s: float = 0.05, window: np.ndarray | None = None) -> None:
        if max_gap_s <= 0:
            raise ValueError(f'max_gap_s must be > 0, found {max_gap_s}')
        if window is None:
            window = np.zeros(N_WINDOW)
        elif window.dtype != np.float64 or window.ndim != 1 or window.shape[0] < N_WINDOW \
                or not window.flags.c_contiguous:
            raise ValueError(f'window must be a contiguous float64 array of >= {N_WINDOW} '
                             f'entries, found {window.dtype} {window.shape}')
        self.max_gap_ns = int(round(max_gap_s * 1e9))
        self._window = window[:N_WINDOW]
        self._window_view = memoryview(self._window)
        self._count = 0
        #: True when 4 grid samples are held (read-only; an attribute, read once per step)
        self.ready = False
        #: grid time of the newest history entry, ns (read-only)
        self.newest_grid_stamp_ns: int | None = None
        self._last_stamp_ns: int | None = None
        self._last_angle: list[float] = [0.0] * N_JOINTS
        self._last_velocity: list[float] = [0.0] * N_JOINTS
        self._next_grid_ns: int | None = None
        self.dropped_out_of_order = 0
        self.resets = 0

    def reset(self) -> None:
        """Forget all samples (the next sample re-anchors the grid)."""
        self._count = 0
        self.ready = False
        self.newest_grid_stamp_ns = None
        self._last_stamp_ns = None
        self._next_grid_ns = None

    @property
    def last_stamp_ns(self) -> int | None:
        """Stamp of the newest accepted input sample, ns."""
        return self._last_stamp_ns

    def push(self, stamp_ns: int, angle_rad, velocity_rad_s) -> int:
        """Add one input sample: (4,) arrays or sequences, joint order JOINT_NAMES.

        :returns: number of grid samples appended (0 for an input between grid points), or -1
            for a dropped (out-of-order or repeated) sample.
        :raises ValueError: a sample that does not have 4 values.
        """
        return self.push_values(stamp_ns, joint_values(angle_rad),
                                joint_values(velocity_rad_s))

    def push_values(self, stamp_ns: int, angle: list[float], velocity: list[float]) -> int:
        """:meth:`push` for values already converted by :func:`~.features.joint_values`.

        The lists are kept (not copied) until the next sample: do not change them afterwards.
        """
        if type(stamp_ns) is not int:
            stamp_ns = int(stamp_ns)
        last_ns = self._last_stamp_ns
        if last_ns is not None:
            step_ns = stamp_ns - last_ns
            if step_ns == SAMPLE_PERIOD_NS <= self.max_gap_ns and self._next_grid_ns == stamp_ns:
                # the common case, a 100 Hz input on the grid: one entry, stored as it is
                # (:meth:`_append` written out: one call less per step)
                a0, a1, a2, a3 = angle
                v0, v1, v2, v3 = velocity
                window = self._window_view
                window[:_NEWEST] = window[_PER_SAMPLE:]
                window[_NEWEST], window[_NEWEST + 1] = a0, v0
                window[_NEWEST + 2], window[_NEWEST + 3] = a1, v1
                window[_NEWEST + 4], window[_NEWEST + 5] = a2, v2
                window[_NEWEST + 6], window[_NEWEST + 7] = a3, v3
                if not self.ready:
                    self._count += 1
                    self.ready = self._count >= HISTORY_LEN
                self.newest_grid_stamp_ns = stamp_ns
                self._next_grid_ns = stamp_ns + SAMPLE_PERIOD_NS
                self._last_stamp_ns = stamp_ns
                self._last_angle = angle
                self._last_velocity = velocity
                return 1
            if -self.max_gap_ns <= step_ns <= 0:
                self.dropped_out_of_order += 1
                return -1
            if abs(step_ns) > self.max_gap_ns:
                self.resets += 1
                self.reset()
                last_ns = None
        if last_ns is None:
            self._append(stamp_ns, angle, velocity)
            self._next_grid_ns = stamp_ns + SAMPLE_PERIOD_NS
            self._remember(stamp_ns, angle, velocity)
            return 1
        appended = 0
        span = stamp_ns - last_ns
        grid = self._next_grid_ns
        while grid <= stamp_ns:
            if grid == stamp_ns:
                self._append(grid, angle, velocity)
            else:
                w = (grid - last_ns) / span
                la, lv = self._last_angle, self._last_velocity
                self._append(grid, [p + w * (x - p) for p, x in zip(la, angle)],
                             [p + w * (x - p) for p, x in zip(lv, velocity)])
            grid += SAMPLE_PERIOD_NS
            appended += 1
        self._next_grid_ns = grid
        self._remember(stamp_ns, angle, velocity)
        return appended

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Return (angle, velocity) of shape (4, 4), oldest first. Only valid when ready."""
        if not self.ready:
            raise RuntimeError(f'history holds {self._count} of {HISTORY_LEN} samples')
        window = self._window.reshape(HISTORY_LEN, N_JOINTS, 2)
        return window[:, :, 0].copy(), window[:, :, 1].copy()

    def write_window(self, out: np.ndarray) -> None:
        """Copy the 32 history features into ``out[:32]`` (float64, feature order).

        ``out[:32]`` then equals :func:`~.features.build_features` of :meth:`arrays` (bitwise);
        the caller sets ``out[32]``, the delay parameter. Only valid when ready.
        """
        out[:N_WINDOW] = self._window

    def _append(self, grid_ns: int, angle: list[float], velocity: list[float]) -> None:
        a0, a1, a2, a3 = angle
        v0, v1, v2, v3 = velocity
        window = self._window_view
        window[:_NEWEST] = window[_PER_SAMPLE:]  # memoryview copies overlapping ranges safely
        window[_NEWEST], window[_NEWEST + 1] = a0, v0
        window[_NEWEST + 2], window[_NEWEST + 3] = a1, v1
        window[_NEWEST + 4], window[_NEWEST + 5] = a2, v2
        window[_NEWEST + 6], window[_NEWEST + 7] = a3, v3
        if not self.ready:
            self._count += 1
            self.ready = self._count >= HISTORY_LEN
        self.newest_grid_stamp_ns = grid_ns

    def _remember(self, stamp_ns: int, angle: list[float], velocity: list[float]) -> None:
        self._last_stamp_ns = stamp_ns
        self._last_angle = angle
        self._last_velocity = velocity
