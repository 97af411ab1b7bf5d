"""Parallel simulation jobs: worker counts, Ray addresses, and a job pool (serial, processes, Ray).

:func:`map_jobs` runs ``fn(item)`` for every item of a list of independent jobs (walks of a
walk table, ECN collection episodes, whole train-ecn runs), serially, in a pool of local worker
processes, or as Ray tasks on a cluster (:mod:`exo_sim.core.ray_backend`, imported only when a
Ray address is given), and returns the results in item order. PPO rollouts in parallel are
:mod:`exo_sim.core.vec_env`.

Worker processes start with the ``forkserver`` method (a fork of a clean server process that
has imported the simulator once): no locks or threads of the parent (torch, Ray, ROS) are
copied into a worker, and a worker starts in a fraction of a second. Workers ignore SIGINT so
that Ctrl-C reaches the parent alone, which then stops them.
"""

from __future__ import annotations

from concurrent.futures import as_completed, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
import multiprocessing as mp
import os
import signal
from typing import Callable, Sequence, TypeVar

from exo_sim.core.errors import ConfigError, ExoSimError

T = TypeVar('T')
R = TypeVar('R')

#: Modules the forkserver imports once, so that forked workers start without importing them.
PRELOAD_MODULES = ['exo_sim.core.env', 'exo_sim.core.env_group', 'exo_sim.core.walk',
                   'exo_sim.core.ecn_dataset']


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


def map_jobs(fn: Callable[[T], R], items: Sequence[T], *, workers: int = 1,
             ray_address: str | None = None,
             on_result: Callable[[int, R], None] | None = None) -> list[R]:
    """Return ``[fn(item) for item in items]``, computed serially, in processes or on Ray.

    ``fn`` must be a module-level function and items and results picklable (they cross
    process boundaries). Results come back in item order whatever order the jobs finish in;
    ``on_result(index, result)`` is called in the calling process as each one finishes
    (completion order), e.g. for progress lines.
    :param workers: processes (1 = in this process); with Ray, the most jobs in flight.
    :param ray_address: run the jobs as Ray tasks (each retried on another node when its node
        dies); see :mod:`exo_sim.core.ray_backend`.
    :raises ConfigError: bad settings. :raises WorkerLostError: a worker process died.
    """
    workers = check_workers(workers)
    if check_ray_address(ray_address) is not None:
        from exo_sim.core import ray_backend
        return ray_backend.map_jobs(fn, items, workers=workers, address=ray_address,
                                    on_result=on_result)
    results: list = [None] * len(items)
    if workers == 1 or len(items) <= 1:
        for i, item in enumerate(items):
            results[i] = fn(item)
            if on_result is not None:
                on_result(i, results[i])
        return results
    with ProcessPoolExecutor(max_workers=min(workers, len(items)),
                             mp_context=forkserver_context(),
                             initializer=signal.signal,
                             initargs=(signal.SIGINT, signal.SIG_IGN)) as pool:
        futures: dict[Future, int] = {pool.submit(fn, item): i for i, item in enumerate(items)}
        try:
            for future in as_completed(futures):
                i = futures[future]
                results[i] = future.result()
                if on_result is not None:
                    on_result(i, results[i])
        except BrokenProcessPool as exc:
            raise WorkerLostError(f'a worker process died ({exc})') from exc
        except BaseException:
            for future in futures:
                future.cancel()
            raise
    return results
