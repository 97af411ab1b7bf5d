"""``exo-eval ros-replay``: replay a trial bag through the controller on ROS, in one command.

::

    exo-eval ros-replay --bag BAG --model M [--rate R] [--record OUT] [--figures]
                        [--timeout-s T] --out DIR

The launch file of a pip-only install (``ros2 launch`` is not on PyPI): starts ecn_node (model
M, one command per sample, reliable input), evaluator_node (writing metrics.json, table1.md,
table1.csv and report.md into DIR), recorder_node (only with --record: the run as an MCAP
bag OUT, with the replay and recorder status topics; see docs/recording.md) and replay_node
(BAG at R times real time) as ``ros2 run`` processes in the user's ROS_DOMAIN_ID, waits for
discovery and for the replay and the evaluation to end, stops every node with SIGINT and
prints a one-line summary. Node logs go to DIR/logs/<node>.log; progress goes to stderr.

Exit codes: 0 every node exited 0 and the metrics were written; 1 a node failed or timed out
(its name and the tail of its log are printed); 2 bad input (bag, model, rate, an existing
--out or --record); 130 interrupted (the nodes are stopped and the recording closed).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from exo_eval import cli_help

#: Seconds added to the replay's own duration before a node counts as hung.
TIMEOUT_MARGIN_S = 120.0


def add_parser(subparsers) -> argparse.ArgumentParser:
    """Register ``ros-replay`` on the ``exo-eval`` subparsers; sets ``func``."""
    parser = subparsers.add_parser(
        'ros-replay', help='replay a bag through ecn_node on ROS, evaluate (and record) it',
        description=cli_help.description(__doc__),
        formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--bag', required=True, type=Path, help='trial bag folder to replay')
    parser.add_argument('--model', required=True,
                        help='model folder, or a model name under models/ (e.g. ecn_level)')
    parser.add_argument('--rate', type=parse_rate, default=1.0,
                        help='replay real-time factor, 0 < R <= 1000 (default 1)')
    parser.add_argument('--record', type=Path, default=None,
                        help='also record the run to this bag folder (must not exist)')
    parser.add_argument('--figures', action='store_true',
                        help='the evaluator also draws its PNG figures')
    parser.add_argument('--timeout-s', type=parse_rate, default=None,
                        help='longest wait for the replay and for the evaluator, s '
                             f'(default: bag duration / rate + {TIMEOUT_MARGIN_S:g})')
    parser.add_argument('--out', required=True, type=Path,
                        help="folder for the evaluator's output and the logs (new or empty)")
    parser.set_defaults(func=run)
    return parser


def parse_rate(text: str) -> float:
    """Parse a finite number in (0, 1000] (argparse type)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number, found {text!r}') from None
    if not (math.isfinite(value) and 0 < value <= 1000):
        raise argparse.ArgumentTypeError(f'expected 0 < value <= 1000, found {text!r}')
    return value


def _err(message: str) -> int:
    print(f'exo-eval ros-replay: {message}', file=sys.stderr)
    return 2


def run(args: argparse.Namespace) -> int:
    """Execute ``exo-eval ros-replay``; returns the exit code (see module doc)."""
    from exo_controller.core.discovery import apply_localhost_discovery_default
    from exo_controller.core.errors import ExoControllerError
    from exo_controller.core.model_io import load_model
    from exo_eval.core.bags import read_trial_metadata
    from exo_eval.core.errors import ExoEvalError
    from exo_eval.launch import user_env
    from exo_eval.pipeline import (launch_replay, recorder_counts, ReplayLaunch, STATUS_TOPICS,
                                   TOPICS)

    try:
        trial = read_trial_metadata(args.bag)
    except ExoEvalError as exc:
        return _err(f'--bag: {exc}')
    try:
        model = load_model(args.model)
    except ExoControllerError as exc:
        return _err(f'--model: {exc}')
    out = args.out
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        return _err(f'--out {out}: exists and is not an empty folder, not overwriting')
    if args.record is not None and args.record.exists():
        return _err(f'--record {args.record}: exists already, not overwriting')
    try:
        (out / 'logs').mkdir(parents=True, exist_ok=True)
        if args.record is not None:
            args.record.resolve().parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        return _err(f'cannot create the output folders: {exc}')
    duration_s = float(trial.get('duration_s') or 0.0)
    timeout_s = args.timeout_s or duration_s / args.rate + TIMEOUT_MARGIN_S

    # the probe of this process must discover like the nodes do
    apply_localhost_discovery_default()
    launch = ReplayLaunch(
        bag=args.bag.resolve(), model=str(model.path.resolve()),
        model_name=model.path.name, out_dir=out.resolve(), logs=(out / 'logs').resolve(),
        rate=args.rate, record=args.record.resolve() if args.record is not None else None,
        env=user_env(), figures=args.figures, timeout_s=timeout_s,
        # replay_node publishes reliable: a reliable reader drops no sample
        ecn_params={'sensor_qos': 'reliable'},
        # the status topics too: docs/foxglove_layout.json shows them beside the signals
        record_topics=tuple(TOPICS + STATUS_TOPICS))
    t0 = time.monotonic()
    print(f"ros-replay: {trial.get('subject')}/{trial.get('condition')} "
          f'({duration_s:.1f} s) with {model.path.name} at {args.rate:g}x', file=sys.stderr)
    try:
        result = launch_replay(launch, progress=lambda line: print(f'  {line}', file=sys.stderr,
                                                                   flush=True))
    except KeyboardInterrupt:
        print('exo-eval ros-replay: interrupted; nodes stopped', file=sys.stderr)
        return 130
    except TimeoutError as exc:
        print(f'exo-eval ros-replay: {exc}; nodes stopped, logs in {out / "logs"}',
              file=sys.stderr)
        return 1
    failed = {name: code for name, code in result.returncodes.items() if code != 0}
    if failed or result.metrics is None:
        for name, text in result.logs.items():
            if name in failed or (result.metrics is None and name == 'evaluator_node'):
                tail = '\n'.join(text.strip().splitlines()[-8:])
                print(f'--- {name} (exit {result.returncodes.get(name)}), last lines of '
                      f'{out / "logs" / (name + ".log")} ---\n{tail}', file=sys.stderr)
        print(f'exo-eval ros-replay: failed: exit codes {result.returncodes}'
              + ('' if result.metrics is not None else ', no metrics written'), file=sys.stderr)
        return 1
    record = result.metrics['trials'][0]
    counts = result.stream_counts
    lost = result.lost(int(trial.get('n_samples') or 0))
    line = (f"ros-replay: {record['subject']}/{record['condition']} at {args.rate:g}x: "
            f"{counts.get('samples')} samples, {lost} lost (no ground truth or no command); "
            f"xcorr hip {record['xcorr']['hip_torque']:.3f} knee "
            f"{record['xcorr']['knee_torque']:.3f}; {out / 'metrics.json'}")
    if launch.record is not None:
        rec = recorder_counts(launch.record)
        line += f"; recorded {rec.get('received')} messages to {args.record}"
    print(f'{line}; {time.monotonic() - t0:.1f} s', flush=True)
    return 0
