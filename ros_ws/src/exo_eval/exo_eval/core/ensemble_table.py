"""Ensemble gait tables (one mean stride per file, e.g. Winter's adult cadences) -> trials.

Input: a CSV with one row per stride percentage (0 = heel strike, 0-100 %) and the columns

| column | unit | sign |
|---|---|---|
| ``percent_stride`` | % of stride | - |
| ``angle_deg_{hip,knee}_mean`` | deg | flexion positive |
| ``moment_nm_per_kg_{hip,knee}_mean`` | N*m/kg | EXTENSOR positive (``moment_sign``) |
| ``power_w_per_kg_{hip,knee}_mean`` (optional) | W/kg | generation positive |

(the layout of Winter's adult tables in ``shared/data/winter_adult``; other columns are ignored).
Moments are converted to the project's flexion-positive convention, angles to rad.

Stride time: a table of one normalized stride does not state its duration. When it holds power
columns (power = moment x angular velocity of the source), the stride time is estimated from
the table itself: with phase ``p`` in [0, 1] and ``omega = (d theta / d p) / T``,
``P = M_ext x (-(d theta / d p)) / T`` (an extensor moment during flexion absorbs), so ``1 / T`` is
the least-squares slope of ``P`` on ``-M_ext x d theta / d p`` over hip and knee pooled. Otherwise
the cadence must be given. The walking speed, when not given, follows from the cadence with a
constant adult walk ratio (:data:`~exo_eval.core.normative.WALK_RATIO_M_MIN`):
``v = WR x cadence^2 / 60``.

The tiled trial (:func:`ensemble_trial`) repeats the mean stride, left leg at phase 0, right leg
half a stride later (:func:`~exo_eval.core.normative.tile_cycle`): a synthetic trial of real
mean curves, not a measurement of one person.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exo_eval.core.errors import InputFileError
from exo_eval.core.normative import periodic_spline, tile_cycle, WALK_RATIO_M_MIN
from exo_eval.core.ranges import MOMENT_LIMIT_NM_KG
from exo_eval.core.trial import condition_label, Trial

JOINTS = ('hip', 'knee')
MOMENT_SIGNS = ('extensor', 'flexor')
#: Plausible adult cadences, steps/min; an estimate outside means the table is not what it seems.
CADENCE_RANGE_STEPS_MIN = (50.0, 180.0)
#: Mass of the synthetic subject, kg (the tables are per kg; the mass only scales N*m).
ENSEMBLE_MASS_KG = 70.0


@dataclass(frozen=True)
class EnsembleTable:
    """One mean stride in the project convention.

    :param path: the source file.
    :param phase: (P,) stride fraction in [0, 1].
    :param angle_rad: ``{'hip', 'knee'}`` -> (P,) flexion-positive angle, rad.
    :param moment_nm_kg: ``{'hip', 'knee'}`` -> (P,) flexion-positive moment, N*m/kg.
    :param power_w_kg: ``{'hip', 'knee'}`` -> (P,) power, W/kg (generation positive), or empty.
    """

    path: Path
    phase: np.ndarray
    angle_rad: dict[str, np.ndarray]
    moment_nm_kg: dict[str, np.ndarray]
    power_w_kg: dict[str, np.ndarray]

    def cycle(self) -> dict[str, np.ndarray]:
        """Return the cycle dict of :func:`~exo_eval.core.normative.tile_cycle`."""
        out = {'phase': self.phase}
        for j in JOINTS:
            out[f'{j}_angle_rad'] = self.angle_rad[j]
            out[f'{j}_moment_nm_kg'] = self.moment_nm_kg[j]
        return out


def read_ensemble_table(path: str | Path, moment_sign: str = 'extensor') -> EnsembleTable:
    """Parse an ensemble CSV (module docstring) into the project convention.

    :param moment_sign: ``extensor`` (the file's moments are extensor-positive: negated) or
        ``flexor`` (kept).
    :raises InputFileError: unreadable file, missing column, non-numeric or non-finite value,
        percentages not increasing from 0 to 100, fewer than 11 rows, angles outside
        -90..150 deg or moments beyond 5 N*m/kg (a unit or sign mix-up).
    :raises ValueError: unknown ``moment_sign``.
    """
    path = Path(path)
    if moment_sign not in MOMENT_SIGNS:
        raise ValueError(f'moment sign must be one of {MOMENT_SIGNS}, not {moment_sign!r}')
    try:
        with path.open(newline='', encoding='utf8') as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise InputFileError(path, f'cannot read ({exc.strerror})') from None
    except UnicodeDecodeError:
        raise InputFileError(path, 'not a text file') from None
    if len(rows) < 11:
        raise InputFileError(path, 'too few rows for one stride', column='percent_stride',
                             expected='>= 11 rows', found=len(rows))

    def column(name: str, required: bool = True) -> np.ndarray | None:
        if name not in rows[0]:
            if not required:
                return None
            raise InputFileError(path, 'missing column', column=name, expected='present',
                                 found=sorted(rows[0])[:8])
        try:
            values = np.array([float(r[name]) for r in rows])
        except (TypeError, ValueError):
            raise InputFileError(path, 'non-numeric value', column=name) from None
        if not np.all(np.isfinite(values)):
            raise InputFileError(path, 'non-finite value', column=name)
        return values

    percent = column('percent_stride')
    if abs(percent[0]) > 1e-9 or abs(percent[-1] - 100.0) > 1e-9 or np.any(np.diff(percent) <= 0):
        raise InputFileError(path, 'percentages must increase from 0 to 100',
                             column='percent_stride', expected='0 .. 100',
                             found=f'{percent[0]:g} .. {percent[-1]:g}')
    factor = -1.0 if moment_sign == 'extensor' else 1.0
    angle, moment, power = {}, {}, {}
    for j in JOINTS:
        deg = column(f'angle_deg_{j}_mean')
        if np.any(deg < -90.0) or np.any(deg > 150.0):
            raise InputFileError(path, 'angle outside -90..150 deg (radians, or another '
                                       'convention?)', column=f'angle_deg_{j}_mean',
                                 expected='-90..150 deg', found=f'{deg.min():g}..{deg.max():g}')
        m = column(f'moment_nm_per_kg_{j}_mean')
        if np.any(np.abs(m) > MOMENT_LIMIT_NM_KG):
            raise InputFileError(path, f'moment beyond {MOMENT_LIMIT_NM_KG:g} N*m/kg (not per '
                                       'kg, or N*mm?)',
                                 column=f'moment_nm_per_kg_{j}_mean',
                                 expected=f'|M| <= {MOMENT_LIMIT_NM_KG:g}',
                                 found=f'{np.abs(m).max():g}')
        angle[j] = np.deg2rad(deg)
        moment[j] = factor * m
        p = column(f'power_w_per_kg_{j}_mean', required=False)
        if p is not None:
            power[j] = p
    if power and len(power) != len(JOINTS):
        power = {}
    return EnsembleTable(path, percent / 100.0, angle, moment, power)


def estimate_stride_time_s(table: EnsembleTable) -> float:
    """Stride time from the table's power columns (module docstring), s.

    Uses the flexion-positive moment ``M`` directly: ``P = M x omega``, ``omega =
    (d theta / d p) / T``, so ``1 / T`` = least-squares slope of ``P`` on ``M x d theta / d p``.

    :raises InputFileError: no power columns, or an estimate outside
        :data:`CADENCE_RANGE_STEPS_MIN` (then give the cadence).
    """
    if not table.power_w_kg:
        raise InputFileError(table.path, 'no power columns to estimate the stride time from: '
                                         'give the cadence', column='power_w_per_kg_hip_mean')
    x_parts, y_parts = [], []
    for j in JOINTS:
        dtheta_dp = periodic_spline(table.phase, table.angle_rad[j]).derivative()(table.phase)
        x_parts.append(table.moment_nm_kg[j] * dtheta_dp)
        y_parts.append(table.power_w_kg[j])
    x, y = np.concatenate(x_parts), np.concatenate(y_parts)
    slope = float(x @ y / (x @ x)) if float(x @ x) > 0 else float('nan')
    stride_s = 1.0 / slope if slope > 0 else float('nan')
    cadence = 120.0 / stride_s if math.isfinite(stride_s) else float('nan')
    lo, hi = CADENCE_RANGE_STEPS_MIN
    if not (lo <= cadence <= hi):
        raise InputFileError(table.path, 'stride time from the power columns is implausible: '
                                         'give the cadence', column='power_w_per_kg_*',
                             expected=f'{lo:g}-{hi:g} steps/min', found=f'{cadence:.1f}')
    return stride_s


def ensemble_trial(table: EnsembleTable, *, subject: str, cadence_steps_min: float | None = None,
                   speed_mps: float | None = None, duration_s: float = 20.0,
                   source_note: str = '') -> Trial:
    """Tile an ensemble table into a 100 Hz level-walking :class:`Trial`.

    :param cadence_steps_min: steps per minute; None = estimated from the power columns.
    :param speed_mps: None = from the cadence with the walk ratio (module docstring).
    :param source_note: provenance text stored in the metadata (e.g. the citation).
    :raises InputFileError: stride time cannot be estimated.
    :raises ValueError: cadence or speed out of range, bad duration.
    """
    lo, hi = CADENCE_RANGE_STEPS_MIN
    if cadence_steps_min is None:
        stride_s = estimate_stride_time_s(table)
        cadence = 120.0 / stride_s
        cadence_source = 'estimated from the power columns (power = moment x angular velocity)'
    else:
        if not (lo <= cadence_steps_min <= hi):
            raise ValueError(f'cadence must be {lo:g}-{hi:g} steps/min, found '
                             f'{cadence_steps_min!r}')
        cadence = float(cadence_steps_min)
        stride_s = 120.0 / cadence
        cadence_source = 'given'
    if speed_mps is None:
        speed = WALK_RATIO_M_MIN * cadence ** 2 / 60.0
        speed_source = f'walk ratio {WALK_RATIO_M_MIN} m/(step/min) x cadence^2 / 60'
    else:
        if not (math.isfinite(speed_mps) and 0.1 <= speed_mps <= 3.0):
            raise ValueError(f'speed must be 0.1-3.0 m/s, found {speed_mps!r}')
        speed = float(speed_mps)
        speed_source = 'given'
    time_s, angle, velocity, moment = tile_cycle(table.cycle(), stride_s, duration_s)
    speed_label = round(speed, 1)
    metadata = {
        'source': 'ensemble gait table (mean stride), tiled',
        'synthetic': True,
        'description': ('Mean stride of an ensemble table repeated at its stride time; every '
                        'stride is identical. Real mean curves, not one person\'s walk.'),
        'source_files': {'ensemble': table.path.name},
        'source_note': source_note,
        'cadence_steps_min': round(cadence, 3),
        'cadence_source': cadence_source,
        'stride_time_s': round(stride_s, 6),
        'speed_mps_estimate': round(speed, 4),
        'speed_source': speed_source,
        'interpolation': 'periodic cubic spline over the mean stride, right leg shifted 50 %',
        'velocity': 'central differences (np.gradient) of the 100 Hz angles',
        'signs': 'angles flexion-positive (kept); moments extensor-positive (negated)',
        'source_units': {'angle': 'deg', 'moment': 'N*m/kg'},
        'mass_note': f'synthetic subject mass {ENSEMBLE_MASS_KG} kg; moments are per kg',
        'notes': ['level walking only', 'one leg of the source, mirrored to both legs'],
    }
    return Trial(subject=subject, condition=condition_label(speed_label, 0.0),
                 speed_mps=speed_label, slope_deg=0.0, mass_kg=ENSEMBLE_MASS_KG, time_s=time_s,
                 angle_rad=angle, velocity_rad_s=velocity, moment_nm_kg=moment,
                 valid=np.ones_like(angle, dtype=bool), metadata=metadata)
