"""Offline evaluation: per-trial metrics, aggregation, and the ``metrics.json`` document.

Used by ``exo-eval evaluate`` (:mod:`exo_eval.cli_evaluate`) and by the ROS evaluator node, so
both paths compute the same numbers:

- :func:`evaluate_trial` -> one ``metrics.json`` trial record (contract fields below);
- :func:`trial_profiles` -> phase-normalized mean curves of one trial (for figures);
- :func:`build_metrics_document` -> the whole document (records sorted, ``table`` per
  condition, ``environments``);
- :func:`write_outputs` -> ``metrics.json``, ``table1.md``, ``table1.csv``, ``report.md`` and
  ``figures/*.png`` in an output folder;
- :func:`evaluate_trials` -> the offline batch loop (model per condition, torque delays).

Units and signs: flexion-positive everywhere. Ground-truth moments are N*m/kg. The ECN predicts
N*m; the prediction is made **per kg by dividing by the subject mass** (``Trial.mass_kg``), so
predicted torques are N*m/kg and all powers (torque x angular velocity) are W/kg.

Trial record (contract field names; floats rounded to :data:`DECIMALS` decimals, NaN -> null)::

    subject, condition, environment, speed_mps, slope_deg, mass_kg, model, model_role,
    delay_s, n_samples, n_valid, coverage, incomplete, n_cycles {left, right},
    xcorr        {hip_torque, knee_torque, hip_power, knee_power}   zero-lag Pearson, both
                 legs pooled (the coefficient of the concatenated left+right valid samples)
    xcorr_peak   {same keys: {r, lag_s}}   peak within +/- max_lag_s, pooled the same way;
                 lag_s > 0 = the prediction lags the ground truth
    xcorr_by_joint {hip_flexion_l, ...: {torque, power, torque_peak {r, lag_s},
                 power_peak {r, lag_s}}}
    power        {hip, knee: {pred: {MP, MPP, MNP}, gt: {MP, MPP, MNP}}}   W/kg, paper Eq. 3-5,
                 both legs pooled, over the samples where both powers are valid
    power_by_joint {hip_flexion_l, ...: {pred: {...}, gt: {...}}}

``model_role``: ``matched`` (the model of :func:`~exo_eval.core.trial.model_for_condition`),
``mismatch`` (``ecn_level`` on a ramp, paper Fig. 5), ``baseline`` (a ``baseline_*`` predictor of
:mod:`exo_eval.core.baselines`) or ``forced`` (any other model).
``n_valid``: samples (rows) where the ground-truth and predicted power of all four joints
are valid. ``coverage``: fraction of ground-truth-valid samples after the expected gap (3
warm-up rows + the torque delay) that have a finite prediction; ``incomplete`` = coverage <
``min_coverage``. The zero-lag coefficient is the lag-0 entry of the same masked sums as the
peak (equal to a two-pass Pearson within ~1e-12).

Document (``metrics.json``, :func:`build_metrics_document`)::

    format_version, units, settings, inputs, models {folder: card summary},
    trials        [trial records, sorted by condition (paper order), subject, model, delay]
    table         [per (condition, model, delay_s): condition, environment, model, model_role,
                   delay_s, n_subjects, subjects, n_incomplete, xcorr, xcorr_peak, power
                   (means over subjects, same shape as a record) and sd {xcorr, xcorr_peak,
                   power} (sample SD over subjects, 0 for one subject)]
    environments  [per (environment, model_role, delay_s), and per baseline model: conditions,
                   models, xcorr, xcorr_peak, power (mean of the condition means, paper
                   Table 1 b), sd]
    skipped       [{subject, condition, model, reason}]
"""

from __future__ import annotations

import json
import math
import time
from collections import defaultdict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterable, Iterator, Sequence

import numpy as np
import torch

from exo_controller.core.features import HISTORY_LEN, JOINT_NAMES, SAMPLE_RATE_HZ
from exo_controller.core.model_io import LoadedModel, load_model, resolve_model_path

from exo_eval.core import gait, metrics
from exo_eval.core.baselines import BASELINE_NAMES, baseline_summary, predict_baseline_nm
from exo_eval.core.errors import ExoEvalError
from exo_eval.core.inference import delay_samples, delay_torque, predict_torque_nm
from exo_eval.core.trial import Trial, environment_of, model_for_condition

FORMAT_VERSION = 1
DECIMALS = 6
DEFAULT_MIN_COVERAGE = 0.95
DEFAULT_DELAYS_S: tuple[float, ...] = (0.0, 0.05, 0.1, 0.15)
#: Joint types and the (left, right) columns of each in JOINT_NAMES order.
JOINT_TYPES: dict[str, tuple[int, int]] = {'hip': (0, 1), 'knee': (2, 3)}
#: Keys of ``xcorr`` (contract).
XCORR_KEYS: tuple[str, ...] = ('hip_torque', 'knee_torque', 'hip_power', 'knee_power')
#: Condition order of the paper's Table 1.
CONDITION_ORDER: tuple[str, ...] = ('level_0.6', 'level_1.2', 'level_1.8', 'level_2.0',
                                    'level_2.5', 'incline_5', 'incline_10', 'decline_5',
                                    'decline_10')
ENVIRONMENTS: tuple[str, ...] = ('level', 'incline', 'decline')
#: Model names of baseline predictors start with this (contract).
BASELINE_PREFIX = 'baseline_'
UNITS = {
    'torque_gt': 'N*m/kg (biological moment)',
    'torque_pred': 'N*m/kg (ECN torque in N*m divided by the subject mass)',
    'power': 'W/kg (torque x angular velocity)',
    'lag_s': 's (positive = prediction lags the ground truth)',
    'sign_convention': 'flexion-positive angles, velocities, torques and moments',
}


def model_role(condition: str, model_name: str) -> str:
    """Return ``matched``, ``mismatch``, ``baseline`` or ``forced`` (module docstring)."""
    if model_name.startswith(BASELINE_PREFIX):
        return 'baseline'
    if model_name == model_for_condition(condition):
        return 'matched'
    if model_name == 'ecn_level' and not condition.startswith('level'):
        return 'mismatch'
    return 'forced'


def condition_sort_key(condition: str) -> tuple:
    """Paper Table 1 order: level by speed, then incline, then decline by slope; others last."""
    env, _, value = condition.partition('_')
    try:
        number = float(value)
    except ValueError:
        number = float('inf')
    return (ENVIRONMENTS.index(env) if env in ENVIRONMENTS else len(ENVIRONMENTS), number,
            condition)


def clean_number(value: float | int | None) -> float | int | None:
    """Round a float to :data:`DECIMALS` (NaN/inf -> None, -0.0 -> 0.0) for stable JSON."""
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    v = float(value)
    if not math.isfinite(v):
        return None
    return round(v, DECIMALS) + 0.0


def clean(obj):
    """Recursively apply :func:`clean_number` to every number of a JSON-like structure."""
    if isinstance(obj, dict):
        return {str(k): clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [clean(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return [clean(v) for v in obj.tolist()]
    if isinstance(obj, (bool, np.bool_, int, float, np.integer, np.floating)) or obj is None:
        return clean_number(obj)
    return obj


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
    return TrialSignals(pred_kg, gt, metrics.power_w_kg(pred_kg, velocity),
                        metrics.power_w_kg(gt, velocity))


def evaluate_trial(trial: Trial, predicted_torque_nm: np.ndarray, *, model_name: str,
                   delay_s: float, max_lag_s: float = metrics.DEFAULT_MAX_LAG_S,
                   min_coverage: float = DEFAULT_MIN_COVERAGE,
                   cycles: tuple[np.ndarray, np.ndarray] | None = None) -> dict:
    """Compute one ``metrics.json`` trial record (see the module docstring for the fields).

    :param trial: kinematics and ground truth (100 Hz).
    :param predicted_torque_nm: (N, 4) N*m, the torque *as applied* at each sample of the trial,
        i.e. already shifted by the torque delay (offline: :func:`~exo_eval.core.inference.
        delay_torque`; ROS: the commands aligned by stamp). NaN rows = missing commands.
    :param model_name: recorded in the record; decides ``model_role``.
    :param delay_s: torque delay the prediction carries, s (recorded; sets the expected gap).
    :param max_lag_s: peak cross-correlation search range, s.
    :param min_coverage: below this coverage the record is flagged ``incomplete``.
    :param cycles: (left, right) cycles from :func:`trial_cycles`, to reuse across models and
        delays of one trial (computed when None).
    :returns: a JSON-ready dict, floats rounded to :data:`DECIMALS`.
    :raises ExoEvalError: prediction of the wrong shape, non-positive subject mass.
    """
    return evaluate_trial_batch(trial, [predicted_torque_nm], model_name=model_name,
                                delays_s=[delay_s], max_lag_s=max_lag_s,
                                min_coverage=min_coverage, cycles=cycles)[0]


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
    :param coverage: (D,) fraction of the expected ground-truth samples with a prediction.
    """

    r0: np.ndarray
    peak: np.ndarray
    lag_s: np.ndarray
    power: dict[str, np.ndarray]
    n_valid: np.ndarray
    coverage: np.ndarray


def batch_arrays(trial: Trial, predicted_torque_nm: Sequence[np.ndarray], *,
                 delays_s: Sequence[float], max_lag_s: float = metrics.DEFAULT_MAX_LAG_S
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
    sums = metrics.lagged_sums(reference=ref_rows.reshape(4, 2, n),
                               predicted=pred_rows.reshape(n_pred, 4, 2, n), max_lag=max_lag,
                               center_axes=(-2, -1))                            # (6, D, 4, 2, L)
    all_sums = np.empty((6, n_pred, 12, n_lags))
    all_sums[:, :, :8] = sums.reshape(6, n_pred, 8, n_lags)
    np.add(sums[:, :, :, 0], sums[:, :, :, 1], out=all_sums[:, :, 8:])
    r = metrics.r_from_sums(all_sums)                                           # (D, 12, L)
    peak, lag = metrics.peak_from_r(r)                                          # (D, 12)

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
    gt_ok = np.isfinite(ref_rows[:n_joints])                                    # (4, N)
    pred_ok = np.isfinite(pred_rows[:, :n_joints])                              # (D, 4, N)
    coverage = np.zeros(n_pred)
    for i, delay in enumerate(delays_s):
        skip = min(n, HISTORY_LEN - 1 + delay_samples(delay))
        expected = gt_ok[:, skip:]
        n_expected = np.count_nonzero(expected)
        if n_expected:
            coverage[i] = np.count_nonzero(expected & pred_ok[i, :, skip:]) / n_expected
    return BatchArrays(r[..., max_lag], peak, lag, power, n_valid, coverage)


def evaluate_trial_batch(trial: Trial, predicted_torque_nm: Sequence[np.ndarray], *,
                         model_name: str, delays_s: Sequence[float],
                         max_lag_s: float = metrics.DEFAULT_MAX_LAG_S,
                         min_coverage: float = DEFAULT_MIN_COVERAGE,
                         cycles: tuple[np.ndarray, np.ndarray] | None = None) -> list[dict]:
    """Evaluate several predictions of one trial at once (e.g. one per torque delay).

    Gives the same records as :func:`evaluate_trial` on each, in one vectorized pass
    (:func:`batch_arrays`; the reference spectra are computed once).

    :param predicted_torque_nm: D arrays (N, 4) in N*m, as applied (already delayed).
    :param delays_s: D torque delays, s, one per prediction.
    """
    arrays = batch_arrays(trial, predicted_torque_nm, delays_s=delays_s, max_lag_s=max_lag_s)
    n = len(trial.time_s)
    if cycles is None:
        cycles = trial_cycles(trial)
    n_cycles = {'left': int(cycles[0].shape[0]), 'right': int(cycles[1].shape[0])}
    r0_l, peak_l, lag_l = _py(arrays.r0), _py(arrays.peak), _py(arrays.lag_s)
    pw_l = {who: _py(v) for who, v in arrays.power.items()}
    records = []
    for i, delay in enumerate(delays_s):
        coverage = float(arrays.coverage[i])
        r0_i, peak_i, lag_i = r0_l[i], peak_l[i], lag_l[i]

        def pstats(col: int, i: int = i) -> dict:
            return {who: {'MP': pw_l[who][0][i][col], 'MPP': pw_l[who][1][i][col],
                          'MNP': pw_l[who][2][i][col]} for who in ('pred', 'gt')}

        records.append({
            'subject': trial.subject,
            'condition': trial.condition,
            'environment': environment_of(trial.slope_deg),
            'speed_mps': clean_number(trial.speed_mps),
            'slope_deg': clean_number(trial.slope_deg),
            'mass_kg': clean_number(trial.mass_kg),
            'model': model_name,
            'model_role': model_role(trial.condition, model_name),
            'delay_s': clean_number(delay),
            'n_samples': int(n),
            'n_valid': int(arrays.n_valid[i]),
            'coverage': clean_number(coverage),
            'incomplete': bool(coverage < min_coverage),
            'n_cycles': dict(n_cycles),
            'xcorr': {key: r0_i[8 + k] for k, key in enumerate(XCORR_KEYS)},
            'xcorr_peak': {key: {'r': peak_i[8 + k], 'lag_s': lag_i[8 + k]}
                           for k, key in enumerate(XCORR_KEYS)},
            'xcorr_by_joint': {joint: {'torque': r0_i[j], 'power': r0_i[4 + j],
                                       'torque_peak': {'r': peak_i[j], 'lag_s': lag_i[j]},
                                       'power_peak': {'r': peak_i[4 + j],
                                                      'lag_s': lag_i[4 + j]}}
                               for j, joint in enumerate(JOINT_NAMES)},
            'power': {'hip': pstats(4), 'knee': pstats(5)},
            'power_by_joint': {joint: pstats(j) for j, joint in enumerate(JOINT_NAMES)},
        })
    return records


def _py(values: np.ndarray) -> list:
    """Nested lists of rounded Python floats (NaN/inf -> None, -0.0 -> 0.0), vectorized."""
    arr = np.round(np.asarray(values, dtype=np.float64), DECIMALS) + 0.0
    finite = np.isfinite(arr)
    if finite.all():
        return arr.tolist()
    obj = arr.astype(object)
    obj[~finite] = None
    return obj.tolist()


def trial_cycles(trial: Trial) -> tuple[np.ndarray, np.ndarray]:
    """Return the (left, right) gait cycles of a trial.

    Each is (C, 2) [start, end] sample indices, cut at the maximum hip flexion of that leg
    (:func:`exo_eval.core.gait.segment_cycles`).
    """
    return (gait.segment_cycles(trial.angle_rad[:, 0]),
            gait.segment_cycles(trial.angle_rad[:, 1]))


def trial_profiles(trial: Trial, predicted_torque_nm: np.ndarray, *, model_name: str,
                   delay_s: float, cycles: tuple[np.ndarray, np.ndarray] | None = None
                   ) -> dict:
    """Phase-normalized (0-100 %, 101 points) mean curves of one trial, both legs pooled.

    Each leg is segmented at its own maximum hip flexion (:func:`exo_eval.core.gait.
    segment_cycles`); the left columns use left cycles, the right columns right cycles, and the
    mean is over all usable cycles of both legs. Torques N*m/kg, powers W/kg, unscaled.

    :returns: ``{subject, condition, model, delay_s, n_cycles, curves: {hip_torque, knee_torque,
        hip_power, knee_power: {pred: (101,), gt: (101,)}}}`` (numpy arrays, not rounded).
    """
    sig = trial_signals(trial, predicted_torque_nm)
    if cycles is None:
        cycles = trial_cycles(trial)
    curves = {}
    n_cycles = 0
    for jtype, cols in JOINT_TYPES.items():
        for quantity in ('torque', 'power'):
            entry = {}
            for who in ('pred', 'gt'):
                data = getattr(sig, f'{who}_{quantity}')
                per_leg = [gait.phase_normalize(data[:, col], cyc)
                           for col, cyc in zip(cols, cycles)]
                prof = gait.phase_profile(np.concatenate(per_leg, axis=0))
                entry[who] = prof.mean
                n_cycles = max(n_cycles, prof.n_cycles)
            curves[f'{jtype}_{quantity}'] = entry
    return {'subject': trial.subject, 'condition': trial.condition, 'model': model_name,
            'delay_s': float(delay_s), 'n_cycles': n_cycles, 'curves': curves}


def aggregate_profiles(profiles: Iterable[dict]) -> dict[tuple[str, str, float], dict]:
    """Mean and SD over subjects of per-trial profiles, keyed (condition, model, delay_s).

    :returns: ``{key: {n_subjects, curves: {name: {pred|gt: {mean: (101,), sd: (101,)}}}}}``;
        SD is over subjects (ddof=1, 0 for one subject).
    """
    groups: dict[tuple[str, str, float], list[dict]] = defaultdict(list)
    for prof in profiles:
        groups[(prof['condition'], prof['model'], round(float(prof['delay_s']), DECIMALS))
               ].append(prof)
    out = {}
    for key in sorted(groups, key=lambda k: (condition_sort_key(k[0]), k[1], k[2])):
        members = sorted(groups[key], key=lambda p: p['subject'])
        curves = {}
        for name in XCORR_KEYS:
            curves[name] = {}
            for who in ('pred', 'gt'):
                stack = np.stack([m['curves'][name][who] for m in members])
                usable = stack[np.all(np.isfinite(stack), axis=1)]
                if usable.shape[0] == 0:
                    mean = sd = np.full(gait.N_PHASE_POINTS, np.nan)
                else:
                    mean = usable.mean(axis=0)
                    sd = usable.std(axis=0, ddof=1) if usable.shape[0] > 1 else \
                        np.zeros(gait.N_PHASE_POINTS)
                curves[name][who] = {'mean': mean, 'sd': sd}
        out[key] = {'n_subjects': len(members), 'curves': curves}
    return out


# ---------------------------------------------------------------------------------------------
# aggregation


def _mean_sd(values: list) -> tuple[float | None, float | None]:
    vals = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    if not vals:
        return None, None
    arr = np.array(vals)
    sd = float(arr.std(ddof=1)) if arr.size > 1 else 0.0
    return float(arr.mean()), sd


def _aggregate_tree(trees: list) -> tuple[object, object]:
    """Mean and SD trees of equally shaped nested dicts of numbers."""
    first = trees[0]
    if isinstance(first, dict):
        means, sds = {}, {}
        for key in first:
            means[key], sds[key] = _aggregate_tree([t.get(key) for t in trees
                                                    if isinstance(t, dict)])
        return means, sds
    return _mean_sd(trees)


_AGG_FIELDS = ('xcorr', 'xcorr_peak', 'power')


def aggregate_records(records: list[dict]) -> list[dict]:
    """``table``: per (condition, model, delay_s), mean and SD over subjects.

    Each entry has the record's keys ``xcorr``, ``xcorr_peak``, ``power`` holding the means,
    ``sd`` with the same three trees holding sample SDs (ddof=1; 0 for one subject), and
    ``n_subjects``, ``subjects``, ``n_incomplete``. Missing values (null) are left out of both.
    """
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for rec in records:
        groups[(rec['condition'], rec['model'], rec['delay_s'])].append(rec)
    table = []
    for key in sorted(groups, key=lambda k: (condition_sort_key(k[0]), k[1], k[2])):
        members = groups[key]
        entry = {'condition': key[0], 'environment': members[0]['environment'],
                 'model': key[1], 'model_role': members[0]['model_role'], 'delay_s': key[2],
                 'n_subjects': len({m['subject'] for m in members}),
                 'subjects': sorted({m['subject'] for m in members}),
                 'n_incomplete': sum(1 for m in members if m.get('incomplete'))}
        _add_mean_and_sd(entry, members)
        table.append(entry)
    return table


def _add_mean_and_sd(entry: dict, members: list[dict]) -> None:
    """Put the mean of every aggregated tree of ``members`` into ``entry``, their SDs in ``sd``."""
    sd = {}
    for name in _AGG_FIELDS:
        entry[name], sd[name] = _aggregate_tree([m[name] for m in members])
    entry['sd'] = sd


def aggregate_environments(table: list[dict]) -> list[dict]:
    """Per (environment, model_role, delay_s): mean and SD over the condition means.

    Same as the paper's Table 1 (b): e.g. level = mean of the five level-speed means. Each
    baseline model gets rows of its own (role ``baseline``).
    """
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for entry in table:
        # each baseline is its own row; the ECN roles pool their per-condition models
        model = entry['model'] if entry['model_role'] == 'baseline' else ''
        groups[(entry['environment'], entry['model_role'], entry['delay_s'], model)
               ].append(entry)
    env_order = {e: i for i, e in enumerate(ENVIRONMENTS)}
    out = []
    for key in sorted(groups, key=lambda k: (env_order.get(k[0], 9), k[0], k[1], k[2], k[3])):
        members = groups[key]
        entry = {'environment': key[0], 'model_role': key[1], 'delay_s': key[2],
                 'conditions': [m['condition'] for m in members],
                 'models': sorted({m['model'] for m in members})}
        _add_mean_and_sd(entry, members)
        out.append(entry)
    return out


def record_sort_key(rec: dict) -> tuple:
    """Stable order of trial records: condition (paper order), subject, model, delay."""
    return (condition_sort_key(rec['condition']), rec['subject'], rec['model'], rec['delay_s'])


def build_metrics_document(records: list[dict], *, settings: dict | None = None,
                           models: dict | None = None, inputs: dict | None = None,
                           skipped: list[dict] | None = None) -> dict:
    """Assemble ``metrics.json``: sorted ``trials``, ``table``, ``environments`` and context.

    :param records: outputs of :func:`evaluate_trial` (any order).
    :param settings: evaluation settings to record (delays, max lag, ...).
    :param models: ``{folder name: card summary}`` of the models used.
    :param inputs: description of the inputs (bag names relative to the input root).
    :param skipped: ``[{subject, condition, model, reason}]`` of trials not evaluated.
    :returns: a JSON-ready dict; no timestamps or absolute paths, so identical inputs give an
        identical document.
    """
    trials = sorted((clean(r) for r in records), key=record_sort_key)
    table = clean(aggregate_records(trials))
    doc = {
        'format_version': FORMAT_VERSION,
        'units': dict(UNITS),
        'settings': clean(settings or {}),
        'inputs': clean(inputs or {}),
        'models': clean(models or {}),
        'trials': trials,
        'table': table,
        'environments': clean(aggregate_environments(table)),
        'skipped': sorted(clean(skipped or []), key=lambda s: (
            condition_sort_key(s.get('condition', '')), s.get('subject', ''),
            s.get('model', ''))),
    }
    return doc


def dumps_document(document: dict) -> str:
    """Serialize a metrics document deterministically (indent 1, trailing newline).

    Keys keep their insertion order (the contract's reading order); NaN is refused.
    """
    return json.dumps(document, indent=1, allow_nan=False) + '\n'


def write_outputs(document: dict, out_dir: str | Path, *, figures: bool = True,
                  profiles: Iterable[dict] | None = None) -> list[Path]:
    """Write ``metrics.json``, ``table1.md``, ``table1.csv``, ``report.md`` and figures.

    :param document: from :func:`build_metrics_document`.
    :param out_dir: created if missing; files of the same names are replaced.
    :param figures: draw ``figures/*.png`` (needs ``profiles``; without profiles only the
        Fig. 6 power bars, which come from the document, are drawn).
    :param profiles: :func:`trial_profiles` outputs for the phase-profile figures (Figs 3-5, 7).
    :returns: the written files, sorted.
    """
    from exo_eval.core import report  # matplotlib only when writing

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    written = [out / 'metrics.json']
    (out / 'metrics.json').write_text(dumps_document(document))
    written += report.write_tables(document, out)
    figure_list = []
    if figures:
        from exo_eval.core import figures as figs
        aggregated = aggregate_profiles(profiles) if profiles is not None else {}
        figure_list = figs.make_figures(document, aggregated, out / 'figures')
        written += [f.path for f in figure_list]
    written.append(report.write_report(document, out, figure_list))
    return sorted(written)


# ---------------------------------------------------------------------------------------------
# batch loop


@dataclass
class EvaluationResult:
    """Outcome of :func:`evaluate_trials`.

    :param records: trial records (one per trial x model x delay).
    :param profiles: :func:`trial_profiles` per record (empty when not requested).
    :param skipped: trials not evaluated, with the reason.
    :param models: card summaries of the models used, by folder name.
    :param n_sample_evaluations: sum of ``n_samples`` over the records.
    :param compute_s: wall time of inference + metrics only (no I/O, no profiles), s.
    """

    records: list[dict] = field(default_factory=list)
    profiles: list[dict] = field(default_factory=list)
    skipped: list[dict] = field(default_factory=list)
    models: dict = field(default_factory=dict)
    n_sample_evaluations: int = 0
    compute_s: float = 0.0

    @property
    def samples_per_s(self) -> float:
        """Sample evaluations per second of compute time (inference + metrics)."""
        return self.n_sample_evaluations / self.compute_s if self.compute_s > 0 else 0.0


def card_summary(model: LoadedModel) -> dict:
    """Return the model-card fields the report shows."""
    card = model.card
    return {'card_name': model.name, 'terrain': card.get('terrain'),
            'description': card.get('description', ''),
            'max_torque_nm': model.max_torque_nm,
            'default_delay_s': card.get('default_delay_s'),
            'training_command': (card.get('training') or {}).get('command')}


class ModelLibrary:
    """Load models by name from one folder once; missing ones are remembered as missing.

    :param models_dir: folder holding ``<name>/model_card.json`` + weights.
    """

    def __init__(self, models_dir: str | Path) -> None:
        self.models_dir = Path(models_dir)
        self._cache: dict[str, LoadedModel | None] = {}

    def get(self, name: str) -> LoadedModel | None:
        """Return the model, or None when ``models_dir/name`` does not exist.

        :raises exo_controller.core.errors.ModelError: the folder exists but is not a valid
            model (a broken model is an error, not a skip).
        """
        if name not in self._cache:
            folder = self.models_dir / name
            self._cache[name] = load_model(folder) if folder.is_dir() else None
        return self._cache[name]

    def forced(self, name: str) -> LoadedModel:
        """Resolve ``--model NAME`` (a name under ``models_dir`` or a folder path).

        :raises exo_controller.core.errors.ModelError: not found or invalid.
        """
        folder = resolve_model_path(name, self.models_dir)
        model = load_model(folder)
        self._cache[folder.name] = model
        return model


def models_for_trial(trial: Trial, *, forced: str | None, mismatch: bool) -> list[str]:
    """Return the model names to run on a trial.

    The forced one or the condition's, plus ``ecn_level`` on ramps with ``mismatch``.
    """
    names = [forced if forced else model_for_condition(trial.condition)]
    if mismatch and not trial.condition.startswith('level') and 'ecn_level' not in names:
        names.append('ecn_level')
    return names


def evaluate_trials(trials: Iterable[Trial], *, models_dir: str | Path,
                    model: str | None = None,
                    delays_s: Sequence[float] = DEFAULT_DELAYS_S, mismatch: bool = False,
                    max_lag_s: float = metrics.DEFAULT_MAX_LAG_S,
                    with_profiles: bool = True,
                    baselines: Sequence[str] = (),
                    on_skip: Callable[[str], None] | None = None) -> EvaluationResult:
    """Batch-evaluate trials offline (no ROS).

    Inference runs once per trial x model, then the metrics per torque delay.

    Model choice: ``model`` (``--model``) forces one model for every trial; otherwise each
    trial gets :func:`~exo_eval.core.trial.model_for_condition` (``ecn_level`` for level speeds,
    ``ecn_incline_5`` ... for ramps), and ``mismatch`` adds ``ecn_level`` on ramp trials. A
    condition whose model folder is missing from ``models_dir`` is **skipped with a message**
    (passed to ``on_skip`` and listed under ``skipped`` in metrics.json), so a partial model set
    still evaluates what it can; a forced model that is missing or any invalid model raises.

    Runs torch with one thread for the duration (restored afterwards): the per-trial matrices
    are small, and extra threads only contend with other processes.

    Torque delays (``delays_s``) shift the inferred torque (:func:`~exo_eval.core.inference.
    delay_torque`); the network's delay input stays at 0.025 s.

    ``baselines`` (names of :data:`exo_eval.core.baselines.BASELINE_NAMES`) are evaluated on
    every trial that any model was evaluated on, with the same delays; their records have
    ``model`` = the baseline's name and ``model_role`` ``baseline``.

    :param trials: any iterable (a generator reading bags keeps memory flat).
    :raises exo_controller.core.errors.ModelError: forced model missing, or an invalid model.
    :raises ExoEvalError: bad delays, unknown baseline.
    """
    delays = [float(d) for d in delays_s]
    unknown = [b for b in baselines if b not in BASELINE_NAMES]
    if unknown:
        raise ExoEvalError(f'unknown baseline(s) {", ".join(unknown)}; known: '
                           f'{", ".join(BASELINE_NAMES)}')
    if not delays:
        raise ExoEvalError('no torque delays given (need at least one, e.g. 0)')
    for d in delays:
        delay_samples(d)
    library = ModelLibrary(models_dir)
    forced_name = None
    if model is not None:
        forced_name = library.forced(model).path.name
    result = EvaluationResult()
    # small (N, 64) matrices: one thread is fastest and does not fight other processes
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        _evaluate_loop(trials, library, result, forced_name=forced_name, mismatch=mismatch,
                       delays=delays, max_lag_s=max_lag_s, with_profiles=with_profiles,
                       baselines=tuple(baselines), on_skip=on_skip)
    finally:
        torch.set_num_threads(threads)
    return result


def _evaluate_loop(trials: Iterable[Trial], library: ModelLibrary, result: EvaluationResult, *,
                   forced_name: str | None, mismatch: bool, delays: list[float],
                   max_lag_s: float, with_profiles: bool, baselines: tuple[str, ...],
                   on_skip: Callable[[str], None] | None) -> None:
    for trial in trials:
        cycles = None
        evaluated = False
        for name in models_for_trial(trial, forced=forced_name, mismatch=mismatch):
            loaded = library.get(name)
            if loaded is None:
                reason = f"no model folder '{name}' in {library.models_dir}"
                result.skipped.append({'subject': trial.subject, 'condition': trial.condition,
                                       'model': name, 'reason': f"model '{name}' not found"})
                if on_skip:
                    on_skip(f'skipped {trial.subject}/{trial.condition}: {reason}')
                continue
            result.models[name] = card_summary(loaded)
            t0 = time.perf_counter()
            if cycles is None:
                cycles = trial_cycles(trial)
            torque = predict_torque_nm(loaded, trial)
            _add_prediction(result, trial, torque, name, delays=delays, max_lag_s=max_lag_s,
                            cycles=cycles, with_profiles=with_profiles, started=t0)
            evaluated = True
        if not evaluated:
            continue
        for name in baselines:
            result.models.setdefault(name, baseline_summary(name))
            t0 = time.perf_counter()
            torque = predict_baseline_nm(name, trial)
            _add_prediction(result, trial, torque, name, delays=delays, max_lag_s=max_lag_s,
                            cycles=cycles, with_profiles=with_profiles, started=t0)


def _add_prediction(result: EvaluationResult, trial: Trial, torque_nm: np.ndarray, name: str, *,
                    delays: list[float], max_lag_s: float,
                    cycles: tuple[np.ndarray, np.ndarray], with_profiles: bool,
                    started: float) -> None:
    """Evaluate one (N, 4) N*m prediction of a trial at every delay into ``result``.

    :param started: ``time.perf_counter()`` when its inference began (for ``compute_s``).
    """
    shifted = [(d, torque_nm if d == 0 else delay_torque(torque_nm, d)) for d in delays]
    recs = evaluate_trial_batch(trial, [tq for _, tq in shifted], model_name=name,
                                delays_s=delays, max_lag_s=max_lag_s, cycles=cycles)
    result.compute_s += time.perf_counter() - started
    result.records.extend(recs)
    result.n_sample_evaluations += sum(r['n_samples'] for r in recs)
    if with_profiles:
        result.profiles.extend(trial_profiles(trial, tq, model_name=name, delay_s=d,
                                              cycles=cycles) for d, tq in shifted)


def iter_with_progress(items: Sequence, desc: str, enabled: bool = True) -> Iterator:
    """Iterate with a tqdm bar on stderr (plain iteration when disabled)."""
    if not enabled:
        yield from items
        return
    from tqdm import tqdm
    yield from tqdm(items, desc=desc, unit='trial', dynamic_ncols=True, leave=False)
