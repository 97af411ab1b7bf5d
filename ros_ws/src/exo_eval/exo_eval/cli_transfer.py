"""``exo-eval transfer``: the model and its baselines on every real development data set.

::

    exo-eval transfer --data DIR --models DIR [--model ecn_level] [--no-figures] [--quiet]
                      --out DIR

Converts each development set found under ``--data`` (layout and sets:
:mod:`exo_eval.core.dev_data`; a developer's ``../shared/data``) into a trial bag under
``<out>/bags``, evaluates ``--model`` (default ``ecn_level``) with ``--baselines`` at torque
delay 0, and writes the usual evaluation files plus ``transfer.md`` (the model beside the
baselines, per data set) into ``--out``. The split of what these sets may choose is in
docs/validation.md.

Exit codes: 0 success, 2 bad input (no data set found, bad files or models), 1 nothing evaluated.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from exo_controller.core.errors import ExoControllerError

from exo_eval import cli_help


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``transfer`` on the ``exo-eval`` subparsers; sets ``func``."""
    parser = subparsers.add_parser(
        'transfer', help='evaluate a model beside the baselines on real development data',
        description=cli_help.description(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--data', required=True, type=Path,
                        help='folder holding winter_adult/ and/or opensim_subject01/')
    parser.add_argument('--models', required=True, type=Path, help='folder of models/<name>/')
    parser.add_argument('--model', default='ecn_level',
                        help='model to evaluate on every set (default: %(default)s)')
    parser.add_argument('--no-figures', action='store_true', help='skip the PNG figures')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    parser.add_argument('--out', required=True, type=Path, help='output folder')
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Execute ``exo-eval transfer``; returns the exit code."""
    from exo_eval.core.bags import read_trial
    from exo_eval.core.baselines import BASELINE_NAMES
    from exo_eval.core.dev_data import convert_dev_sets
    from exo_eval.core.errors import ExoEvalError
    from exo_eval.core.document import build_metrics_document
    from exo_eval.core.evaluate import evaluate_trials, evaluation_settings, iter_with_progress
    from exo_eval.core.report import write_outputs
    from exo_eval.core.transfer_report import transfer_markdown

    def err(msg: str) -> None:
        print(f'exo-eval transfer: {msg}', file=sys.stderr)

    start = time.perf_counter()
    bag_dir = args.out / 'bags'
    try:
        if bag_dir.exists():
            err(f'error: {bag_dir} exists already (choose a new --out or delete it)')
            return 2
        bags = convert_dev_sets(args.data, bag_dir, on_skip=err)
        if not bags:
            err(f'error: no development data set found under {args.data}')
            return 2
        names = {str(p.relative_to(bag_dir)): name for name, p in bags.items()}
        trials = (read_trial(b) for b in iter_with_progress(list(bags.values()), 'transfer',
                                                            enabled=not args.quiet))
        result = evaluate_trials(trials, models_dir=args.models, model=args.model,
                                 delays_s=[0.0], with_profiles=not args.no_figures,
                                 baselines=BASELINE_NAMES, on_skip=err)
        if not result.records:
            err('error: nothing evaluated')
            return 1
        settings = evaluation_settings(delays_s=[0.0], forced_model=args.model,
                                       baselines=BASELINE_NAMES)
        document = build_metrics_document(
            result.records, settings=settings, models=result.models,
            inputs={'root': args.data.resolve().name, 'bags': sorted(names),
                    'n_trials': len(bags), 'data_sets': names},
            skipped=result.skipped)
        write_outputs(document, args.out, figures=not args.no_figures,
                      profiles=result.profiles if not args.no_figures else None)
        text = transfer_markdown(document)
        (args.out / 'transfer.md').write_text(text)
    except (ExoEvalError, ExoControllerError, ValueError) as exc:
        err(f'error: {exc}')
        return 2
    except OSError as exc:
        err(f'error: cannot write to {args.out} ({exc.strerror or exc})')
        return 2
    print(text)
    print(f'transfer: {len(bags)} data set(s), {len(result.records)} evaluations, '
          f'{time.perf_counter() - start:.1f} s; wrote {args.out}/transfer.md')
    return 0
