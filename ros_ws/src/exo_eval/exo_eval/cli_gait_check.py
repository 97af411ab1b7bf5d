"""``exo-eval gait-check``: a simulated walk's mean moments against an adult ensemble table.

::

    exo-eval gait-check --walk out/walk/summary.json --table winter_natural.csv --out DIR

The simulator-first target of docs/validation.md: hip and knee moment r >= 0.9 with the adult
table, flexion and extension peaks within 25 %. Writes gait_check.json and gait_check.png into
--out and prints one line per joint. Exit codes: 0 done (whether or not the target is met; the
JSON says), 2 bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from exo_eval import cli_help


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``gait-check`` on the ``exo-eval`` subparsers; sets ``func``."""
    parser = subparsers.add_parser(
        'gait-check', help="compare a simulated walk's mean moments with an adult table",
        description=cli_help.description(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--walk', required=True, type=Path,
                        help='summary.json of an exo-sim walk (with profiles)')
    parser.add_argument('--table', required=True, type=Path,
                        help='ensemble table CSV (Winter layout, extensor-positive moments)')
    parser.add_argument('--out', required=True, type=Path, help='output folder')
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Execute ``exo-eval gait-check``; returns the exit code."""
    from exo_eval.core import gait_check
    from exo_eval.core.ensemble_table import read_ensemble_table
    from exo_eval.core.errors import ExoEvalError

    try:
        table = read_ensemble_table(args.table)
        phase, curves, summary = gait_check.read_walk_profiles(args.walk)
        checks = gait_check.compare(phase, curves, table)
    except ExoEvalError as exc:
        print(f'exo-eval gait-check: error: {exc}', file=sys.stderr)
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    doc = gait_check.checks_to_json(checks, walk=str(args.walk), table=args.table.name)
    doc['walk_speed_mps'] = summary.get('mean_speed_mps')
    (args.out / 'gait_check.json').write_text(json.dumps(doc, indent=1) + '\n')
    gait_check.draw(checks, table.phase, args.out / 'gait_check.png',
                    f'{args.walk.parent.name} vs {args.table.stem}')
    for c in checks:
        print(f'{c.joint}: moment r {c.r_moment:.2f}, angle r {c.r_angle:.2f}, flexion peak '
              f'x{c.peak_ratio["flexion_peak"]:.2f}, extension peak '
              f'x{c.peak_ratio["extension_peak"]:.2f}: '
              f'{"meets" if c.meets_target else "misses"} the target')
    print(f'gait-check: wrote {args.out}/gait_check.json and gait_check.png')
    return 0
