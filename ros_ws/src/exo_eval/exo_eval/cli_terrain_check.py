"""``exo-eval terrain-check``: automatic terrain selection on held-back simulated walks.

::

    exo-eval terrain-check --walks runs/terrain_data --models models --out DIR

Reads the walk files of ``exo-sim train-terrain`` (``--walks``: ``test_*.npz`` and
``sequences/sequence_q*.npz``; arrays ``angle_rad``, ``velocity_rad_s``, ``bio_nm`` (N, 4) at
100 Hz, flexion-positive, JOINT_NAMES order, and a JSON ``meta``) and

1. writes each held-back test walk as a trial bag under ``<out>/bags`` (subject
   ``SIM_<walk>``, condition from its slope and speed) and evaluates them like
   ``exo-eval evaluate --model auto --mismatch`` at torque delay 0: metrics.json, table1.md
   (with the auto block: own model, auto, level), table1.csv, report.md in ``<out>``;
2. runs each level -> ramp -> level sequence three ways: ``auto`` (selector + blended switch),
   ``oracle`` (the model of the terrain under foot, switched with the same blend at each seam)
   and ``level`` (``ecn_level`` throughout), and writes the zero-lag torque and power
   cross-correlations (legs pooled, exo_eval.core.metrics) and the selector's switch times
   against the seams to ``<out>/transitions.json`` and ``transitions.md``.

Progress on stderr, a one-line summary on stdout. Exit codes: 0 success, 2 bad input.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
import time

import numpy as np

from exo_controller.core.errors import ExoControllerError

from exo_eval import cli_help


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``terrain-check`` on the ``exo-eval`` subparsers; sets ``func``."""
    parser = subparsers.add_parser(
        'terrain-check', help='automatic terrain selection on held-back simulated walks',
        description=cli_help.description(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--walks', required=True, type=Path,
                        help='data folder of exo-sim train-terrain')
    parser.add_argument('--models', required=True, type=Path,
                        help='folder with the five ECNs and terrain_selector/')
    parser.add_argument('--switch-blend-s', type=float, default=0.1,
                        help='crossfade time of a switch, s (default 0.1)')
    parser.add_argument('--out', required=True, type=Path, help='output folder')
    parser.set_defaults(func=run)
    return parser


def walk_trial(path: Path, *, subject: str | None = None, condition: str | None = None):
    """Return the :class:`~exo_eval.core.trial.Trial` of a walk or sequence file.

    The condition is the walk's (``level_<speed>``, ``incline_5``, ...), or ``condition``.
    """
    from exo_eval.core.trial import condition_label, Trial
    with np.load(path) as f:
        angle, velocity, bio = f['angle_rad'], f['velocity_rad_s'], f['bio_nm']
        meta = json.loads(str(f['meta']))
    episode = meta.get('episode', meta)
    speed = float(episode['speed_mps'])
    slope = float(episode['slope_deg'])
    mass = float(meta['mass_kg'])
    n = len(angle)
    moment = bio / mass
    return Trial(subject=subject or f'SIM_{path.stem}',
                 condition=condition or condition_label(round(speed, 1), slope),
                 speed_mps=speed, slope_deg=slope, mass_kg=mass,
                 time_s=np.arange(n) / 100.0, angle_rad=angle, velocity_rad_s=velocity,
                 moment_nm_kg=moment, valid=np.isfinite(moment),
                 metadata={'source': f'exo-sim train-terrain walk {path.name}',
                           'walk': meta, 'units': 'rad, rad/s, N*m/kg'})


def check_sequences(paths: list[Path], models_dir: Path, switch_blend_s: float) -> list[dict]:
    """Auto, oracle and level on each sequence file: xcorr and switch times (module doc)."""
    from exo_controller.core.model_io import MODEL_NAMES
    from exo_controller.core.terrain_selector import SELECTOR_NAME, TerrainSelector
    from exo_eval.core.auto_select import predict_auto_nm_arrays, switched_nm_arrays
    from exo_eval.core.evaluate import ModelLibrary
    from exo_eval.core.records import evaluate_trial_batch

    selector = TerrainSelector.from_folder(models_dir / SELECTOR_NAME)
    library = ModelLibrary(models_dir)
    models = {n: library.get(n) for n in selector.model_names}
    rows = []
    for path in paths:
        with np.load(path) as f:
            terrain = [str(t) for t in f['terrain']]
            starts = [int(s) for s in f['starts']]
        ramp = terrain[starts[0]]
        trial = walk_trial(path, condition=ramp)
        oracle_names = [MODEL_NAMES[t] for t in terrain]
        auto = predict_auto_nm_arrays(selector, models, trial.angle_rad, trial.velocity_rad_s,
                                      switch_blend_s=switch_blend_s)
        oracle = switched_nm_arrays(models, trial.angle_rad, trial.velocity_rad_s,
                                    choose=lambda i, _kin: oracle_names[i],
                                    initial=oracle_names[0], switch_blend_s=switch_blend_s)
        level = switched_nm_arrays(models, trial.angle_rad, trial.velocity_rad_s,
                                   choose=lambda _i, _kin: 'ecn_level', initial='ecn_level')
        recs = evaluate_trial_batch(trial, [auto.torque_nm, oracle.torque_nm,
                                            level.torque_nm], model_name='auto',
                                    delays_s=[0.0, 0.0, 0.0])
        xcorr = {who: rec['xcorr'] for who, rec in zip(('auto', 'oracle', 'level'), recs)}
        rows.append({'sequence': path.stem, 'ramp': ramp, 'seams_s': [s / 100 for s in starts],
                     'n_samples': len(terrain),
                     'auto_switches': [{'t_s': round(i / 100, 2), 'to': auto.model[i]}
                                       for i in auto.switch_samples],
                     'auto_share_right': round(float(np.mean(
                         [a == o for a, o in zip(auto.model, oracle_names) if a])), 4),
                     'xcorr': xcorr})
    return rows


def transitions_markdown(rows: list[dict]) -> str:
    """Markdown table of :func:`check_sequences`: xcorr per sequence and the switch times."""
    lines = ['| sequence | ramp | seams (s) | auto switches (s -> model) | right-model share | '
             'hip torque auto / oracle / level | knee torque auto / oracle / level |',
             '|---|---|---|---|---|---|---|']
    for r in rows:
        sw = ', '.join(f"{s['t_s']:.2f} -> {s['to']}" for s in r['auto_switches']) or 'none'
        x = r['xcorr']
        cells = [' / '.join(f"{x[w].get(k):.3f}" for w in ('auto', 'oracle', 'level'))
                 for k in ('hip_torque', 'knee_torque')]
        lines.append(f"| {r['sequence']} | {r['ramp']} | "
                     f"{', '.join(f'{s:.2f}' for s in r['seams_s'])} | {sw} | "
                     f"{r['auto_share_right']:.3f} | {cells[0]} | {cells[1]} |")
    return '\n'.join(lines) + '\n'


def run(args: argparse.Namespace) -> int:
    """Execute the check; returns the exit code."""
    from exo_eval.core.bags import read_trial, write_trial
    from exo_eval.core.document import build_metrics_document
    from exo_eval.core.errors import ExoEvalError
    from exo_eval.core.evaluate import evaluate_trials, evaluation_settings
    from exo_eval.core.report import write_outputs

    def err(msg: str) -> None:
        print(f'terrain-check: {msg}', file=sys.stderr, flush=True)

    start = time.perf_counter()
    tests = sorted(args.walks.glob('test_*.npz'))
    sequences = sorted((args.walks / 'sequences').glob('sequence_q*.npz'))
    if not tests and not sequences:
        err(f'error: {args.walks}: no test_*.npz or sequences/sequence_q*.npz walk files')
        return 2
    try:
        bags_dir = args.out / 'bags'
        bags_dir.mkdir(parents=True, exist_ok=True)
        bags = []
        for path in tests:
            trial = walk_trial(path)
            bag = bags_dir / f'{trial.subject}_{trial.condition}'
            if not bag.exists():
                write_trial(trial, bag)
            bags.append(bag)
        err(f'{len(bags)} test walk bags in {bags_dir}')
        result = evaluate_trials((read_trial(b) for b in bags), models_dir=args.models,
                                 model='auto', delays_s=[0.0], mismatch=True,
                                 with_profiles=False, on_skip=err,
                                 switch_blend_s=args.switch_blend_s)
        settings = evaluation_settings(delays_s=[0.0], mismatch=True, forced_model='auto',
                                       switch_blend_s=args.switch_blend_s)
        document = build_metrics_document(
            result.records, settings=settings, models=result.models,
            inputs={'root': bags_dir.resolve().name, 'bags': [b.name for b in bags],
                    'n_trials': len(bags)}, skipped=result.skipped)
        write_outputs(document, args.out, figures=False, profiles=None)
        err(f'{len(sequences)} level -> ramp -> level sequences')
        rows = check_sequences(sequences, args.models, args.switch_blend_s)
        (args.out / 'transitions.json').write_text(json.dumps(rows, indent=1) + '\n')
        (args.out / 'transitions.md').write_text(transitions_markdown(rows))
    except (ExoEvalError, ExoControllerError) as exc:
        err(f'error: {exc}')
        return 2
    auto = [r for r in result.records if r['model'] == 'auto']
    print(f'terrain-check: {len(auto)} test walks and {len(rows)} sequences with auto '
          f'selection in {time.perf_counter() - start:.1f} s; wrote {args.out}')
    return 0
