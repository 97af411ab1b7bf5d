"""Gait-cycle segmentation, phase normalization and the paper's display rescaling.

Segmentation (paper Results: "we used the maximum hip flexion angle as the starting point of
gait phase", since ground reaction forces are not available for every trial): per leg, a cycle
runs from one maximum of the hip flexion angle to the next. Peaks are found with
:func:`exo_eval.core.peaks.find_peaks` (scipy.signal's ``find_peaks`` semantics, without its
import cost) using

- a minimum distance of ``0.6 x`` the stride period, where the stride period is estimated from
  the cadence: the first peak of the autocorrelation of the (mean-removed) hip angle between
  0.5 s and 2.5 s (stride periods of walking at 0.6-2.5 m/s are about 0.8-1.6 s); when no such
  peak exists the period falls back to 1.0 s;
- a minimum prominence of 25 % of the angle's 5-95 % range, so small swing-phase wiggles are not
  taken as a new cycle.

Cycles whose duration differs from the median cycle by more than 35 %, or that contain a
non-finite sample of the signal being averaged, are dropped (per signal).

Phase normalization resamples each cycle to :data:`N_PHASE_POINTS` = 101 points (0, 1, ..., 100 %
of the cycle) by linear interpolation in sample index.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_controller.core.features import SAMPLE_RATE_HZ

from exo_eval.core.fft_length import next_fast_len_real
from exo_eval.core.peaks import find_peaks

#: Points of a phase-normalized cycle (0..100 % in 1 % steps).
N_PHASE_POINTS = 101
PHASE_PERCENT = np.linspace(0.0, 100.0, N_PHASE_POINTS)
MIN_DISTANCE_FRACTION = 0.6
MIN_PROMINENCE_FRACTION = 0.25
MAX_DURATION_DEVIATION = 0.35
STRIDE_SEARCH_S = (0.5, 2.5)
FALLBACK_STRIDE_S = 1.0


def estimate_stride_period_s(hip_angle_rad: np.ndarray,
                             sample_rate_hz: float = SAMPLE_RATE_HZ) -> float:
    """Stride period in s from the autocorrelation of one leg's hip angle.

    The first local maximum of the autocorrelation inside :data:`STRIDE_SEARCH_S` with a
    coefficient above 0.3 is taken; otherwise :data:`FALLBACK_STRIDE_S`. NaN samples are
    replaced by the mean (they lower the autocorrelation but do not shift it).
    """
    x = np.asarray(hip_angle_rad, dtype=np.float64)
    finite = np.isfinite(x)
    lo = int(STRIDE_SEARCH_S[0] * sample_rate_hz)
    hi = int(STRIDE_SEARCH_S[1] * sample_rate_hz)
    if finite.sum() < 2 * lo:
        return FALLBACK_STRIDE_S
    x = np.where(finite, x - x[finite].mean(), 0.0)
    n = x.size
    nfft = next_fast_len_real(2 * n - 1)
    spec = np.fft.rfft(x, nfft)
    ac = np.fft.irfft(spec * np.conj(spec), nfft)[:n]
    if not ac[0] > 0:
        return FALLBACK_STRIDE_S
    # unbiased normalization so long lags are not penalized
    ac = ac / ac[0] * n / np.maximum(n - np.arange(n), 1)
    hi = min(hi, n - 2)
    k = np.arange(max(lo, 1), hi + 1)
    if k.size == 0:
        return FALLBACK_STRIDE_S
    is_peak = (ac[k] > 0.3) & (ac[k] >= ac[k - 1]) & (ac[k] >= ac[k + 1])
    if not is_peak.any():
        return FALLBACK_STRIDE_S
    return float(k[np.argmax(is_peak)] / sample_rate_hz)


def detect_cycle_starts(hip_angle_rad: np.ndarray,
                        sample_rate_hz: float = SAMPLE_RATE_HZ) -> np.ndarray:
    """Sample indices of maximum hip flexion of one leg (cycle starts), ascending.

    :param hip_angle_rad: (N,) flexion-positive hip angle; NaN allowed.
    :returns: (K,) int indices; consecutive pairs bound the K-1 candidate cycles.
    """
    x = np.asarray(hip_angle_rad, dtype=np.float64)
    finite = np.isfinite(x)
    if finite.sum() < 3:
        return np.zeros(0, dtype=np.int64)
    period_s = estimate_stride_period_s(x, sample_rate_hz)
    low, high = np.percentile(x[finite], [5, 95])
    filled = np.where(finite, x, -np.inf)
    distance = max(1, int(MIN_DISTANCE_FRACTION * period_s * sample_rate_hz))
    peaks = find_peaks(filled, distance=distance,
                       prominence=MIN_PROMINENCE_FRACTION * max(high - low, 1e-9))
    return peaks.astype(np.int64)


def cycles_from_starts(starts: np.ndarray) -> np.ndarray:
    """(C, 2) [start, end] index pairs of plausible cycles (duration within 35 % of median)."""
    starts = np.asarray(starts, dtype=np.int64)
    if starts.size < 2:
        return np.zeros((0, 2), dtype=np.int64)
    bounds = np.stack([starts[:-1], starts[1:]], axis=1)
    duration = bounds[:, 1] - bounds[:, 0]
    median = np.median(duration)
    keep = np.abs(duration - median) <= MAX_DURATION_DEVIATION * median
    return bounds[keep]


def segment_cycles(hip_angle_rad: np.ndarray,
                   sample_rate_hz: float = SAMPLE_RATE_HZ) -> np.ndarray:
    """Cycles of one leg as (C, 2) [start, end] sample indices (end = next cycle's start)."""
    return cycles_from_starts(detect_cycle_starts(hip_angle_rad, sample_rate_hz))


def phase_normalize(signal: np.ndarray, cycles: np.ndarray) -> np.ndarray:
    """Resample ``signal`` in every cycle to 101 phase points (vectorized).

    :param signal: (N,) or (N, S) samples; NaN allowed.
    :param cycles: (C, 2) [start, end] indices from :func:`segment_cycles`.
    :returns: (C, 101) or (C, 101, S); a cycle with a non-finite sample in its span is all NaN.
    """
    x = np.asarray(signal, dtype=np.float64)
    squeeze = x.ndim == 1
    if squeeze:
        x = x[:, None]
    cycles = np.asarray(cycles, dtype=np.int64).reshape(-1, 2)
    n_sig = x.shape[1]
    if cycles.shape[0] == 0:
        out = np.zeros((0, N_PHASE_POINTS, n_sig))
        return out[..., 0] if squeeze else out
    start = cycles[:, :1].astype(np.float64)
    length = (cycles[:, 1:] - cycles[:, :1]).astype(np.float64)
    pos = start + length * (PHASE_PERCENT[None, :] / 100.0)            # (C, 101)
    i0 = np.clip(np.floor(pos).astype(np.int64), 0, x.shape[0] - 1)
    i1 = np.clip(i0 + 1, 0, x.shape[0] - 1)
    w = (pos - i0)[..., None]
    out = (1.0 - w) * x[i0] + w * x[i1]                               # (C, 101, S)
    # a cycle is usable for a signal only when its whole span is finite
    bad = ~np.isfinite(x)
    cum = np.concatenate([np.zeros((1, n_sig)), np.cumsum(bad, axis=0)], axis=0)
    n_bad = cum[np.minimum(cycles[:, 1] + 1, x.shape[0])] - cum[cycles[:, 0]]  # (C, S)
    out = np.where((n_bad > 0)[:, None, :], np.nan, out)
    return out[..., 0] if squeeze else out


@dataclass(frozen=True)
class PhaseProfile:
    """Mean and SD over cycles of a phase-normalized signal.

    :param mean: (101,) mean over the usable cycles (NaN when none).
    :param sd: (101,) sample standard deviation (ddof=1; 0 for one cycle, NaN for none).
    :param n_cycles: number of usable cycles.
    """

    mean: np.ndarray
    sd: np.ndarray
    n_cycles: int


def phase_profile(cycles_by_phase: np.ndarray) -> PhaseProfile:
    """Mean/SD of (C, 101) phase-normalized cycles, ignoring all-NaN (unusable) cycles."""
    arr = np.asarray(cycles_by_phase, dtype=np.float64).reshape(-1, N_PHASE_POINTS)
    usable = arr[np.all(np.isfinite(arr), axis=1)]
    n = usable.shape[0]
    if n == 0:
        nan = np.full(N_PHASE_POINTS, np.nan)
        return PhaseProfile(nan, nan.copy(), 0)
    sd = usable.std(axis=0, ddof=1) if n > 1 else np.zeros(N_PHASE_POINTS)
    return PhaseProfile(usable.mean(axis=0), sd, n)


def rescale_to_reference(*, reference: np.ndarray, predicted: np.ndarray
                         ) -> tuple[np.ndarray, float, float]:
    """Rescale a prediction onto the reference's amplitude range (the paper's display scaling).

    Paper (Results): "the inferred assistance torques were rescaled to match the amplitude range
    of the GT prior to visualization, preserving zero values". We scale the two signs separately,
    positive samples by ``max(reference) / max(predicted)`` and negative samples by
    ``min(reference) / min(predicted)``, so zero stays zero, sign changes stay where they are, and
    the rescaled curve spans exactly the reference's [min, max]. A single scale could match only
    one of the two extremes. If the prediction has no positive (negative) part, or the reference
    none of that sign, that part's scale is 1.

    This is for figures only: metrics use the unscaled per-kg prediction (Pearson coefficients
    are scale-invariant anyway, mean powers are not).

    :returns: (rescaled copy, positive scale, negative scale).
    """
    ref = np.asarray(reference, dtype=np.float64)
    pred = np.asarray(predicted, dtype=np.float64)
    ref_max, ref_min = np.nanmax(ref), np.nanmin(ref)
    pred_max, pred_min = np.nanmax(pred), np.nanmin(pred)
    pos = float(ref_max / pred_max) if pred_max > 0 and ref_max > 0 else 1.0
    neg = float(ref_min / pred_min) if pred_min < 0 and ref_min < 0 else 1.0
    return np.where(pred > 0, pred * pos, pred * neg), pos, neg
