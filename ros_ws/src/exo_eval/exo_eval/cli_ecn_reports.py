r"""``exo-eval`` subcommands that produce the ECN study tables and store results in the cards.

``bag-classes`` (zero-lag hip / knee torque r per bag, :mod:`exo_eval.core.bag_classes`),
``delay-input`` (the model's output against its delay input, :mod:`exo_eval.core.delay_input`),
``doc-tables`` (the training-log and delay tables of docs/ecn_training.md,
:mod:`exo_eval.core.doc_tables`) and ``card-metrics`` (evaluation results into the model cards,
:mod:`exo_eval.core.card_metrics`). Exit codes: 0 done, 2 bad input.

::

    exo-eval bag-classes models/ecn_level models/ecn_incline_5 --bags data/samples
    exo-eval delay-input --model models/ecn_level --bag data/samples/SCHWARTZ_level_1.2 \\
        --out out/ecn_delay --figure docs/figures/ecn_delay_input.png
    exo-eval doc-tables --models models --delay-json out/ecn_delay/delay_input.json \\
        --metrics out/ecn_eval/metrics.json
    exo-eval card-metrics --eval out/ecn_eval --transfer out/transfer \\
        --delay out/ecn_delay/delay_input.json
"""

from __future__ import annotations

import argparse
import inspect
import json
import sys
from pathlib import Path

from exo_eval import cli_help
from exo_eval.cli_options import bags_parent, models_dir_parent, out_parent


def _parser(subparsers, name: str, help_text: str, doc: str, parents=()):
    """Add subcommand ``name`` whose description is ``doc`` (a run function's docstring)."""
    parser = subparsers.add_parser(name, help=help_text, parents=list(parents),
                                   description=cli_help.description(inspect.cleandoc(doc)),
                                   formatter_class=argparse.RawDescriptionHelpFormatter)
    return parser


def add_parsers(subparsers) -> None:
    """Register ``bag-classes``, ``delay-input``, ``doc-tables`` and ``card-metrics``."""
    p = _parser(subparsers, 'bag-classes', 'zero-lag hip / knee torque r of models per bag',
                run_bag_classes.__doc__, [bags_parent()])
    p.add_argument('model_dirs', nargs='+', metavar='MODEL',
                   help='model folders (models/ecn_level, ...)')
    p.set_defaults(func=run_bag_classes)

    p = _parser(subparsers, 'delay-input', "an ECN's output against its delay input (0-150 ms)",
                run_delay_input.__doc__, [out_parent('out/ecn_delay')])
    p.add_argument('--model', default='models/ecn_level', help='model folder (default: '
                   '%(default)s)')
    p.add_argument('--bag', default='data/samples/SCHWARTZ_level_1.2',
                   help='trial bag (default: %(default)s)')
    p.add_argument('--timeseries', default=None,
                   help='use an exo-sim walk timeseries.csv (no-ECN run: bio = total moment) '
                   'instead of --bag; --mass gives the body mass')
    p.add_argument('--mass', type=float, default=None,
                   help="body mass of --timeseries, kg (default: exo_sim's median body, 75.35)")
    p.add_argument('--figure', default='docs/figures/ecn_delay_input.png',
                   help='PNG to write (default: %(default)s)')
    p.set_defaults(func=run_delay_input)

    p = _parser(subparsers, 'doc-tables', 'markdown tables of docs/ecn_training.md',
                run_doc_tables.__doc__, [models_dir_parent()])
    from exo_eval.core.doc_tables import TERRAINS
    p.add_argument('--terrain', default='level', choices=TERRAINS,
                   help='terrain of the per-iteration table (default: %(default)s)')
    p.add_argument('--delay-json', action='append', default=[],
                   help='delay_input.json of exo-eval delay-input (repeatable)')
    p.add_argument('--metrics', default=None, help='metrics.json of exo-eval evaluate')
    p.add_argument('--condition', default='level_1.2',
                   help='condition of the torque-delay table (default: %(default)s)')
    p.set_defaults(func=run_doc_tables)

    p = _parser(subparsers, 'card-metrics', 'store evaluation results in the ECN model cards',
                run_card_metrics.__doc__, [models_dir_parent()])
    p.add_argument('--eval', required=True, type=Path,
                   help='exo-eval evaluate output folder (metrics.json) on the sample bags')
    p.add_argument('--delay', default=None, type=Path,
                   help='delay_input.json of exo-eval delay-input')
    p.add_argument('--transfer', default=None, type=Path,
                   help='exo-eval transfer output folder (metrics.json)')
    from exo_eval.core.card_metrics import EVALUATE_COMMAND
    p.add_argument('--command', default=EVALUATE_COMMAND,
                   help='the evaluate command recorded in the cards (default: %(default)s)')
    p.set_defaults(func=run_card_metrics)


def _error(command: str, exc: Exception) -> int:
    """Print a one-line error for ``exo-eval <command>``; return exit code 2."""
    print(f'exo-eval {command}: error: {exc}', file=sys.stderr)
    return 2


def run_bag_classes(args: argparse.Namespace) -> int:
    """Print one line per model: ``hip r/knee r`` on each bag, sorted by name.

    Zero-lag torque cross-correlation, both legs pooled, delay input 0.025 s; for the Schwartz
    sample bags the columns are the speed classes VerySlow 0.6 .. VeryFast 1.8 m/s.
    """
    from exo_controller.core.errors import ExoControllerError
    from exo_controller.core.model_io import load_model
    from exo_eval.core.bag_classes import torque_correlations
    from exo_eval.core.bags import find_bags, read_trial
    from exo_eval.core.errors import ExoEvalError
    try:
        bags = sorted(find_bags(args.bags))
        if not bags:
            raise FileNotFoundError(f'no bags under {args.bags}')
        trials = [read_trial(b) for b in bags]
        models = [(path, load_model(path)) for path in args.model_dirs]
    except (ExoEvalError, ExoControllerError, OSError) as exc:
        return _error('bag-classes', exc)
    print('model ' + ' '.join(t.condition for t in trials))
    for path, model in models:
        cells = torque_correlations(model, trials)
        print(path, ' '.join(f'{hip:.2f}/{knee:.2f}' for hip, knee in cells), flush=True)
    return 0


def run_delay_input(args: argparse.Namespace) -> int:
    """Write OUT/delay_input.json and a figure: how the ECN output shifts with its delay input.

    Per delay input 0-150 ms: the output's lead against the zero-delay output, the zero-lag r
    with the ground-truth moment and the lag of its peak, RMS torque and mean positive /
    negative power, hips and knees (both legs averaged).
    """
    from exo_controller.core.errors import ExoControllerError
    from exo_controller.core.model_io import load_model
    from exo_eval.core import delay_input as study
    from exo_eval.core.bags import read_trial
    from exo_eval.core.errors import ExoEvalError
    try:
        model = load_model(args.model)
        if args.timeseries:
            mass = study.SIM_MEDIAN_MASS_KG if args.mass is None else args.mass
            trial, source = study.timeseries_trial(args.timeseries, mass), args.timeseries
        else:
            trial, source = read_trial(args.bag), args.bag
    except (ExoEvalError, ExoControllerError) as exc:
        return _error('delay-input', exc)
    outs = study.infer_delays(model, trial)
    rows = study.delay_rows(trial, outs)
    for row in rows:
        print(f"delay input {row['delay_input_s'] * 1000:5.1f} ms: hip lead "
              f"{row['hip']['lead_ms']:6.1f} ms, r(GT) {row['hip']['r_gt_zero_lag']:.3f}; knee "
              f"lead {row['knee']['lead_ms']:6.1f} ms, r(GT) {row['knee']['r_gt_zero_lag']:.3f}",
              flush=True)
    doc = study.delay_document(args.model, source, trial, rows,
                               weights_sha256=model.card.get('weights_sha256'))
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / 'delay_input.json').write_text(json.dumps(doc, indent=2) + '\n')
    study.draw_delay_figure(args.figure, trial, outs, rows)
    print(f'delay input 0 -> 150 ms: hip output lead {rows[0]["hip"]["lead_ms"]:.0f} -> '
          f'{rows[-1]["hip"]["lead_ms"]:.0f} ms (slope {doc["hip_lead_per_delay_ms_per_ms"]:.2f})'
          f', knee {rows[0]["knee"]["lead_ms"]:.0f} -> {rows[-1]["knee"]["lead_ms"]:.0f} ms -> '
          f'{args.out / "delay_input.json"}, {args.figure}')
    return 0


def run_doc_tables(args: argparse.Namespace) -> int:
    """Print the markdown tables of docs/ecn_training.md.

    From the five ECN model cards: the per-terrain summary, the per-iteration table of
    --terrain and the seed-ensemble / distillation table; one delay-input table per
    --delay-json, and with --metrics the torque-delay table of --condition.
    """
    from exo_eval.core import doc_tables
    from exo_eval.core.errors import ExoEvalError
    try:
        cards = doc_tables.read_cards(args.models)
        delays = [(p, json.loads(Path(p).read_text())) for p in args.delay_json]
        metrics = json.loads(Path(args.metrics).read_text()) if args.metrics else None
        torque_table = (doc_tables.torque_delay_table(metrics, args.condition)
                        if metrics is not None else None)
    except (ExoEvalError, OSError, ValueError) as exc:
        return _error('doc-tables', exc)
    print(doc_tables.summary_table(cards))
    print()
    print(doc_tables.iteration_table(cards[args.terrain]))
    print()
    print(doc_tables.distillation_table(cards))
    for path, doc in delays:
        print(f'\n{path}:\n')
        print(doc_tables.delay_input_table(doc))
    if torque_table is not None:
        print(f'\n{args.metrics} ({args.condition}):\n')
        print(torque_table)
    return 0


def run_card_metrics(args: argparse.Namespace) -> int:
    """Write each evaluated model's results into models/<name>/model_card.json.

    metrics.reference_gait from --eval (the sample bags), metrics.transfer from --transfer,
    metrics.delay_input from --delay; a model of the evaluation without a folder under
    --models is skipped.
    """
    from exo_controller.core.errors import ExoControllerError
    from exo_controller.core.model_io import load_model
    from exo_eval.core.card_metrics import card_metrics, rewrite_card_metrics
    from exo_eval.core.errors import ExoEvalError
    sources = (str(args.eval / 'metrics.json'),
               str(args.transfer / 'metrics.json') if args.transfer else '',
               str(args.delay) if args.delay else '')
    try:
        doc = json.loads((args.eval / 'metrics.json').read_text())
        delay = json.loads(args.delay.read_text()) if args.delay else None
        transfer = (json.loads((args.transfer / 'metrics.json').read_text())
                    if args.transfer else None)
    except (OSError, ValueError) as exc:
        return _error('card-metrics', exc)
    for name in sorted({r['model'] for r in doc['table']}):
        folder = args.models / name
        if not folder.is_dir():
            continue
        try:
            card = load_model(folder).card
            metrics = card_metrics(card.get('metrics', {}), name, doc, transfer, delay,
                                   command=args.command,
                                   weights_sha256=card.get('weights_sha256'), sources=sources)
            rewrite_card_metrics(folder, metrics)
        except (ExoControllerError, ExoEvalError) as exc:
            return _error('card-metrics', exc)
        print(f'{name}: metrics.reference_gait ({len(metrics["reference_gait"]["rows"])} rows)'
              + (', metrics.transfer' if 'transfer' in metrics else '')
              + (', metrics.delay_input' if 'delay_input' in metrics else ''))
    return 0
