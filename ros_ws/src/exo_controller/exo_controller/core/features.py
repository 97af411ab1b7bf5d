"""The one table of ECN inputs and outputs (paper Section II-A).

The ECN state ``s_e`` has 33 entries: 4 consecutive samples at 100 Hz (oldest first) x 4 joints
x (angle, velocity), then the delay parameter. Training, the ROS node and the offline evaluator
all build inputs through :func:`build_features` / :func:`build_feature_windows`, and every model
card stores :func:`feature_names`, so an input layout can never drift silently.

Sign convention (project-wide, see README): angles are flexion-positive in rad, velocities are
the time derivative of those angles in rad/s, torques and moments are flexion-positive in N*m
(or N*m/kg for per-kg biological moments).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Joint order of every (..., 4) array in the project (contract names).
JOINT_NAMES: tuple[str, ...] = ('hip_flexion_l', 'hip_flexion_r', 'knee_flexion_l',
                                'knee_flexion_r')
N_JOINTS = len(JOINT_NAMES)
#: History length in samples (paper: four consecutive time steps).
HISTORY_LEN = 4
#: Rate of the history and of the ECN in Hz.
SAMPLE_RATE_HZ = 100.0
SAMPLE_PERIOD_NS = 10_000_000
#: Default value of the delay parameter fed to the network, in s (paper: 25 ms).
DEFAULT_DELAY_S = 0.025
#: Maximum assistance torque in N*m; the network's tanh output is multiplied by it.
MAX_TORQUE_NM = 50.0
#: Quantities per joint and sample, in feature order.
QUANTITIES: tuple[tuple[str, str], ...] = (('angle', 'rad'), ('velocity', 'rad/s'))
#: Entries of the kinematic window (all features but the delay parameter).
N_WINDOW = HISTORY_LEN * N_JOINTS * len(QUANTITIES)
N_FEATURES = N_WINDOW + 1

#: Plausible ranges (rad, rad/s) per joint: a sample outside is a sensor fault, not gait.
ANGLE_LIMITS_RAD: dict[str, tuple[float, float]] = {
    'hip_flexion_l': (-1.2, 2.6), 'hip_flexion_r': (-1.2, 2.6),
    'knee_flexion_l': (-0.5, 2.9), 'knee_flexion_r': (-0.5, 2.9),
}
VELOCITY_LIMIT_RAD_S = 40.0
_ANGLE_LOW = np.array([ANGLE_LIMITS_RAD[j][0] for j in JOINT_NAMES])
_ANGLE_HIGH = np.array([ANGLE_LIMITS_RAD[j][1] for j in JOINT_NAMES])
_FLOAT64 = np.dtype(np.float64)
_SAMPLE_SHAPE = (N_JOINTS,)
_ANGLE_LOW_0, _ANGLE_LOW_1, _ANGLE_LOW_2, _ANGLE_LOW_3 = _ANGLE_LOW.tolist()
_ANGLE_HIGH_0, _ANGLE_HIGH_1, _ANGLE_HIGH_2, _ANGLE_HIGH_3 = _ANGLE_HIGH.tolist()


@dataclass(frozen=True)
class FeatureSpec:
    """One ECN input.

    :param index: position in the 33-vector.
    :param name: stable name, e.g. ``hip_flexion_l.angle[t-3]``; stored in model cards.
    :param unit: physical unit of the entry.
    :param lag: samples before the newest one (3 = oldest), ``None`` for the delay parameter.
    :param joint: joint name, ``None`` for the delay parameter.
    :param quantity: ``angle``, ``velocity`` or ``delay``.
    """

    index: int
    name: str
    unit: str
    lag: int | None
    joint: str | None
    quantity: str


def _make_layout() -> tuple[FeatureSpec, ...]:
    specs = []
    for step in range(HISTORY_LEN):
        lag = HISTORY_LEN - 1 - step
        for joint in JOINT_NAMES:
            for quantity, unit in QUANTITIES:
                specs.append(FeatureSpec(len(specs), f'{joint}.{quantity}[t-{lag}]', unit, lag,
                                         joint, quantity))
    specs.append(FeatureSpec(len(specs), 'delay_s', 's', None, None, 'delay'))
    return tuple(specs)


#: The feature table, index order.
FEATURE_LAYOUT: tuple[FeatureSpec, ...] = _make_layout()
assert len(FEATURE_LAYOUT) == N_FEATURES == 33


def feature_names() -> list[str]:
    """Return the 33 feature names in input order (what model cards store)."""
    return [spec.name for spec in FEATURE_LAYOUT]


def build_features(angle_rad: np.ndarray, velocity_rad_s: np.ndarray,
                   delay_s: float) -> np.ndarray:
    """Build one ECN input vector.

    :param angle_rad: (4, 4) = (history step oldest first, joint in :data:`JOINT_NAMES` order).
    :param velocity_rad_s: (4, 4), same layout.
    :param delay_s: the delay parameter in s.
    :returns: (33,) float64.
    """
    angle = np.asarray(angle_rad, dtype=np.float64)
    velocity = np.asarray(velocity_rad_s, dtype=np.float64)
    if angle.shape != (HISTORY_LEN, N_JOINTS) or velocity.shape != (HISTORY_LEN, N_JOINTS):
        raise ValueError(f'expected angle and velocity of shape {(HISTORY_LEN, N_JOINTS)}, '
                         f'found {angle.shape} and {velocity.shape}')
    out = np.empty(N_FEATURES)
    out[:-1] = np.stack([angle, velocity], axis=-1).reshape(-1)
    out[-1] = delay_s
    return out


def build_feature_windows(angle_rad: np.ndarray, velocity_rad_s: np.ndarray,
                          delay_s: float | np.ndarray) -> np.ndarray:
    """Build ECN inputs for every sample of a 100 Hz sequence (vectorized).

    Row ``i`` uses samples ``i-3 .. i``; the first three rows have no full history and repeat the
    first sample (the same as a controller that was primed with a constant posture), so the output
    has one row per input sample.

    :param angle_rad: (N, 4) flexion-positive angles at 100 Hz.
    :param velocity_rad_s: (N, 4) velocities at 100 Hz.
    :param delay_s: scalar or (N,) delay parameter in s.
    :returns: (N, 33) float64; row ``i`` equals :func:`build_features` on samples ``i-3..i``.
    """
    angle = np.asarray(angle_rad, dtype=np.float64)
    velocity = np.asarray(velocity_rad_s, dtype=np.float64)
    if angle.ndim != 2 or angle.shape[1] != N_JOINTS or angle.shape != velocity.shape:
        raise ValueError(f'expected angle and velocity of shape (N, {N_JOINTS}), '
                         f'found {angle.shape} and {velocity.shape}')
    n = angle.shape[0]
    pad = HISTORY_LEN - 1
    per_sample = np.stack([angle, velocity], axis=-1).reshape(n, -1)  # (N, 8)
    padded = np.concatenate([np.repeat(per_sample[:1], pad, axis=0), per_sample], axis=0)
    windows = np.lib.stride_tricks.sliding_window_view(padded, HISTORY_LEN, axis=0)
    # windows: (N, 8, 4) -> (N, 4 steps, 8) -> (N, 32)
    out = np.empty((n, N_FEATURES))
    out[:, :-1] = windows.transpose(0, 2, 1).reshape(n, -1)
    out[:, -1] = delay_s
    return out


def sample_in_range(angle_rad: np.ndarray, velocity_rad_s: np.ndarray) -> bool:
    """Return True when one (4,) sample is finite and inside the plausible joint ranges."""
    angle = np.asarray(angle_rad, dtype=np.float64)
    velocity = np.asarray(velocity_rad_s, dtype=np.float64)
    # NaN fails every comparison, +/-Inf fails the bounds: no separate isfinite pass needed
    return bool(((angle >= _ANGLE_LOW) & (angle <= _ANGLE_HIGH)
                 & (np.abs(velocity) <= VELOCITY_LIMIT_RAD_S)).all())


def joint_values(values) -> list[float]:
    """Return one (4,) sample as 4 Python floats (float64 values, bit-exact).

    :param values: a (4,) array or sequence of numbers, joint order :data:`JOINT_NAMES`.
    :raises ValueError: when it does not hold exactly 4 values.
    """
    # identity test of the builtin dtype singleton: a dtype comparison costs more than the rest
    if type(values) is not np.ndarray or values.dtype is not _FLOAT64:
        values = np.asarray(values, dtype=np.float64)
    if values.shape != (N_JOINTS,):
        raise ValueError(f'expected {N_JOINTS} joint values, found shape {values.shape}')
    return values.tolist()


def values_in_range(angle_rad: list[float], velocity_rad_s: list[float]) -> bool:
    """:func:`sample_in_range` for 4 + 4 Python floats (from :func:`joint_values`).

    Plain comparisons, no numpy call: for one sample this is several times faster, and NaN
    fails every comparison just as in the array version.
    """
    a0, a1, a2, a3 = angle_rad
    v0, v1, v2, v3 = velocity_rad_s
    vmax = VELOCITY_LIMIT_RAD_S
    return (_ANGLE_LOW_0 <= a0 <= _ANGLE_HIGH_0 and _ANGLE_LOW_1 <= a1 <= _ANGLE_HIGH_1
            and _ANGLE_LOW_2 <= a2 <= _ANGLE_HIGH_2 and _ANGLE_LOW_3 <= a3 <= _ANGLE_HIGH_3
            and -vmax <= v0 <= vmax and -vmax <= v1 <= vmax and -vmax <= v2 <= vmax
            and -vmax <= v3 <= vmax)


def checked_sample(angle_rad, velocity_rad_s) -> tuple[list[float], list[float]] | None:
    """:func:`joint_values` of a sample's angles and velocities, None when out of range.

    One call for what a controller does with each input sample: the conversions of
    :func:`joint_values` and the range check of :func:`values_in_range`.

    :raises ValueError: when either does not hold exactly 4 values.
    """
    if type(angle_rad) is np.ndarray and angle_rad.dtype is _FLOAT64 \
            and angle_rad.shape == _SAMPLE_SHAPE:
        angle = angle_rad.tolist()
    else:
        angle = joint_values(angle_rad)
    if type(velocity_rad_s) is np.ndarray and velocity_rad_s.dtype is _FLOAT64 \
            and velocity_rad_s.shape == _SAMPLE_SHAPE:
        velocity = velocity_rad_s.tolist()
    else:
        velocity = joint_values(velocity_rad_s)
    return (angle, velocity) if values_in_range(angle, velocity) else None


def feature_buffer(delay_s: float) -> np.ndarray:
    """Return a (33,) float64 input buffer whose delay entry is ``delay_s``, window zero.

    A controller keeps one and lets its history keep the window in ``[:32]``
    (``KinematicsHistory(window=...)``) or copies it there
    (:meth:`~exo_controller.core.history.KinematicsHistory.write_window`): no allocation.
    """
    out = np.zeros(N_FEATURES)
    out[-1] = delay_s
    return out
