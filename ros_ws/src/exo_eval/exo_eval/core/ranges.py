"""Physiological range checks at the dataset boundary (converters), before a bag is written.

A value outside these ranges is a unit or sign mix-up (degrees read as radians, N*m not divided
by the mass, a corrupt number), not gait: converting it would give a bag whose samples the
controller and the evaluator reject one by one. Angles and velocities use the controller's own
plausibility limits (:data:`exo_controller.core.features.ANGLE_LIMITS_RAD`,
:data:`~exo_controller.core.features.VELOCITY_LIMIT_RAD_S`), so a trial that passes here is one
the controller accepts. NaN (masked samples) is not checked.
"""

from __future__ import annotations

import math

import numpy as np

from exo_controller.core.features import ANGLE_LIMITS_RAD, JOINT_NAMES, VELOCITY_LIMIT_RAD_S
from exo_eval.core.errors import InputFileError
from exo_eval.core.trial import Trial

#: Largest plausible biological hip/knee moment in walking, N*m/kg (adults peak near 1-2).
MOMENT_LIMIT_NM_KG = 5.0
#: Plausible subject mass, kg.
MASS_RANGE_KG = (20.0, 300.0)


def check_trial_ranges(trial: Trial, source: str) -> None:
    """Refuse a trial with any finite value outside the physiological ranges.

    :param source: the file named in the error (the converter's input).
    :raises InputFileError: names the quantity, joint, expected range, worst value found and
        how many samples are out of range.
    """
    lo_m, hi_m = MASS_RANGE_KG
    if not (math.isfinite(trial.mass_kg) and lo_m <= trial.mass_kg <= hi_m):
        raise InputFileError(source, 'subject mass out of range', column='mass_kg',
                             expected=f'{lo_m:g}-{hi_m:g} kg', found=trial.mass_kg)
    checks = []
    for j, name in enumerate(JOINT_NAMES):
        lo, hi = ANGLE_LIMITS_RAD[name]
        checks.append((trial.angle_rad[:, j], lo, hi, f'angle {name}', 'rad'))
        checks.append((trial.velocity_rad_s[:, j], -VELOCITY_LIMIT_RAD_S, VELOCITY_LIMIT_RAD_S,
                       f'velocity {name}', 'rad/s'))
        checks.append((trial.moment_nm_kg[:, j], -MOMENT_LIMIT_NM_KG, MOMENT_LIMIT_NM_KG,
                       f'moment {name}', 'N*m/kg'))
    for values, lo, hi, label, unit in checks:
        arr = np.asarray(values, dtype=np.float64)
        with np.errstate(invalid='ignore'):
            bad = np.isinf(arr) | (np.isfinite(arr) & ((arr < lo) | (arr > hi)))
        if bad.any():
            worst = arr[bad][np.argmax(np.abs(arr[bad]))]
            raise InputFileError(source, f'{int(bad.sum())} of {arr.size} samples out of the '
                                         f'physiological range (units or signs?)', column=label,
                                 expected=f'{lo:g}..{hi:g} {unit}', found=f'{worst:.4g}')
