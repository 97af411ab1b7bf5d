"""Parallel simulation jobs: worker counts, Ray addresses, and a job pool (serial, processes, Ray).

:func:`map_jobs` runs ``fn(item)`` for every item of a list of independent jobs (walks of a
walk table, ECN collection episodes, whole train-ecn runs), serially, in a pool of local worker
processes, or as Ray tasks on a cluster (:mod:`exo_sim.core.scale.ray_backend`, imported only
when a Ray address is given), and returns the results in item order. PPO rollouts in parallel are
:mod:`exo_sim.core.scale.vec_env`.

Worker processes start with the ``forkserver`` method (a fork of a clean server process that
has imported the simulator once): no locks or threads of the parent (torch, Ray, ROS) are
copied into a worker, and a worker starts in a fraction of a second. Workers ignore SIGINT so
that Ctrl-C reaches the parent alone, which then stops them.
"""

from __future__ import annotations

from concurrent.futures import as_completed, Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
import signal
from typing import Callable, Sequence, TypeVar

from exo_sim.core.scale.workers import (check_ray_address, check_workers, forkserver_context,
                                        WorkerLostError)

T = TypeVar('T')
R = TypeVar('R')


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
        dies); see :mod:`exo_sim.core.scale.ray_backend`.
    :raises ConfigError: bad settings. :raises WorkerLostError: a worker process died.
    """
    workers = check_workers(workers)
    if check_ray_address(ray_address) is not None:
        from exo_sim.core.scale import ray_backend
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
