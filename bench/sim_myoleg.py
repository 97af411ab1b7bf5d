"""MyoLeg simulation speed: simulated seconds per wall second of a headless MyoLeg walk.

:func:`exo_sim.core.mcn.myoleg_walk.run_myoleg_walk` (what ``exo-sim walk --human myoleg``
runs): myo-sim's 80-muscle ``myolegs`` with the sagittal pelvis, 500 Hz physics, MuJoCo
activation dynamics on, the reference-tracking human controller and the MyoLeg MCN
(``models/mcn_myoleg``) at every physics step, the trained MyoLeg policy
(``models/human_policy_myoleg``, its residual once per control step; the controller alone
when the folder is absent), 100 Hz control. One process, one thread
(``torch`` is not used in the loop). The walk restarts after a fall until ``WALK_S`` simulated
seconds are done; ``sim_myoleg_real_time_factor`` = simulated time / wall time, median over
repeats (model building is not timed). On a shared machine the wall figure depends on the
load; ``sim_myoleg_detail.cpu_real_time_factor`` divides by the process's CPU time instead
(what one free core would give, approximately).
"""

from __future__ import annotations

import time

from bench.common import progress, REPO_ROOT, Skip
from bench.stats import median

WALK_S = 5.0
REPEATS = 3
TARGET = 5.0
MCN_DIR = REPO_ROOT / 'models' / 'mcn_myoleg'


def _require():
    try:
        from exo_sim.core.mcn.myoleg_mcn import load_myoleg_mcn
        from exo_sim.core.mcn.myoleg_policy import controller_description, \
            resolve_myoleg_policy
        from exo_sim.core.mcn.myoleg_walk import MyoLegRunner
        from exo_sim.core.walk.runner import WalkConfig
    except ImportError as exc:
        raise Skip(f'exo_sim MyoLeg walk not available: {exc}') from exc
    if not (MCN_DIR / 'model_card.json').is_file():
        raise Skip(f'no MyoLeg MCN ({MCN_DIR}/model_card.json missing)')
    return load_myoleg_mcn, MyoLegRunner, WalkConfig, resolve_myoleg_policy, \
        controller_description


def _rtf(runner, total_s: float) -> tuple[float, float, int]:
    """Step ``runner`` (restarting after falls) for ``total_s`` simulated s.

    :returns: (simulated / wall s, simulated / process CPU s, falls).
    """
    walked = wall = cpu = 0.0
    falls = 0
    # the walked times are sums of 10 ms steps: compare with a margin, or a remainder below
    # it (4.99999999999997 of 5 s) would restart the walk for zero steps forever
    while walked < total_s - 1e-6:
        runner.reset()
        t0, c0 = time.perf_counter(), time.process_time()
        while runner.time_s < total_s - walked - 1e-6:
            if runner.step().fell:
                falls += 1
                break
        wall += time.perf_counter() - t0
        cpu += time.process_time() - c0
        walked += runner.time_s
    return walked / wall, walked / cpu, falls


def run(repeats: int = REPEATS, walk_s: float = WALK_S) -> dict:
    """Time MyoLeg walks; returns ``sim_myoleg_real_time_factor`` and details."""
    load_myoleg_mcn, MyoLegRunner, WalkConfig, resolve_policy, describe = _require()
    t0 = time.perf_counter()
    policy = resolve_policy('')
    runner = MyoLegRunner(WalkConfig(speed_mps=1.2), load_myoleg_mcn(MCN_DIR), policy=policy)
    build_s = time.perf_counter() - t0
    runs, cpu_runs, falls = [], [], []
    for _ in range(repeats):
        rtf, cpu_rtf, n = _rtf(runner, walk_s)
        runs.append(rtf)
        cpu_runs.append(cpu_rtf)
        falls.append(n)
    progress(f'sim_myoleg: rtf {median(runs):.1f}x wall, {median(cpu_runs):.1f}x per CPU '
             f'second ({sum(falls)} falls)')
    return {'sim_myoleg_real_time_factor': round(median(runs), 2), 'sim_myoleg_detail': {
        'target': TARGET, 'walk_s': walk_s, 'runs': [round(x, 2) for x in runs],
        'falls_per_run': falls, 'meets_target': median(runs) >= TARGET,
        'cpu_real_time_factor': round(median(cpu_runs), 2),
        'cpu_runs': [round(x, 2) for x in cpu_runs],
        'muscles': runner.muscle_count, 'build_s': round(build_s, 2),
        'human_controller': describe(policy), 'mcn': str(MCN_DIR)}}


if __name__ == '__main__':
    import json
    print(json.dumps(run(), indent=2))
