"""``exo-eval evaluate``: offline batch evaluation of ECN models on trial bags (no ROS).

::

    exo-eval evaluate --bags DIR|BAG --models DIR [--model NAME|auto]
                      [--delays 0,0.05,0.1,0.15] [--mismatch] [--baselines] [--max-lag-s 0.2]
                      [--switch-blend-s 0.1] [--no-figures] [--quiet] --out DIR

Each trial gets the model of its condition (``ecn_level`` for level speeds, ``ecn_incline_5``
... for ramps); ``--model`` forces one model for all; ``--mismatch`` also runs ``ecn_level`` on
ramp trials. ``--model auto`` keeps each trial's own model and adds automatic terrain selection
beside it (records with ``model`` ``auto``): ``--models``/terrain_selector picks among the five
ECNs stride by stride, as ecn_node does with ``model:=auto``, switching with a
``--switch-blend-s`` crossfade. A trial whose condition model is missing from ``--models`` is
skipped with a message (and listed in metrics.json); if nothing could be evaluated the command
fails.
``--delays`` are torque delays applied to the inferred torque (s), not the network's delay
input (kept at 0.025 s). ``--baselines`` adds, beside the models, the simplest predictors a
user would try (``baseline_ridge``: ridge regression of the 32 kinematic features;
``baseline_phase``: normative moment curve by gait phase; both fitted on the bundled Schwartz
2008 curves only), evaluated on the same trials and delays. Writes metrics.json, table1.md,
table1.csv, report.md and figures/ into ``--out``; progress on stderr, then a one-line summary
with the throughput.

Exit codes: 0 success, 2 bad input (bags, models, arguments), 1 nothing evaluated.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from exo_controller.core.errors import ExoControllerError

from exo_eval import cli_help

#: Largest accepted peak cross-correlation search range, s (a stride is about 1 s).
MAX_LAG_LIMIT_S = 2.0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``evaluate`` on the ``exo-eval`` subparsers; sets ``func``."""
    parser = subparsers.add_parser(
        'evaluate', help='batch-evaluate ECN models on trial bags (no ROS)',
        description=cli_help.description(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--bags', required=True, type=Path,
                        help='a trial bag folder, or a folder searched for bags')
    parser.add_argument('--models', required=True, type=Path,
                        help='folder of models/<name>/ (model_card.json + weights)')
    parser.add_argument('--model', default=None,
                        help='force this model (name under --models, or a folder) for all; '
                             "'auto' adds automatic terrain selection beside each trial's "
                             'own model')
    parser.add_argument('--switch-blend-s', type=parse_blend, default=0.1,
                        help='crossfade time of a model switch under --model auto, s '
                             '(default 0.1; 0 = instant)')
    parser.add_argument('--delays', default='0,0.05,0.1,0.15', type=parse_delays,
                        help='comma-separated torque delays in s imposed on the inferred '
                             'torque (default: 0,0.05,0.1,0.15)')
    parser.add_argument('--mismatch', action='store_true',
                        help='also evaluate the level model ecn_level on ramp trials')
    parser.add_argument('--baselines', action='store_true',
                        help='also evaluate baseline_ridge and baseline_phase (fitted on the '
                             'bundled Schwartz curves) on every evaluated trial')
    parser.add_argument('--max-lag-s', type=parse_max_lag, default=0.2,
                        help='search range of the peak cross-correlation, s (default 0.2)')
    parser.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    parser.add_argument('--out', required=True, type=Path, help='output folder')
    parser.set_defaults(func=run)
    return parser


def parse_delays(text: str) -> list[float]:
    """Parse ``0,0.05,0.1`` into sorted unique non-negative floats (argparse type)."""
    try:
        values = sorted({float(v) for v in text.split(',') if v.strip()})
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected comma-separated seconds like '0,0.05', found {text!r}") from None
    if not values or any(not (0.0 <= v <= 1.0) for v in values):
        raise argparse.ArgumentTypeError(f'delays must be 0..1 s, found {text!r}')
    return values


def parse_blend(text: str) -> float:
    """Parse the switch crossfade time: a finite number of seconds in 0..1 (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected seconds like 0.1, found {text!r}') from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f'switch blend must be 0..1 s, found {text!r}')
    return value


def parse_max_lag(text: str) -> float:
    """Parse the peak search range: a finite number of seconds in 0..2 (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected seconds like 0.2, found {text!r}') from None
    if not 0.0 <= value <= MAX_LAG_LIMIT_S:
        raise argparse.ArgumentTypeError(f'max lag must be 0..{MAX_LAG_LIMIT_S:g} s, found '
                                         f'{text!r}')
    return value


def no_cycle_notes(records: list[dict]) -> list[str]:
    """One line per trial without a complete gait cycle (its phase profiles stay empty)."""
    from exo_eval.core.records import trials_without_cycle
    return [f'no complete gait cycle in {s}/{c} ({n} samples, {n / 100:.2f} s): its profile '
            'figures stay empty (cycles run from one maximum hip flexion to the next)'
            for s, c, n in trials_without_cycle(records)]


def run(args: argparse.Namespace) -> int:
    """Execute ``exo-eval evaluate``; returns the exit code."""
    from exo_eval.core.bags import find_bags, read_trial
    from exo_eval.core.baselines import BASELINE_NAMES
    from exo_eval.core.errors import ExoEvalError
    from exo_eval.core.document import build_metrics_document
    from exo_eval.core.evaluate import evaluate_trials, evaluation_settings, iter_with_progress
    from exo_eval.core.report import write_outputs

    def err(msg: str) -> None:
        print(f'exo-eval evaluate: {msg}', file=sys.stderr)

    start = time.perf_counter()
    try:
        bags = find_bags(args.bags)
        if not bags:
            err(f'error: no trial bags found under {args.bags}')
            return 2
        if not args.models.is_dir():
            err(f'error: {args.models}: models folder not found')
            return 2
        args.out.mkdir(parents=True, exist_ok=True)
        if not os.access(args.out, os.W_OK):
            err(f'error: {args.out}: output folder is not writable')
            return 2
        root = args.bags if args.bags.is_dir() and bags != [args.bags] else args.bags.parent
        names = [str(b.relative_to(root)) for b in bags]
        trials = (read_trial(b) for b in iter_with_progress(bags, 'evaluate',
                                                            enabled=not args.quiet))
        result = evaluate_trials(trials, models_dir=args.models, model=args.model,
                                 delays_s=args.delays, mismatch=args.mismatch,
                                 max_lag_s=args.max_lag_s, with_profiles=not args.no_figures,
                                 baselines=BASELINE_NAMES if args.baselines else (),
                                 on_skip=err, switch_blend_s=args.switch_blend_s)
        settings = evaluation_settings(delays_s=args.delays, max_lag_s=args.max_lag_s,
                                       mismatch=args.mismatch, forced_model=args.model,
                                       baselines=BASELINE_NAMES if args.baselines else (),
                                       switch_blend_s=args.switch_blend_s)
        if not result.records:
            err(f'error: nothing evaluated ({len(result.skipped)} trial(s) skipped: no '
                f'matching model under {args.models})')
            return 1
        document = build_metrics_document(
            result.records, settings=settings, models=result.models,
            inputs={'root': args.bags.resolve().name, 'bags': names, 'n_trials': len(bags)},
            skipped=result.skipped)
        for note in no_cycle_notes(result.records):
            err(f'note: {note}')
        written = write_outputs(document, args.out, figures=not args.no_figures,
                                profiles=result.profiles if not args.no_figures else None)
    except (ExoEvalError, ExoControllerError) as exc:
        err(f'error: {exc}')
        return 2
    except OSError as exc:
        err(f'error: cannot write to {args.out} ({exc.strerror or exc})')
        return 2
    total_s = time.perf_counter() - start
    print(f'evaluated {len(result.records)} trial evaluations ({len(bags)} bags, '
          f'{len(result.models)} models, {len(args.delays)} delays, {len(result.skipped)} '
          f'skipped): {result.n_sample_evaluations} sample evaluations (trial samples x '
          f'delays) in {result.compute_s:.2f} s inference+metrics = '
          f'{result.samples_per_s:,.0f} samples/s; total {total_s:.1f} s; '
          f'wrote {len(written)} files to {args.out}')
    return 0
