r"""``exo-sim train-terrain``: simulate walks on five slopes and fit the terrain selector.

Examples::

    exo-sim train-terrain --data runs/terrain_data --out models/terrain_selector
    exo-sim train-terrain --data /tmp/td --out /tmp/sel --walks-per-seed 1 --duration 8 \
        --transitions-per-ramp 1                                       # a small set

Step 1 simulates the walks of :func:`exo_sim.core.terrain.data.default_walks` into ``--data``
(one file per walk; walks already there are kept, so an interrupted run resumes). Step 2 fits
the classifier on the training seeds, measures it on the held-back test seeds and on the
level -> ramp -> level sequences (:mod:`exo_sim.core.terrain.train`; the joined sequences go to
``--data``/sequences for ``exo-eval terrain-check``), and writes the selector
folder with a card holding the command, the data and the measured figures. Progress on stdout,
then a one-line summary.
"""

from __future__ import annotations

import json
import shlex
import sys


def add_parser(sub) -> None:
    """Register ``train-terrain``."""
    from exo_controller.core.terrain_selector import SelectionConfig
    defaults = SelectionConfig()
    p = sub.add_parser('train-terrain',
                       help='simulate walks on five slopes and fit the terrain selector')
    p.add_argument('--data', required=True, help='folder of the simulated walks (made or '
                   'completed by this command)')
    p.add_argument('--out', required=True, help='selector folder to write '
                   '(models/terrain_selector)')
    p.add_argument('--walks-per-seed', type=int, default=5,
                   help='walks per terrain and data seed (default 5)')
    p.add_argument('--duration', type=float, default=15.0, help='simulated s per walk')
    p.add_argument('--transitions-per-ramp', type=int, default=2,
                   help='level -> ramp -> level sequences per ramp terrain (default 2)')
    p.add_argument('--test-walks-per-seed', type=int, default=3,
                   help='held-back walks per terrain and test seed (default 3)')
    p.add_argument('--hysteresis-strides', type=int, default=defaults.hysteresis_strides,
                   help='consecutive confident stride votes needed to switch (default '
                        f'{defaults.hysteresis_strides})')
    p.add_argument('--vote-probability', type=float, default=defaults.vote_probability,
                   help='class probability a stride needs to vote (default '
                        f'{defaults.vote_probability})')
    p.add_argument('--distance-quantile', type=float, default=0.99,
                   help='a stride farther from the training strides than this quantile of '
                        'their distances casts no vote (default 0.99)')
    p.add_argument('--no-distance-limit', action='store_true',
                   help='every stride votes, however unlike the training data')
    p.add_argument('--seed', type=int, default=0, help='fit seed')
    p.add_argument('--workers', type=int, default=1, help='processes simulating the walks')
    p.set_defaults(func=run)


def run(args) -> int:
    """Execute ``exo-sim train-terrain``; returns the exit code."""
    from exo_controller.core.terrain_selector import save_selector, SelectionConfig
    from exo_sim.core.errors import ExoSimError
    from exo_sim.core.terrain.data import (default_walks, generate, TEST_SEEDS, TRAIN_SEEDS,
                                           TRANSITION_SEED, write_sequences)
    from exo_sim.core.terrain.train import train_selector

    def say(msg: str) -> None:
        print(f'train-terrain: {msg}', flush=True)

    try:
        config = SelectionConfig(hysteresis_strides=args.hysteresis_strides,
                                 vote_probability=args.vote_probability)
        walks = default_walks(walks_per_seed=args.walks_per_seed,
                              test_walks_per_seed=args.test_walks_per_seed,
                              duration_s=args.duration,
                              transitions_per_ramp=args.transitions_per_ramp,
                              transition_part_s=min(args.duration, 10.0))
        say(f'{len(walks)} walks, {sum(w.episode.duration_s for w in walks):.0f} simulated s '
            f'into {args.data}')
        generate(args.data, walks, workers=args.workers, progress=say)
        say(f'{len(write_sequences(args.data))} level -> ramp -> level sequences joined in '
            f'{args.data}/sequences')
        quantile = None if args.no_distance_limit else args.distance_quantile
        if quantile is not None and not 0.0 < quantile <= 1.0:
            raise ValueError(f'--distance-quantile must be in (0, 1], found {quantile}')
        selector, record = train_selector(args.data, config=config, seed=args.seed,
                                          distance_quantile=quantile, progress=say)
    except (ExoSimError, ValueError) as exc:
        print(f'exo-sim train-terrain: error: {exc}', file=sys.stderr)
        return 2
    measured = record.pop('measured')
    training = {'command': 'exo-sim ' + shlex.join(sys.argv[1:]) if sys.argv[1:] else None,
                'data': {'train_seeds': list(TRAIN_SEEDS), 'test_seeds': list(TEST_SEEDS),
                         'transition_seed': TRANSITION_SEED,
                         'walks_per_seed': args.walks_per_seed,
                         'test_walks_per_seed': args.test_walks_per_seed,
                         'walk_s': args.duration,
                         'transitions_per_ramp': args.transitions_per_ramp,
                         'source': 'exo_sim.core.terrain.data (planar human, SimRunner)'},
                **record}
    clf = selector.classifier
    save_selector(args.out, model_names=selector.model_names, mean=clf.mean,
                  scale=1.0 / clf.inv_scale, layers=clf.layers, config=selector.config,
                  training=training, metrics={'simulation': measured},
                  description='terrain of the last strides from the 32 kinematic features '
                              '(model:=auto); trained on simulated walks only')
    trans = measured['transitions']
    print(json.dumps(measured['confusion_rows_true_cols_predicted']), flush=True)
    print(f"trained terrain selector: test stride accuracy {measured['stride_accuracy']:.3f} "
          f"({measured['test_strides']} strides), transitions switched "
          f"{trans['seams_switched']}/{trans['seams']}, latency max "
          f"{trans['latency_strides_max']} strides, {trans['wrong_switches']} wrong switches; "
          f'wrote {args.out}')
    return 0
