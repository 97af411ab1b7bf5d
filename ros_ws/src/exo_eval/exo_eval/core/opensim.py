"""Reader of OpenSim inverse-kinematics (.mot) and inverse-dynamics (.sto) results.

File format: a header ending with a line ``endheader``, then one line of tab-separated column
names starting with ``time``, then whitespace-separated numbers. Angle units of the kinematics
file (``angle_units``): ``auto`` takes the ``inDegrees=yes|no`` header line; a file without it but
with an old SIMM motion header (``# SIMM Motion File Header`` or its ``datacolumns`` /
``datarows`` / ``range`` lines) holds degrees, as SIMM motion files always did; any other file
without ``inDegrees`` is refused unless ``deg`` or ``rad`` is given.

Time spans (``time_span``): ``match`` (default) refuses IK and ID files whose spans differ by more
than one sample period of the coarser file (a mismatched pair); ``overlap`` converts the span
both cover (e.g. an ID run on part of the IK motion) and records the trimmed seconds. Both
files may have any sampling rate; they are resampled (linearly, never across NaN) onto a common
100 Hz grid over the time span both cover.

Columns used: IK ``hip_flexion_l/r``, ``knee_angle_l/r``; ID ``hip_flexion_l/r_moment``,
``knee_angle_l/r_moment`` in N*m, divided by the subject mass -> N*m/kg.

Knee sign: ``knee_angle`` is NEGATIVE in flexion in gait2392/gait2354 and the GT24 model, but
POSITIVE in flexion in Rajagopal 2015 (range 0..120 deg). ID moments are positive in the
direction of their coordinate, so one factor (-1 or +1) converts both knee angle and knee
moment to the project's flexion-positive convention. ``knee_flexion_sign='auto'`` (default)
takes the sign of the knee angle's largest excursion (walking flexes the knee by 60-70 deg
and hyperextends it by a few deg at most); the decision is stored in the trial metadata.
Hip flexion is flexion-positive in all these models and kept.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from exo_controller.core.features import JOINT_NAMES, SAMPLE_RATE_HZ
from exo_eval.core.errors import InputFileError
from exo_eval.core.resample import resample_linear, uniform_grid
from exo_eval.core.trial import condition_label, LEVEL_SPEEDS_MPS, parse_condition, Trial

#: IK column of each project joint and whether it is a knee (sign may flip).
IK_COLUMNS: dict[str, str] = {'hip_flexion_l': 'hip_flexion_l', 'hip_flexion_r': 'hip_flexion_r',
                              'knee_flexion_l': 'knee_angle_l', 'knee_flexion_r': 'knee_angle_r'}
ID_COLUMNS: dict[str, str] = {j: c + '_moment' for j, c in IK_COLUMNS.items()}
KNEE_SIGNS = ('auto', 'negative', 'positive')
ANGLE_UNITS = ('auto', 'deg', 'rad')
TIME_SPANS = ('match', 'overlap')
#: Header keys written by SIMM motion files (always in degrees).
SIMM_HEADER_KEYS = ('datacolumns', 'datarows', 'range')


@dataclass
class StorageTable:
    """A parsed .mot/.sto file.

    :param path: the file.
    :param header: ``key=value`` header lines, keys lower-cased (e.g. ``indegrees``).
    :param columns: column names, ``time`` first.
    :param data: (N, len(columns)) float array.
    """

    path: Path
    header: dict[str, str]
    columns: list[str]
    data: np.ndarray
    simm_header: bool = False

    def column(self, name: str) -> np.ndarray:
        """One column by name.

        :raises InputFileError: missing column.
        """
        if name not in self.columns:
            raise InputFileError(self.path, 'missing column', column=name, expected='present',
                                 found=self.columns[:10] + (['...'] if len(self.columns) > 10
                                                            else []))
        return self.data[:, self.columns.index(name)]

    @property
    def in_degrees(self) -> bool | None:
        """The ``inDegrees`` header as bool, None when absent.

        :raises InputFileError: a value other than yes/no.
        """
        value = self.header.get('indegrees')
        if value is None:
            return None
        if value.lower() not in ('yes', 'no'):
            raise InputFileError(self.path, 'invalid header value', column='inDegrees',
                                 expected='yes or no', found=value)
        return value.lower() == 'yes'


def read_storage(path: str | Path) -> StorageTable:
    """Parse an OpenSim .mot/.sto file.

    :raises InputFileError: unreadable or empty file, no ``endheader``, no ``time`` column,
        ragged or non-numeric rows, no data rows, time not strictly increasing.
    """
    path = Path(path)
    try:
        lines = path.read_text(encoding='utf8').splitlines()
    except OSError as exc:
        raise InputFileError(path, f'cannot read ({exc.strerror})') from None
    except UnicodeDecodeError:
        raise InputFileError(path, 'not a text file') from None
    if not any(line.strip() for line in lines):
        raise InputFileError(path, 'empty file')
    try:
        end = next(i for i, line in enumerate(lines) if line.strip().lower() == 'endheader')
    except StopIteration:
        raise InputFileError(path, "no 'endheader' line: not an OpenSim storage file") from None
    header = {}
    simm = False
    for line in lines[:end]:
        if '=' in line:
            key, _, value = line.partition('=')
            header[key.strip().lower()] = value.strip()
        else:
            words = line.strip().lower().split()
            simm |= 'simm motion file header' in line.lower() or \
                bool(words and words[0] in SIMM_HEADER_KEYS)
    body = [line for line in lines[end + 1:] if line.strip()]
    if not body:
        raise InputFileError(path, 'no column header after endheader', column='time')
    columns = [c.strip() for c in body[0].split('\t')] if '\t' in body[0] else body[0].split()
    if columns[0] != 'time':
        raise InputFileError(path, 'first column must be time', column='time',
                             expected='time', found=columns[0])
    rows = []
    for lineno, line in enumerate(body[1:], start=end + 3):
        fields = line.split()
        if len(fields) != len(columns):
            raise InputFileError(path, f'line {lineno} has {len(fields)} values, header has '
                                       f'{len(columns)} columns (truncated file?)')
        try:
            rows.append([float(x) for x in fields])
        except ValueError:
            raise InputFileError(path, f'line {lineno} holds a non-numeric value') from None
    if len(rows) < 2:
        raise InputFileError(path, 'needs at least 2 data rows', column='time',
                             expected='>= 2 rows', found=len(rows))
    data = np.array(rows, dtype=float)
    if np.any(~np.isfinite(data[:, 0])) or np.any(np.diff(data[:, 0]) <= 0):
        raise InputFileError(path, 'time is not strictly increasing', column='time')
    return StorageTable(path, header, columns, data, simm_header=simm)


def detect_knee_flexion_sign(knee_angle: np.ndarray) -> str:
    """``negative`` when the knee angle's largest excursion is negative, else ``positive``."""
    finite = knee_angle[np.isfinite(knee_angle)]
    if finite.size == 0:
        return 'negative'
    return 'negative' if abs(finite.min()) > abs(finite.max()) else 'positive'


def _angle_units(ik: StorageTable, option: str) -> tuple[bool, str]:
    """(angles in degrees?, where that came from) for the IK table (module docstring)."""
    if option != 'auto':
        return option == 'deg', f'given ({option})'
    if ik.in_degrees is not None:
        return ik.in_degrees, 'inDegrees header'
    if ik.simm_header:
        return True, 'SIMM motion header (SIMM motion files hold degrees)'
    raise InputFileError(ik.path, 'header lacks inDegrees: units of the angles unknown (give '
                                  'the angle units: deg or rad)', column='inDegrees',
                         expected='inDegrees=yes or inDegrees=no', found='absent')


def read_opensim_trial(ik_path: str | Path, id_path: str | Path, mass_kg: float,
                       subject: str | None = None, condition: str = 'level_1.2',
                       knee_flexion_sign: str = 'auto', angle_units: str = 'auto',
                       time_span: str = 'match') -> Trial:
    """Convert an IK (.mot) + ID (.sto) pair into a 100 Hz :class:`Trial`.

    :param mass_kg: subject mass; ID moments in N*m are divided by it.
    :param subject: default: the IK file name without extension.
    :param condition: contract condition label; speed and slope are parsed from it.
    :param knee_flexion_sign: ``auto``, ``negative`` (gait2392: knee_angle < 0 in flexion) or
        ``positive`` (Rajagopal 2015).
    :param angle_units: ``auto``, ``deg`` or ``rad`` for the IK angles (module docstring).
    :param time_span: ``match`` or ``overlap`` (module docstring).
    :raises InputFileError: invalid ``inDegrees`` header, or none and no SIMM header with
        ``angle_units='auto'``; missing columns; time spans that do not match (``match``) or
        do not overlap by two 100 Hz samples; empty files.
    :raises ValueError: bad mass, condition, knee sign, angle units or time span option.
    """
    ik_path, id_path = Path(ik_path), Path(id_path)
    if not (np.isfinite(mass_kg) and mass_kg > 0):
        raise ValueError(f'mass must be > 0 kg, got {mass_kg!r}')
    if knee_flexion_sign not in KNEE_SIGNS:
        raise ValueError(f'knee flexion sign must be one of {KNEE_SIGNS}, not '
                         f'{knee_flexion_sign!r}')
    if angle_units not in ANGLE_UNITS:
        raise ValueError(f'angle units must be one of {ANGLE_UNITS}, not {angle_units!r}')
    if time_span not in TIME_SPANS:
        raise ValueError(f'time span must be one of {TIME_SPANS}, not {time_span!r}')
    speed_mps, slope_deg = parse_condition(condition)
    ik = read_storage(ik_path)
    idt = read_storage(id_path)
    in_degrees, units_source = _angle_units(ik, angle_units)
    ik_t, id_t = ik.column('time'), idt.column('time')
    tol = max(np.median(np.diff(ik_t)), np.median(np.diff(id_t))) + 1e-9
    if time_span == 'match' and (abs(ik_t[0] - id_t[0]) > tol or abs(ik_t[-1] - id_t[-1]) > tol):
        raise InputFileError(id_path, 'time column does not match the IK file (convert the '
                                      'span both cover with time_span overlap)', column='time',
                             expected=f'{ik_t[0]:g}-{ik_t[-1]:g} s ({ik_path.name})',
                             found=f'{id_t[0]:g}-{id_t[-1]:g} s')
    start, end = max(ik_t[0], id_t[0]), min(ik_t[-1], id_t[-1])
    if end - start < 2.0 / SAMPLE_RATE_HZ:
        raise InputFileError(id_path, 'common time span shorter than two 100 Hz samples',
                             column='time')
    angles = np.column_stack([ik.column(c) for c in IK_COLUMNS.values()])
    moments = np.column_stack([idt.column(c) for c in ID_COLUMNS.values()])
    if in_degrees:
        angles = np.deg2rad(angles)
    if knee_flexion_sign == 'auto':
        knee_sign = detect_knee_flexion_sign(angles[:, 2:4])
    else:
        knee_sign = knee_flexion_sign
    factor = np.array([1.0, 1.0] + [-1.0 if knee_sign == 'negative' else 1.0] * 2)
    grid = uniform_grid(start, end)
    angle_rad = resample_linear(ik_t - start, angles * factor, grid)
    moment = resample_linear(id_t - start, moments * factor / mass_kg, grid)
    velocity = np.gradient(angle_rad, 1.0 / SAMPLE_RATE_HZ, axis=0)
    valid = np.isfinite(moment) & np.isfinite(angle_rad) & np.isfinite(velocity)
    moment = np.where(valid, moment, np.nan)
    ik_rate = 1.0 / float(np.median(np.diff(ik_t)))
    id_rate = 1.0 / float(np.median(np.diff(id_t)))
    metadata = {
        'source': 'OpenSim inverse kinematics + inverse dynamics',
        'source_files': {'ik': ik_path.name, 'id': id_path.name},
        'source_rate_hz': {'ik': round(ik_rate, 6), 'id': round(id_rate, 6)},
        'source_units': {'angle': 'deg' if in_degrees else 'rad', 'moment': 'N*m'},
        'angle_units_source': units_source,
        'time_span': time_span,
        'trimmed_s': {'ik': round(float((start - ik_t[0]) + (ik_t[-1] - end)), 6),
                      'id': round(float((start - id_t[0]) + (id_t[-1] - end)), 6)},
        'source_time_offset_s': float(start),
        'resampling': 'linear onto 100 Hz over the common time span, no interpolation across '
                      'NaN',
        'velocity': 'central differences (np.gradient) of the 100 Hz angles',
        'knee_flexion_sign': knee_sign,
        'knee_flexion_sign_option': knee_flexion_sign,
        'signs': ('hip_flexion kept; knee_angle and knee_angle_moment '
                  + ('negated (knee_angle negative in flexion)' if knee_sign == 'negative'
                     else 'kept (knee_angle positive in flexion)')),
        'mass_note': f'ID moments (N*m) divided by mass_kg = {mass_kg:g}',
        'masked_samples': {n: int(np.count_nonzero(~valid[:, j]))
                           for j, n in enumerate(JOINT_NAMES)},
        'notes': [],
    }
    if speed_mps is not None and speed_mps not in LEVEL_SPEEDS_MPS.values():
        metadata['notes'].append(f'speed {speed_mps} m/s is not one of the GT24 conditions')
    return Trial(subject=subject or ik_path.stem,
                 condition=condition_label(speed_mps, slope_deg), speed_mps=speed_mps,
                 slope_deg=slope_deg, mass_kg=float(mass_kg), time_s=grid, angle_rad=angle_rad,
                 velocity_rad_s=velocity, moment_nm_kg=moment, valid=valid, metadata=metadata)
