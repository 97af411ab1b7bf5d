"""``exo-sim select-hcn`` and ``exo-sim average-ppo``: choosing and averaging PPO checkpoints.

``select-hcn`` scores every new checkpoint of a training run on the 45-walk target table into
``<run>/select.json`` (:mod:`exo_sim.core.hcn.select`) and prints the ranking; ``average-ppo``
writes a new run folder from the parameter mean of PPO checkpoints, which ``train-hcn --resume``
fine-tunes (:mod:`exo_sim.core.hcn.ppo_average`). Exit codes: 0 done, 2 bad input.

::

    exo-sim select-hcn --run runs/hcn3 --duration 20 [--min-steps 6400000]
    exo-sim average-ppo --run runs/hcn10 --steps 11220460 13862380 --out runs/hcn14
    exo-sim average-ppo --run runs/hcn14 runs/hcn15 --from-steps 13862381 --out runs/hcn16
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def add_parsers(sub) -> None:
    """Register ``select-hcn`` and ``average-ppo``."""
    p = sub.add_parser('select-hcn', help="score a training run's checkpoints on the walk table",
                       description=__doc__.split('\n\n')[0],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--run', required=True, type=Path, help='training run folder (runs/hcn)')
    p.add_argument('--duration', type=float, default=20.0, help='simulated s per walk')
    p.add_argument('--min-steps', type=int, default=0, help='skip earlier checkpoints')
    p.add_argument('--every', type=int, default=1, help='score every n-th new checkpoint')
    p.add_argument('--speed-input-range', type=float, nargs=2, default=None,
                   metavar=('LO', 'HI'),
                   help='speed-input bounds the run trained with (m/s); default: from '
                        'train_state.json when it trained with --speed-regulation, else none')
    p.set_defaults(func=run_select)

    p = sub.add_parser('average-ppo',
                       help='a resumable run from the parameter mean of PPO checkpoints',
                       description=__doc__.split('\n\n')[0],
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument('--run', required=True, type=Path, nargs='+', help='source run folder(s)')
    p.add_argument('--steps', type=int, nargs='*', default=[],
                   help='checkpoint step counts (one source run only)')
    p.add_argument('--from-steps', type=int, help='all checkpoints from this step count ...')
    p.add_argument('--to-steps', type=int, help='... up to this one (inclusive)')
    p.add_argument('--out', required=True, type=Path, help='new run folder')
    p.set_defaults(func=run_average)


def run_select(args) -> int:
    """Execute ``exo-sim select-hcn``; returns the exit code."""
    from exo_sim.core.errors import ExoSimError
    from exo_sim.core.hcn.select import ranked, select_checkpoints

    def report(row: dict) -> None:
        print(f"{row['steps']}: no fall {row['no_fall']}/45, within 10 % {row['within_10pct']}, "
              f"hip r {row['hip_r']}, knee r {row['knee_r']}, angles r {row['hip_angle_r']} / "
              f"{row['knee_angle_r']} ({row['wall_s']} s); failed: "
              f"{', '.join(row['failed'])}; off speed: {', '.join(row['off_speed'])}", flush=True)

    try:
        done = select_checkpoints(args.run, args.duration, min_steps=args.min_steps,
                                  every=args.every,
                                  speed_input_range_mps=(tuple(args.speed_input_range)
                                                         if args.speed_input_range else None),
                                  progress=report)
    except ExoSimError as err:
        print(f'exo-sim select-hcn: {err}', file=sys.stderr)
        return 2
    print('ranked (no_fall + within_10pct, then hip r + knee r):')
    for d in ranked(done)[:8]:
        print(f"  {d['steps']}: {d['no_fall']} / {d['within_10pct']}, hip {d['hip_r']}, "
              f"knee {d['knee_r']}")
    return 0


def run_average(args) -> int:
    """Execute ``exo-sim average-ppo``; returns the exit code."""
    from exo_sim.core.errors import ExoSimError
    from exo_sim.core.hcn.ppo_average import average_checkpoints, checkpoint_sources
    try:
        sources = checkpoint_sources(args.run, args.steps, args.from_steps, args.to_steps)
    except ExoSimError as err:
        print(f'exo-sim average-ppo: {err}', file=sys.stderr)
        return 2
    zip_path = average_checkpoints(sources, args.run, args.out)
    print(f'average-ppo: mean of {len(sources)} checkpoints -> {zip_path}')
    return 0
