"""A grid of ECN training runs (terrains x seeds), each writing its own run folder.

``exo-sim train-ecn --terrain level,incline_5 --seeds 0,3 --out runs/ecn_grid`` makes one job
per (terrain, seed): a full :func:`~exo_sim.core.ecn.training.train_ecn` run (its ensemble and
distillation included) in ``<out>/<terrain>_seed<seed>/``:

| path | content |
|---|---|
| ``model/`` | the trained ECN (weights + model card) |
| ``log/`` | iterations.jsonl, checkpoints/, member_<seed>/, teachers/ (as ``--log``) |
| ``train.log`` | the run's progress lines |
| ``result.json`` | terrain, seed, iterations, converged, final loss, wall time, model path |

The jobs run in worker processes or as Ray tasks (:func:`exo_sim.core.scale.parallel.map_jobs`).
A job is a pure function of its settings, so a job retried after its node died writes the same
model again (wall times aside).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import json
from pathlib import Path
from typing import Callable

from exo_sim.core.ecn.dataset import TERRAIN_SLOPES_DEG
from exo_sim.core.errors import ConfigError


@dataclass(frozen=True)
class EcnJob:
    """One grid run: its folder (absolute) and its settings (out_dir / log_dir inside it).

    ``config`` is a :class:`~exo_sim.core.ecn.training.TrainEcnConfig`.
    """

    run_dir: str
    config: object


def parse_terrains(text: str) -> list[str]:
    """Terrains of ``--terrain``: one name, a comma-separated list, or ``all``.

    :raises ConfigError: an unknown or repeated terrain.
    """
    names = sorted(TERRAIN_SLOPES_DEG) if text == 'all' else [t.strip() for t in text.split(',')]
    bad = [t for t in names if t not in TERRAIN_SLOPES_DEG]
    if bad or len(set(names)) != len(names) or not names:
        raise ConfigError(f"--terrain must be 'all' or distinct names of "
                          f'{sorted(TERRAIN_SLOPES_DEG)}, comma-separated; got {text!r}')
    return names


def parse_seeds(text: str) -> list[int]:
    """Seeds of ``--seeds``: comma-separated distinct integers >= 0.

    :raises ConfigError: anything else.
    """
    try:
        seeds = [int(v) for v in text.split(',')]
    except ValueError:
        seeds = []
    if not seeds or any(s < 0 for s in seeds) or len(set(seeds)) != len(seeds):
        raise ConfigError(f'--seeds must be distinct integers >= 0, comma-separated; got '
                          f'{text!r}')
    return seeds


def grid_jobs(base, out_dir: str | Path, terrains: list[str], seeds: list[int]) -> list[EcnJob]:
    """One job per (terrain, seed), terrain-major, from the settings ``base``.

    Paths are made absolute here: a worker on another node or in another working directory
    writes where the driver expects. The human policy paths too.
    """
    out = Path(out_dir).resolve()

    def absolute(path: str) -> str:
        return str(Path(path).resolve()) if path and Path(path).exists() else path

    jobs = []
    for terrain in terrains:
        for seed in seeds:
            run = out / f'{terrain}_seed{seed}'
            cfg = replace(base, terrain=terrain, seed=seed, out_dir=str(run / 'model'),
                          log_dir=str(run / 'log'), policy=absolute(base.policy),
                          extra_policies=tuple(absolute(p) for p in base.extra_policies),
                          workers=1, ray_address=None)
            jobs.append(EcnJob(run_dir=str(run), config=cfg))
    return jobs


def run_job(job: EcnJob) -> dict:
    """Train one grid run; returns (and writes to ``result.json``) its summary.

    :raises ExoSimError: as :func:`~exo_sim.core.ecn.training.train_ecn`.
    """
    from exo_sim.core.ecn.training import train_ecn
    run = Path(job.run_dir)
    run.mkdir(parents=True, exist_ok=True)
    with open(run / 'train.log', 'w') as log:
        def progress(line: str) -> None:
            log.write(line + '\n')
            log.flush()
        result = train_ecn(job.config, progress=progress)
    last = result.iterations[-1]
    summary = {'terrain': job.config.terrain, 'seed': job.config.seed,
               'model_dir': str(result.model_dir), 'iterations': len(result.iterations),
               'converged': result.converged, 'final_loss': result.final_loss,
               'aggregated_samples': last['aggregated_samples'],
               'bio_fraction_hip': last['bio_fraction_hip'],
               'distilled': result.distillation is not None,
               'wall_time_s': result.wall_time_s}
    (run / 'result.json').write_text(json.dumps(summary, indent=2) + '\n')
    return summary


def run_grid(jobs: list[EcnJob], *, workers: int, ray_address: str | None,
             progress: Callable[[str], None] = print) -> list[dict]:
    """Run the jobs (:func:`run_job`) in processes or on Ray; summaries in job order."""
    from exo_sim.core.scale.parallel import map_jobs

    def report(_index: int, summary: dict) -> None:
        progress(f"[{summary['terrain']} seed {summary['seed']}] {summary['iterations']} "
                 f"iterations, final loss {summary['final_loss']:.5f}, "
                 f"{summary['wall_time_s']:.0f} s -> {summary['model_dir']}")

    return map_jobs(run_job, jobs, workers=workers, ray_address=ray_address, on_result=report)
