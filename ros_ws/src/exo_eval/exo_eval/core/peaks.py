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

import math

import numpy as np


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
    keep = np.ones(peaks.shape[0], dtype=bool)
    d = math.ceil(distance)
    position = peaks.tolist()
    for j in np.argsort(heights)[::-1].tolist():
        if not keep[j]:
            continue
        lo = int(np.searchsorted(peaks, position[j] - d, side='right'))
        hi = int(np.searchsorted(peaks, position[j] + d, side='left'))
        keep[lo:j] = False
        keep[j + 1:hi] = False
    return keep


def prominences(x: np.ndarray, peaks: np.ndarray) -> np.ndarray:
    """(K,) prominence of each peak of ``x`` (no window limit, as scipy's ``wlen=None``)."""
    out = np.empty(peaks.shape[0])
    n = x.shape[0]
    for k, p in enumerate(peaks.tolist()):
        height = x[p]
        # scipy walks out while x[i] <= height: the first sample failing that bounds the side
        with np.errstate(invalid='ignore'):
            left_stop = np.flatnonzero(~(x[:p] <= height))
            right_stop = np.flatnonzero(~(x[p + 1:] <= height))
        a = int(left_stop[-1]) + 1 if left_stop.size else 0
        b = p + 1 + int(right_stop[0]) if right_stop.size else n
        out[k] = height - max(x[a:p + 1].min(), x[p:b].min())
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
