"""``train-hcn --rollout overlap`` through Ray: actors collect the bytes of worker processes.

Its recovery from a killed worker process is test_scale_out's, parametrized over the modes.
"""

from __future__ import annotations

from pathlib import Path
import subprocess

import pytest

from helpers.ray_cluster import LocalRayCluster

pytestmark = pytest.mark.slow


def _smoke(args: list[str], env: dict[str, str], out: Path) -> bytes:
    proc = subprocess.run(['exo-sim', 'train-hcn', '--smoke', '--rollout', 'overlap',
                           '--workers', '2', *args, '--out', str(out)], env=env,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          stdin=subprocess.DEVNULL, timeout=240)
    assert proc.returncode == 0, proc.stdout
    return (out / 'policy_latest' / 'policy.safetensors').read_bytes()


def test_overlap_through_a_ray_cluster_matches_two_processes(tmp_path):
    """The same seed and 2 workers: Ray actors give the weights of 2 worker processes."""
    (tmp_path / 'ray_nodes').mkdir()
    cluster = LocalRayCluster(tmp_path / 'ray_nodes', nodes=2, cpus_per_node=1)
    try:
        ray_bytes = _smoke(['--ray-address', cluster.address], cluster.env, tmp_path / 'ray')
    finally:
        cluster.stop()
    assert ray_bytes == _smoke([], cluster.env, tmp_path / 'local')
