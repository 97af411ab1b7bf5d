"""Distil the saved teachers of a training run again, with other distillation settings.

``exo-sim train-ecn --ensemble N --log RUN`` keeps the trained networks it distilled in
``RUN/teachers/seed_<s>/``. This script fits a fresh student to their mean again, on new walks
with that mean in the loop, exactly as the run's distillation did (same episodes, seeds,
styles, hip offsets and mirroring, those of ``exo-sim train-ecn``'s defaults; for a run with
the defaults and the same ``--seed`` and input noise it reproduces the run's student bit for
bit, checked on the shipped ``ecn_level``), but with the student's input noise, Adam steps or
episodes changed, so the distillation can be studied without retraining the teachers:

    python scripts/redistill.py --run runs/ecn_ens9/level --policy models/human_policy \\
        --input-noise 1.0 --out runs/redistill/noise1   # -> runs/redistill/noise1/ecn_level

then ``exo-eval transfer --models runs/redistill/noise1 --model ecn_level``. ``--foot`` walks the
distillation episodes on another foot model (default: the policy's). The student is written as
an ordinary model folder whose card records this command; it is a study artefact, not a
shipped model.
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path
import shlex
import sys


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring); exit 2 on a run folder without teachers."""
    from exo_sim.core.sim.model_builder import FOOT_MODELS
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument('--run', required=True, type=Path,
                   help='run folder of exo-sim train-ecn --log (holds teachers/seed_*/)')
    p.add_argument('--policy', default='',
                   help='human policy folder (default models/human_policy)')
    p.add_argument('--terrain', default='level', help='terrain of the run (default level)')
    p.add_argument('--seed', type=int, default=0, help="the run's --seed (default 0)")
    p.add_argument('--input-noise', type=float, required=True,
                   help="student's input noise, feature standard deviations (the run's: 2.0)")
    p.add_argument('--steps', type=int, default=None, help='Adam steps (default the run\'s)')
    p.add_argument('--episodes', type=int, default=None, help='episodes (default the run\'s)')
    p.add_argument('--episode-s', type=float, default=None, help='s per episode')
    p.add_argument('--foot', choices=FOOT_MODELS, default=None,
                   help="foot model of the walks (default the policy's)")
    p.add_argument('--out', required=True, type=Path, help='folder to write <out>/<model>/')
    args = p.parse_args(argv)
    from exo_controller.core.model_io import load_model, MODEL_NAMES, save_model
    from exo_sim.core.ecn.dataset import TERRAIN_SLOPES_DEG
    from exo_sim.core.ecn.distill import distill_ecn, MeanEcn
    from exo_sim.core.ecn.training import TrainEcnConfig
    from exo_sim.core.walk.runner import resolve_policy
    folders = sorted((args.run / 'teachers').glob('seed_*'))
    if not folders:
        print(f'redistill: no teachers under {args.run / "teachers"}', file=sys.stderr)
        return 2
    teacher = MeanEcn([load_model(f).numpy_net for f in folders])
    settings = (('input_noise', args.input_noise), ('steps', args.steps),
                ('episodes', args.episodes), ('episode_s', args.episode_s), ('foot', args.foot))
    changes = {k: v for k, v in settings if v is not None}
    base = TrainEcnConfig(terrain=args.terrain, out_dir=str(args.out), seed=args.seed)
    cfg = replace(base.distill_config(), **changes)
    result = distill_ecn(teacher, [resolve_policy(args.policy)], TERRAIN_SLOPES_DEG[args.terrain],
                         cfg)
    name = MODEL_NAMES[args.terrain]
    command = 'python scripts/redistill.py ' + shlex.join(sys.argv[1:] if argv is None else argv)
    save_model(args.out / name, result.network, name=name, terrain=args.terrain,
               training={'command': command, 'teachers': [str(f) for f in folders],
                         'distillation': {'input_noise': cfg.input_noise, 'steps': cfg.steps,
                                          'episodes': cfg.episodes, 'foot': cfg.foot,
                                          'rms_error_nm': round(result.rms_error_nm, 3)}})
    print(f'redistill: {len(folders)} teachers, student input noise {cfg.input_noise:g}, RMS '
          f'error {result.rms_error_nm:.2f} N*m -> {args.out / name}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
