"""``exo-sim train-ecn``: train one terrain's ECN with the human policy in the loop (Eq. 2).

Examples::

    exo-sim train-ecn --terrain level --out models/ecn_level --log runs/ecn/level
    exo-sim train-ecn --terrain incline_5 --out /tmp/ecn --smoke      # CI, < 30 s
    # a grid of runs (terrains x seeds), each in <out>/<terrain>_seed<seed>/ (ecn_grid.py)
    exo-sim train-ecn --terrain all --seeds 0,3 --out runs/ecn_grid --ray-address auto
"""

from __future__ import annotations

import argparse
import shlex
import sys


def add_parser(sub) -> None:
    """Register ``train-ecn``."""
    from exo_sim.core.sim.model_builder import FOOT_MODELS
    from exo_sim.core.ecn import method
    from exo_sim.core.ecn.dataset import TERRAIN_SLOPES_DEG
    p = sub.add_parser('train-ecn', help='train an ECN in the simulation (paper Eq. 2)')
    p.add_argument('--terrain', required=True,
                   help=f"terrain: one of {', '.join(sorted(TERRAIN_SLOPES_DEG))} (level, "
                   "+5/+10 deg, -5/-10 deg); several comma-separated, or 'all', for a grid")
    p.add_argument('--seeds', default=None,
                   help='comma-separated seeds for a grid of runs (terrains x seeds), each '
                   'seed with its own ensemble SEED.. (default: --seed, one run per terrain)')
    p.add_argument('--out', required=True,
                   help='model folder to write (models/ecn_<terrain>); for a grid (several '
                   'terrains or --seeds) the folder of the run folders <terrain>_seed<seed>/')
    p.add_argument('--log', default=None,
                   help='run folder for iterations.jsonl and checkpoints (runs/ecn/<terrain>); '
                   'a grid run logs into its own run folder')
    p.add_argument('--iterations', type=int, default=6, help='max collect+fit iterations')
    p.add_argument('--episodes', type=int, default=10, help='episodes per iteration')
    p.add_argument('--episode-s', type=float, default=15.0, help='simulated s per episode')
    p.add_argument('--fit-steps', type=int, default=4000, help='Adam steps per fit')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--policy', default='', help='human policy folder (default '
                   'models/human_policy)')
    p.add_argument('--extra-policy', action='append', default=[],
                   help='another human policy folder (repeat): episodes cycle through the '
                   'main and the extra policies (gait-style randomization)')
    p.add_argument('--hip-offset', default='{:g},{:g}'.format(*method.HIP_OFFSET_RANGE_RAD),
                   help='hip angle offset range drawn per episode, rad: LO,HI, added to the '
                   'sensed (pelvis-relative) hip angle (default %(default)s; 0,0 = none)')
    p.add_argument('--no-mirror', action='store_true',
                   help='do not add the left/right mirrored copy of the data')
    p.add_argument('--target-lowpass-hz', type=float, default=method.TARGET_LOWPASS_HZ,
                   help='zero-phase low-pass cutoff of the biological moment targets, Hz '
                   '(default %(default)s; 0 = none, the raw simulated moments)')
    p.add_argument('--input-noise', type=float, default=method.INPUT_NOISE,
                   help='training-time Gaussian noise on the standardized kinematic inputs, in '
                   'feature standard deviations (default %(default)s; 0 = none)')
    p.add_argument('--gait-styles', action=argparse.BooleanOptionalAction,
                   default=method.GAIT_STYLES,
                   help='draw a gait style per episode (the human follows a varied reference: '
                   'hip offset and range, knee flexion, ankle offset, stride period; ranges '
                   'exo_sim.core.sim.reference.STYLE_RANGES; default %(default)s)')
    p.add_argument('--foot', choices=FOOT_MODELS, default=None,
                   help="the simulated human's foot model (exo_sim/core/sim/model_builder.py): "
                   'capsule (one rigid sole) or toes (a passive toe joint); default: the one '
                   'the human policy was trained with (its card)')
    p.add_argument('--ensemble', type=int, default=3,
                   help='networks trained with seeds SEED, SEED+1, ...; their mean is distilled '
                   'into the shipped one (default 3; 1 = one network)')
    p.add_argument('--distill-episodes', type=int, default=30,
                   help='episodes of the distillation stage: a fresh network is fitted to the '
                   'mean of the trained ones on walks with it in the loop and shipped (default '
                   '30; 0 = ship the trained network, needs --ensemble 1)')
    p.add_argument('--distill-steps', type=int, default=6000,
                   help='Adam steps of the distillation fit (default 6000)')
    p.add_argument('--distill-input-noise', type=float, default=None,
                   help="input noise of the distillation's student fit, feature standard "
                   'deviations (default: --input-noise)')
    p.add_argument('--human', choices=('planar', 'myoleg'), default='planar',
                   help='human model, as exo-sim walk --human; only planar can train an ECN '
                   'yet (myoleg is refused: its trained policy falls within seconds on level '
                   'ground, within about 2 s with an ECN on)')
    p.add_argument('--smoke', action='store_true',
                   help='CI smoke: 1 iteration, 2 episodes of 2 s, 200 Adam steps per '
                   'network, distillation on 1 episode with 100 steps')
    from exo_sim.cli_options import add_scale_out_options
    add_scale_out_options(p, 'processes collecting the episodes of a run, or for a grid the '
                          'runs at once; the data do not depend on it')
    p.set_defaults(func=run)


def run(args) -> int:
    """Train; exit 0 on success, 2 on bad settings or an unreadable policy."""
    from exo_sim.cli_options import resolve_workers
    from exo_sim.core.ecn import method
    from exo_sim.core.ecn.grid import parse_seeds, parse_terrains
    from exo_sim.core.ecn.training import train_ecn, TrainEcnConfig
    from exo_sim.core.errors import ExoSimError
    if args.human != 'planar':
        # the ECN's episodes need a human that walks for episode_s; the MyoLeg human falls
        # within seconds, sooner with assistance (docs/musculoskeletal.md)
        print(f'exo-sim train-ecn: --human {args.human} cannot train an ECN yet: its episodes '
              'need a human that walks for --episode-s, and the MyoLeg human falls within '
              'seconds on level ground (within about 2 s with an ECN on); use --human planar',
              file=sys.stderr)
        return 2
    try:
        terrains = parse_terrains(args.terrain)
        seeds = parse_seeds(args.seeds) if args.seeds is not None else [args.seed]
    except ExoSimError as err:
        print(f'exo-sim train-ecn: {err}', file=sys.stderr)
        return 2
    grid = len(terrains) > 1 or args.seeds is not None
    workers = resolve_workers(args, 'exo-sim train-ecn')
    if workers is None:
        return 2
    command = 'exo-sim train-ecn ' + ' '.join(shlex.quote(a) for a in sys.argv[2:]) \
        if len(sys.argv) > 2 and sys.argv[1] == 'train-ecn' else \
        f'exo-sim train-ecn --terrain {args.terrain} --out {args.out}'
    try:
        lo, hi = (float(v) for v in args.hip_offset.split(','))
    except ValueError:
        print(f'exo-sim train-ecn: --hip-offset must be LO,HI in rad, got {args.hip_offset!r}',
              file=sys.stderr)
        return 2
    try:
        # run size: the CI smoke's, or the options'
        size = (dict(iterations=1, episodes=2, episode_s=2.0, fit_steps=200, min_iterations=1,
                     distill_episodes=min(args.distill_episodes, 1), distill_steps=100)
                if args.smoke else
                dict(iterations=args.iterations, episodes=args.episodes,
                     episode_s=args.episode_s, fit_steps=args.fit_steps,
                     distill_episodes=args.distill_episodes, distill_steps=args.distill_steps))
        cfg = TrainEcnConfig(terrain=terrains[0], out_dir=args.out, log_dir=args.log,
                             policy=args.policy, extra_policies=tuple(args.extra_policy),
                             seed=args.seed, ensemble=args.ensemble,
                             hip_offset_range_rad=(lo, hi), mirror=not args.no_mirror,
                             target_lowpass_hz=args.target_lowpass_hz or None,
                             input_noise=args.input_noise,
                             distill_input_noise=args.distill_input_noise,
                             style_ranges=method.style_ranges(args.gait_styles),
                             foot=args.foot,
                             command=command, workers=workers,
                             ray_address=args.ray_address, **size)
        if grid:
            return _run_grid(cfg, args, terrains, seeds, workers)
        result = train_ecn(cfg, progress=lambda line: print(line, flush=True))
    except ExoSimError as err:
        print(f'exo-sim train-ecn: {err}', file=sys.stderr)
        return 2
    last = result.iterations[-1]
    print(f'train-ecn {args.terrain}: {len(result.iterations)} iterations '
          f'({"converged" if result.converged else "max iterations"}), '
          f'{last["aggregated_samples"]} samples, final loss {result.final_loss:.5f}, '
          f'bio/total hip {last["bio_fraction_hip"]:.3f}'
          + (f', distilled (RMS error {result.distillation["rms_error_nm"]} N*m)'
             if result.distillation else '')
          + f', {result.wall_time_s:.0f} s -> {result.model_dir}', flush=True)
    return 0


def _run_grid(cfg, args, terrains: list[str], seeds: list[int], workers: int) -> int:
    """Run the grid of ``cfg`` over terrains x seeds (exo_sim.core.ecn.grid); writes grid.json.

    :raises ExoSimError: bad settings or a failed run.
    """
    import json
    from pathlib import Path
    import time
    from exo_sim.core.ecn.grid import grid_jobs, run_grid
    from exo_sim.core.walk.runner import resolve_policy
    resolve_policy(cfg.policy)  # an unreadable policy fails here once, not in every job
    jobs = grid_jobs(cfg, args.out, terrains, seeds)
    t0 = time.monotonic()
    summaries = run_grid(jobs, workers=workers, ray_address=args.ray_address,
                         progress=lambda line: print(line, flush=True))
    wall_s = time.monotonic() - t0
    out = Path(args.out)
    (out / 'grid.json').write_text(json.dumps({
        'terrains': terrains, 'seeds': seeds, 'workers': workers,
        'ray_address': args.ray_address, 'wall_time_s': round(wall_s, 1),
        'runs': summaries}, indent=2) + '\n')
    print(f'train-ecn grid: {len(jobs)} runs ({len(terrains)} terrains x {len(seeds)} seeds) '
          f'in {wall_s:.0f} s, {workers} worker(s)'
          f"{', Ray ' + args.ray_address if args.ray_address else ''} -> {out / 'grid.json'}",
          flush=True)
    return 0
