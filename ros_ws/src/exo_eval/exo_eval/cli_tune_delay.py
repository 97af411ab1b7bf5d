"""``exo-eval tune-delay``: the torque delay per condition with the most net assistance power.

::

    exo-eval tune-delay --bags DIR --models DIR [--model NAME] [--sweep 0:0.15:0.01]
                        [--fixed 0] --out DIR

Evaluates every trial at each torque delay of the sweep (as ``exo-eval evaluate --delays``),
picks per condition the delay whose mean net predicted power (hip + knee, W/kg) is highest
(:mod:`exo_eval.core.delay_tuning`), and writes delay_table.json (the ``output_delay_s`` per
condition for ecn_node), delay_table.md and the sweep's metrics.json into --out. Tune on
development data only (docs/validation.md). Exit codes: 0 done, 2 bad input, 1 nothing evaluated.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from exo_controller.core.errors import ExoControllerError

from exo_eval import cli_help

#: Longest delay a sweep may hold, s (the paper studies 50-150 ms).
MAX_SWEEP_S = 0.5


def parse_sweep(text: str) -> list[float]:
    """Parse ``START:STOP:STEP`` (inclusive) or a comma list of seconds (argparse type)."""
    try:
        if ':' in text:
            start, stop, step = (float(v) for v in text.split(':'))
            if not step > 0:
                raise ValueError
            n = int(round((stop - start) / step)) + 1
            values = [round(start + i * step, 6) for i in range(max(n, 0))]
        else:
            values = [float(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected START:STOP:STEP or a comma list of seconds, "
                                         f"found {text!r}") from None
    values = sorted(set(values))
    if not values or len(values) > 200 or any(not 0.0 <= v <= MAX_SWEEP_S for v in values):
        raise argparse.ArgumentTypeError(f'sweep must hold 1-200 delays in 0..{MAX_SWEEP_S:g} s, '
                                         f'found {text!r}')
    return values


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``tune-delay`` on the ``exo-eval`` subparsers; sets ``func``."""
    parser = subparsers.add_parser(
        'tune-delay', help='pick the torque delay per condition with the most net power',
        description=cli_help.description(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--bags', required=True, type=Path, help='a bag or a folder of bags')
    parser.add_argument('--models', required=True, type=Path, help='folder of models/<name>/')
    parser.add_argument('--model', default=None, help='force one model for every trial')
    parser.add_argument('--sweep', type=parse_sweep, default=parse_sweep('0:0.15:0.01'),
                        help='delays to try, s: START:STOP:STEP or a comma list '
                             '(default 0:0.15:0.01)')
    parser.add_argument('--fixed', type=float, default=0.0,
                        help='delay the gain is reported against, s (default 0; must be in '
                             'the sweep)')
    parser.add_argument('--quiet', action='store_true', help='no progress bar')
    parser.add_argument('--out', required=True, type=Path, help='output folder')
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Execute ``exo-eval tune-delay``; returns the exit code."""
    from exo_eval.core import delay_tuning
    from exo_eval.core.bags import find_bags, read_trial
    from exo_eval.core.document import build_metrics_document, dumps_document
    from exo_eval.core.errors import ExoEvalError
    from exo_eval.core.evaluate import evaluate_trials, evaluation_settings, iter_with_progress

    def err(msg: str) -> None:
        print(f'exo-eval tune-delay: {msg}', file=sys.stderr)

    start = time.perf_counter()
    if args.fixed not in args.sweep:
        err(f'error: the fixed delay {args.fixed:g} s is not in the sweep {args.sweep}')
        return 2
    try:
        bags = find_bags(args.bags)
        if not bags:
            err(f'error: no trial bags found under {args.bags}')
            return 2
        trials = (read_trial(b) for b in iter_with_progress(bags, 'tune-delay',
                                                            enabled=not args.quiet))
        result = evaluate_trials(trials, models_dir=args.models, model=args.model,
                                 delays_s=args.sweep, with_profiles=False, on_skip=err)
        if not result.records:
            err('error: nothing evaluated')
            return 1
        table = delay_tuning.tune(result.records, fixed_delay_s=args.fixed)
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / 'delay_table.json').write_text(json.dumps(table, indent=1) + '\n')
        (args.out / 'delay_table.md').write_text(delay_tuning.table_markdown(table))
        (args.out / 'metrics.json').write_text(dumps_document(build_metrics_document(
            result.records, models=result.models,
            settings={**evaluation_settings(delays_s=args.sweep, forced_model=args.model),
                      'tuning': table['criterion']})))
    except (ExoEvalError, ExoControllerError, ValueError) as exc:
        err(f'error: {exc}')
        return 2
    except OSError as exc:
        err(f'error: cannot write to {args.out} ({exc.strerror or exc})')
        return 2
    for cond, e in table['conditions'].items():
        print(f"{cond}: output_delay_s {e['output_delay_s']:g} s, net power "
              f"{e['net_power_w_kg']:.4f} W/kg ({e['gain_w_kg']:+.4f} vs {args.fixed:g} s)")
    print(f'tune-delay: {len(table["conditions"])} condition(s), {len(args.sweep)} delays, '
          f'{time.perf_counter() - start:.1f} s; wrote {args.out}/delay_table.json')
    return 0
