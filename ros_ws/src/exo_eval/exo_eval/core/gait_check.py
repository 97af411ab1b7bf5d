"""The simulator-first check: a simulated walk's mean moments against an adult ensemble table.

Reads the ``profiles`` of an ``exo-sim walk`` ``summary.json`` (mean curves over the strides of
the RIGHT leg, 0 % = right heel strike from the ground reaction force, N*m/kg and rad,
flexion-positive; the left-leg curves there are on the right leg's clock, so they are not used)
and an ensemble table (:mod:`exo_eval.core.ensemble_table`, one leg, 0 % = heel strike),
resamples the walk onto the table's percentages and reports per joint:

- ``r_moment``, ``r_angle``: Pearson r of the mean curves over the stride;
- ``peak_ratio``: simulated / table value of the flexion peak (max) and of the extension peak
  (min) of the moment (1.0 = equal; the transfer target is within 0.75-1.25);
- the curves themselves, for the figure.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exo_eval.core.ensemble_table import EnsembleTable, JOINTS
from exo_eval.core.errors import InputFileError

#: Transfer targets of the simulator (docs/validation.md).
R_TARGET = 0.9
PEAK_TOLERANCE = 0.25


@dataclass(frozen=True)
class JointCheck:
    """Comparison of one joint (module docstring); curves on the table's phase, (P,)."""

    joint: str
    r_moment: float
    r_angle: float
    peak_ratio: dict[str, float]
    sim_moment_nm_kg: np.ndarray
    table_moment_nm_kg: np.ndarray

    @property
    def meets_target(self) -> bool:
        """Whether r >= R_TARGET and both peaks are within PEAK_TOLERANCE."""
        return self.r_moment >= R_TARGET and all(
            abs(v - 1.0) <= PEAK_TOLERANCE for v in self.peak_ratio.values())


def read_walk_profiles(path: str | Path) -> tuple[np.ndarray, dict[str, np.ndarray], dict]:
    """``(phase (P,) in [0, 1], {<joint>_<side>_<quantity>: (P,)}, summary)`` of a walk.

    :raises InputFileError: unreadable JSON or no profiles (e.g. a walk without strides).
    """
    path = Path(path)
    try:
        summary = json.loads(path.read_text(encoding='utf8'))
        prof = summary['profiles']
        phase = np.asarray(prof['phase_pct'], dtype=float) / 100.0
        curves = {k: np.asarray(v, dtype=float) for k, v in prof.items() if k != 'phase_pct'}
    except OSError as exc:
        raise InputFileError(path, f'cannot read ({exc.strerror})') from None
    except (ValueError, KeyError, TypeError) as exc:
        raise InputFileError(path, f'not an exo-sim walk summary with profiles ({exc})',
                             column='profiles') from None
    if phase.size < 3:
        raise InputFileError(path, 'the walk has no stride profile (fell, or too short?)',
                             column='profiles.phase_pct', expected='>= 3 points',
                             found=int(phase.size))
    return phase, curves, summary


def _r(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.corrcoef(a, b)[0, 1])


def compare(phase: np.ndarray, curves: dict[str, np.ndarray], table: EnsembleTable
            ) -> list[JointCheck]:
    """Compare the walk's right-leg mean curves with the table, hip and knee (module docstring).

    :raises InputFileError: a profile the comparison needs is missing from the walk.
    """
    out = []
    for joint in JOINTS:
        sims = {}
        for quantity in ('bio_moment_nm_kg', 'angle_rad'):
            key = f'{joint}_r_{quantity}'
            if key not in curves:
                raise InputFileError('summary.json', 'missing profile', column=key)
            sims[quantity] = np.interp(table.phase, phase, curves[key])
        sim_m, tab_m = sims['bio_moment_nm_kg'], table.moment_nm_kg[joint]
        ratio = {'flexion_peak': float(sim_m.max() / tab_m.max()),
                 'extension_peak': float(sim_m.min() / tab_m.min())}
        r_angle = _r(sims['angle_rad'], table.angle_rad[joint])
        out.append(JointCheck(joint, _r(sim_m, tab_m), r_angle, ratio, sim_m, tab_m))
    return out


def checks_to_json(checks: list[JointCheck], *, walk: str, table: str) -> dict:
    """JSON-ready result (curves rounded to 6 decimals)."""
    return {'walk': walk, 'table': table, 'r_target': R_TARGET,
            'peak_tolerance': PEAK_TOLERANCE,
            'joints': {c.joint: {'r_moment': round(c.r_moment, 4),
                                 'r_angle': round(c.r_angle, 4),
                                 'peak_ratio': {k: round(v, 4) for k, v in c.peak_ratio.items()},
                                 'meets_target': c.meets_target,
                                 'sim_moment_nm_kg': np.round(c.sim_moment_nm_kg, 6).tolist(),
                                 'table_moment_nm_kg': np.round(c.table_moment_nm_kg,
                                                                6).tolist()}
                       for c in checks}}


def draw(checks: list[JointCheck], phase: np.ndarray, path: Path, title: str) -> Path:
    """Figure: simulated vs table mean moment per joint over the stride (PNG)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(checks), figsize=(5 * len(checks), 3.6))
    for ax, c in zip(np.atleast_1d(axes), checks):
        ax.plot(100 * phase, c.table_moment_nm_kg, 'k-', label='adult table')
        ax.plot(100 * phase, c.sim_moment_nm_kg, 'C3-', label='simulated human')
        ax.axhline(0, color='0.8', lw=0.8)
        ax.set_title(f'{c.joint}: r = {c.r_moment:.2f}')
        ax.set_xlabel('stride (% from heel strike)')
        ax.set_ylabel('moment, N*m/kg (flexion +)')
        ax.legend(fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
