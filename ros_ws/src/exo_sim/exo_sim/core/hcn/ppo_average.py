"""A training run started from the parameter mean of SB3 PPO checkpoints (a resumable soup).

``exo-sim average-policy`` averages exported policies (actor only, for walking); this averages
whole PPO checkpoints (actor, critic and log std) of one run, or of several runs of one start,
so that ``exo-sim train-hcn --resume`` can fine-tune the average. The new run folder gets:

- ``checkpoints/ppo_<steps>.zip``: the last listed checkpoint with every policy parameter
  replaced by the mean over the listed ones (optimizer state and step count of the last one);
- ``checkpoints/vecnorm_<steps>.json``: observation mean and variance averaged (as
  ``average_policies`` does), return statistics and counts of the last one;
- ``train_state.json`` pointing at both (total steps, curriculum and speed-input range copied
  from the first source run), and ``averaged_from.json`` listing the sources.

The SB3 zips are this project's own training checkpoints (pickle-based; never load zips from
elsewhere).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from exo_sim.core.errors import ConfigError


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


def checkpoint_sources(runs: list[Path], steps: list[int], from_steps: int | None,
                       to_steps: int | None) -> list[tuple[Path, int]]:
    """Return the (run, steps) checkpoints to average, in run order then step order.

    :param steps: explicit step counts (one run only).
    :param from_steps: all checkpoints from this step count (of every run) ...
    :param to_steps: ... up to this one, inclusive.
    :raises ConfigError: explicit steps with several runs, nothing chosen, or a chosen
        checkpoint whose zip or vecnorm file is missing.
    """
    if steps and len(runs) > 1:
        raise ConfigError('--steps needs a single --run')
    sources: list[tuple[Path, int]] = [(runs[0], n) for n in steps]
    if from_steps is not None or to_steps is not None:
        lo = from_steps or 0
        hi = to_steps if to_steps is not None else 2 ** 62
        for run in runs:
            sources += [(run, n) for n in checkpoint_steps(run) if lo <= n <= hi]
    sources = sorted(set(sources), key=lambda s: (runs.index(s[0]), s[1]))
    missing = [f'{run}/checkpoints/ppo_{n}' for run, n in sources
               if not (run / 'checkpoints' / f'ppo_{n}.zip').is_file()
               or not (run / 'checkpoints' / f'vecnorm_{n}.json').is_file()]
    if not sources or missing:
        raise ConfigError(f'no checkpoints given, or missing: {missing}')
    return sources


def average_checkpoints(sources: list[tuple[Path, int]], runs: list[Path], out: Path) -> Path:
    """Write the averaged run folder ``out`` (see the module doc); return the checkpoint zip."""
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
    out_ckpt = out / 'checkpoints'
    out_ckpt.mkdir(parents=True, exist_ok=True)
    last = sources[-1][1]
    zip_path = out_ckpt / f'ppo_{last}.zip'
    vn_path = out_ckpt / f'vecnorm_{last}.json'
    base.save(zip_path)
    vn_path.write_text(json.dumps(vecnorm))
    src_state = json.loads((runs[0] / 'train_state.json').read_text())
    state = dict(src_state, last_checkpoint=str(zip_path), last_vecnorm=str(vn_path),
                 steps=int(base.num_timesteps))
    (out / 'train_state.json').write_text(json.dumps(state, indent=2))
    (out / 'averaged_from.json').write_text(json.dumps(
        {'checkpoints': [{'run': str(run), 'steps': n} for run, n in sources]}, indent=2))
    return zip_path
