"""The in-memory trial every part of the validation pipeline exchanges.

Converters produce :class:`Trial` objects and write them to bags; the offline evaluator, the
replay node and the tests read them back. All arrays are 100 Hz, joint order
:data:`exo_controller.core.features.JOINT_NAMES`, project sign convention (flexion-positive
angles, velocities and moments; see README).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np

from exo_controller.core.features import JOINT_NAMES, N_JOINTS, SAMPLE_RATE_HZ

#: Environment of each condition token (paper Table 1 b).
LEVEL_SPEEDS_MPS: dict[str, float] = {'0-6': 0.6, '1-2': 1.2, '1-8': 1.8, '2-0': 2.0, '2-5': 2.5}
RAMP_SLOPES_DEG: dict[str, float] = {'up5': 5.0, 'up10': 10.0, 'down5': -5.0, 'down10': -10.0}
#: Range of a condition's walking speed (level) and slope magnitude (ramps).
SPEED_RANGE_MPS = (0.1, 3.0)
SLOPE_RANGE_DEG = (0.5, 20.0)
_CONDITION = re.compile(r'(level|incline|decline)_([0-9]+(?:\.[0-9]+)?)')


@dataclass
class Trial:
    """One subject x condition walking trial.

    :param subject: e.g. ``BT02``.
    :param condition: contract condition label: ``level_0.6`` ... ``level_2.5``, ``incline_5``,
        ``incline_10``, ``decline_5``, ``decline_10`` (see :func:`condition_label`).
    :param speed_mps: treadmill speed in m/s, None when unknown (ramps).
    :param slope_deg: ground slope in deg, + uphill.
    :param mass_kg: subject mass used to turn N*m into N*m/kg.
    :param time_s: (N,) seconds from trial start, 100 Hz.
    :param angle_rad: (N, 4) flexion-positive joint angles.
    :param velocity_rad_s: (N, 4) angular velocities (central differences of ``angle_rad``).
    :param moment_nm_kg: (N, 4) ground-truth biological moments, flexion-positive, N*m/kg;
        NaN where masked.
    :param valid: (N, 4) bool, False where the moment is masked (per leg and joint).
    :param metadata: provenance: source files, units, signs, dropped samples, notes.
    """

    subject: str
    condition: str
    speed_mps: float | None
    slope_deg: float
    mass_kg: float
    time_s: np.ndarray
    angle_rad: np.ndarray
    velocity_rad_s: np.ndarray
    moment_nm_kg: np.ndarray
    valid: np.ndarray
    metadata: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.subject, str) or not self.subject:
            raise ValueError(f'Trial subject must be a non-empty string, found {self.subject!r}')
        parse_condition(self.condition)
        numbers = ('mass_kg', 'slope_deg') + (('speed_mps',) if self.speed_mps is not None
                                              else ())
        for name in numbers:
            value = getattr(self, name)
            is_number = isinstance(value, (int, float, np.floating, np.integer)) and \
                not isinstance(value, bool)
            if not is_number or not math.isfinite(value):
                raise ValueError(f'Trial {self.subject}/{self.condition}: {name} must be a '
                                 f'finite number, found {value!r}')
        n = len(self.time_s)
        for name in ('angle_rad', 'velocity_rad_s', 'moment_nm_kg', 'valid'):
            arr = getattr(self, name)
            if arr.shape != (n, N_JOINTS):
                raise ValueError(f'Trial {self.subject}/{self.condition}: {name} has shape '
                                 f'{arr.shape}, expected ({n}, {N_JOINTS})')

    @property
    def environment(self) -> str:
        """``level``, ``incline`` or ``decline``."""
        return environment_of(self.slope_deg)

    @property
    def sample_rate_hz(self) -> float:
        """Always 100 Hz (the ECN rate)."""
        return SAMPLE_RATE_HZ

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Column order of the (N, 4) arrays."""
        return JOINT_NAMES


def environment_of(slope_deg: float) -> str:
    """Map a slope in deg to ``level`` / ``incline`` / ``decline``."""
    if slope_deg > 0:
        return 'incline'
    if slope_deg < 0:
        return 'decline'
    return 'level'


def condition_label(speed_mps: float | None, slope_deg: float) -> str:
    """Contract condition label: ``level_1.2``, ``incline_5``, ``decline_10``, ..."""
    if slope_deg == 0:
        if speed_mps is None:
            raise ValueError('a level condition needs a speed')
        return f'level_{speed_mps:.1f}'
    return f'{environment_of(slope_deg)}_{abs(slope_deg):g}'


def parse_condition(condition: str) -> tuple[float | None, float]:
    """``(speed_mps, slope_deg)`` of a contract condition label, validated.

    ``level_<m/s>`` with a speed in :data:`SPEED_RANGE_MPS`, ``incline_<deg>`` /
    ``decline_<deg>`` with a slope in :data:`SLOPE_RANGE_DEG` (speed None). Nothing else: a label
    also names a model folder (:func:`model_for_condition`), so it can never hold a path.

    :raises ValueError: names the label and what is accepted.
    """
    match = _CONDITION.fullmatch(condition) if isinstance(condition, str) else None
    if match is None:
        raise ValueError(f'condition {condition!r} is not level_<m/s>, incline_<deg> or '
                         f'decline_<deg> (e.g. level_1.2, incline_5)')
    env, number = match.group(1), float(match.group(2))
    lo, hi = SPEED_RANGE_MPS if env == 'level' else SLOPE_RANGE_DEG
    if not lo <= number <= hi:
        unit = 'm/s' if env == 'level' else 'deg'
        raise ValueError(f'condition {condition!r}: {number:g} {unit} is outside '
                         f'{lo:g}-{hi:g} {unit}')
    if env == 'level':
        return number, 0.0
    return None, number if env == 'incline' else -number


def model_for_condition(condition: str) -> str:
    """Contract model name for a condition label (``level_*`` -> ``ecn_level``)."""
    if condition.startswith('level'):
        return 'ecn_level'
    return 'ecn_' + condition
