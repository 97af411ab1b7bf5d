"""Reference gait from the Schwartz 2008 normative curves, time-scaled per commanded speed.

Data: ``data/schwartz2008/Schwartz2008.json`` (CC-BY-SA, see its README): five speed classes,
51 points over one gait cycle (0-100 % in 2 % steps, 0 % = right heel strike), mean = midpoint
of the two stored bounds (mean-SD, mean+SD). Sagittal = axis X. Converted at this boundary to the
project convention: angles flexion-positive rad (ankle dorsiflexion-positive), moments
flexion-positive N*m/kg (the JSON stores extensor-positive N*mm/kg: negate and /1000).

Model hip angle: the simulated pelvis and trunk are one rigid, upright segment, so the reference
hip angle is the thigh angle relative to an upright trunk: Schwartz hip flexion minus Schwartz
pelvis (anterior) tilt at the same instant. Trunk pitch reference is 0 (upright).

Speed: each class gets a nominal dimensionless (Froude) speed ``v_hat = v / sqrt(g * L_leg)``
(:data:`CLASS_FROUDE_SPEED`, approximate class centres of Schwartz et al. 2008); curves for a
commanded speed are interpolated linearly between the two neighbouring classes in v_hat (clamped
outside). Cadence: stride length follows the power law of Grieve (step length ~ v^0.42),
``stride_length = 1.36 m * (L_leg / 0.925 m) * (v_hat / 0.398) ** 0.42``, stride period =
stride_length / v. At 1.2 m/s for a 1.745 m body this is 1.36 m and 0.88 strides/s
(106 steps/min); 0.65 m/s -> 0.61 strides/s, 2.0 m/s -> 1.19 strides/s.

Curves are fitted with a periodic Fourier series (:data:`N_HARMONICS`) so that angle and angular
velocity can be evaluated at any phase.

Gait styles (:class:`GaitStyle`): one walker's variation of the reference (hip offset and range,
knee flexion, ankle offset, stride period at the same speed), applied to the fitted curves by
:meth:`ReferenceLibrary.gait`; :class:`GaitStyleRanges` draws them per episode, so that
simulated walkers cover more of the space of real walking than the one normative gait. The
reference moments are not changed.
"""

from __future__ import annotations

from dataclasses import dataclass
import json
import math
import os
from pathlib import Path

import numpy as np

from exo_sim.core.errors import ExoSimError

SPEED_CLASSES = ('VerySlow', 'Slow', 'Free', 'Fast', 'VeryFast')
#: Approximate dimensionless speed of each Schwartz class (v / sqrt(g * leg length)).
CLASS_FROUDE_SPEED = {'VerySlow': 0.19, 'Slow': 0.29, 'Free': 0.398, 'Fast': 0.50,
                      'VeryFast': 0.62}
N_HARMONICS = 8
GRAVITY_MPS2 = 9.81
#: Fraction of the cycle the foot is in stance (heel strike at 0).
STANCE_FRACTION = 0.60
ANGLE_VARIABLES = {'hip_angle': 'HipAngles', 'knee_angle': 'KneeAngles',
                   'ankle_angle': 'AnkleAngles', 'pelvis_tilt': 'PelvisAngles'}
MOMENT_VARIABLES = {'hip_moment': 'HipMoment', 'knee_moment': 'KneeMoment',
                    'ankle_moment': 'AnkleMoment'}


class ReferenceDataError(ExoSimError):
    """The Schwartz 2008 JSON is missing or has an unexpected layout."""


def default_data_path() -> Path:
    """Schwartz2008.json of the repository (EXO_REPO_ROOT, else found upward from this file)."""
    root = os.environ.get('EXO_REPO_ROOT')
    candidates = [Path(root)] if root else []
    candidates += list(Path(__file__).resolve().parents)
    for base in candidates:
        path = base / 'data' / 'schwartz2008' / 'Schwartz2008.json'
        if path.is_file():
            return path
    raise ReferenceDataError('data/schwartz2008/Schwartz2008.json not found above '
                             f'{Path(__file__).resolve()} (set EXO_REPO_ROOT)')


def load_schwartz_means(path: str | os.PathLike | None = None) -> dict[str, dict[str, np.ndarray]]:
    """Mean curves per class: ``{class: {variable: (51,) array}}`` in the FILE's units and signs.

    Variables: the keys of ANGLE_VARIABLES and MOMENT_VARIABLES (sagittal X only).
    :raises ReferenceDataError: file missing or a class/variable/axis absent or not 51 x 3.
    """
    path = Path(path) if path is not None else default_data_path()
    try:
        data = json.loads(path.read_text())['Schwartz2008']
    except (OSError, KeyError, json.JSONDecodeError) as err:
        raise ReferenceDataError(f'{path}: cannot read Schwartz2008 curves ({err})') from err
    out: dict[str, dict[str, np.ndarray]] = {}
    for cls in SPEED_CLASSES:
        out[cls] = {}
        for key, var in {**ANGLE_VARIABLES, **MOMENT_VARIABLES}.items():
            try:
                rows = np.asarray(data[cls][var]['X'], dtype=float)
            except KeyError as err:
                raise ReferenceDataError(f'{path}: missing {cls}/{var}/X') from err
            if rows.shape != (51, 3):
                raise ReferenceDataError(f'{path}: {cls}/{var}/X has shape {rows.shape}, '
                                         'expected (51, 3)')
            out[cls][key] = 0.5 * (rows[:, 1] + rows[:, 2])
    return out


def _fourier_fit(values_51: np.ndarray) -> np.ndarray:
    """Coefficients (2H+1,) of a periodic fit to 51 points over one cycle (last = first)."""
    phase = np.arange(50) / 50.0
    cols = [np.ones(50)]
    for k in range(1, N_HARMONICS + 1):
        cols += [np.cos(2 * np.pi * k * phase), np.sin(2 * np.pi * k * phase)]
    basis = np.stack(cols, axis=1)
    coef, *_ = np.linalg.lstsq(basis, values_51[:50], rcond=None)
    return coef


def _fourier_eval(coef: np.ndarray, phase: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Value and d/dphase (per cycle) of Fourier series ``coef`` (..., 2H+1) at ``phase``."""
    k = np.arange(1, N_HARMONICS + 1)
    arg = 2 * np.pi * np.multiply.outer(phase, k)
    a, b = coef[..., 1::2], coef[..., 2::2]
    value = coef[..., 0] + (a * np.cos(arg) + b * np.sin(arg)).sum(-1)
    deriv = (2 * np.pi * k * (-a * np.sin(arg) + b * np.cos(arg))).sum(-1)
    return value, deriv


def stride_length_m(speed_mps: float, leg_length_m: float) -> float:
    """Stride length (two steps) for a speed and leg length, m (see module docstring)."""
    v_hat = speed_mps / math.sqrt(GRAVITY_MPS2 * leg_length_m)
    return 1.36 * (leg_length_m / 0.925) * (v_hat / 0.398) ** 0.42


@dataclass(frozen=True)
class ReferenceGait:
    """Reference for one commanded speed and body.

    Joint order of the (6,) arrays: :data:`exo_sim.core.sim.model_builder.LEG_JOINTS`
    (hip l, hip r, knee l, knee r, ankle l, ankle r). Phase 0 = right heel strike; the left leg
    runs half a cycle later.

    :param speed_mps: commanded speed.
    :param stride_period_s: duration of one gait cycle.
    :param angle_coef: (3, 2H+1) Fourier coefficients of hip (model), knee, ankle angles, rad.
    :param moment_coef: (3, 2H+1) of hip, knee, ankle moments, flexion-positive N*m/kg.
    """

    speed_mps: float
    stride_period_s: float
    angle_coef: np.ndarray
    moment_coef: np.ndarray

    def joint_targets(self, phase: float) -> tuple[np.ndarray, np.ndarray]:
        """Angles (6,) rad and velocities (6,) rad/s at gait phase ``phase`` (cycles, any real)."""
        phases = np.array([phase + 0.5, phase]) % 1.0  # left, right
        value, dphase = _fourier_eval(self.angle_coef[:, None, :], phases[None, :])
        # value[j, side] -> order hip_l, hip_r, knee_l, knee_r, ankle_l, ankle_r
        return value.reshape(6), dphase.reshape(6) / self.stride_period_s

    def moment_targets(self, phase: float) -> np.ndarray:
        """Return reference moments (4,) hip_l, hip_r, knee_l, knee_r, flexion-positive N*m/kg."""
        phases = np.array([phase + 0.5, phase]) % 1.0  # left, right
        value, _ = _fourier_eval(self.moment_coef[:2, None, :], phases[None, :])
        return value.reshape(4)

    def profiles(self, n_points: int = 51) -> dict[str, np.ndarray]:
        """Right-leg curves over one cycle at ``n_points`` phases (0..1 inclusive).

        Keys: ``phase``, ``hip_angle_rad``, ``knee_angle_rad``, ``ankle_angle_rad``,
        ``hip_moment_nm_kg``, ``knee_moment_nm_kg``, ``ankle_moment_nm_kg``.
        """
        phase = np.linspace(0.0, 1.0, n_points)
        ang, _ = _fourier_eval(self.angle_coef[:, None, :], phase[None, :])
        mom, _ = _fourier_eval(self.moment_coef[:, None, :], phase[None, :])
        out = {'phase': phase}
        for i, name in enumerate(('hip', 'knee', 'ankle')):
            out[f'{name}_angle_rad'] = ang[i]
            out[f'{name}_moment_nm_kg'] = mom[i]
        return out

    def in_stance(self, phase: float) -> np.ndarray:
        """(2,) bool, left and right foot expected in stance at ``phase``."""
        phases = np.array([phase + 0.5, phase]) % 1.0
        return phases < STANCE_FRACTION


@dataclass(frozen=True)
class GaitStyle:
    """A variation of the reference gait; the defaults change nothing.

    :param hip_offset_rad: added to the reference hip angle, rad (flexion positive).
    :param hip_range_scale: the hip curve scaled about its cycle mean (1 = unchanged).
    :param knee_scale: the knee flexion curve scaled about straight (0 rad): stance and swing
        flexion together.
    :param ankle_offset_rad: added to the reference ankle angle, rad (dorsiflexion positive).
    :param stride_period_scale: stride period factor at the same speed (> 1: longer, slower
        strides; < 1: a higher cadence).
    """

    hip_offset_rad: float = 0.0
    hip_range_scale: float = 1.0
    knee_scale: float = 1.0
    ankle_offset_rad: float = 0.0
    stride_period_scale: float = 1.0

    def __post_init__(self) -> None:
        for name in ('hip_range_scale', 'knee_scale', 'stride_period_scale'):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.5 <= value <= 2.0):
                raise ReferenceDataError(f'gait style {name} must lie in [0.5, 2], got {value}')
        for name in ('hip_offset_rad', 'ankle_offset_rad'):
            value = getattr(self, name)
            if not (math.isfinite(value) and abs(value) <= 0.5):
                raise ReferenceDataError(f'gait style {name} must lie in [-0.5, 0.5] rad, got '
                                         f'{value}')

    def apply(self, angle_coef: np.ndarray, stride_period_s: float
              ) -> tuple[np.ndarray, float]:
        """Styled (3, 2H+1) hip/knee/ankle Fourier coefficients (rad) and stride period (s)."""
        coef = np.array(angle_coef, dtype=float)
        coef[0, 1:] *= self.hip_range_scale
        coef[0, 0] += self.hip_offset_rad
        coef[1] *= self.knee_scale
        coef[2, 0] += self.ankle_offset_rad
        return coef, stride_period_s * self.stride_period_scale


@dataclass(frozen=True)
class GaitStyleRanges:
    """Uniform ranges of the :class:`GaitStyle` fields, (low, high) each, same units."""

    hip_offset_rad: tuple[float, float] = (0.0, 0.0)
    hip_range_scale: tuple[float, float] = (1.0, 1.0)
    knee_scale: tuple[float, float] = (1.0, 1.0)
    ankle_offset_rad: tuple[float, float] = (0.0, 0.0)
    stride_period_scale: tuple[float, float] = (1.0, 1.0)

    def __post_init__(self) -> None:
        for name, (lo, hi) in self.items():
            if not lo <= hi:
                raise ReferenceDataError(f'gait style range {name} must have low <= high, got '
                                         f'({lo}, {hi})')
        GaitStyle(**{name: lo for name, (lo, _) in self.items()})
        GaitStyle(**{name: hi for name, (_, hi) in self.items()})

    def items(self) -> list[tuple[str, tuple[float, float]]]:
        """(field name, (low, high)) in the order of :class:`GaitStyle`'s fields."""
        return [(name, tuple(getattr(self, name))) for name in GaitStyle.__dataclass_fields__]

    def draw(self, rng: np.random.Generator) -> GaitStyle:
        """One style, each field uniform in its range (rounded to 4 decimals)."""
        return GaitStyle(**{name: round(float(rng.uniform(lo, hi)), 4)
                            for name, (lo, hi) in self.items()})


#: The walker variations the project trains with (``exo-sim train-hcn --gait-styles``,
#: ``exo-sim train-ecn --gait-styles``): hip offset +/- 0.1 rad and range x0.85-1.15, knee
#: x0.9-1.25, ankle offset +/- 0.08 rad, stride period x0.9-1.1. Within them the human policy
#: of 21.4 M steps walks 15 s without a fall at 0.8, 1.2 and 1.8 m/s (a knee scale of 0.8 made
#: it fall at 0.8-1.2 m/s).
STYLE_RANGES = GaitStyleRanges(hip_offset_rad=(-0.1, 0.1), hip_range_scale=(0.85, 1.15),
                               knee_scale=(0.9, 1.25), ankle_offset_rad=(-0.08, 0.08),
                               stride_period_scale=(0.9, 1.1))


class ReferenceLibrary:
    """Loads the file once and builds :class:`ReferenceGait` per speed and leg length."""

    def __init__(self, path: str | os.PathLike | None = None) -> None:
        means = load_schwartz_means(path)
        self._speeds = np.array([CLASS_FROUDE_SPEED[c] for c in SPEED_CLASSES])
        ang, mom = [], []
        for cls in SPEED_CLASSES:
            m = means[cls]
            hip_model = m['hip_angle'] - m['pelvis_tilt']
            ang.append(np.deg2rad(np.stack([hip_model, m['knee_angle'], m['ankle_angle']])))
            mom.append(-np.stack([m['hip_moment'], m['knee_moment'], m['ankle_moment']])
                       / 1000.0)
        fit = np.vectorize(_fourier_fit, signature='(n)->(k)')
        self._angle_coef = fit(np.stack(ang))   # (5 classes, 3, 2H+1)
        self._moment_coef = fit(np.stack(mom))

    def gait(self, speed_mps: float, leg_length_m: float,
             style: GaitStyle | None = None) -> ReferenceGait:
        """Build the reference for a commanded speed (> 0), leg length (m) and gait style."""
        if not speed_mps > 0.0:
            raise ReferenceDataError(f'speed must be > 0 m/s, got {speed_mps}')
        v_hat = speed_mps / math.sqrt(GRAVITY_MPS2 * leg_length_m)
        x = float(np.clip(v_hat, self._speeds[0], self._speeds[-1]))
        i = int(np.clip(np.searchsorted(self._speeds, x) - 1, 0, len(self._speeds) - 2))
        w = (x - self._speeds[i]) / (self._speeds[i + 1] - self._speeds[i])
        angle = (1 - w) * self._angle_coef[i] + w * self._angle_coef[i + 1]
        moment = (1 - w) * self._moment_coef[i] + w * self._moment_coef[i + 1]
        period = stride_length_m(speed_mps, leg_length_m) / speed_mps
        if style is not None:  # the default style changes no value (x 1.0, + 0.0)
            angle, period = style.apply(angle, period)
        return ReferenceGait(speed_mps=speed_mps, stride_period_s=period,
                             angle_coef=angle, moment_coef=moment)
