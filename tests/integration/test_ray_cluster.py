"""Scale-out through Ray: a local two-node cluster (one CPU each) runs smoke PPO trainings
(lockstep and rollout-level) and a walk table; a walk table survives losing a node mid-job
(its walk is retried).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import subprocess

import pytest

from helpers.ray_cluster import LocalRayCluster
from helpers.ros_env import wait_until
from exo_sim.core.walk.runner import default_policy_dir, resolve_policy
from exo_sim.core.walk.table import run_walk_table

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(default_policy_dir() is None,
                                 reason='no committed models/human_policy')]

SPEEDS, SLOPES = (1.2, 2.0), (0.0, 5.0)
WALK_S = 4.0


@pytest.fixture(scope='module')
def cluster(tmp_path_factory):
    c = LocalRayCluster(tmp_path_factory.mktemp('ray_nodes'), nodes=2, cpus_per_node=1)
    try:
        yield c
    finally:
        c.stop()


def _exo_sim(args: list[str], env: dict[str, str], **kwargs) -> subprocess.Popen:
    return subprocess.Popen(['exo-sim', *args], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, stdin=subprocess.DEVNULL,
                            start_new_session=True, **kwargs)


def _finish(proc: subprocess.Popen, timeout_s: float) -> str:
    try:
        out, _ = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, 9)
        out, _ = proc.communicate()
        pytest.fail(f'exo-sim still running after {timeout_s} s:\n{out}')
    return out


def _rows_without_wall_time(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k != 'real_time_factor'} for r in rows]


def test_smoke_training_through_the_cluster_matches_one_process(cluster, tmp_path):
    ray_run, local_run = tmp_path / 'ray', tmp_path / 'local'
    proc = _exo_sim(['train-hcn', '--smoke', '--ray-address', cluster.address, '--out',
                     str(ray_run)], cluster.env)
    out = _finish(proc, 180)
    assert proc.returncode == 0, out
    proc = _exo_sim(['train-hcn', '--smoke', '--workers', '1', '--out', str(local_run)],
                    cluster.env)
    out_local = _finish(proc, 180)
    assert proc.returncode == 0, out_local
    card = json.loads((ray_run / 'policy_latest' / 'policy_card.json').read_text())
    assert card['training']['config']['ray_address'] == cluster.address
    assert card['training']['config']['workers'] == 2  # the cluster's CPUs
    assert ((ray_run / 'policy_latest' / 'policy.safetensors').read_bytes()
            == (local_run / 'policy_latest' / 'policy.safetensors').read_bytes())


def test_rollout_level_training_through_the_cluster_matches_two_processes(cluster, tmp_path):
    """Ray actors collect the same segments as worker processes: same seed, same 2 workers."""
    runs = {}
    for name, where in (('ray', ['--ray-address', cluster.address]), ('local', [])):
        proc = _exo_sim(['train-hcn', '--smoke', '--rollout', 'worker', '--workers', '2',
                         *where, '--out', str(tmp_path / name)], cluster.env)
        out = _finish(proc, 180)
        assert proc.returncode == 0, out
        runs[name] = (tmp_path / name / 'policy_latest' / 'policy.safetensors').read_bytes()
    assert runs['ray'] == runs['local']


def test_walk_table_finishes_when_a_node_dies_mid_walk(cluster, tmp_path):
    out_dir = tmp_path / 'table'
    proc = _exo_sim(['walk-table', '--duration', str(WALK_S), '--speeds',
                     ','.join(map(str, SPEEDS)), f'--slopes={",".join(map(str, SLOPES))}',
                     '--ray-address', cluster.address, '--out', str(out_dir)], cluster.env)
    worker_node = cluster.nodes[1]
    try:
        # kill the worker node while it is inside a walk, not between two
        wait_until(lambda: worker_node.running('walk_table_row') or proc.poll() is not None,
                   120, what='a walk running on the worker node')
    except TimeoutError:
        os.killpg(proc.pid, 9)
        raise
    assert proc.poll() is None, 'the table finished before a walk ran on the worker node'
    worker_node.kill()
    out = _finish(proc, 240)
    assert proc.returncode == 0, out
    assert 'retried' in out, out  # Ray's notice that the lost walk was retried
    table = json.loads((out_dir / 'table.json').read_text())
    assert table['ray_address'] == cluster.address and len(table['rows']) == 3 * 2 * 2
    serial = run_walk_table(WALK_S, policy=resolve_policy(''), speeds=SPEEDS, slopes=SLOPES)
    assert _rows_without_wall_time(table['rows']) == _rows_without_wall_time(serial)
    assert Path(out_dir / 'table.md').is_file()
