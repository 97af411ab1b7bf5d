"""``exo-eval transfer-spread``: several ``exo-eval transfer`` runs of one method, and the worst.

::

    exo-eval transfer-spread RUN [RUN ...] [--model ecn_level] [--out FILE.md]

Each RUN is the output folder of one ``exo-eval transfer`` (its ``metrics.json``), one per
trained draw of a method (a seed or a seed ensemble). Prints, and with ``--out`` writes, the
model's hip / knee torque cross-correlation per data set for every run, the means over the
sets, the ridge comparisons won, the targets each run meets, and the worst run's figures
(:mod:`exo_eval.core.transfer_spread`). A method meets the targets only if its worst run does.

Exit codes: 0 success, 2 bad input (a folder without metrics.json, the model not in a run).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from exo_eval import cli_help


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``transfer-spread`` on the ``exo-eval`` subparsers; sets ``func``."""
    parser = subparsers.add_parser(
        'transfer-spread', help='several transfer runs of one method side by side, and the '
        'worst', description=cli_help.description(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('runs', nargs='+', type=Path,
                        help='output folders of exo-eval transfer (one per trained draw)')
    parser.add_argument('--model', default='ecn_level',
                        help='model evaluated in the runs (default: %(default)s)')
    parser.add_argument('--out', type=Path, default=None, help='markdown file to write')
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Execute ``exo-eval transfer-spread``; returns the exit code."""
    from exo_eval.core.transfer_spread import run_summary, spread_markdown
    summaries = []
    for folder in args.runs:
        path = folder / 'metrics.json'
        try:
            document = json.loads(path.read_text(encoding='utf8'))
            summaries.append(run_summary(str(folder), document, args.model))
        except OSError as exc:
            print(f'exo-eval transfer-spread: error: {path}: cannot read '
                  f'({exc.strerror or exc})', file=sys.stderr)
            return 2
        except (ValueError, KeyError, TypeError) as exc:
            print(f'exo-eval transfer-spread: error: {path}: {exc}', file=sys.stderr)
            return 2
    text = spread_markdown(summaries, args.model)
    print(text, end='')
    if args.out is not None:
        try:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(text)
        except OSError as exc:
            print(f'exo-eval transfer-spread: error: cannot write {args.out} '
                  f'({exc.strerror or exc})', file=sys.stderr)
            return 2
    return 0
