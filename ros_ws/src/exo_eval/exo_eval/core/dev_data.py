"""The real adult development data sets the transfer check knows, and their conversion.

These are the files of the project's development folder (``shared/data`` beside a developer's
checkout; not shipped: their reuse terms are not established). A user points ``exo-eval
transfer --data`` at a folder with the same layout. What each set may be used for is written in
``docs/validation.md``: development data may choose anything, it never trains an ECN.

- ``winter_slow``, ``winter_natural``, ``winter_fast``: ``winter_adult/winter_<cadence>.csv``,
  Winter's adult ensemble means, one stride tiled (:mod:`exo_eval.core.ensemble_table`);
- ``opensim_subject01_2d``: ``opensim_subject01/walk_2d_{IK.mot,ID.sto}``, one adult (72.6 kg),
  planar model, overground, 2.5 s;
- ``opensim_subject01_3d``: ``opensim_subject01/walk1_3d_{IK.mot,ID.sto}``, the same adult,
  gait2392, the 1.1 s both files cover.

The OpenSim trials carry no treadmill speed; they are labelled ``level_1.2`` (a label only: the
ECN does not see it; the phase baseline picks its normative class from it).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from exo_eval.core.bags import write_trial
from exo_eval.core.ensemble_table import ensemble_trial, read_ensemble_table
from exo_eval.core.opensim import read_opensim_trial
from exo_eval.core.ranges import check_trial_ranges
from exo_eval.core.trial import Trial

#: Mass of OpenSim's example subject01 (sum of the scaled model's body masses), kg.
SUBJECT01_MASS_KG = 72.6


@dataclass(frozen=True)
class DevSet:
    """One development data set.

    :param name: set name (the subject id of its bag).
    :param files: paths relative to the data root that must all exist.
    :param load: builds the trial from the absolute paths of ``files``.
    """

    name: str
    files: tuple[str, ...]
    load: Callable[[list[Path]], Trial]


def _winter(name: str, cadence: str) -> DevSet:
    return DevSet(name, (f'winter_adult/winter_{cadence}.csv',),
                  lambda p: ensemble_trial(read_ensemble_table(p[0]), subject=name.upper(),
                                           source_note=f"Winter's adult ensemble, {cadence} "
                                                       'cadence'))


def _opensim(name: str, stem: str, time_span: str) -> DevSet:
    return DevSet(name, (f'opensim_subject01/{stem}_IK.mot', f'opensim_subject01/{stem}_ID.sto'),
                  lambda p: read_opensim_trial(p[0], p[1], SUBJECT01_MASS_KG,
                                               subject=name.upper(), time_span=time_span))


DEV_SETS: tuple[DevSet, ...] = (
    _winter('winter_slow', 'slow'), _winter('winter_natural', 'natural'),
    _winter('winter_fast', 'fast'),
    _opensim('opensim_subject01_2d', 'walk_2d', 'match'),
    _opensim('opensim_subject01_3d', 'walk1_3d', 'overlap'),
)


def convert_dev_sets(data_root: str | Path, out_dir: str | Path,
                     on_skip: Callable[[str], None] | None = None) -> dict[str, Path]:
    """Convert every development set found under ``data_root`` to a bag in ``out_dir``.

    A set whose files are missing is skipped with a message (``on_skip``).

    :returns: ``{set name: bag folder}`` in :data:`DEV_SETS` order.
    :raises exo_eval.core.errors.InputFileError: a present file is malformed or out of range.
    :raises exo_eval.core.errors.OutputExistsError: a bag exists already.
    """
    root, out = Path(data_root), Path(out_dir)
    bags: dict[str, Path] = {}
    for dev in DEV_SETS:
        paths = [root / f for f in dev.files]
        missing = [str(p) for p in paths if not p.is_file()]
        if missing:
            if on_skip:
                on_skip(f'skipped {dev.name}: missing {", ".join(missing)}')
            continue
        trial = dev.load(paths)
        check_trial_ranges(trial, paths[0])
        bags[dev.name] = write_trial(trial, out / f'{trial.subject}_{trial.condition}')
    return bags
