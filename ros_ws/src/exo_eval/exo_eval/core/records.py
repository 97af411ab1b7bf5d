"""Trial records of ``metrics.json`` and phase profiles, from a trial and its predictions.

- :func:`evaluate_trial` / :func:`evaluate_trial_batch` -> trial records (contract fields
  below), from the metric arrays of :func:`exo_eval.core.metrics.batch_arrays`;
- :func:`trial_profiles` -> phase-normalized mean curves of one trial (for figures), and
  :func:`aggregate_profiles` -> their means over subjects.

Units and signs: flexion-positive everywhere. Ground-truth moments are N*m/kg. The ECN predicts
N*m; the prediction is made **per kg by dividing by the subject mass** (``Trial.mass_kg``), so
predicted torques are N*m/kg and all powers (torque x angular velocity) are W/kg.

Trial record (contract field names; floats rounded to 6 decimals, NaN -> null)::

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

``model_role``: :func:`exo_eval.core.conditions.model_role`. ``n_valid``: samples (rows) where
the ground-truth and predicted power of all four joints are valid. ``coverage``: fraction of
ground-truth-valid samples after the expected gap (3 warm-up rows + the torque delay) that have
a finite prediction made from in-range kinematics (a window holding a rejected sample gets the
controller's zero torque, which does not count); ``incomplete`` = coverage < ``min_coverage``.
The zero-lag coefficient is the lag-0 entry of the same masked sums as the peak (equal to a
two-pass Pearson within ~1e-12).
"""

from __future__ import annotations

from collections import defaultdict
from typing import Iterable, Sequence

import numpy as np

from exo_controller.core.features import JOINT_NAMES

from exo_eval.core import gait, metrics
from exo_eval.core.conditions import (condition_sort_key, JOINT_TYPES, model_role,
                                      XCORR_KEYS)
from exo_eval.core.document import clean_number, DECIMALS, rounded_lists
from exo_eval.core.trial import environment_of, Trial

DEFAULT_MIN_COVERAGE = 0.95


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
    arrays = metrics.batch_arrays(trial, predicted_torque_nm, delays_s=delays_s,
                                  max_lag_s=max_lag_s)
    n = len(trial.time_s)
    if cycles is None:
        cycles = trial_cycles(trial)
    n_cycles = {'left': int(cycles[0].shape[0]), 'right': int(cycles[1].shape[0])}
    r0_l, peak_l = rounded_lists(arrays.r0), rounded_lists(arrays.peak)
    lag_l = rounded_lists(arrays.lag_s)
    pw_l = {who: rounded_lists(v) for who, v in arrays.power.items()}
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
    sig = metrics.trial_signals(trial, predicted_torque_nm)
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


def trials_without_cycle(records: Iterable[dict]) -> list[tuple[str, str, int]]:
    """List ``(subject, condition, n_samples)`` of the trials without a complete gait cycle.

    A trial whose records have no cycle on either leg has empty phase profiles. Sorted.
    """
    found = {(r['subject'], r['condition']): r['n_samples'] for r in records
             if not (r['n_cycles']['left'] or r['n_cycles']['right'])}
    return [(s, c, n) for (s, c), n in sorted(found.items())]
