"""Train the five terrain ECNs with the shipped settings, the way the shipped ones were made.

Every terrain is one :func:`~exo_sim.core.ecn.training.train_ecn` run with the default settings
(the seeds of :data:`~exo_sim.core.ecn.method.ENSEMBLE_BY_TERRAIN`, else three, distilled into
one network; the regularization of :mod:`exo_sim.core.ecn.method`)
and one human policy per terrain (default :data:`~exo_sim.core.ecn.method.POLICY_BY_TERRAIN`,
else :data:`MAIN_POLICY`, the committed ``models/human_policy``; a given ``policy`` serves every
terrain; ``extra_policies`` adds gait styles, none by default). Terrain
``T`` writes ``<models>/ecn_T`` and logs into ``<runs>/T/`` (``train.log``, ``result.json``,
``iterations.jsonl``, ``checkpoints/``). The runs are seeded and single-threaded, so running
several terrains at once gives the same weights.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
import shlex
from typing import Callable

#: Terrains in training order.
TERRAIN_ORDER = ('level', 'incline_5', 'decline_5', 'incline_10', 'decline_10')
#: Human policy of the shipped ECNs (docs/validation.md: why this one).
MAIN_POLICY = 'models/human_policy'


def terrain_jobs(models: str | Path, runs: str | Path, policy: str | None = None,
                 extra_policies: tuple[str, ...] = (),
                 terrains: tuple[str, ...] = TERRAIN_ORDER, workers: int = 1, **settings) -> list:
    """One grid job (:class:`~exo_sim.core.ecn.grid.EcnJob`) per terrain.

    The card of each records the equivalent ``exo-sim train-ecn`` command.
    :param policy: human policy folder of every terrain; None = each terrain's shipped one
        (:func:`terrain_policy`).
    :param workers: processes collecting the episodes within one run.
    :param settings: other :class:`~exo_sim.core.ecn.training.TrainEcnConfig` fields.
    :raises ConfigError: bad settings.
    """
    from exo_sim.core.ecn.grid import EcnJob
    from exo_sim.core.ecn import method
    from exo_sim.core.ecn.training import TrainEcnConfig
    jobs = []
    for terrain in terrains:
        out, log = Path(models) / f'ecn_{terrain}', Path(runs) / terrain
        human = policy or terrain_policy(terrain)
        argv = ['--terrain', terrain, '--policy', human, '--out', str(out), '--log', str(log)]
        for extra in extra_policies:
            argv += ['--extra-policy', extra]
        ensemble = method.ENSEMBLE_BY_TERRAIN.get(terrain, TrainEcnConfig.ensemble)
        if terrain in method.ENSEMBLE_BY_TERRAIN:
            argv += ['--ensemble', str(ensemble)]
        cfg = TrainEcnConfig(terrain=terrain, out_dir=str(out), log_dir=str(log), policy=human,
                             extra_policies=tuple(extra_policies), workers=workers,
                             ensemble=ensemble,
                             command='exo-sim train-ecn ' + ' '.join(shlex.quote(a)
                                                                     for a in argv))
        jobs.append(EcnJob(run_dir=str(log), config=replace(cfg, **settings)))
    return jobs


def terrain_policy(terrain: str) -> str:
    """Return the human policy folder the shipped ECN of ``terrain`` is trained with."""
    from exo_sim.core.ecn import method
    return method.POLICY_BY_TERRAIN.get(terrain, MAIN_POLICY)


def train_terrains(jobs: list, *, parallel: int = 1,
                   progress: Callable[[str], None] = print) -> list[dict]:
    """Run the jobs, ``parallel`` at a time; return their summaries in job order."""
    from exo_sim.core.ecn.grid import run_grid
    return run_grid(jobs, workers=parallel, ray_address=None, progress=progress)
