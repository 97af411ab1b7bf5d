"""``exo-sim`` command line: simulation, human policy, ECN and MCN training.

Subcommands: ``train-hcn`` (PPO human policy), ``publish-policy``, ``train-ecn``, ``walk`` (one
simulated trial), ``walk-table``, ``train-mcn`` and ``mcn-check`` (musculoskeletal tier,
docs/musculoskeletal.md); the pipeline steps ``select-hcn``, ``average-ppo``
(:mod:`exo_sim.cli_hcn_steps`), ``ecn-sim-table`` and ``train-ecn-all``
(:mod:`exo_sim.cli_ecn_steps`).

Examples::

    exo-sim train-hcn --steps 4000000 --out runs/hcn            # background job, resumable
    exo-sim train-hcn --smoke --out /tmp/hcn                     # CI smoke (< 60 s)
    exo-sim walk --speed 1.2 --slope 0 --duration 30 --out out/walk_level
    exo-sim walk --speed 1.2 --slope 5 --duration 30 --ecn ecn_incline_5 --out out/walk_ecn
"""

from __future__ import annotations

import argparse
import sys

from exo_sim.cli_options import add_rollout_option, add_scale_out_options, resolve_workers


def _add_train(sub) -> None:
    from exo_sim.core.sim.model_builder import FOOT_MODELS
    p = sub.add_parser('train-hcn', help='train the human control policy with PPO')
    p.add_argument('--steps', type=int, default=4_000_000, help='total environment steps')
    p.add_argument('--out', default=None, help='run folder (default runs/hcn)')
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--n-envs', type=int, default=4)
    p.add_argument('--resume', action='store_true', help='continue from the last checkpoint')
    p.add_argument('--checkpoint-s', type=float, default=300.0,
                   help='seconds between checkpoints')
    p.add_argument('--learning-rate', type=float, default=3e-4,
                   help='Adam step size (also applied to a resumed run)')
    p.add_argument('--reward-version', type=int, default=None,
                   help='reward of hcn.reward.REWARD_VERSIONS (default: REWARD_VERSION, 3)')
    p.add_argument('--speed-regulation', action='store_true',
                   help='train with the outer speed loop (speed_regulator.py) in the '
                        'environment: the policy\'s speed input follows the measured speed')
    p.add_argument('--speed-input-range', type=float, nargs=2, default=(0.45, 2.15),
                   metavar=('LO', 'HI'),
                   help='bounds of the regulated speed input during training, m/s '
                        '(default 0.45 2.15, as the committed policy; with --speed-regulation)')
    p.add_argument('--late-slopes', default=None,
                   help='comma-separated slopes (deg) drawn beyond the curriculum; repeat one '
                        'to draw it more often (default -10,-10,-5,0,5,10,10; write '
                        '--late-slopes=-10,...)')
    p.add_argument('--corner-envs', type=int, default=0,
                   help='environments that draw small bodies, 1.7-2.0 m/s, +5/+10 deg '
                        'beyond the curriculum (train.CORNER_RANGES; default 0)')
    p.add_argument('--gait-styles', action='store_true',
                   help='draw a gait style per episode: the human follows a varied reference '
                        '(hip offset and range, knee flexion, ankle offset, stride period; '
                        'exo_sim.core.sim.reference.STYLE_RANGES; planar human)')
    p.add_argument('--human', choices=('planar', 'myoleg'), default='planar',
                   help='human model: planar (torque-driven; default) or myoleg (80 muscles: '
                        'a residual policy on its reference-tracking controller, random exo '
                        'assistance; hcn/myoleg_env.py)')
    p.add_argument('--foot', choices=FOOT_MODELS, default='capsule',
                   help="the planar human's foot: capsule (one rigid sole; default) or toes "
                        '(a passive toe joint; sim/model_builder.py); recorded in the card, '
                        'walks with the policy use it')
    p.add_argument('--smoke', action='store_true',
                   help='tiny run for CI: 512 steps, small rollouts')
    add_scale_out_options(p, 'processes (or Ray actors) stepping the environments, at most '
                          '--n-envs of them; with --rollout lockstep the weights do not '
                          'depend on it')
    add_rollout_option(p)
    p.set_defaults(func=_run_train)


def _stop_on_sigterm(signum, frame) -> None:
    raise KeyboardInterrupt(f'signal {signum}')


#: Initial log standard deviation of the myoleg human's residual actions.
MYOLEG_LOG_STD_INIT = -1.5
#: Times train-hcn resumes from its last checkpoint after losing an environment worker.
WORKER_LOSS_RESUMES = 3


def _run_train(args) -> int:
    import signal
    from exo_sim.core.hcn.train import default_out_dir, train, TrainConfig
    # SIGTERM and SIGINT (also for a background job, where SIGINT starts out ignored) stop
    # training cleanly: the final checkpoint and export are written in train()'s finally.
    signal.signal(signal.SIGTERM, _stop_on_sigterm)
    signal.signal(signal.SIGINT, signal.default_int_handler)
    from exo_sim.core.hcn.reward import REWARD_VERSION
    out = args.out or default_out_dir()
    version = args.reward_version or REWARD_VERSION
    common = {'out_dir': out, 'seed': args.seed, 'resume': args.resume,
              'reward_version': version, 'learning_rate': args.learning_rate,
              'speed_regulation': args.speed_regulation,
              'speed_input_range_mps': tuple(args.speed_input_range),
              'late_slopes_deg': (tuple(float(v) for v in args.late_slopes.split(','))
                                  if args.late_slopes else None),
              'corner_envs': args.corner_envs, 'ray_address': args.ray_address,
              'rollout': args.rollout, 'gait_styles': args.gait_styles,
              'human': args.human, 'foot': args.foot}
    if args.human == 'myoleg':
        # the residual starts near the controller alone: action noise std 0.22 (x 0.5 N*m/kg)
        common['log_std_init'] = MYOLEG_LOG_STD_INIT
    # run size: the CI smoke's, or the options'
    size = ({'total_steps': 512, 'n_envs': 2, 'n_steps': 128, 'batch_size': 128, 'n_epochs': 2,
             'checkpoint_s': 1e9} if args.smoke else
            {'total_steps': args.steps, 'n_envs': args.n_envs, 'checkpoint_s': args.checkpoint_s})
    from dataclasses import replace
    from exo_sim.core.errors import ConfigError
    from exo_sim.core.scale.workers import WorkerLostError
    workers = resolve_workers(args, 'train-hcn')
    if workers is None:
        return 2
    try:
        cfg = TrainConfig(**common, **size, workers=workers)
    except ConfigError as exc:
        print(f'train-hcn: {exc}', file=sys.stderr)
        return 2
    for attempt in range(WORKER_LOSS_RESUMES + 1):
        try:
            train(cfg)
            return 0
        except ConfigError as exc:
            print(f'train-hcn: {exc}', file=sys.stderr)
            return 2
        except KeyboardInterrupt:
            print('train-hcn: stopped; last checkpoint and policy_latest written', flush=True)
            return 130
        except WorkerLostError as exc:
            if attempt == WORKER_LOSS_RESUMES:
                print(f'train-hcn: {exc}; gave up after {attempt} resumes (the last '
                      'checkpoint is written: rerun with --resume)', file=sys.stderr)
                return 1
            # train() wrote a checkpoint on the way out; new workers continue from it
            print(f'train-hcn: {exc}; resuming from the last checkpoint ({attempt + 1} of '
                  f'{WORKER_LOSS_RESUMES})', flush=True)
            cfg = replace(cfg, resume=True)
    return 1


def _add_publish(sub) -> None:
    p = sub.add_parser('publish-policy', help='copy a run\'s policy to models/ with its card')
    p.add_argument('--run', required=True, help='training run folder (runs/hcn)')
    p.add_argument('--out', required=True, help='model folder (models/human_policy)')
    p.add_argument('--table', default=None, help='walk-table output folder (table.json)')
    p.add_argument('--command', required=True, help='training command(s), recorded verbatim')
    p.add_argument('--notes', default='', help='free text for the card')
    p.add_argument('--policy-dir', default=None,
                   help='exported policy to publish (default <run>/policy_latest)')
    p.add_argument('--log', action='append', default=None,
                   help='progress.csv of each job, oldest first (repeat; default '
                   '<run>/progress.csv)')
    p.set_defaults(func=_run_publish)


def _run_publish(args) -> int:
    import json
    from pathlib import Path
    from exo_sim.core.hcn.publish import publish_policy
    table = (json.loads((Path(args.table) / 'table.json').read_text()) if args.table
             else None)
    out = publish_policy(args.run, args.out, table=table, command=args.command,
                         notes=args.notes, policy_dir=args.policy_dir, log_paths=args.log)
    print(f'publish-policy: {out}')
    return 0


def _add_average(sub) -> None:
    p = sub.add_parser('average-policy',
                       help='average the parameters of exported checkpoints of one run')
    p.add_argument('--out', required=True, help='policy folder to write')
    p.add_argument('policies', nargs='+', help='exported policy folders (oldest first)')
    p.set_defaults(func=_run_average)


def _run_average(args) -> int:
    from exo_sim.core.errors import PolicyFileError
    from exo_sim.core.hcn.policy import average_policies, load_policy, save_policy
    try:
        policies = [load_policy(f) for f in args.policies]
        ranges = {tuple(p.card.get('speed_input_range_mps', ())) for p in policies}
        if len(ranges) > 1:
            raise PolicyFileError(', '.join(args.policies), 'trained with different '
                                  f'speed-input ranges: {sorted(ranges)}')
        avg = average_policies(policies)
    except PolicyFileError as err:
        print(f'average-policy: {err}', file=sys.stderr)
        return 2
    last = policies[-1].card
    extra = {'training': {**last.get('training', {}),
                          'averaged_from': [{'policy': p.card['path'],
                                             'steps': p.card.get('training', {}).get('steps')}
                                            for p in policies]}}
    if 'speed_input_range_mps' in last:
        extra['speed_input_range_mps'] = last['speed_input_range_mps']
    save_policy(args.out, avg, extra)
    print(f'average-policy: {len(policies)} policies -> {args.out}')
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Parser with all subcommands."""
    parser = argparse.ArgumentParser(prog='exo-sim', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', required=True)
    _add_train(sub)
    _add_publish(sub)
    _add_average(sub)
    from exo_sim import (cli_ecn_steps, cli_hcn_steps, cli_mcn, cli_terrain, cli_train_ecn,
                         cli_walk)
    cli_train_ecn.add_parser(sub)
    cli_walk.add_parser(sub)
    cli_mcn.add_parser(sub)
    cli_terrain.add_parser(sub)
    cli_hcn_steps.add_parsers(sub)
    cli_ecn_steps.add_parsers(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Entry point; returns the exit code."""
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == '__main__':
    sys.exit(main())
