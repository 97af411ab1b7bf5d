"""Score the checkpoints of a human-policy training run on the 45-walk target table.

For every ``checkpoints/ppo_<steps>.zip`` (+ ``vecnorm_<steps>.json``) of a run folder not
scored yet: export the actor as a safetensors policy (``<run>/exports/<steps>/``), walk the
45-condition table (3 bodies x 0.65 / 1.2 / 2.0 m/s x five slopes) and append one row to
``<run>/select.json``: walks without a fall, walks within 10 % of the commanded speed, and the
level 1.2 m/s median-body moment and angle correlations with the Schwartz reference (right hip /
knee). The moment correlation changes a lot between checkpoints (docs/simulation.md), so a
policy is picked from this table, not by the training reward.

The SB3 zips are this project's own training checkpoints (pickle-based; never load zips from
elsewhere).
"""

from __future__ import annotations

import json
from pathlib import Path
import re
import time
from types import SimpleNamespace
from typing import Callable

import numpy as np

from exo_sim.core.errors import ConfigError


def export_checkpoint(run: Path, steps: int,
                      speed_input_range_mps: tuple[float, float] | None = None) -> Path:
    """Export ``ppo_<steps>.zip`` + ``vecnorm_<steps>.json`` to ``<run>/exports/<steps>``.

    ``speed_input_range_mps``: the run trained with the speed loop in the environment within
    these bounds (m/s); walks then regulate within them. An existing export is kept.
    """
    from stable_baselines3 import PPO
    from exo_sim.core.hcn.train import export_policy, stage_for
    folder = run / 'exports' / str(steps)
    if (folder / 'policy_card.json').is_file():
        return folder
    model = PPO.load(run / 'checkpoints' / f'ppo_{steps}.zip', device='cpu')
    state = json.loads((run / 'checkpoints' / f'vecnorm_{steps}.json').read_text())
    vecnorm = SimpleNamespace(obs_rms=SimpleNamespace(mean=np.array(state['obs_mean']),
                                                      var=np.array(state['obs_var'])),
                              clip_obs=10.0)
    state = json.loads((run / 'train_state.json').read_text())
    curriculum = int(state.get('curriculum_steps', state['total_steps']))
    export_policy(model, vecnorm, folder, {'training': {
        'steps': steps, 'seed': state.get('seed'), 'stage': stage_for(steps / curriculum)[0],
        'curriculum_steps': curriculum, 'assist_scale_at_export': 0.0,
        'checkpoint': f'{run}/checkpoints/ppo_{steps}.zip'}},
        speed_input_range_mps=speed_input_range_mps, foot=state.get('foot', 'capsule'))
    return folder


def score(rows: list[dict]) -> dict:
    """Return walk-table counts and the level 1.2 m/s median-body moment correlations."""
    from exo_sim.core.walk.table import tracks_speed
    ok = [r for r in rows if not r['fell']]
    within = [r for r in ok if tracks_speed(r)]
    level = [r for r in rows if r['body'] == 'median' and r['speed_mps'] == 1.2
             and r['slope_deg'] == 0.0][0]
    return {'walks': len(rows), 'no_fall': len(ok), 'within_10pct': len(within),
            'hip_r': level['hip_r_moment_r'], 'knee_r': level['knee_r_moment_r'],
            'hip_angle_r': level.get('hip_r_angle_r'), 'knee_angle_r': level.get('knee_r_angle_r'),
            'failed': [f"{r['body']} {r['speed_mps']} {r['slope_deg']:+.0f}"
                       for r in rows if r['fell']],
            'off_speed': [f"{r['body']} {r['speed_mps']} {r['slope_deg']:+.0f}: "
                          f"{r['mean_speed_mps']:.2f}" for r in ok if not tracks_speed(r)]}


def checkpoint_steps(run: Path) -> list[int]:
    """Step counts of the run's ``checkpoints/ppo_<steps>.zip``, ascending."""
    return sorted(int(m.group(1)) for p in (run / 'checkpoints').glob('ppo_*.zip')
                  if (m := re.match(r'ppo_(\d+)\.zip', p.name)))


def run_speed_input_range(run: Path) -> tuple[float, float] | None:
    """Return the speed-input bounds a run trained with (train_state.json); None: no loop.

    :raises ConfigError: the run folder has no train_state.json.
    """
    path = run / 'train_state.json'
    if not path.is_file():
        raise ConfigError(f'{run} is not a training run folder: {path} not found')
    state = json.loads(path.read_text())
    return tuple(state['speed_input_range_mps']) if state.get('speed_regulation') else None


def select_checkpoints(run: str | Path, duration_s: float, *, min_steps: int = 0,
                       every: int = 1,
                       speed_input_range_mps: tuple[float, float] | None = None,
                       progress: Callable[[dict], None] | None = None) -> list[dict]:
    """Score the run's unscored checkpoints; return every row of ``<run>/select.json``.

    ``select.json`` is rewritten after each checkpoint, so an interrupted selection resumes.
    :param speed_input_range_mps: None = from train_state.json (:func:`run_speed_input_range`).
    :param every: score every n-th new checkpoint (from ``min_steps`` on).
    :raises ConfigError: not a run folder, or ``every`` < 1.
    """
    from exo_sim.core.hcn.policy import load_policy
    from exo_sim.core.walk.table import run_walk_table
    run = Path(run)
    if every < 1:
        raise ConfigError(f'--every must be >= 1, got {every}')
    input_range = (speed_input_range_mps if speed_input_range_mps is not None
                   else run_speed_input_range(run))
    out = run / 'select.json'
    done = json.loads(out.read_text()) if out.is_file() else []
    seen = {d['steps'] for d in done}
    todo = [s for s in checkpoint_steps(run) if s >= min_steps and s not in seen][::every]
    for steps in todo:
        t0 = time.perf_counter()
        folder = export_checkpoint(run, steps, input_range)
        rows = run_walk_table(duration_s, policy=load_policy(folder))
        row = {'steps': steps, 'policy': str(folder), 'duration_s': duration_s,
               **score(rows), 'wall_s': round(time.perf_counter() - t0, 1)}
        done.append(row)
        out.write_text(json.dumps(done, indent=2) + '\n')
        if progress is not None:
            progress(row)
    return done


def ranked(rows: list[dict]) -> list[dict]:
    """Rows best first: no-fall + within-10 % count, then hip r + knee r."""
    return sorted(rows, key=lambda d: (d['no_fall'] + d['within_10pct'],
                                       (d['hip_r'] or 0) + (d['knee_r'] or 0)), reverse=True)
