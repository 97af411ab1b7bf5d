"""``train-hcn --rollout overlap``: it survives a killed worker process (the rollout in flight
during the update is lost with it), and Ray actors collect the bytes of worker processes.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
import signal
import subprocess

import pytest

from helpers.ray_cluster import LocalRayCluster
from helpers.ros_env import wait_until

pytestmark = pytest.mark.slow


def _children(pid: int) -> list[int]:
    """Process ids whose parent is ``pid`` (from /proc)."""
    out = []
    for entry in os.listdir('/proc'):
        if entry.isdigit():
            try:
                text = Path(f'/proc/{entry}/stat').read_text()
            except OSError:
                continue
            if int(text[text.rindex(')') + 2:].split()[1]) == pid:
                out.append(int(entry))
    return out


def test_an_overlap_run_resumes_after_a_worker_process_is_killed(tmp_path):
    out = tmp_path / 'hcn'
    log = open(tmp_path / 'train.log', 'w+')
    # 2 environments x 512 steps per rollout: 3 rollouts; from the first one on a worker is
    # nearly always inside a segment, so the kill lands in a rollout in flight
    proc = subprocess.Popen(['exo-sim', 'train-hcn', '--steps', '3072', '--n-envs', '2',
                             '--workers', '2', '--checkpoint-s', '1e9', '--out', str(out),
                             '--rollout', 'overlap'],
                            stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        # the environment workers are the children of the forkserver, a child of exo-sim
        def workers() -> list[int]:
            return [w for c in _children(proc.pid) for w in _children(c)]
        wait_until(lambda: len(workers()) == 2 and (out / 'progress.csv').is_file()
                   and len((out / 'progress.csv').read_text().splitlines()) >= 2, 240,
                   what='a first rollout with two worker processes')
        os.kill(workers()[0], signal.SIGKILL)
        assert proc.wait(timeout=300) == 0, Path(log.name).read_text()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        log.close()
    text = Path(log.name).read_text()
    assert 'resuming from the last checkpoint (1 of 3)' in text, text
    assert 'environment worker process' in text
    state = json.loads((out / 'train_state.json').read_text())
    assert state['steps'] >= 3072
    rows = list(csv.DictReader(open(out / 'progress.csv')))
    assert int(rows[-1]['steps']) >= 3072
    card = json.loads((out / 'policy_latest' / 'policy_card.json').read_text())
    assert card['training']['config']['rollout'] == 'overlap'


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
