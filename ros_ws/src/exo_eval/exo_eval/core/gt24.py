"""Reader of the GT24 "Parsed" release (Molinaro et al. 2024) into :class:`Trial` objects.

Layout (docs/GT24_FORMAT.md):
``<root>/[Parsed[/Phase<N>]|Phase1And2_Parsed/]BT##/<trial>/BT##_<trial>_<type>.csv``, 200 Hz,
``time`` in session seconds (not starting at 0). Per trial:

- angles from ``angle_filt`` (deg; ``hip_flexion_s`` flexion-positive, ``knee_angle_s``
  NEGATIVE in flexion);
- biological moments from ``moment_filt_bio`` (N*m/kg; ``knee_angle_s_moment`` positive in
  EXTENSION), falling back to ``moment_filt`` (total human + exo moment) with a note in the
  metadata when the trial has no ``_bio`` file.

Conversion at this boundary: time made 0-based and resampled 200 -> 100 Hz (exact decimation
for aligned grids, never interpolated across NaN), deg -> rad, knee angle and knee moment
negated (hip unchanged) so that everything is flexion-positive, velocities by central
differences (``np.gradient``) of the 100 Hz angles, NaN runs masked per leg and joint.
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from exo_controller.core.features import JOINT_NAMES, SAMPLE_RATE_HZ
from exo_eval.core.errors import InputFileError
from exo_eval.core.resample import nan_runs, resample_linear, uniform_grid
from exo_eval.core.trial import condition_label, LEVEL_SPEEDS_MPS, RAMP_SLOPES_DEG, Trial

#: Sampling rate of the Parsed release.
GT24_RATE_HZ = 200.0
#: Phase 1 subjects in the release (BT04 and BT05 are not in it).
PHASE1_SUBJECTS: tuple[str, ...] = ('BT01', 'BT02', 'BT03', 'BT06', 'BT07', 'BT08', 'BT09',
                                    'BT10', 'BT11', 'BT12')
#: The paper's 9 evaluation subjects: Phase 1 without BT01.
DEFAULT_SUBJECTS: tuple[str, ...] = PHASE1_SUBJECTS[1:]
#: Subject masses in kg (docs/GT24_FORMAT.md): (without exo, with exo).
SUBJECT_MASSES_KG: dict[str, tuple[float, float]] = {
    'BT01': (80.59, 87.02), 'BT02': (72.24, 79.09), 'BT03': (95.29, 101.52),
    'BT06': (79.33, 85.78), 'BT07': (64.49, 70.61), 'BT08': (69.13, 75.67),
    'BT09': (82.31, 88.97), 'BT10': (93.45, 100.11), 'BT11': (50.39, 56.98),
    'BT12': (78.15, 84.62),
}
#: Which mass :func:`subject_mass_kg` returns by default: body mass without the exo, the
#: usual normaliser of per-kg joint moments (the release does not say which one it used).
DEFAULT_MASS_SOURCE = 'without_exo'
#: Trial folder names (both index-field variants: BT01 ``normal_walk_3_1-2_off``, BT02
#: ``normal_walk_1_2_1-2_off``).
TRIAL_RE = re.compile(r'^(normal_walk|incline_walk)(?:_\d+){1,2}_'
                      r'(0-6|1-2|1-8|2-0|2-5|up5|up10|down5|down10)_(off|on)$')
SUBJECT_RE = re.compile(r'^BT\d\d$')
#: Folders below ``--root`` that may hold the subject folders, in search order.
ROOT_LAYOUTS: tuple[str, ...] = ('Parsed', 'Phase1And2_Parsed', '.')
#: Dataset column of each project joint, and the factor to the flexion-positive convention.
ANGLE_COLUMNS: dict[str, tuple[str, float]] = {
    'hip_flexion_l': ('hip_flexion_l', 1.0), 'hip_flexion_r': ('hip_flexion_r', 1.0),
    'knee_flexion_l': ('knee_angle_l', -1.0), 'knee_flexion_r': ('knee_angle_r', -1.0),
}
MOMENT_COLUMNS: dict[str, tuple[str, float]] = {
    joint: (col + '_moment', sign) for joint, (col, sign) in ANGLE_COLUMNS.items()
}
SIGN_NOTE = ('GT24 hip_flexion angle/moment kept (flexion-positive); knee_angle (negative in '
             'flexion) and knee_angle_moment (positive in extension) negated')


def subject_mass_kg(subject: str, source: str = DEFAULT_MASS_SOURCE) -> float:
    """Mass of a GT24 subject in kg; ``source`` is ``without_exo`` or ``with_exo``.

    :raises KeyError: unknown subject. :raises ValueError: unknown source.
    """
    if source not in ('without_exo', 'with_exo'):
        raise ValueError(f"mass source must be 'without_exo' or 'with_exo', not {source!r}")
    return SUBJECT_MASSES_KG[subject][0 if source == 'without_exo' else 1]


@dataclass(frozen=True)
class TrialName:
    """A parsed trial folder name, e.g. ``normal_walk_1_2_1-2_off``."""

    folder: str
    task: str
    token: str
    powered: bool

    @property
    def speed_mps(self) -> float | None:
        """Treadmill speed for level tokens, None for ramps."""
        return LEVEL_SPEEDS_MPS.get(self.token)

    @property
    def slope_deg(self) -> float:
        """Slope in deg, + uphill, 0 for level tokens."""
        return RAMP_SLOPES_DEG.get(self.token, 0.0)

    @property
    def condition(self) -> str:
        """Contract condition label (``level_1.2``, ``incline_5``, ...)."""
        return condition_label(self.speed_mps, self.slope_deg)


def parse_trial_name(folder: str) -> TrialName | None:
    """Parse a trial folder name; None for anything that is not a walking/ramp trial."""
    match = TRIAL_RE.match(folder)
    if match is None:
        return None
    return TrialName(folder, match.group(1), match.group(2), match.group(3) == 'on')


def parse_conditions(spec: str | None) -> set[str] | None:
    """Condition filter from ``1-2,up5,level_1.8,decline_10`` (tokens or labels); None = all.

    :raises ValueError: an unknown token or label.
    """
    if not spec:
        return None
    all_tokens = list(LEVEL_SPEEDS_MPS) + list(RAMP_SLOPES_DEG)
    by_label = {condition_label(LEVEL_SPEEDS_MPS.get(t), RAMP_SLOPES_DEG.get(t, 0.0)): t
                for t in all_tokens}
    out = set()
    for item in (s.strip() for s in spec.split(',')):
        if not item:
            continue
        if item in by_label:
            out.add(item)
        elif item in all_tokens:
            out.add(next(lbl for lbl, t in by_label.items() if t == item))
        else:
            raise ValueError(f'unknown condition {item!r}; use tokens {all_tokens} or labels '
                             f'{sorted(by_label)}')
    return out


def subject_bases(root: Path) -> list[Path]:
    """Folders that may hold ``BT##`` folders, in search order.

    ``<root>/Parsed``, its phase folders ``<root>/Parsed/<Phase...>`` (the layout of the
    dataset's own loaders, e.g. ``Parsed/Phase1/BT02``), ``<root>/Phase1And2_Parsed``, ``<root>``.
    """
    bases = []
    for layout in ROOT_LAYOUTS:
        base = root if layout == '.' else root / layout
        bases.append(base)
        if layout == 'Parsed' and base.is_dir():
            bases.extend(sorted(p for p in base.iterdir()
                                if p.is_dir() and p.name.lower().startswith('phase')))
    return bases


def find_subject_dir(root: Path, subject: str) -> Path | None:
    """Return the first ``<base>/<subject>`` folder of :func:`subject_bases`, or None."""
    for base in subject_bases(root):
        candidate = base / subject
        if candidate.is_dir():
            return candidate
    return None


def list_subjects(root: Path) -> list[str]:
    """All ``BT##`` folders found in any of the accepted layouts below ``root``."""
    found = set()
    for base in subject_bases(root):
        if base.is_dir():
            found.update(p.name for p in base.iterdir() if p.is_dir() and SUBJECT_RE.match(p.name))
    return sorted(found)


def read_csv_columns(path: Path, columns: list[str]) -> dict[str, np.ndarray]:
    """Read the named float columns of a comma-separated file with a header row.

    Empty fields and ``NaN`` become NaN.

    :raises InputFileError: empty file, missing column (named), ragged or non-numeric rows.
    """
    try:
        with path.open(newline='', encoding='utf8') as fh:
            reader = csv.reader(fh)
            header = next(reader, None)
            if header is None:
                raise InputFileError(path, 'empty file (no header row)')
            header = [h.strip() for h in header]
            index = {}
            for col in columns:
                if col not in header:
                    raise InputFileError(path, 'missing column', column=col,
                                         expected='present', found=header[:8] + (
                                             ['...'] if len(header) > 8 else []))
                index[col] = header.index(col)
            rows = []
            for lineno, row in enumerate(reader, start=2):
                if not row:
                    continue
                if len(row) != len(header):
                    raise InputFileError(path, f'row {lineno} has {len(row)} fields, header '
                                               f'has {len(header)} (truncated file?)')
                rows.append([row[i] for i in index.values()])
    except OSError as exc:
        raise InputFileError(path, f'cannot read ({exc.strerror})') from None
    except UnicodeDecodeError:
        raise InputFileError(path, 'not a text CSV file') from None
    if not rows:
        raise InputFileError(path, 'no data rows', column=columns[0])
    out = {}
    for k, col in enumerate(columns):
        raw = [r[k].strip() for r in rows]
        try:
            out[col] = np.array([float(x) if x else np.nan for x in raw], dtype=float)
        except ValueError:
            bad = next(x for x in raw if not _is_float(x))
            raise InputFileError(path, 'non-numeric value', column=col, expected='a number',
                                 found=bad) from None
    return out


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return bool(not text)
    return True


def check_time_column(path: Path, time_s: np.ndarray, rate_hz: float = GT24_RATE_HZ) -> None:
    """Require a finite, uniform time column at ``rate_hz`` (tolerance 10 % of a period).

    :raises InputFileError: naming the file and the ``time`` column.
    """
    if len(time_s) < 2 or not np.all(np.isfinite(time_s)):
        raise InputFileError(path, 'time column needs >= 2 finite samples', column='time')
    dt = np.diff(time_s)
    period = 1.0 / rate_hz
    if np.any(np.abs(dt - period) > 0.1 * period):
        worst = float(dt[np.argmax(np.abs(dt - period))])
        raise InputFileError(path, 'time column is not uniformly sampled', column='time',
                             expected=f'dt = {period} s ({rate_hz:g} Hz)', found=f'dt = {worst} s')


def read_angle_file(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read an ``angle_filt`` file: ``(time_s (N,), angle_deg (N, 4))``.

    Time is as stored (session time); angles in JOINT_NAMES order, converted to
    flexion-positive (knee_angle negated), still in deg and at the file's rate.

    :raises InputFileError: see :func:`read_csv_columns`.
    """
    cols = read_csv_columns(path, ['time'] + [c for c, _ in ANGLE_COLUMNS.values()])
    return cols['time'], np.column_stack([cols[c] * s for c, s in ANGLE_COLUMNS.values()])


def read_moment_file(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a ``moment_filt(_bio)`` (or Complete-format ``Joint_Moments_Filt``) file.

    :returns: ``(time_s (N,), moment_nm_kg (N, 4))`` in JOINT_NAMES order, flexion-positive
        (knee_angle_moment negated), N*m/kg, at the file's rate; NaN kept.
    :raises InputFileError: see :func:`read_csv_columns`.
    """
    cols = read_csv_columns(path, ['time'] + [c for c, _ in MOMENT_COLUMNS.values()])
    return cols['time'], np.column_stack([cols[c] * s for c, s in MOMENT_COLUMNS.values()])


def trial_files(trial_dir: Path, subject: str) -> dict[str, Path]:
    """Paths of the files of one trial folder, keyed by type (only those that exist)."""
    out = {}
    for kind in ('angle_filt', 'moment_filt_bio', 'moment_filt'):
        p = trial_dir / f'{subject}_{trial_dir.name}_{kind}.csv'
        if p.is_file():
            out[kind] = p
    return out


def _mask_runs_s(valid: np.ndarray) -> dict[str, list[list[float]]]:
    out = {}
    for j, name in enumerate(JOINT_NAMES):
        runs = nan_runs(~valid[:, j])
        if runs:
            out[name] = [[a / SAMPLE_RATE_HZ, b / SAMPLE_RATE_HZ] for a, b in runs]
    return out


def read_gt24_trial(trial_dir: Path, subject: str | None = None,
                    mass_source: str = DEFAULT_MASS_SOURCE) -> Trial:
    """Convert one Parsed trial folder (``BT##/<trial>``) into a 100 Hz :class:`Trial`.

    A sample is valid for a joint when its moment, angle and velocity are finite; invalid
    samples carry NaN moments. The metadata lists source files, the moment file type used,
    units, signs, the mass source, the session-time offset and the masked runs in s.

    :raises InputFileError: unparseable folder name, missing angle or moment file, missing
        column, non-uniform or mismatched ``time`` columns, empty files.
    """
    trial_dir = Path(trial_dir)
    subject = subject or trial_dir.parent.name
    name = parse_trial_name(trial_dir.name)
    if name is None:
        raise InputFileError(trial_dir, 'not a walking trial folder name',
                             expected=TRIAL_RE.pattern, found=trial_dir.name)
    files = trial_files(trial_dir, subject)
    if 'angle_filt' not in files:
        raise InputFileError(trial_dir / f'{subject}_{trial_dir.name}_angle_filt.csv',
                             'missing angle file')
    moment_kind = 'moment_filt_bio' if 'moment_filt_bio' in files else 'moment_filt'
    if moment_kind not in files:
        raise InputFileError(trial_dir / f'{subject}_{trial_dir.name}_moment_filt_bio.csv',
                             'missing moment file (neither moment_filt_bio nor moment_filt)')
    ang_time, angle_deg = read_angle_file(files['angle_filt'])
    mom_time, moment = read_moment_file(files[moment_kind])
    check_time_column(files['angle_filt'], ang_time)
    if len(ang_time) != len(mom_time) or not np.allclose(ang_time, mom_time, atol=1e-6, rtol=0):
        raise InputFileError(files[moment_kind], 'time column differs from the angle file',
                             column='time',
                             expected=f'{len(ang_time)} rows, {ang_time[0]}-{ang_time[-1]} s '
                                      f"({files['angle_filt'].name})",
                             found=f'{len(mom_time)} rows, {mom_time[0]}-{mom_time[-1]} s')
    t0 = float(ang_time[0])
    src_t = ang_time - t0
    grid = uniform_grid(0.0, float(src_t[-1]))
    angle_rad = np.deg2rad(resample_linear(src_t, angle_deg, grid))
    moment_100 = resample_linear(src_t, moment, grid)
    velocity = np.gradient(angle_rad, 1.0 / SAMPLE_RATE_HZ, axis=0)
    valid = np.isfinite(moment_100) & np.isfinite(angle_rad) & np.isfinite(velocity)
    moment_100 = np.where(valid, moment_100, np.nan)
    mass = subject_mass_kg(subject, mass_source) if subject in SUBJECT_MASSES_KG else None
    if mass is None:
        raise InputFileError(trial_dir.parent, 'no mass known for this subject', column='subject',
                             expected=sorted(SUBJECT_MASSES_KG), found=subject)
    notes = []
    if moment_kind == 'moment_filt':
        notes.append('no moment_filt_bio file: moments are moment_filt (total human + exo '
                     'moment), not biological moments')
    metadata = {
        'source': 'GT24 (Molinaro et al. 2024, Nature 635:337-344), DOI 10.35090/gatech/75759',
        'source_release': 'Parsed',
        'source_trial': trial_dir.name,
        'source_files': {'angle': files['angle_filt'].name, 'moment': files[moment_kind].name},
        'moment_source': moment_kind,
        'session_time_offset_s': t0,
        'source_rate_hz': GT24_RATE_HZ,
        'resampling': '200 -> 100 Hz linear (aligned grid: every second row), no interpolation '
                      'across NaN',
        'velocity': 'central differences (np.gradient) of the 100 Hz angles',
        'mass_source': mass_source,
        'mass_note': 'GT24 moments are already per kg; mass_kg is the subject mass '
                     f'{mass_source.replace("_", " ")} (docs/GT24_FORMAT.md table)',
        'signs': SIGN_NOTE,
        'source_units': {'angle': 'deg', 'moment': 'N*m/kg'},
        'masked_runs_s': _mask_runs_s(valid),
        'masked_fraction': {n: float(np.mean(~valid[:, j])) for j, n in enumerate(JOINT_NAMES)},
        'notes': notes,
    }
    return Trial(subject=subject, condition=name.condition, speed_mps=name.speed_mps,
                 slope_deg=name.slope_deg, mass_kg=mass, time_s=grid, angle_rad=angle_rad,
                 velocity_rad_s=velocity, moment_nm_kg=moment_100, valid=valid,
                 metadata=metadata)


@dataclass
class PlannedTrial:
    """A trial folder selected for conversion, with its output bag name."""

    subject: str
    name: TrialName
    trial_dir: Path

    @property
    def bag_name(self) -> str:
        """``<subject>_<condition>``, e.g. ``BT02_level_1.2``."""
        return f'{self.subject}_{self.name.condition}'


@dataclass
class ConversionPlan:
    """What :func:`plan_conversion` found: trials to convert and (folder, reason) skips."""

    trials: list[PlannedTrial] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)


def plan_conversion(root: Path, subjects: list[str] | None = None,
                    conditions: set[str] | None = None) -> ConversionPlan:
    """Select the trials to convert: ``_off`` walking/ramp trials, one per subject x condition.

    Skipped, with a reason: missing subject folders, ``shuffle``/``skip`` trials, other
    tasks, powered ``_on`` trials, unselected conditions, and further trials of a subject x
    condition already planned (the first in sorted folder order is kept).

    :raises InputFileError: ``root`` is not a folder or holds no ``BT##`` folder in any
        accepted layout.
    """
    root = Path(root)
    if not root.is_dir():
        raise InputFileError(root, 'GT24 root is not a folder')
    if not list_subjects(root):
        raise InputFileError(root, 'no BT## subject folders found (expected <root>/Parsed/BT##, '
                                   '<root>/Parsed/Phase<N>/BT##, <root>/Phase1And2_Parsed/BT## '
                                   'or <root>/BT##)')
    plan = ConversionPlan()
    for subject in subjects or list(DEFAULT_SUBJECTS):
        sdir = find_subject_dir(root, subject)
        if sdir is None:
            plan.skipped.append((subject, 'subject folder not found'))
            continue
        if subject not in SUBJECT_MASSES_KG:
            plan.skipped.append((subject, 'no mass known for this subject (Phase 1 only)'))
            continue
        seen: dict[str, str] = {}
        for tdir in sorted(p for p in sdir.iterdir() if p.is_dir()):
            label = f'{subject}/{tdir.name}'
            if 'shuffle' in tdir.name or 'skip' in tdir.name:
                plan.skipped.append((label, 'shuffle/skip trial'))
                continue
            name = parse_trial_name(tdir.name)
            if name is None:
                plan.skipped.append((label, 'not a treadmill walking or ramp trial'))
                continue
            if name.powered:
                plan.skipped.append((label, 'powered exo (_on); the paper uses _off'))
                continue
            if conditions is not None and name.condition not in conditions:
                plan.skipped.append((label, 'condition not selected'))
                continue
            if name.condition in seen:
                plan.skipped.append((label, f'duplicate {name.condition}, kept '
                                            f'{seen[name.condition]}'))
                continue
            files = trial_files(tdir, subject)
            if 'angle_filt' not in files:
                plan.skipped.append((label, f'no {subject}_{tdir.name}_angle_filt.csv'))
                continue
            if 'moment_filt_bio' not in files and 'moment_filt' not in files:
                plan.skipped.append((label, 'no moment_filt_bio or moment_filt file'))
                continue
            seen[name.condition] = tdir.name
            plan.trials.append(PlannedTrial(subject, name, tdir))
    return plan
