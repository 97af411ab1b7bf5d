"""``exo-eval sample-bags``: build the shipped sample bags from the Schwartz 2008 curves.

::

    exo-eval sample-bags [--out data/samples] [--duration-s 20] [--force]

One bag ``SCHWARTZ_level_<speed>`` per speed class (VerySlow .. VeryFast), each the tiled
normative mean cycle (:func:`exo_eval.core.normative.normative_trial`). Existing bags are kept
unless --force. Prints one line per bag and a summary. Exit codes: 0 done, 2 bad input.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import time

from exo_eval import cli_help
from exo_eval.cli_options import out_parent


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``sample-bags`` on the ``exo-eval`` subparsers; sets ``func``."""
    parser = subparsers.add_parser(
        'sample-bags', help='build the sample bags from the Schwartz 2008 normative curves',
        parents=[out_parent('data/samples')], description=cli_help.description(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--duration-s', type=float, default=20.0,
                        help='length of each bag, s (default: %(default)s)')
    parser.add_argument('--force', action='store_true', help='replace existing sample bags')
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Execute ``exo-eval sample-bags``; returns the exit code."""
    from tqdm import tqdm
    from exo_eval.core.bags import write_trial
    from exo_eval.core.errors import ExoEvalError
    from exo_eval.core.normative import normative_trial, SPEED_CLASSES

    if not args.duration_s > 0:
        print(f'exo-eval sample-bags: error: --duration-s must be > 0, got {args.duration_s}',
              file=sys.stderr)
        return 2
    started = time.monotonic()
    written = []
    try:
        for name in tqdm(SPEED_CLASSES, desc='sample bags', unit='bag', file=sys.stderr):
            trial = normative_trial(name, duration_s=args.duration_s)
            out = args.out / f'{trial.subject}_{trial.condition}'
            if out.exists():
                if not args.force:
                    print(f'kept existing {out}')
                    continue
                shutil.rmtree(out)
            write_trial(trial, out)
            size = sum(p.stat().st_size for p in out.iterdir())
            written.append(out)
            print(f'wrote {out} ({name}, {len(trial.time_s)} samples, {size / 1e6:.2f} MB)')
    except ExoEvalError as exc:
        print(f'exo-eval sample-bags: error: {exc}', file=sys.stderr)
        return 2
    print(f'exo-eval sample-bags: {len(written)} bag(s) in {args.out}, '
          f'{time.monotonic() - started:.1f} s')
    return 0
