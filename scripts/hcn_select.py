#!/usr/bin/env python3
"""Score the checkpoints of a human-policy training run with the issue's walk-table metrics.

For every ``checkpoints/ppo_<steps>.zip`` (+ ``vecnorm_<steps>.json``) of a run folder that is
not scored yet: export the actor as a safetensors policy (``<run>/exports/<steps>/``), walk the
45-condition table (3 bodies x 0.65/1.2/2.0 m/s x five slopes) for ``--duration`` simulated
seconds each, and append one row to ``<run>/select.json``: walks without a fall, walks within
10 % of the commanded speed, and the level 1.2 m/s median-body moment correlations with the
Schwartz reference (right hip / knee). The moment correlation changes a lot between
checkpoints (docs/simulation.md), so the committed policy is picked from this table.

    python3 scripts/hcn_select.py --run runs/hcn3 --duration 20 [--min-steps 6400000]

The SB3 zips are this project's own training checkpoints (pickle-based; never load zips from
elsewhere). Prints one line per checkpoint and a sorted summary at the end.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import re
import sys
import time
from types import SimpleNamespace

import numpy as np


def export_checkpoint(run: Path, steps: int,
                      speed_input_range_mps: tuple[float, float] | None = None) -> Path:
    """Export ``ppo_<steps>.zip`` + ``vecnorm_<steps>.json`` to ``<run>/exports/<steps>``.

    ``speed_input_range_mps``: the run trained with the speed loop in the environment within
    these bounds (m/s); walks then regulate within them.
    """
    from stable_baselines3 import PPO
    from exo_sim.core.hcn.train import export_policy
    folder = run / 'exports' / str(steps)
    if (folder / 'policy_card.json').is_file():
        return folder
    model = PPO.load(run / 'checkpoints' / f'ppo_{steps}.zip', device='cpu')
    state = json.loads((run / 'checkpoints' / f'vecnorm_{steps}.json').read_text())
    vecnorm = SimpleNamespace(obs_rms=SimpleNamespace(mean=np.array(state['obs_mean']),
                                                      var=np.array(state['obs_var'])),
                              clip_obs=10.0)
    from exo_sim.core.hcn.train import stage_for
    state = json.loads((run / 'train_state.json').read_text())
    curriculum = int(state.get('curriculum_steps', state['total_steps']))
    export_policy(model, vecnorm, folder, {'training': {
        'steps': steps, 'seed': state.get('seed'), 'stage': stage_for(steps / curriculum)[0],
        'curriculum_steps': curriculum, 'assist_scale_at_export': 0.0,
        'checkpoint': f'{run}/checkpoints/ppo_{steps}.zip'}},
        speed_input_range_mps=speed_input_range_mps)
    return folder


def score(rows: list[dict]) -> dict:
    """Walk-table counts and the level 1.2 m/s median-body moment correlations."""
    from exo_sim.core.walk.walk import tracks_speed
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


def main(argv: list[str] | None = None) -> int:
    """Score new checkpoints; returns 0."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--run', required=True, help='training run folder (runs/hcn3)')
    ap.add_argument('--duration', type=float, default=20.0, help='simulated s per walk')
    ap.add_argument('--min-steps', type=int, default=0, help='skip earlier checkpoints')
    ap.add_argument('--every', type=int, default=1, help='score every n-th new checkpoint')
    ap.add_argument('--speed-input-range', type=float, nargs=2, default=None,
                    metavar=('LO', 'HI'),
                    help='speed-input bounds the run trained with (m/s); default: from '
                         'train_state.json when it trained with --speed-regulation, else none')
    args = ap.parse_args(argv)
    from exo_sim.core.hcn.policy import load_policy
    from exo_sim.core.walk.walk import run_walk_table
    run = Path(args.run)
    out = run / 'select.json'
    input_range = args.speed_input_range
    if input_range is None:
        state = json.loads((run / 'train_state.json').read_text())
        if state.get('speed_regulation'):
            input_range = state['speed_input_range_mps']
    done = json.loads(out.read_text()) if out.is_file() else []
    seen = {d['steps'] for d in done}
    steps_all = sorted(int(m.group(1)) for p in (run / 'checkpoints').glob('ppo_*.zip')
                       if (m := re.match(r'ppo_(\d+)\.zip', p.name)))
    todo = [s for s in steps_all if s >= args.min_steps and s not in seen][::args.every]
    for steps in todo:
        t0 = time.perf_counter()
        folder = export_checkpoint(run, steps, input_range)
        rows = run_walk_table(args.duration, policy=load_policy(folder))
        row = {'steps': steps, 'policy': str(folder), 'duration_s': args.duration,
               **score(rows), 'wall_s': round(time.perf_counter() - t0, 1)}
        done.append(row)
        out.write_text(json.dumps(done, indent=2) + '\n')
        print(f"{steps}: no fall {row['no_fall']}/45, within 10 % {row['within_10pct']}, "
              f"hip r {row['hip_r']}, knee r {row['knee_r']}, angles r {row['hip_angle_r']} / "
              f"{row['knee_angle_r']} ({row['wall_s']} s); failed: "
              f"{', '.join(row['failed'])}; off speed: {', '.join(row['off_speed'])}", flush=True)
    ranked = sorted(done, key=lambda d: (d['no_fall'] + d['within_10pct'],
                                         (d['hip_r'] or 0) + (d['knee_r'] or 0)), reverse=True)
    print('ranked (no_fall + within_10pct, then hip r + knee r):')
    for d in ranked[:8]:
        print(f"  {d['steps']}: {d['no_fall']} / {d['within_10pct']}, hip {d['hip_r']}, "
              f"knee {d['knee_r']}")
    return 0


if __name__ == '__main__':
    sys.exit(main())
