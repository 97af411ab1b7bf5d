#!/usr/bin/env python3
"""Start a training run from the parameter mean of SB3 PPO checkpoints (a resumable soup).

``exo-sim average-policy`` averages exported policies (actor only, for walking); this averages
whole PPO checkpoints (actor, critic and log std) of one run, so that ``exo-sim train-hcn
--resume`` can fine-tune the average. The new run folder gets:

- ``checkpoints/ppo_<steps>.zip``: the last listed checkpoint with every policy parameter
  replaced by the mean over the listed ones (optimizer state and step count of the last one);
- ``checkpoints/vecnorm_<steps>.json``: observation mean and variance averaged (as
  ``average_policies`` does), return statistics and counts of the last one;
- ``train_state.json`` pointing at both (total steps, curriculum and speed-input range copied
  from the source run), and ``averaged_from.json`` listing the sources.

Usage: ``python3 scripts/ppo_average.py --run runs/hcn10 --steps 11220460 13862380 ...
--out runs/hcn14``; all checkpoints between two step counts with ``--from-steps A --to-steps
B``, also over several runs of one start (``--run runs/hcn14 runs/hcn15 --from-steps ...``:
the last run's newest checkpoint gives the optimizer state, the first run the train state).
Exit code 2 on a missing checkpoint.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys

import numpy as np


def checkpoint_steps(run: Path) -> list[int]:
    """Step counts of the run's checkpoints (those with a vecnorm file), ascending."""
    steps = []
    for z in (run / 'checkpoints').glob('ppo_*.zip'):
        n = int(z.stem.split('_')[1])
        if (run / 'checkpoints' / f'vecnorm_{n}.json').is_file():
            steps.append(n)
    return sorted(steps)


def average_vecnorm(states: list[dict]) -> dict:
    """Observation mean / variance averaged; return statistics and counts of the last state."""
    out = dict(states[-1])
    out['obs_mean'] = np.mean([s['obs_mean'] for s in states], axis=0).tolist()
    out['obs_var'] = np.mean([s['obs_var'] for s in states], axis=0).tolist()
    return out


def main(argv: list[str] | None = None) -> int:
    """Write the averaged run folder; 0 on success, 2 on bad input."""
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--run', required=True, type=Path, nargs='+', help='source run folder(s)')
    ap.add_argument('--steps', type=int, nargs='*', default=[],
                    help='checkpoint step counts (one source run only)')
    ap.add_argument('--from-steps', type=int, help='all checkpoints from this step count ...')
    ap.add_argument('--to-steps', type=int, help='... up to this one (inclusive)')
    ap.add_argument('--out', required=True, type=Path, help='new run folder')
    args = ap.parse_args(argv)
    if args.steps and len(args.run) > 1:
        print('ppo_average: --steps needs a single --run', file=sys.stderr)
        return 2
    sources: list[tuple[Path, int]] = [(args.run[0], n) for n in args.steps]
    if args.from_steps is not None or args.to_steps is not None:
        lo = args.from_steps or 0
        hi = args.to_steps if args.to_steps is not None else 2 ** 62
        for run in args.run:
            sources += [(run, n) for n in checkpoint_steps(run) if lo <= n <= hi]
    sources = sorted(set(sources), key=lambda s: (args.run.index(s[0]), s[1]))
    missing = [f'{run}/checkpoints/ppo_{n}' for run, n in sources
               if not (run / 'checkpoints' / f'ppo_{n}.zip').is_file()
               or not (run / 'checkpoints' / f'vecnorm_{n}.json').is_file()]
    if not sources or missing:
        print(f'ppo_average: no checkpoints given, or missing: {missing}', file=sys.stderr)
        return 2
    import torch
    from stable_baselines3 import PPO

    models = [PPO.load(run / 'checkpoints' / f'ppo_{n}.zip', device='cpu') for run, n in sources]
    dicts = [m.policy.state_dict() for m in models]
    mean = {k: torch.stack([d[k].double() for d in dicts]).mean(0).to(dicts[-1][k].dtype)
            for k in dicts[-1]}
    base = models[-1]
    base.policy.load_state_dict(mean)
    vecnorm = average_vecnorm([json.loads((run / 'checkpoints' / f'vecnorm_{n}.json')
                                          .read_text()) for run, n in sources])
    out_ckpt = args.out / 'checkpoints'
    out_ckpt.mkdir(parents=True, exist_ok=True)
    last = sources[-1][1]
    zip_path = out_ckpt / f'ppo_{last}.zip'
    vn_path = out_ckpt / f'vecnorm_{last}.json'
    base.save(zip_path)
    vn_path.write_text(json.dumps(vecnorm))
    src_state = json.loads((args.run[0] / 'train_state.json').read_text())
    state = dict(src_state, last_checkpoint=str(zip_path), last_vecnorm=str(vn_path),
                 steps=int(base.num_timesteps))
    (args.out / 'train_state.json').write_text(json.dumps(state, indent=2))
    (args.out / 'averaged_from.json').write_text(json.dumps(
        {'checkpoints': [{'run': str(run), 'steps': n} for run, n in sources]}, indent=2))
    print(f'ppo_average: mean of {len(sources)} checkpoints -> {zip_path}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
