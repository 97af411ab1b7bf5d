"""``exo-eval convert gt24|opensim|ensemble``: dataset files -> one trial bag per trial.

Every converted trial is checked against physiological ranges (:mod:`exo_eval.core.ranges`)
before its bag is written; ``--no-range-check`` skips that on purpose.

Exit codes: 0 done, 2 bad input (message names the file and column; no half-written bag).
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

from tqdm import tqdm

from exo_eval.core.bags import write_trial
from exo_eval.core.errors import ExoEvalError, InputFileError, OutputExistsError
from exo_eval.core.gt24 import (DEFAULT_MASS_SOURCE, DEFAULT_SUBJECTS, parse_conditions,
                                plan_conversion, read_gt24_trial)
from exo_eval.core.ensemble_table import ensemble_trial, MOMENT_SIGNS, read_ensemble_table
from exo_eval.core.opensim import ANGLE_UNITS, KNEE_SIGNS, read_opensim_trial, TIME_SPANS
from exo_eval.core.ranges import check_trial_ranges

EXIT_BAD_INPUT = 2
#: Subject ids become file names: letters, digits, ``_``, ``-`` and ``.`` (not leading).
SAFE_NAME = re.compile(r'[A-Za-z0-9_-][A-Za-z0-9_.-]*')


def add_parser(subparsers: argparse._SubParsersAction) -> None:
    """Register ``convert gt24`` and ``convert opensim``."""
    convert = subparsers.add_parser('convert', help='convert dataset files to trial bags')
    kinds = convert.add_subparsers(dest='source', required=True)

    gt24 = kinds.add_parser('gt24', help='GT24 Parsed release (Molinaro et al. 2024)',
                            description='Convert the _off treadmill walking and ramp trials of '
                                        'the GT24 Parsed release to one bag per subject x '
                                        'condition, named <out>/<subject>_<condition>.')
    gt24.add_argument('--root', required=True, type=Path,
                      help='folder holding Parsed/BT##, Parsed/Phase<N>/BT##, '
                           'Phase1And2_Parsed/BT## or BT##')
    gt24.add_argument('--out', required=True, type=Path, help='output folder for the bags')
    gt24.add_argument('--subjects', default=','.join(DEFAULT_SUBJECTS),
                      help='comma-separated subjects (default: Phase 1 without BT01: '
                           '%(default)s)')
    gt24.add_argument('--conditions', default=None,
                      help='comma-separated condition tokens or labels, e.g. 1-2,up5 or '
                           'level_1.2,incline_5 (default: all)')
    gt24.add_argument('--mass', choices=('without_exo', 'with_exo'), default=DEFAULT_MASS_SOURCE,
                      help='which subject mass to store (default: %(default)s)')
    gt24.add_argument('--no-range-check', action='store_true',
                      help='write bags even with values outside the physiological ranges')
    gt24.set_defaults(func=run_gt24)

    osim = kinds.add_parser('opensim', help='OpenSim IK (.mot) + ID (.sto) pair',
                            description='Convert one OpenSim inverse-kinematics + inverse-'
                                        'dynamics pair (any rate) to a 100 Hz trial bag named '
                                        '<out>/<subject>_<condition>.')
    osim.add_argument('--ik', required=True, type=Path, help='IK result .mot (inDegrees header)')
    osim.add_argument('--id', required=True, type=Path, help='ID result .sto (N*m)')
    osim.add_argument('--mass', required=True, type=float, help='subject mass in kg')
    osim.add_argument('--subject', default=None, help='subject id (default: IK file stem)')
    osim.add_argument('--condition', default='level_1.2',
                      help='level_<m/s>, incline_<deg> or decline_<deg> (default: %(default)s)')
    osim.add_argument('--knee-flexion-sign', choices=KNEE_SIGNS, default='auto',
                      help='sign of knee_angle in flexion: negative (gait2392), positive '
                           '(Rajagopal 2015) or auto-detect (default)')
    osim.add_argument('--angle-units', choices=ANGLE_UNITS, default='auto',
                      help='units of the IK angles: from the inDegrees header, degrees for an '
                           'old SIMM header without it (auto, default), or deg / rad')
    osim.add_argument('--time-span', choices=TIME_SPANS, default='match',
                      help='match: refuse IK/ID files covering different spans (default); '
                           'overlap: convert the span both cover')
    osim.add_argument('--no-range-check', action='store_true',
                      help='write the bag even with values outside the physiological ranges')
    osim.add_argument('--out', required=True, type=Path, help='output folder for the bag')
    osim.set_defaults(func=run_opensim)

    ens = kinds.add_parser('ensemble', help='ensemble gait table (one mean stride, CSV)',
                           description='Tile the mean stride of an ensemble table (Winter '
                                       'layout: percent_stride, angle_deg_<joint>_mean, '
                                       'moment_nm_per_kg_<joint>_mean, power_w_per_kg_<joint>'
                                       '_mean) into a 100 Hz level trial bag named '
                                       '<out>/<subject>_<condition>. The stride time comes '
                                       'from the power columns unless --cadence is given.')
    ens.add_argument('--csv', required=True, type=Path, help='the ensemble table')
    ens.add_argument('--subject', required=True, help='subject id for the bag, e.g. WINTER_NAT')
    ens.add_argument('--cadence', type=float, default=None,
                     help='steps/min (default: estimated from the power columns)')
    ens.add_argument('--speed', type=float, default=None,
                     help='walking speed, m/s (default: from the cadence, walk ratio 0.0064)')
    ens.add_argument('--moment-sign', choices=MOMENT_SIGNS, default='extensor',
                     help='sign of the moment columns (default: extensor-positive, Winter)')
    ens.add_argument('--duration', type=float, default=20.0, help='trial length, s')
    ens.add_argument('--no-range-check', action='store_true',
                     help='write the bag even with values outside the physiological ranges')
    ens.add_argument('--out', required=True, type=Path, help='output folder for the bag')
    ens.set_defaults(func=run_ensemble)


def _error(exc: Exception) -> int:
    print(f'exo-eval convert: error: {exc}', file=sys.stderr)
    return EXIT_BAD_INPUT


def run_gt24(args: argparse.Namespace) -> int:
    """Convert the selected GT24 trials; print skipped trials with reasons and a summary."""
    started = time.monotonic()
    try:
        subjects = [s.strip() for s in args.subjects.split(',') if s.strip()]
        conditions = parse_conditions(args.conditions)
        plan = plan_conversion(args.root, subjects, conditions)
    except (ExoEvalError, ValueError) as exc:
        return _error(exc)
    if not plan.trials:
        for label, reason in plan.skipped:
            print(f'skipped {label}: {reason}')
        print(f'exo-eval convert: error: nothing to convert under {args.root} for subjects '
              f'{",".join(subjects)}', file=sys.stderr)
        return EXIT_BAD_INPUT
    converted: list[str] = []
    skipped = list(plan.skipped)
    try:
        for item in tqdm(plan.trials, desc='convert gt24', unit='trial', file=sys.stderr):
            out = args.out / item.bag_name
            if out.exists():
                skipped.append((f'{item.subject}/{item.trial_dir.name}',
                                f'output {out} exists'))
                continue
            trial = read_gt24_trial(item.trial_dir, item.subject, mass_source=args.mass)
            if not args.no_range_check:
                check_trial_ranges(trial, item.trial_dir)
            write_trial(trial, out)
            masked = max(trial.metadata['masked_fraction'].values())
            note = ' (moment_filt fallback)' if trial.metadata['notes'] else ''
            converted.append(f'{out.name}: {len(trial.time_s)} samples, '
                             f'{100 * masked:.1f} % masked (worst joint){note}')
    except InputFileError as exc:
        _error(exc)
        print(f'stopped after {len(converted)} bag(s); no partial bag was left', file=sys.stderr)
        return EXIT_BAD_INPUT
    for line in converted:
        print(f'converted {line}')
    for label, reason in skipped:
        if reason != 'condition not selected':
            print(f'skipped {label}: {reason}')
    n_unselected = sum(1 for _, r in skipped if r == 'condition not selected')
    print(f'convert gt24: {len(converted)} bag(s) written to {args.out}, {len(skipped)} skipped'
          f'{f" ({n_unselected} not selected)" if n_unselected else ""}, '
          f'{time.monotonic() - started:.1f} s')
    return 0


def run_opensim(args: argparse.Namespace) -> int:
    """Convert one IK/ID pair to ``<out>/<subject>_<condition>``."""
    try:
        if args.subject is not None:
            check_name(args.subject)
        trial = read_opensim_trial(args.ik, args.id, args.mass, subject=args.subject,
                                   condition=args.condition,
                                   knee_flexion_sign=args.knee_flexion_sign,
                                   angle_units=args.angle_units, time_span=args.time_span)
        check_name(trial.subject)
        if not args.no_range_check:
            check_trial_ranges(trial, args.ik)
        out = write_trial(trial, args.out / f'{trial.subject}_{trial.condition}')
    except (InputFileError, OutputExistsError, ValueError) as exc:
        return _error(exc)
    print(f'convert opensim: wrote {out} ({len(trial.time_s)} samples at 100 Hz, knee flexion '
          f'sign {trial.metadata["knee_flexion_sign"]}, angles from '
          f'{trial.metadata["angle_units_source"]})')
    return 0


def run_ensemble(args: argparse.Namespace) -> int:
    """Tile one ensemble table into ``<out>/<subject>_<condition>``."""
    try:
        check_name(args.subject)
        table = read_ensemble_table(args.csv, moment_sign=args.moment_sign)
        trial = ensemble_trial(table, subject=args.subject, cadence_steps_min=args.cadence,
                               speed_mps=args.speed, duration_s=args.duration)
        if not args.no_range_check:
            check_trial_ranges(trial, args.csv)
        out = write_trial(trial, args.out / f'{trial.subject}_{trial.condition}')
    except (InputFileError, OutputExistsError, ValueError) as exc:
        return _error(exc)
    meta = trial.metadata
    print(f'convert ensemble: wrote {out} ({len(trial.time_s)} samples at 100 Hz, cadence '
          f'{meta["cadence_steps_min"]:.1f} steps/min {meta["cadence_source"]}, speed '
          f'{meta["speed_mps_estimate"]:.2f} m/s)')
    return 0


def check_name(name: str) -> str:
    """Refuse a subject id that is not a plain file name (no ``/``, no ``..``).

    :raises ValueError: names what is allowed.
    """
    if not SAFE_NAME.fullmatch(name) or '..' in name:
        raise ValueError(f'subject id must be letters, digits, _, - and . (a plain file '
                         f'name), found {name!r}')
    return name
