"""``exo-eval``: dataset conversion and offline evaluation (contract command names).

Subcommands: ``convert gt24``, ``convert opensim``, ``convert ensemble``
(:mod:`exo_eval.cli_convert`), ``evaluate`` (:mod:`exo_eval.cli_evaluate`), ``transfer``
(:mod:`exo_eval.cli_transfer`), ``transfer-spread`` (:mod:`exo_eval.cli_transfer_spread`),
``gait-check`` (:mod:`exo_eval.cli_gait_check`) and
``tune-delay`` (:mod:`exo_eval.cli_tune_delay`), ``ros-replay`` (:mod:`exo_eval.cli_ros_replay`);
the study steps ``bag-classes``, ``delay-input``, ``doc-tables``, ``card-metrics``
(:mod:`exo_eval.cli_ecn_reports`) and ``sample-bags`` (:mod:`exo_eval.cli_sample_bags`);
``terrain-check`` (:mod:`exo_eval.cli_terrain_check`). Exit code 0 on success, 2 on bad input.
"""

from __future__ import annotations

import argparse
import os
import sys

# Set before numpy is imported (OpenBLAS reads it when it loads): the commands' matrices are
# small (a trial's (N, 64) layers), where a thread per core is slower than one and contends
# with other processes. An explicit setting in the environment wins.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')


def build_parser() -> argparse.ArgumentParser:
    """Return the full ``exo-eval`` argument parser."""
    from exo_eval import (cli_convert, cli_ecn_reports, cli_evaluate, cli_gait_check,
                          cli_ros_replay, cli_sample_bags, cli_terrain_check, cli_transfer,
                          cli_transfer_spread, cli_tune_delay)

    parser = argparse.ArgumentParser(prog='exo-eval', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True)
    cli_convert.add_parser(sub)
    cli_evaluate.add_parser(sub)
    cli_transfer.add_parser(sub)
    cli_transfer_spread.add_parser(sub)
    cli_gait_check.add_parser(sub)
    cli_tune_delay.add_parser(sub)
    cli_ros_replay.add_parser(sub)
    cli_ecn_reports.add_parsers(sub)
    cli_sample_bags.add_parser(sub)
    cli_terrain_check.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``exo-eval``; each subparser sets ``func(args) -> int``."""
    args = build_parser().parse_args(argv)
    return int(args.func(args))


if __name__ == '__main__':
    sys.exit(main())
