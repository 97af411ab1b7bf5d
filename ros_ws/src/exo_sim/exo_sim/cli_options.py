"""Options shared by the ``exo-sim`` subcommands that scale out (docs/scaling.md)."""

from __future__ import annotations

import sys


def add_scale_out_options(p, workers_help: str) -> None:
    """Register ``--workers`` and ``--ray-address`` (docs/scaling.md) on a subcommand."""
    p.add_argument('--workers', type=int, default=None,
                   help=f'{workers_help} (default: the cores of this machine, or with '
                   '--ray-address the CPUs of the cluster)')
    p.add_argument('--ray-address', default=None, metavar='ADDRESS',
                   help="run on a Ray cluster: HOST:PORT of its head, 'auto' (the cluster "
                   "this machine joined) or 'local' (a Ray instance in this process)")


def add_rollout_option(p) -> None:
    """Register ``--rollout lockstep|worker|overlap`` (how PPO rollouts are collected).

    docs/scaling.md describes the modes.
    """
    from exo_sim.core.scale.workers import ROLLOUT_MODES
    p.add_argument('--rollout', choices=ROLLOUT_MODES, default='lockstep',
                   help='lockstep: the learner steps the workers\' environments every step '
                   '(weights independent of --workers; default); worker: each worker collects '
                   'its whole rollout with a copy of the policy (faster with several workers; '
                   'weights depend on --workers); overlap: as worker, and the workers collect '
                   'the next rollout during the PPO update, with the policy one update behind')


def resolve_workers(args, command: str) -> int | None:
    """``--workers``, or its default (cores; the cluster's CPUs with --ray-address).

    :returns: the count, or None after printing a one-line error (the caller exits 2).
    """
    from exo_sim.core.errors import ConfigError
    from exo_sim.core.scale.workers import available_cpus, check_ray_address, check_workers
    try:
        check_ray_address(args.ray_address)
        if args.workers is not None:
            return check_workers(args.workers, what='--workers')
        if args.ray_address is None:
            return available_cpus()
        from exo_sim.core.scale import ray_backend
        ray_backend.connect(args.ray_address)
        return ray_backend.cluster_cpus()
    except ConfigError as exc:
        print(f'{command}: {exc}', file=sys.stderr)
        return None
