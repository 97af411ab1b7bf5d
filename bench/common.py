"""Shared pieces of the benchmarks: repository paths, node processes, test models, a ROS probe.

Node processes and ROS isolation come from :mod:`exo_eval.launch` (one implementation for
tests and benchmarks): each benchmark holds its own ROS_DOMAIN_ID, nodes run in their own
session with localhost-only discovery and are stopped by process group. Messages are built by
:mod:`exo_eval.ros.messages`, stamps read by :mod:`exo_controller.core.stamps`.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from exo_controller.core.stamps import stamp_to_ns
from exo_eval.launch import DomainLease, NodeProcess, ros_args, ros_env, wait_until  # noqa: F401
from exo_eval.ros.messages import joint_state as joint_state_msg  # noqa: F401

from bench.stats import parse_proc_stat

REPO_ROOT = Path(__file__).resolve().parents[1]
CLOCK_TICKS_PER_S = os.sysconf('SC_CLK_TCK')


class Skip(Exception):
    """A benchmark cannot run because a piece is missing; the message says which.

    :param reason: what is missing, e.g. ``exo_eval.ros.replay_node not available``.
    :param partial: figures that were measured anyway (merged into the results).
    """

    def __init__(self, reason: str, partial: dict | None = None) -> None:
        super().__init__(reason)
        self.reason = reason
        self.partial = partial or {}


def save_test_model(folder: Path, seed: int = 11, name: str = 'ecn_bench',
                    terrain: str = 'level') -> Path:
    """Save an untrained network of the shipped architecture (timing ignores the weights)."""
    from exo_controller.core.model_io import save_model
    from exo_controller.core.ecn_torch import make_network
    return save_model(folder, make_network(seed), name=name, terrain=terrain,
                      training={'note': 'benchmark network, untrained'})


class PythonNodeProcess(NodeProcess):
    """``python -m <module> --ros-args ...`` run like :class:`NodeProcess` (own session, log).

    Used for the relay baseline, which is not an installed ROS package.
    """

    def __init__(self, module: str, *, env: dict[str, str], log_path: Path,
                 params: dict[str, object] | None = None, extra_args=()) -> None:
        self.name = module
        self.log_path = Path(log_path)
        self._log = open(self.log_path, 'wb')
        argv = [sys.executable, '-m', module, *ros_args(params or {}), *extra_args]
        self.proc = subprocess.Popen(argv, env=env, stdout=self._log, stderr=subprocess.STDOUT,
                                     stdin=subprocess.DEVNULL, start_new_session=True,
                                     cwd=str(REPO_ROOT))


def group_cpu_ticks(pgid: int) -> int:
    """Sum utime + stime (clock ticks) of the live processes of process group ``pgid``."""
    total = 0
    for entry in os.scandir('/proc'):
        if not entry.name.isdigit():
            continue
        try:
            with open(f'/proc/{entry.name}/stat') as handle:
                fields = parse_proc_stat(handle.read())
        except (OSError, ValueError):
            continue
        if fields['pgrp'] == pgid:
            total += fields['utime'] + fields['stime']
    return total


def stamp_ns_of(msg) -> int:
    """Return header.stamp of a message in integer ns."""
    return stamp_to_ns(msg.header.stamp)


def gait(n_samples: int) -> tuple[np.ndarray, np.ndarray]:
    """(angle (N, 4) rad, velocity (N, 4) rad/s) of normative gait at 100 Hz, in range.

    The Schwartz 2008 free-speed mean cycle (shipped in data/schwartz2008) tiled at a 1 s
    stride, right leg half a cycle behind.
    """
    from exo_eval.core.normative import normative_cycle, tile_cycle
    _, angle, velocity, _ = tile_cycle(normative_cycle('Free'), 1.0, n_samples / 100.0)
    return angle[:n_samples], velocity[:n_samples]


def progress(text: str) -> None:
    """One progress line on stderr, flushed."""
    print(f'[bench {time.strftime("%H:%M:%S")}] {text}', file=sys.stderr, flush=True)
