"""Agreement metrics between predicted assistance and ground-truth biological moments.

All functions take keyword-only ``reference=`` (ground truth) and ``predicted=`` so the two can
never be swapped. Samples where either input is non-finite (NaN-masked ground truth, missing
commands, the warm-up and delay rows of an inference) are excluded.

Units: the evaluator feeds per-kg quantities. Ground-truth moments are N*m/kg; the ECN predicts
N*m, which :func:`batch_arrays` divides by the subject mass (``Trial.mass_kg``) to get
N*m/kg. Power = torque x angular velocity, so ground-truth and predicted power are both W/kg.
Signs: project convention (flexion-positive torques and velocities), so positive power means the
moment does positive work on the joint (generation), negative power means absorption.

Cross-correlation lag convention: a **positive lag means the prediction lags the reference**,
i.e. ``predicted(t) ~ reference(t - lag_s)``; the peak coefficient at lag ``k`` samples is the
Pearson coefficient of ``reference[t]`` against ``predicted[t + k]`` over the overlapping valid
samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from exo_controller.core.features import HISTORY_LEN, JOINT_NAMES, SAMPLE_RATE_HZ

from exo_eval.core.errors import ExoEvalError
from exo_eval.core.fft_length import next_fast_len_real
from exo_eval.core.inference import delay_samples, history_invalid, samples_in_range
from exo_eval.core.trial import Trial

#: Default search range of the peak cross-correlation, s (+/- 20 samples at 100 Hz).
DEFAULT_MAX_LAG_S = 0.2


@dataclass(frozen=True)
class XcorrResult:
    """Normalized cross-correlation of one prediction against its reference.

    :param r_zero_lag: Pearson coefficient at lag 0 on the common valid samples (NaN when fewer
        than 2 samples or a constant signal).
    :param r_peak: largest coefficient within +/- ``max_lag_s``.
    :param lag_s: lag of ``r_peak`` in s; positive = the prediction lags the reference.
    :param n_valid: number of common valid samples at lag 0.
    """

    r_zero_lag: float
    r_peak: float
    lag_s: float
    n_valid: int


@dataclass(frozen=True)
class PowerStats:
    """Mean power over a set of samples (paper Eq. 3-5), in the unit of the input power (W/kg).

    :param mp: mean power, ``MPP + MNP``.
    :param mpp: sum of the positive samples divided by ``n`` (all samples), >= 0.
    :param mnp: sum of the negative samples divided by ``n`` (all samples), <= 0.
    :param n: number of samples counted (finite ones).
    """

    mp: float
    mpp: float
    mnp: float
    n: int

    def as_dict(self) -> dict[str, float]:
        """``{"MP", "MPP", "MNP"}`` as floats (NaN when ``n`` is 0)."""
        return {'MP': self.mp, 'MPP': self.mpp, 'MNP': self.mnp}


def power_w_kg(torque_nm_kg: np.ndarray, velocity_rad_s: np.ndarray) -> np.ndarray:
    """Joint power in W/kg: per-kg torque (N*m/kg) x angular velocity (rad/s), elementwise.

    Signs follow the inputs (flexion-positive both): positive = generation.
    """
    torque = np.asarray(torque_nm_kg, dtype=np.float64)
    return torque * np.asarray(velocity_rad_s, dtype=np.float64)


def common_valid(*, reference: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """Boolean mask of samples where both arrays are finite."""
    return np.isfinite(reference) & np.isfinite(predicted)


def pearson(*, reference: np.ndarray, predicted: np.ndarray) -> float:
    """Zero-lag Pearson coefficient over the samples where both are finite.

    Arrays of any equal shape are flattened (so a pooled coefficient over several legs is the
    coefficient of their concatenation). Returns NaN with fewer than 2 common samples or when
    either signal is constant on them.
    """
    ref = np.asarray(reference, dtype=np.float64).ravel()
    pred = np.asarray(predicted, dtype=np.float64).ravel()
    if ref.shape != pred.shape:
        raise ValueError(f'reference and predicted differ in size: {ref.shape} vs {pred.shape}')
    mask = common_valid(reference=ref, predicted=pred)
    if mask.sum() < 2:
        return float('nan')
    x = ref[mask] - ref[mask].mean()
    y = pred[mask] - pred[mask].mean()
    denom = np.sqrt(np.dot(x, x) * np.dot(y, y))
    if not denom > 0:
        return float('nan')
    return float(np.clip(np.dot(x, y) / denom, -1.0, 1.0))


def pearson_rows(*, reference: np.ndarray, predicted: np.ndarray) -> np.ndarray:
    """Row-wise :func:`pearson` of (S, N) arrays (vectorized, same masking and NaN rules).

    :returns: (S,) coefficients.
    """
    ref = np.atleast_2d(np.asarray(reference, dtype=np.float64))
    pred = np.atleast_2d(np.asarray(predicted, dtype=np.float64))
    if ref.shape != pred.shape:
        raise ValueError(f'reference and predicted differ in shape: {ref.shape} vs {pred.shape}')
    mask = common_valid(reference=ref, predicted=pred)
    n = mask.sum(axis=-1)
    safe_n = np.maximum(n, 1)
    x = np.where(mask, ref, 0.0)
    y = np.where(mask, pred, 0.0)
    x = np.where(mask, x - (x.sum(axis=-1) / safe_n)[..., None], 0.0)
    y = np.where(mask, y - (y.sum(axis=-1) / safe_n)[..., None], 0.0)
    sxx = np.einsum('...i,...i->...', x, x)
    syy = np.einsum('...i,...i->...', y, y)
    sxy = np.einsum('...i,...i->...', x, y)
    denom = np.sqrt(sxx * syy)
    ok = (n >= 2) & (denom > 0)
    r = np.where(ok, sxy / np.where(ok, denom, 1.0), np.nan)
    return np.clip(r, -1.0, 1.0)


def lagged_sums(*, reference: np.ndarray, predicted: np.ndarray, max_lag: int,
                center_axes: tuple[int, ...] = (-1,)) -> np.ndarray:
    """Masked moment sums of ``reference[t]`` vs ``predicted[t + k]`` for every lag ``k``.

    Summing the result of several segments (e.g. the left and right leg) and passing it to
    :func:`r_from_sums` gives the pooled coefficient of their concatenation at every lag,
    without pairing samples across segment borders.

    Each signal is first shifted by the mean of its valid samples over ``center_axes``
    (Pearson coefficients do not change under a constant shift, and the one-pass variance in
    :func:`r_from_sums` then loses no precision); the sums are therefore sums of shifted values.
    Segments whose sums will be added (pooled) must share the shift: include their axis in
    ``center_axes`` (e.g. ``(-2, -1)`` for legs on axis -2).

    Vectorized: when the valid samples of every row form one contiguous run in both inputs
    (the usual case: NaN only at the start of a delayed prediction), the counts and plain sums
    are differences of prefix sums (O(N + lags) per row) and only the cross term comes from
    FFTs; otherwise all six sums come from FFTs of the masked moments. Both agree with a plain
    loop over the pairs to ~1e-13 relative (tests/unit/test_metrics_fast.py).

    :param reference: (..., N) signals; non-finite samples are masked.
    :param predicted: (..., N), broadcastable against ``reference`` (e.g. ``reference`` (S, N)
        and ``predicted`` (D, S, N) evaluates D predictions against one reference).
    :param max_lag: largest |k| in samples.
    :param center_axes: the trailing axes ``(-k, ..., -1)`` over which the shift is the common
        mean.
    :returns: (6, <broadcast shape>, 2*max_lag+1) = (n, sum x, sum y, sum x^2, sum y^2,
        sum xy) over the common valid pairs, lags ``-max_lag .. max_lag`` in order.
    """
    ref = np.asarray(reference, dtype=np.float64)
    pred = np.asarray(predicted, dtype=np.float64)
    if ref.shape[-1] != pred.shape[-1]:
        raise ValueError(f'reference and predicted differ in length: {ref.shape} vs '
                         f'{pred.shape}')
    shape = np.broadcast_shapes(ref.shape, pred.shape)
    if max_lag < 0:
        raise ValueError(f'max_lag must be >= 0, found {max_lag}')
    n = shape[-1]
    n_lags = 2 * max_lag + 1
    nfft = next_fast_len_real(n + max_lag + 1)
    x, mx = _shifted(ref, center_axes)
    y, my = _shifted(pred, center_axes)
    run_x, ax, bx = _single_run(mx)
    run_y, ay, by = _single_run(my)
    if run_x.all() and run_y.all():
        # spectra at each input's own shape (a broadcast reference is transformed once)
        fx = np.fft.rfft(x, nfft, axis=-1)
        fy = np.fft.rfft(y, nfft, axis=-1)
        if fy.shape[:-1] == shape[:-1]:
            fy *= np.conj(fx)
        else:
            fy = np.conj(fx) * fy
        full = np.fft.irfft(fy, nfft, axis=-1)
        sums = np.empty((6,) + shape[:-1] + (n_lags,))
        sums[5, ..., :max_lag] = full[..., nfft - max_lag:]
        sums[5, ..., max_lag:] = full[..., :max_lag + 1]
        _run_sums(x, y, ax, bx, ay, by, np.arange(-max_lag, max_lag + 1), out=sums[:5])
        return sums
    return _sums_fft(x, mx, y, my, max_lag, nfft)


def _shifted(signal: np.ndarray, center_axes: tuple[int, ...]
             ) -> tuple[np.ndarray, np.ndarray]:
    """(value minus the mean of the valid samples over ``center_axes``, 0 where invalid; mask)."""
    mask = np.isfinite(signal)
    k = max(-a for a in center_axes)
    if sorted(center_axes) != list(range(-k, 0)):
        raise ValueError(f'center_axes must be the trailing axes (-k, ..., -1), found '
                         f'{center_axes}')
    k = min(k, signal.ndim)
    flat_shape = signal.shape[:signal.ndim - k] + (-1,)
    value = np.where(mask, signal, 0.0)
    count = np.maximum(np.count_nonzero(mask.reshape(flat_shape), axis=-1), 1)
    mean = value.reshape(flat_shape).sum(axis=-1) / count
    np.subtract(value, mean.reshape(mean.shape + (1,) * k), out=value, where=mask)
    return value, mask


def _single_run(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row (last axis): (valid samples form one run [a, b) or none, a, b)."""
    count = mask.sum(axis=-1)
    first = np.argmax(mask, axis=-1)
    last = mask.shape[-1] - np.argmax(mask[..., ::-1], axis=-1)
    empty = count == 0
    first = np.where(empty, 0, first)
    last = np.where(empty, 0, last)
    return (last - first) == count, first, last


def _run_sums(x: np.ndarray, y: np.ndarray, ax: np.ndarray, bx: np.ndarray, ay: np.ndarray,
              by: np.ndarray, lags: np.ndarray, out: np.ndarray) -> None:
    """Write (n, sum x, sum y, sum x^2, sum y^2) per lag into ``out`` (5, <broadcast>, L).

    ``x`` (..., N) is zero outside [ax, bx), ``y`` outside [ay, by) (bounds of shape ``...``,
    the two broadcastable); the pairs valid at lag k are t in [max(ax, ay - k),
    min(bx, by - k)), and the y samples paired with them are t + k. Interval sums are
    differences of prefix sums of the (already centred) values and their squares.
    """
    lo = np.maximum(ax[..., None], ay[..., None] - lags)
    hi = np.maximum(np.minimum(bx[..., None], by[..., None] - lags), lo)          # (..., L)
    out[0] = hi - lo
    out[1], out[3] = _interval_sums(x, lo, hi)
    out[2], out[4] = _interval_sums(y, lo + lags, hi + lags)


def _interval_sums(values: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(sum, sum of squares) of ``values[..., lo:hi]`` per interval, shape (2, <broadcast>, L).

    ``values`` (..., N) broadcasts against the leading axes of ``lo``/``hi`` (..., L); a
    broadcast input is summed once per distinct row. Each interval sum is the row total minus
    the few samples before ``lo`` and from ``hi`` on (short prefix sums from either end), so
    no long running sum loses precision; when the excluded ends are long (short signals) a
    full prefix sum is used.
    """
    n = values.shape[-1]
    lead = (1,) * (lo.ndim - values.ndim)
    lo, hi = lo[None], hi[None]
    width = int(max(lo.max(initial=0), (n - hi).max(initial=0)))
    if 2 * width >= n:
        moments = np.stack([values, values * values]).reshape((2,) + lead + values.shape)
        cum = np.zeros(moments.shape[:-1] + (n + 1,))
        np.cumsum(moments, axis=-1, out=cum[..., 1:])
        return np.take_along_axis(cum, hi, axis=-1) - np.take_along_axis(cum, lo, axis=-1)
    total = np.stack([values.sum(axis=-1), np.einsum('...i,...i->...', values, values)])
    ends = np.stack([values[..., :width], values[..., n - width:][..., ::-1]])  # (2, ..., W)
    cum = np.zeros((2, 2) + values.shape[:-1] + (width + 1,))   # (end, moment, ..., W + 1)
    np.cumsum(ends, axis=-1, out=cum[:, 0, ..., 1:])
    np.cumsum(ends * ends, axis=-1, out=cum[:, 1, ..., 1:])
    cum = cum.reshape((2, 2) + lead + values.shape[:-1] + (width + 1,))
    # cum[0][j] = sum of the first j samples, cum[1][j] = sum of the last j samples
    return (total.reshape((2,) + lead + total.shape[1:])[..., None]
            - np.take_along_axis(cum[0], lo, axis=-1)
            - np.take_along_axis(cum[1], n - hi, axis=-1))


def _sums_fft(x: np.ndarray, mx: np.ndarray, y: np.ndarray, my: np.ndarray, max_lag: int,
              nfft: int) -> np.ndarray:
    """Lagged sums of (..., N) signals with arbitrary masks, all six from FFT correlations."""
    fx = np.fft.rfft(np.stack([mx.astype(np.float64), x, x * x]), nfft, axis=-1)
    fy = np.fft.rfft(np.stack([my.astype(np.float64), y, y * y]), nfft, axis=-1)
    cfx = np.conj(fx)
    shape = np.broadcast_shapes(fx.shape[1:], fy.shape[1:])
    products = np.empty((6,) + shape, dtype=np.complex128)
    # sum_t a[t] b[t + k] = irfft(conj(A) * B)[k]; negative k wrap to the end.
    for out, (i, j) in enumerate(((0, 0), (1, 0), (0, 1), (2, 0), (0, 2), (1, 1))):
        # (n, sum x, sum y, sum x^2, sum y^2, sum xy)
        np.multiply(cfx[i], fy[j], out=products[out])
    full = np.fft.irfft(products, nfft, axis=-1)
    sums = np.concatenate([full[..., nfft - max_lag:], full[..., :max_lag + 1]], axis=-1)
    sums[0] = np.round(sums[0])
    return sums


def r_from_sums(sums: np.ndarray) -> np.ndarray:
    """Pearson coefficients from :func:`lagged_sums` output (first axis the 6 sums).

    NaN where fewer than 2 pairs or a constant signal; clipped to [-1, 1].
    """
    n, sx, sy, sxx, syy, sxy = sums
    with np.errstate(invalid='ignore', divide='ignore'):
        cov = sxy - sx * sy / n
        var_x = sxx - sx * sx / n
        var_y = syy - sy * sy / n
        denom = np.sqrt(var_x * var_y)
        # a relative floor: a constant signal leaves only rounding noise in its variance
        ok = (n >= 2) & (var_x > 1e-12 * np.maximum(sxx, 1e-300)) & \
            (var_y > 1e-12 * np.maximum(syy, 1e-300))
        r = np.where(ok, cov / np.where(ok, denom, 1.0), np.nan)
    return np.clip(r, -1.0, 1.0)


def peak_from_r(r_by_lag: np.ndarray, sample_rate_hz: float = SAMPLE_RATE_HZ
                ) -> tuple[np.ndarray, np.ndarray]:
    """Peak coefficient and its lag in s along the last axis (lags ``-K .. K``).

    Ties go to the smallest |lag| (then the negative one); all-NaN rows give (NaN, NaN).
    """
    r = np.asarray(r_by_lag, dtype=np.float64)
    k = (r.shape[-1] - 1) // 2
    lags = np.arange(-k, k + 1)
    # search in order of increasing |lag| so argmax resolves ties towards lag 0
    order = np.argsort(np.abs(lags), kind='stable')
    ordered = r[..., order]
    filled = np.where(np.isfinite(ordered), ordered, -np.inf)
    best = np.argmax(filled, axis=-1)
    peak = np.take_along_axis(filled, best[..., None], axis=-1)[..., 0]
    lag_s = lags[order][best] / sample_rate_hz
    none = ~np.isfinite(peak)
    return np.where(none, np.nan, peak), np.where(none, np.nan, lag_s)


def normalized_xcorr(*, reference: np.ndarray, predicted: np.ndarray,
                     sample_rate_hz: float = SAMPLE_RATE_HZ,
                     max_lag_s: float = DEFAULT_MAX_LAG_S) -> XcorrResult:
    """Cross-correlate a prediction with its reference (normalized, NaN-masked).

    :param reference: (N,) or (S, N) ground truth; with (S, N) the S segments (e.g. legs) are
        pooled: each lag's coefficient is over the concatenated pairs of all segments.
    :param predicted: same shape as ``reference``.
    :param sample_rate_hz: sample rate of both, Hz.
    :param max_lag_s: peak search range +/- s (rounded to whole samples).
    :returns: zero-lag coefficient (exact two-pass Pearson), peak coefficient and its lag
        (positive = prediction lags the reference).
    """
    ref = np.atleast_2d(np.asarray(reference, dtype=np.float64))
    pred = np.atleast_2d(np.asarray(predicted, dtype=np.float64))
    max_lag = int(round(max_lag_s * sample_rate_hz))
    sums = lagged_sums(reference=ref, predicted=pred, max_lag=max_lag,
                       center_axes=(-2, -1)).sum(axis=1)
    peak, lag_s = peak_from_r(r_from_sums(sums), sample_rate_hz)
    r0 = pearson(reference=ref, predicted=pred)
    n_valid = int(common_valid(reference=ref, predicted=pred).sum())
    # the exact zero-lag value also bounds the FFT-based peak from below
    if np.isfinite(r0) and not (peak > r0):
        peak, lag_s = np.float64(r0), np.float64(0.0)
    return XcorrResult(r0, float(peak), float(lag_s), n_valid)


def power_stats(power: np.ndarray) -> PowerStats:
    """MP, MPP, MNP of a power signal exactly as the paper's Eq. 3-5.

    ``n`` counts all (finite) samples; ``MPP = sum(p > 0) / n``; ``MNP = sum(p < 0) / n``;
    ``MP = MPP + MNP``. Non-finite samples are dropped first; with none left all three are NaN.
    Unit: that of ``power`` (W/kg here).
    """
    p = np.asarray(power, dtype=np.float64).ravel()
    p = p[np.isfinite(p)]
    n = p.size
    if n == 0:
        nan = float('nan')
        return PowerStats(nan, nan, nan, 0)
    mpp = float(p[p > 0].sum() / n)
    mnp = float(p[p < 0].sum() / n)
    return PowerStats(mpp + mnp, mpp, mnp, n)


def power_stats_rows(power: np.ndarray) -> np.ndarray:
    """Row-wise :func:`power_stats` of an (S, N) array (NaN = excluded sample).

    :returns: (4, S) = (MP, MPP, MNP, n); MP/MPP/MNP NaN where a row has no finite sample.
    """
    p = np.atleast_2d(np.asarray(power, dtype=np.float64))
    finite = np.isfinite(p)
    n = np.count_nonzero(finite, axis=-1)
    q = np.where(finite, p, 0.0)
    with np.errstate(invalid='ignore', divide='ignore'):
        mpp = np.maximum(q, 0.0).sum(axis=-1) / n
        mnp = np.minimum(q, 0.0).sum(axis=-1) / n
    return np.stack([mpp + mnp, mpp, mnp, n.astype(np.float64)])


def paired_power_stats(*, reference: np.ndarray, predicted: np.ndarray
                       ) -> tuple[PowerStats, PowerStats]:
    """Eq. 3-5 for ground-truth and predicted power over their common valid samples.

    Using the same samples for both keeps the two comparable (a missing command does not
    drop a ground-truth sample from one average only).

    :returns: (stats of ``reference``, stats of ``predicted``).
    """
    ref = np.asarray(reference, dtype=np.float64)
    pred = np.asarray(predicted, dtype=np.float64)
    mask = common_valid(reference=ref, predicted=pred)
    return power_stats(ref[mask]), power_stats(pred[mask])


@dataclass(frozen=True)
class TrialSignals:
    """The per-kg signals one trial is evaluated on, (N, 4) in JOINT_NAMES order, NaN = invalid.

    :param pred_torque: predicted torque, N*m/kg.
    :param gt_torque: ground-truth moment, N*m/kg (NaN where ``Trial.valid`` is False).
    :param pred_power: predicted power, W/kg.
    :param gt_power: ground-truth power, W/kg.
    """

    pred_torque: np.ndarray
    gt_torque: np.ndarray
    pred_power: np.ndarray
    gt_power: np.ndarray


def trial_signals(trial: Trial, predicted_torque_nm: np.ndarray) -> TrialSignals:
    """Per-kg torques and powers of a trial and a prediction.

    :param predicted_torque_nm: (N, 4) torque in N*m as applied at each sample (already delayed),
        NaN where no command exists.
    :raises ExoEvalError: wrong shape or a non-positive mass.
    """
    pred = np.asarray(predicted_torque_nm, dtype=np.float64)
    n = len(trial.time_s)
    if pred.shape != (n, len(JOINT_NAMES)):
        raise ExoEvalError(f'{trial.subject}/{trial.condition}: predicted torque has shape '
                           f'{pred.shape}, expected ({n}, {len(JOINT_NAMES)})')
    if not (math.isfinite(trial.mass_kg) and trial.mass_kg > 0):
        raise ExoEvalError(f'{trial.subject}/{trial.condition}: subject mass must be > 0 kg, '
                           f'found {trial.mass_kg!r}')
    pred_kg = pred / float(trial.mass_kg)
    gt = np.where(trial.valid, trial.moment_nm_kg, np.nan)
    velocity = np.asarray(trial.velocity_rad_s, dtype=np.float64)
    return TrialSignals(pred_kg, gt, power_w_kg(pred_kg, velocity),
                        power_w_kg(gt, velocity))


@dataclass(frozen=True)
class BatchArrays:
    """Unrounded metrics of D predictions of one trial (what the records are built from).

    Correlation columns (12): 0-3 torque per joint and 4-7 power per joint (JOINT_NAMES order),
    8-11 the legs pooled in :data:`XCORR_KEYS` order (hip_torque, knee_torque, hip_power,
    knee_power). Power columns (6): the 4 joints, then hip and knee with the legs pooled.

    :param r0: (D, 12) zero-lag coefficients (lag-0 entry of the masked sums).
    :param peak: (D, 12) peak coefficient within +/- max_lag_s.
    :param lag_s: (D, 12) its lag, s (positive = the prediction lags the ground truth).
    :param power: ``{'gt', 'pred'}`` -> (3, D, 6) = (MP, MPP, MNP) in W/kg, Eq. 3-5 over the
        samples where both powers are valid.
    :param n_valid: (D,) rows where both powers of all four joints are valid.
    :param coverage: (D,) fraction of the expected ground-truth samples with a prediction
        made from usable (in-range) kinematics.
    """

    r0: np.ndarray
    peak: np.ndarray
    lag_s: np.ndarray
    power: dict[str, np.ndarray]
    n_valid: np.ndarray
    coverage: np.ndarray


def batch_arrays(trial: Trial, predicted_torque_nm: Sequence[np.ndarray], *,
                 delays_s: Sequence[float], max_lag_s: float = DEFAULT_MAX_LAG_S
                 ) -> BatchArrays:
    """Metric arrays of D predictions of one trial in one vectorized pass.

    Signals are laid out joint-major, (D, 8, N) = 4 torque rows then 4 power rows per
    prediction, so every reduction runs along contiguous memory and the reference is
    transformed once for all D predictions.

    :param predicted_torque_nm: D arrays (N, 4) in N*m, as applied (already delayed).
    :param delays_s: D torque delays, s (set the expected gap of ``coverage``).
    :raises ExoEvalError: count or shape mismatch, non-positive subject mass.
    """
    if len(predicted_torque_nm) != len(delays_s):
        raise ExoEvalError(f'{len(predicted_torque_nm)} predictions but {len(delays_s)} delays')
    n = len(trial.time_s)
    n_joints = len(JOINT_NAMES)
    n_pred = len(predicted_torque_nm)
    if not (math.isfinite(trial.mass_kg) and trial.mass_kg > 0):
        raise ExoEvalError(f'{trial.subject}/{trial.condition}: subject mass must be > 0 kg, '
                           f'found {trial.mass_kg!r}')
    mass_kg = float(trial.mass_kg)
    velocity = np.asarray(trial.velocity_rad_s, dtype=np.float64).T             # (4, N)
    # reference rows: ground-truth moment (NaN where not valid), then its power
    ref_rows = np.empty((2 * n_joints, n))
    np.copyto(ref_rows[:n_joints], np.asarray(trial.moment_nm_kg, dtype=np.float64).T)
    np.copyto(ref_rows[:n_joints], np.nan, where=~np.asarray(trial.valid).T)
    np.multiply(ref_rows[:n_joints], velocity, out=ref_rows[n_joints:])
    # prediction rows: per-kg torque (N*m / kg), then its power
    pred_rows = np.empty((n_pred, 2 * n_joints, n))
    for i, pred in enumerate(predicted_torque_nm):
        pred = np.asarray(pred, dtype=np.float64)
        if pred.shape != (n, n_joints):
            raise ExoEvalError(f'{trial.subject}/{trial.condition}: predicted torque has shape '
                               f'{pred.shape}, expected ({n}, {n_joints})')
        np.divide(pred.T, mass_kg, out=pred_rows[i, :n_joints])
    np.multiply(pred_rows[:, :n_joints], velocity, out=pred_rows[:, n_joints:])

    # rows 2k, 2k+1 are the left and right leg of one joint type and quantity, so pairs are
    # summed to pool the legs; legs on their own axis share the shift, so their sums add up
    max_lag = int(round(max_lag_s * SAMPLE_RATE_HZ))
    n_lags = 2 * max_lag + 1
    sums = lagged_sums(reference=ref_rows.reshape(4, 2, n),
                       predicted=pred_rows.reshape(n_pred, 4, 2, n), max_lag=max_lag,
                       center_axes=(-2, -1))                                    # (6, D, 4, 2, L)
    all_sums = np.empty((6, n_pred, 12, n_lags))
    all_sums[:, :, :8] = sums.reshape(6, n_pred, 8, n_lags)
    np.add(sums[:, :, :, 0], sums[:, :, :, 1], out=all_sums[:, :, 8:])
    r = r_from_sums(all_sums)                                           # (D, 12, L)
    peak, lag = peak_from_r(r)                                          # (D, 12)

    # Eq. 3-5 over the samples where both powers are valid; columns: 4 joints, then hip, knee
    # (legs pooled: positive and negative sums and counts of the two legs added)
    gt_power = ref_rows[n_joints:]                                              # (4, N)
    pred_power = pred_rows[:, n_joints:]                                        # (D, 4, N)
    both = np.isfinite(gt_power) & np.isfinite(pred_power)                      # (D, 4, N)
    n_valid = np.count_nonzero(both.all(axis=1), axis=-1)                      # (D,)
    count = np.empty((n_pred, 6))
    count[:, :4] = np.count_nonzero(both, axis=-1)
    count[:, 4:] = count[:, 0:4:2] + count[:, 1:4:2]
    power = {}
    for who, power_arr in (('gt', gt_power), ('pred', pred_power)):
        p = np.where(both, power_arr, 0.0)
        pos = np.empty((n_pred, 6))
        neg = np.empty((n_pred, 6))
        pos[:, :4] = np.maximum(p, 0.0).sum(axis=-1)
        neg[:, :4] = np.minimum(p, 0.0, out=p).sum(axis=-1)
        pos[:, 4:] = pos[:, 0:4:2] + pos[:, 1:4:2]
        neg[:, 4:] = neg[:, 0:4:2] + neg[:, 1:4:2]
        with np.errstate(invalid='ignore', divide='ignore'):
            mpp, mnp = pos / count, neg / count                                # /n: all samples
        power[who] = np.stack([mpp + mnp, mpp, mnp])                            # (3, D, 6)

    # coverage: ground-truth samples after the expected gap (warm-up + delay) with a prediction
    # made from usable kinematics (a window with a rejected sample gives the controller's zero,
    # which is a command but not a prediction)
    gt_ok = np.isfinite(ref_rows[:n_joints])                                    # (4, N)
    pred_ok = np.isfinite(pred_rows[:, :n_joints])                              # (D, 4, N)
    usable = ~history_invalid(samples_in_range(trial.angle_rad, trial.velocity_rad_s))  # (N,)
    coverage = np.zeros(n_pred)
    for i, delay in enumerate(delays_s):
        d = delay_samples(delay)
        skip = min(n, HISTORY_LEN - 1 + d)
        expected = gt_ok[:, skip:]
        n_expected = np.count_nonzero(expected)
        if n_expected:
            made = pred_ok[i, :, skip:] & usable[skip - d:n - d]
            coverage[i] = np.count_nonzero(expected & made) / n_expected
    return BatchArrays(r[..., max_lag], peak, lag, power, n_valid, coverage)
