"""Worker settings and errors shared by every scale-out path (processes and Ray).

Worker counts (None = the cores this process may use), Ray addresses, the split of a list into
groups, the ``forkserver`` context worker processes start from (a fork of a clean server process
that has imported the simulator once: no locks or threads of the parent are copied, and a worker
starts in a fraction of a second), and the two errors a worker can cause. The job pool is
:mod:`exo_sim.core.scale.parallel`; PPO's vectorized environments are
:mod:`exo_sim.core.scale.vec_env`.
"""

from __future__ import annotations

import multiprocessing as mp
import os

from exo_sim.core.errors import ConfigError, ExoSimError

#: Modules the forkserver imports once, so that forked workers start without importing them.
PRELOAD_MODULES = ['exo_sim.core.hcn.env', 'exo_sim.core.scale.env_group',
                   'exo_sim.core.walk.table', 'exo_sim.core.ecn.dataset']


class WorkerError(ExoSimError):
    """A worker raised while running a call; the message carries the worker's traceback."""


class WorkerLostError(ExoSimError):
    """A worker process or Ray actor died (killed, out of memory, its node lost).

    A training run can continue from its last checkpoint (``train-hcn`` resumes by itself).
    """


def available_cpus() -> int:
    """Return the CPU cores this process may run on (affinity mask; at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def check_workers(workers: int | None, *, what: str = 'workers') -> int:
    """Validate a worker count; None = :func:`available_cpus`.

    :raises ConfigError: not an integer >= 1.
    """
    if workers is None:
        return available_cpus()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f'{what} must be an integer >= 1, got {workers!r}')
    return workers


def check_ray_address(address: str | None) -> str | None:
    """Validate a Ray address: None (no Ray), ``local`` or ``HOST:PORT`` / ``ray://HOST:PORT``.

    :raises ConfigError: an empty string or one without a port.
    """
    if address is None or address == 'local' or address == 'auto':
        return address
    rest = address.split('://', 1)[-1]
    host, _, port = rest.rpartition(':')
    if not host or not port.isdigit():
        raise ConfigError(f"ray address must be 'local', 'auto' or HOST:PORT, got {address!r}")
    return address


def split_groups(n_items: int, n_groups: int) -> list[range]:
    """Split ``range(n_items)`` into ``n_groups`` contiguous ranges, sizes differing by <= 1.

    The first ``n_items % n_groups`` groups get the extra item.
    :raises ConfigError: n_groups < 1 or n_groups > n_items.
    """
    if not 1 <= n_groups <= n_items:
        raise ConfigError(f'need 1 <= groups <= {n_items} items, got {n_groups} groups')
    base, extra = divmod(n_items, n_groups)
    out, start = [], 0
    for g in range(n_groups):
        size = base + (1 if g < extra else 0)
        out.append(range(start, start + size))
        start += size
    return out


def forkserver_context() -> mp.context.BaseContext:
    """Return the ``forkserver`` multiprocessing context, simulator preloaded (module doc)."""
    ctx = mp.get_context('forkserver')
    ctx.set_forkserver_preload(PRELOAD_MODULES)
    return ctx


#: How PPO rollouts are collected (``train-hcn --rollout``): 'lockstep' (the learner steps the
#: workers' environments every step), 'worker' (each worker collects its whole rollout
#: segment with a copy of the policy, exo_sim.core.scale.rollout) or 'overlap' (as 'worker',
#: and the workers collect the next rollout during the PPO update, with the policy one update
#: behind).
ROLLOUT_MODES = ('lockstep', 'worker', 'overlap')


def check_rollout_mode(mode: str) -> str:
    """Return ``mode`` if it is one of :data:`ROLLOUT_MODES`.

    :raises ConfigError: any other value.
    """
    if mode not in ROLLOUT_MODES:
        raise ConfigError(f'rollout must be one of {", ".join(ROLLOUT_MODES)}, got {mode!r}')
    return mode
