"""The simplest predictors a user would try before an ECN, evaluated beside it.

Both are fitted on the bundled Schwartz 2008 normative curves only (``data/schwartz2008``:
five speed classes, the reference gait of the simulated human), never on the data they are
evaluated on, and both are causal (they use the current and past samples only, like the ECN):

- ``baseline_ridge``: ridge regression from the ECN's 32 kinematic features (4 samples x 4
  joints x angle, velocity; :func:`exo_controller.core.features.build_feature_windows` without
  the delay input) to the 4 biological moments in N*m/kg. Features are standardized; the ridge
  penalty is chosen by leave-one-speed-class-out cross-validation on the five classes
  (:data:`RIDGE_ALPHAS`), so nothing about the evaluated data enters.
- ``baseline_phase``: normative-curve lookup by gait phase. Each leg's phase is estimated from
  its hip angle as an exoskeleton would: the last maximum hip flexion event (known
  :data:`EVENT_LATENCY_S` after it happened) and the duration of the stride before it (before
  a second event: the stride time of the Schwartz class); phase = time since the event /
  stride duration, held at 1 when a stride runs long. The moment is the Schwartz mean curve of
  the speed class nearest to the trial's speed (``Free`` when the speed is unknown), aligned so
  that phase 0 is the curve's own maximum hip flexion. Events come from the trial-level peak
  detector of :mod:`exo_eval.core.gait` used causally (detection latency beyond
  :data:`EVENT_LATENCY_S` ignored, which favours the baseline).

Outputs are torques in N*m (per-kg moment x the trial's mass), flexion-positive, JOINT_NAMES
order, NaN where there is no prediction (warm-up, before the first event), so they go through
the same evaluation as an ECN's torque (:func:`exo_eval.core.records.evaluate_trial_batch`).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from exo_controller.core.features import (build_feature_windows, HISTORY_LEN, JOINT_NAMES,
                                          SAMPLE_RATE_HZ)
from exo_eval.core import gait
from exo_eval.core.errors import ExoEvalError
from exo_eval.core.inference import history_invalid, samples_in_range
from exo_eval.core.normative import (normative_cycle, normative_trial, periodic_spline,
                                     SPEED_CLASSES)
from exo_eval.core.trial import Trial

#: Baseline names (``model`` of their metrics.json records; contract prefix ``baseline_``).
BASELINE_NAMES: tuple[str, ...] = ('baseline_ridge', 'baseline_phase')
#: Ridge penalties tried, on standardized features (sum of squares, not mean).
RIDGE_ALPHAS: tuple[float, ...] = tuple(10.0 ** k for k in range(-3, 6))
#: Length of the tiled Schwartz trials the ridge is fitted on, s.
FIT_DURATION_S = 20.0
#: Delay between a maximum hip flexion and the moment the phase estimator knows of it, s.
EVENT_LATENCY_S = 0.05
N_KINEMATIC_FEATURES = 32


@dataclass(frozen=True)
class RidgeFit:
    """A fitted ridge map, standardized features -> moments.

    :param mean: (32,) feature means. :param scale: (32,) feature SDs.
    :param weights: (32, 4). :param intercept: (4,) N*m/kg.
    :param alpha: the chosen penalty. :param cv_r: mean held-out Pearson r per alpha.
    """

    mean: np.ndarray
    scale: np.ndarray
    weights: np.ndarray
    intercept: np.ndarray
    alpha: float
    cv_r: dict[float, float]

    def predict_nm_kg(self, features: np.ndarray) -> np.ndarray:
        """(N, 32) kinematic features -> (N, 4) moments, N*m/kg."""
        return ((features - self.mean) / self.scale) @ self.weights + self.intercept


def kinematic_features(angle_rad: np.ndarray, velocity_rad_s: np.ndarray) -> np.ndarray:
    """Return the (N, 32) ridge features of (N, 4) angles (rad) and velocities (rad/s).

    The ECN's inputs without the delay; rows 0-2 lack a full history (build_feature_windows).
    """
    return build_feature_windows(angle_rad, velocity_rad_s, 0.0)[:, :N_KINEMATIC_FEATURES]


def _solve(x: np.ndarray, y: np.ndarray, alpha: float
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    mean, scale = x.mean(axis=0), x.std(axis=0)
    scale = np.where(scale > 0, scale, 1.0)
    xs = (x - mean) / scale
    y_mean = y.mean(axis=0)
    gram = xs.T @ xs + alpha * np.eye(xs.shape[1])
    weights = np.linalg.solve(gram, xs.T @ (y - y_mean))
    return mean, scale, weights, y_mean


def _pearson_columns(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a - a.mean(axis=0)
    b = b - b.mean(axis=0)
    return (a * b).sum(axis=0) / np.sqrt((a * a).sum(axis=0) * (b * b).sum(axis=0))


def fit_ridge(classes: dict[str, tuple[np.ndarray, np.ndarray]]) -> RidgeFit:
    """Fit the ridge map; pick the penalty by leave-one-class-out CV (mean r of 4 outputs).

    :param classes: ``{name: (features (N, 32), moments (N, 4) N*m/kg)}``, at least two.
    """
    if len(classes) < 2:
        raise ExoEvalError('the ridge baseline needs at least two training classes')
    cv_r: dict[float, float] = {}
    for alpha in RIDGE_ALPHAS:
        scores = []
        for held in classes:
            x = np.concatenate([classes[c][0] for c in classes if c != held])
            y = np.concatenate([classes[c][1] for c in classes if c != held])
            mean, scale, w, b = _solve(x, y, alpha)
            pred = ((classes[held][0] - mean) / scale) @ w + b
            scores.append(float(np.mean(_pearson_columns(pred, classes[held][1]))))
        cv_r[alpha] = float(np.mean(scores))
    best = max(RIDGE_ALPHAS, key=lambda a: (cv_r[a], a))
    fit = ridge_at(np.concatenate([v[0] for v in classes.values()]),
                   np.concatenate([v[1] for v in classes.values()]), best)
    return RidgeFit(fit.mean, fit.scale, fit.weights, fit.intercept, best, cv_r)


def ridge_at(features: np.ndarray, moments_nm_kg: np.ndarray, alpha: float) -> RidgeFit:
    """Fit the ridge map at one penalty (no cross-validation; ``cv_r`` empty).

    :param features: (N, 32). :param moments_nm_kg: (N, 4). :param alpha: penalty on the
        standardized features' weights.
    """
    mean, scale, w, b = _solve(features, moments_nm_kg, alpha)
    return RidgeFit(mean, scale, w, b, alpha, {})


@lru_cache(maxsize=4)
def schwartz_ridge(path: str | None = None) -> RidgeFit:
    """Return the ridge baseline fitted on the five tiled Schwartz classes (cached per process).

    :param path: Schwartz JSON (default: the bundled one).
    """
    classes = {}
    for name in SPEED_CLASSES:
        trial = normative_trial(name, duration_s=FIT_DURATION_S, path=path)
        feats = kinematic_features(trial.angle_rad, trial.velocity_rad_s)
        classes[name] = (feats[HISTORY_LEN - 1:], trial.moment_nm_kg[HISTORY_LEN - 1:])
    return fit_ridge(classes)


def predict_ridge_nm(trial: Trial, fit: RidgeFit | None = None) -> np.ndarray:
    """Ridge baseline torque of a trial, (N, 4) N*m (per-kg prediction x ``trial.mass_kg``).

    Rows 0-2 are NaN (no full history); rows whose 4-sample window holds a non-finite or
    out-of-range sample are 0, as the controller would command.
    """
    fit = fit or schwartz_ridge()
    ok = samples_in_range(trial.angle_rad, trial.velocity_rad_s)
    angle = np.where(ok[:, None], trial.angle_rad, 0.0)
    velocity = np.where(ok[:, None], trial.velocity_rad_s, 0.0)
    torque = fit.predict_nm_kg(kinematic_features(angle, velocity)) * float(trial.mass_kg)
    torque[history_invalid(ok)] = 0.0
    torque[:HISTORY_LEN - 1] = np.nan
    return torque


def nearest_class(speed_mps: float | None) -> str:
    """Schwartz class whose nominal speed is nearest (``Free`` when the speed is unknown)."""
    if speed_mps is None or not np.isfinite(speed_mps):
        return 'Free'
    return min(SPEED_CLASSES, key=lambda c: (abs(SPEED_CLASSES[c].speed_mps - speed_mps), c))


def causal_phase(hip_angle_rad: np.ndarray, nominal_stride_s: float,
                 sample_rate_hz: float = SAMPLE_RATE_HZ) -> np.ndarray:
    """Causal gait phase in [0, 1] from maximum hip flexion events (module docstring).

    :param hip_angle_rad: (N,) one leg's hip angle, flexion-positive.
    :param nominal_stride_s: stride duration used until two events are known, s.
    :returns: (N,) phase since the last known event; NaN before the first one is known.
    """
    n = hip_angle_rad.shape[0]
    events = np.asarray(gait.detect_cycle_starts(hip_angle_rad, sample_rate_hz), dtype=np.int64)
    latency = int(round(EVENT_LATENCY_S * sample_rate_hz))
    phase = np.full(n, np.nan)
    t = np.arange(n)
    known_at = events + latency
    # index of the last event known at each sample (-1 = none yet)
    last = np.searchsorted(known_at, t, side='right') - 1
    has = last >= 0
    idx = last[has]
    start = events[idx]
    stride = np.full(idx.shape, nominal_stride_s * sample_rate_hz)
    prev_ok = idx >= 1
    stride[prev_ok] = events[idx[prev_ok]] - events[idx[prev_ok] - 1]
    phase[has] = np.minimum((t[has] - start) / stride, 1.0)
    return phase


@lru_cache(maxsize=8)
def _class_curves(speed_class: str, path: str | None) -> tuple[object, object, float]:
    """Splines of the class's hip and knee moments and the phase of its maximum hip flexion."""
    cycle = normative_cycle(speed_class, path)
    hip_peak = float(cycle['phase'][int(np.argmax(cycle['hip_angle_rad']))])
    return (periodic_spline(cycle['phase'], cycle['hip_moment_nm_kg']),
            periodic_spline(cycle['phase'], cycle['knee_moment_nm_kg']), hip_peak)


def predict_phase_nm(trial: Trial, path: str | None = None) -> np.ndarray:
    """Phase-lookup baseline torque of a trial, (N, 4) N*m; NaN before a leg's first event."""
    name = nearest_class(trial.speed_mps)
    hip_curve, knee_curve, hip_peak = _class_curves(name, path)
    torque = np.full((len(trial.time_s), len(JOINT_NAMES)), np.nan)
    for leg, (hip_col, knee_col) in enumerate(((0, 2), (1, 3))):
        phase = causal_phase(np.asarray(trial.angle_rad[:, hip_col], dtype=np.float64),
                             SPEED_CLASSES[name].stride_time_s)
        known = np.isfinite(phase)
        curve_phase = np.mod(hip_peak + phase[known], 1.0)
        torque[known, hip_col] = hip_curve(curve_phase)
        torque[known, knee_col] = knee_curve(curve_phase)
    return torque * float(trial.mass_kg)


def predict_baseline_nm(name: str, trial: Trial) -> np.ndarray:
    """Torque of the named baseline (:data:`BASELINE_NAMES`) on a trial, (N, 4) N*m.

    :raises ExoEvalError: unknown name.
    """
    if name == 'baseline_ridge':
        return predict_ridge_nm(trial)
    if name == 'baseline_phase':
        return predict_phase_nm(trial)
    raise ExoEvalError(f'unknown baseline {name!r}; known: {", ".join(BASELINE_NAMES)}')


def baseline_summary(name: str) -> dict:
    """Return the ``models`` entry of a baseline in metrics.json (keys of an ECN card summary)."""
    if name == 'baseline_ridge':
        fit = schwartz_ridge()
        description = ('ridge regression of the 32 kinematic features (4 samples x 4 joints x '
                       'angle, velocity) to the 4 moments, fitted on the five Schwartz 2008 '
                       f'classes; penalty {fit.alpha:g} by leave-one-class-out CV')
    elif name == 'baseline_phase':
        description = ('Schwartz 2008 mean moment curve of the nearest speed class, looked up '
                       'by a causal hip-angle gait phase (last max hip flexion, previous '
                       'stride duration)')
    else:
        raise ExoEvalError(f'unknown baseline {name!r}; known: {", ".join(BASELINE_NAMES)}')
    return {'card_name': name, 'weights_sha256': None, 'terrain': None,
            'description': description,
            'max_torque_nm': None, 'default_delay_s': None,
            'training_command': 'fitted at evaluation time on the bundled '
                                'data/schwartz2008 curves'}
