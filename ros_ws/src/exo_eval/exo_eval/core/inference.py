"""Vectorized batch ECN inference over a whole trial (the offline twin of the controller).

:func:`predict_torque_nm` builds every 33-feature window of a 100 Hz trial with
:func:`exo_controller.core.features.build_feature_windows`, runs the model's weights once on
the whole batch in float64 numpy (:func:`forward_normalized`, the arithmetic of
:class:`~exo_controller.core.network.NumpyEcn`; no torch), scales by the model's max torque and
clamps exactly as :func:`exo_controller.core.safety.clamp_torque`. For rows ``i >= 3`` the result
equals what :meth:`exo_controller.core.controller.EcnController.step` returns for the same
samples fed one by one at 100 Hz (tested to 1e-9), including the zero torque the controller
commands for 4 samples after a non-finite or out-of-range kinematics sample.

Rows 0-2 (no full 4-sample history): the controller commands zero while warming up; here they
are ``warmup_fill`` (NaN by default, so the evaluation treats them as "no command" and excludes
them), or 0.0 for the controller's exact output.

Two different delays (do not confuse them):

- ``network_delay_s`` is the ECN's 33rd input, the delay parameter the network was trained with
  (paper default 0.025 s = :data:`~exo_controller.core.features.DEFAULT_DELAY_S`). The evaluation
  keeps it at that default.
- the evaluation's ``--delays`` are *torque delays* imposed on the inferred torque afterwards
  (paper Fig. 7): :func:`delay_torque` shifts the torque by ``round(delay_s * 100)`` samples, so
  the torque inferred at ``t`` is applied at ``t + delay_s``; the first shifted-in rows are NaN.
"""

from __future__ import annotations

import numpy as np

from exo_controller.core.features import (ANGLE_LIMITS_RAD, DEFAULT_DELAY_S, HISTORY_LEN,
                                          JOINT_NAMES, SAMPLE_RATE_HZ, VELOCITY_LIMIT_RAD_S,
                                          build_feature_windows)
from exo_controller.core.model_io import LoadedModel
from exo_controller.core.network import NumpyEcn
from exo_controller.core.safety import clamp_torque

from exo_eval.core.trial import Trial

_ANGLE_LOW = np.array([ANGLE_LIMITS_RAD[j][0] for j in JOINT_NAMES])
_ANGLE_HIGH = np.array([ANGLE_LIMITS_RAD[j][1] for j in JOINT_NAMES])


def samples_in_range(angle_rad: np.ndarray, velocity_rad_s: np.ndarray) -> np.ndarray:
    """(N,) bool: vectorized :func:`exo_controller.core.features.sample_in_range` per row.

    NaN fails every comparison and the limits are finite, so the range tests alone also reject
    non-finite samples.
    """
    angle = np.asarray(angle_rad, dtype=np.float64)
    velocity = np.asarray(velocity_rad_s, dtype=np.float64)
    with np.errstate(invalid='ignore'):
        ok = (angle >= _ANGLE_LOW) & (angle <= _ANGLE_HIGH)
        ok &= np.abs(velocity) <= VELOCITY_LIMIT_RAD_S
    return ok.all(axis=1)


def forward_normalized(numpy_net: NumpyEcn, features: np.ndarray) -> np.ndarray:
    """Return the network's (B, 4) normalized torques for (B, 33) float64 features.

    The arithmetic of :meth:`~exo_controller.core.network.NumpyEcn.__call__` (``x @ w.T``, bias
    add, ReLU / tanh; equal bit for bit, tested) with the bias and activations applied in place,
    so each layer allocates one array. Within about 1e-15 of the torch module's output (a
    different BLAS).
    """
    x = np.asarray(features, dtype=np.float64)
    last = len(numpy_net.weights) - 1
    for k, (weight, bias) in enumerate(zip(numpy_net.weights, numpy_net.biases)):
        x = x @ weight.T
        x += bias
        if k == last:
            np.tanh(x, out=x)
        else:
            np.maximum(x, 0.0, out=x)
    return x


def history_invalid(ok: np.ndarray) -> np.ndarray:
    """(N,) bool: rows whose 4-sample window holds a sample with ``ok`` False.

    A bad sample clears the controller's history, so it commands zero until 4 good samples
    follow it.
    """
    n = ok.shape[0]
    cum = np.concatenate([[0], np.cumsum(~ok, dtype=np.int64)])
    lo = np.maximum(np.arange(n) - (HISTORY_LEN - 1), 0)
    return (cum[np.arange(n) + 1] - cum[lo]) > 0


def predict_torque_nm_arrays(model: LoadedModel, angle_rad: np.ndarray,
                             velocity_rad_s: np.ndarray, *,
                             network_delay_s: float = DEFAULT_DELAY_S,
                             warmup_fill: float = np.nan) -> np.ndarray:
    """Batch ECN torque for (N, 4) angle/velocity arrays at 100 Hz (see module docstring).

    :returns: (N, 4) flexion-positive torque in N*m, joint order JOINT_NAMES, clamped to
        +/- ``model.max_torque_nm``; rows 0-2 are ``warmup_fill``; rows whose 4-sample window
        holds a non-finite or out-of-range sample are 0 (what the controller commands).
    """
    angle = np.asarray(angle_rad, dtype=np.float64)
    velocity = np.asarray(velocity_rad_s, dtype=np.float64)
    ok = samples_in_range(angle, velocity)
    all_ok = bool(ok.all())
    if not all_ok:
        # non-finite inputs would poison nothing but their own rows; zero them first
        angle = np.where(ok[:, None], angle, 0.0)
        velocity = np.where(ok[:, None], velocity, 0.0)
    features = build_feature_windows(angle, velocity, network_delay_s)
    normalized = forward_normalized(model.numpy_net, features)
    max_torque = model.max_torque_nm
    normalized *= max_torque
    torque = clamp_torque(normalized, max_torque)
    if not all_ok:
        torque[history_invalid(ok)] = 0.0
    torque[:HISTORY_LEN - 1] = warmup_fill
    return torque


def predict_torque_nm(model: LoadedModel, trial: Trial, delay_s: float = DEFAULT_DELAY_S, *,
                      warmup_fill: float = np.nan) -> np.ndarray:
    """Batch ECN torque for a whole trial.

    :param model: a validated model (:func:`exo_controller.core.model_io.load_model`).
    :param trial: 100 Hz kinematics (``angle_rad``, ``velocity_rad_s``).
    :param delay_s: the network's delay *input* (33rd feature), s; keep the default 0.025 s.
        This is not the evaluation's torque delay (see :func:`delay_torque`).
    :param warmup_fill: value of rows 0-2 (NaN = no command; 0.0 = the controller's output).
    :returns: (N, 4) torque in N*m (not per kg), flexion-positive, JOINT_NAMES order.
    """
    return predict_torque_nm_arrays(model, trial.angle_rad, trial.velocity_rad_s,
                                    network_delay_s=delay_s, warmup_fill=warmup_fill)


def delay_samples(delay_s: float, sample_rate_hz: float = SAMPLE_RATE_HZ) -> int:
    """Torque delay in whole samples: ``round(delay_s * sample_rate_hz)``; must be >= 0."""
    if not (np.isfinite(delay_s) and delay_s >= 0):
        raise ValueError(f'torque delay must be a finite number >= 0 s, found {delay_s}')
    return int(round(delay_s * sample_rate_hz))


def delay_torque(torque_nm: np.ndarray, delay_s: float,
                 sample_rate_hz: float = SAMPLE_RATE_HZ) -> np.ndarray:
    """Apply a torque delay: ``out[t] = torque[t - d]``, ``d = round(delay_s * rate)``.

    The torque inferred at ``t`` is applied at ``t + delay_s``; the first ``d`` rows have no
    torque yet and are NaN (excluded from metrics). Returns a new array; ``delay_s = 0`` copies.
    """
    torque = np.asarray(torque_nm, dtype=np.float64)
    d = delay_samples(delay_s, sample_rate_hz)
    out = np.full_like(torque, np.nan)
    if d < torque.shape[0]:
        out[d:] = torque[:torque.shape[0] - d]
    return out
