"""Peak finding with :func:`scipy.signal.find_peaks`'s semantics for ``distance`` + ``prominence``.

:func:`find_peaks` returns the same indices as ``scipy.signal.find_peaks(x, distance=d,
prominence=p)[0]`` (tested against scipy on trial-like and random signals with plateaus, -inf
and short inputs). It exists so that gait segmentation does not import :mod:`scipy.signal`,
which with the modules it pulls in (scipy.interpolate, special, stats) costs about 0.8 s CPU
of a command's start-up; the algorithm is scipy's, step for step:

1. local maxima: a sample (or a flat run of equal samples, a plateau) whose left and right
   neighbours are both strictly lower; a plateau's peak is its midpoint ``(left + right) // 2``;
   the first and last samples are never peaks.
2. distance: peaks are visited from the highest down (order of ``np.argsort`` of the heights,
   as scipy), each kept peak removes the not yet removed peaks closer than ``ceil(distance)``.
3. prominence: per remaining peak, the lowest sample between it and the nearest higher sample
   (or the signal's end) is found on each side; the prominence is the height above the higher
   of the two minima. Peaks with ``prominence >= min_prominence`` are kept. A NaN stops the
   search like a higher sample, as in scipy.
"""

from __future__ import annotations

import bisect
import math

import numpy as np

#: Elements of one (peaks, samples) block of :func:`prominences` (8 MB of float64).
_BLOCK_ELEMENTS = 1 << 20


def local_maxima(x: np.ndarray) -> np.ndarray:
    """(K,) ascending indices of the local maxima of 1-D float64 ``x`` (plateau midpoints)."""
    n = x.shape[0]
    if n < 3:
        return np.zeros(0, dtype=np.intp)
    # runs of equal samples; a run is a peak when both neighbouring runs are strictly lower
    # (NaN != NaN, so every NaN is a run of its own and compares as not lower)
    change = np.flatnonzero(x[1:] != x[:-1]) + 1
    starts = np.concatenate(([0], change))
    ends = np.concatenate((change - 1, [n - 1]))
    values = x[starts]
    peak = np.zeros(starts.shape[0], dtype=bool)
    peak[1:-1] = (values[:-2] < values[1:-1]) & (values[2:] < values[1:-1])
    return ((starts[peak] + ends[peak]) // 2).astype(np.intp)


def select_by_distance(peaks: np.ndarray, heights: np.ndarray, distance: float) -> np.ndarray:
    """(K,) bool: peaks kept when those within ``ceil(distance)`` of a higher kept one go.

    Peaks are visited from the highest down; ties in ``np.argsort``'s order, as scipy.
    """
    n = peaks.shape[0]
    keep = [True] * n
    d = math.ceil(distance)
    position = peaks.tolist()  # ascending: bisect finds the neighbours within d
    for j in np.argsort(heights)[::-1].tolist():
        if not keep[j]:
            continue
        lo = bisect.bisect_right(position, position[j] - d)
        hi = bisect.bisect_left(position, position[j] + d)
        keep[lo:j] = [False] * (j - lo)
        keep[j + 1:hi] = [False] * max(0, hi - j - 1)
    return np.array(keep, dtype=bool)


def prominences(x: np.ndarray, peaks: np.ndarray) -> np.ndarray:
    """(K,) prominence of each peak of ``x`` (no window limit, as scipy's ``wlen=None``).

    Per peak of height ``h`` at ``p``: the side bounds are the nearest samples left and right
    of ``p`` where ``x <= h`` fails (a higher sample or NaN, as scipy's walk stops), else the
    signal's ends; the prominence is ``h`` minus the higher of the two sides' minima (each
    including ``p``). Computed for a block of peaks at once on (peaks, samples) arrays.
    """
    n = x.shape[0]
    out = np.empty(peaks.shape[0])
    index = np.arange(n)
    block = max(1, _BLOCK_ELEMENTS // max(n, 1))
    for lo in range(0, peaks.shape[0], block):
        p = peaks[lo:lo + block, None]
        height = x[p]
        stop = ~(x <= height)  # (B, N); NaN compares False, so it stops as scipy's walk does
        left = np.where(stop & (index < p), index, -1).max(axis=1, keepdims=True)
        right = np.where(stop & (index > p), index, n).min(axis=1, keepdims=True)
        left_min = np.where((index > left) & (index <= p), x, np.inf).min(axis=1)
        right_min = np.where((index >= p) & (index < right), x, np.inf).min(axis=1)
        out[lo:lo + block] = height[:, 0] - np.maximum(left_min, right_min)
    return out


def find_peaks(x: np.ndarray, *, distance: float, prominence: float) -> np.ndarray:
    """Return the peaks of ``x``: the first result of scipy.signal's function of this name.

    Called with ``distance`` and ``prominence`` only (no height, threshold, width or wlen).

    :param x: (N,) signal; NaN and -inf allowed (never peaks).
    :param distance: minimum peak spacing in samples, >= 1.
    :param prominence: minimum prominence, in the signal's units.
    :returns: (K,) ascending ``np.intp`` indices.
    :raises ValueError: ``x`` not 1-D, or ``distance < 1``.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f'x must be 1-D, found shape {x.shape}')
    if not distance >= 1:
        raise ValueError(f'distance must be >= 1 sample, found {distance}')
    peaks = local_maxima(x)
    peaks = peaks[select_by_distance(peaks, x[peaks], distance)]
    return peaks[prominence <= prominences(x, peaks)]
