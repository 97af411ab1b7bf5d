"""Simulation speed: simulated seconds per wall second of a walk with the human policy.

:func:`exo_sim.core.walk.walk.run_walk` (what ``exo-sim walk`` runs): MuJoCo planar human, 500 Hz
physics, 100 Hz control, the trained human policy (``models/human_policy``) and an ECN in the
loop (an untrained network of the shipped architecture: speed does not depend on the weights).
``sim_real_time_factor`` = simulated time walked / wall time, median over repeats.

Without a trained human policy the figure is null (skipped). The reference-PD-only walk (no
policy: the human falls within about a second, then the walk starts again) is still timed and
reported as ``sim_detail.no_policy_real_time_factor``: physics and control cost, not a walk.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

from bench.common import progress, save_test_model, Skip
from bench.stats import median

WALK_S = 10.0
REPEATS = 5
TARGET = 10.0


def _require():
    try:
        from exo_sim.core.walk.runner import default_policy_dir, resolve_policy, WalkConfig
        from exo_sim.core.walk.walk import run_walk
    except ImportError as exc:
        raise Skip(f'exo_sim walk not available: {exc}') from exc
    return default_policy_dir, resolve_policy, WalkConfig, run_walk


def _rtf(run_walk, config, policy, ecn: str | None, total_s: float, falls: list | None = None
         ) -> float:
    """Walk (restarting after falls) until ``total_s`` is simulated; sim s per wall s.

    Appends the number of falls to ``falls`` when given.
    """
    walked = wall = 0.0
    n_falls = 0
    while walked < total_s:
        summary = run_walk(config, total_s - walked, policy=policy, ecn=ecn).summary
        walked += max(float(summary['time_walked_s']), 0.01)
        wall += float(summary['wall_time_s'])
        n_falls += bool(summary['fell'])
    if falls is not None:
        falls.append(n_falls)
    return walked / wall


def run(repeats: int = REPEATS, walk_s: float = WALK_S) -> dict:
    """Time simulated walks; returns ``sim_real_time_factor`` (or a Skip) and details."""
    default_policy_dir, resolve_policy, WalkConfig, run_walk = _require()
    work = Path(tempfile.mkdtemp(prefix='bench_sim_'))
    ecn = str(save_test_model(work / 'ecn_bench'))
    config = WalkConfig(speed_mps=1.2, slope_deg=0.0)
    no_policy = [_rtf(run_walk, config, None, ecn, walk_s / 2) for _ in range(repeats)]
    progress(f'sim without policy: rtf {median(no_policy):.1f}x')
    detail = {'target': TARGET, 'walk_s': walk_s, 'ecn_in_loop': True,
              'no_policy_real_time_factor': round(median(no_policy), 2),
              'no_policy_runs': [round(x, 2) for x in no_policy]}
    folder = default_policy_dir()
    if folder is None:
        raise Skip('no trained human policy (models/human_policy/policy_card.json missing)',
                   {'sim_detail': detail})
    policy = resolve_policy(str(folder))
    falls: list[int] = []
    runs = [_rtf(run_walk, config, policy, ecn, walk_s, falls) for _ in range(repeats)]
    progress(f'sim with human policy: rtf {median(runs):.1f}x ({sum(falls)} falls)')
    no_ecn = [_rtf(run_walk, config, policy, None, walk_s) for _ in range(repeats)]
    progress(f'sim with human policy, no ECN: rtf {median(no_ecn):.1f}x')
    card = getattr(policy, 'card', {}) or {}
    detail.update({'policy': str(folder), 'runs': [round(x, 2) for x in runs],
                   'falls_per_run': falls, 'meets_target': median(runs) >= TARGET,
                   'no_ecn_real_time_factor': round(median(no_ecn), 2),
                   'policy_training_steps': (card.get('training') or {}).get('steps')})
    return {'sim_real_time_factor': round(median(runs), 2), 'sim_detail': detail}
