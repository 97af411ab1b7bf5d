"""Scale-out on one machine, as processes: train-hcn survives a killed worker process (every
rollout mode), and a train-ecn grid writes one run folder per (terrain, seed).
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path
import signal
import subprocess

import pytest

from exo_controller.core.model_io import load_model
from exo_sim.core.walk.runner import default_policy_dir
from helpers.ros_env import wait_until

pytestmark = pytest.mark.slow


def _children(pid: int) -> list[int]:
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


@pytest.mark.parametrize('rollout', ['lockstep', 'worker', 'overlap'])
def test_train_hcn_resumes_after_a_worker_process_is_killed(tmp_path, rollout):
    out = tmp_path / 'hcn'
    log = open(tmp_path / 'train.log', 'w+')
    # 2 environments x 512 steps per rollout: 3 rollouts, the kill lands in one of them (with
    # overlap, from the first one on a worker is nearly always inside a segment in flight)
    proc = subprocess.Popen(['exo-sim', 'train-hcn', '--steps', '3072', '--n-envs', '2',
                             '--workers', '2', '--checkpoint-s', '1e9', '--out', str(out),
                             '--rollout', rollout],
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
    assert card['training']['config']['rollout'] == rollout


@pytest.mark.skipif(default_policy_dir() is None, reason='no committed models/human_policy')
def test_train_ecn_grid_writes_one_run_folder_per_terrain_and_seed(tmp_path):
    out = tmp_path / 'grid'
    done = subprocess.run(['exo-sim', 'train-ecn', '--terrain', 'level,incline_5', '--seeds',
                           '4', '--smoke', '--ensemble', '1', '--distill-episodes', '0',
                           '--workers', '2', '--out', str(out)],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stdout + done.stderr
    grid = json.loads((out / 'grid.json').read_text())
    assert grid['terrains'] == ['level', 'incline_5'] and grid['seeds'] == [4]
    assert [(r['terrain'], r['seed']) for r in grid['runs']] == [('level', 4), ('incline_5', 4)]
    for terrain in ('level', 'incline_5'):
        run = out / f'{terrain}_seed4'
        result = json.loads((run / 'result.json').read_text())
        assert result['terrain'] == terrain and result['iterations'] == 1
        assert (run / 'log' / 'iterations.jsonl').is_file()
        assert 'iter 0' in (run / 'train.log').read_text()
        model = load_model(run / 'model')
        assert model.card['terrain'] == terrain
        assert model.card['training']['config']['seed'] == 4
    assert 'train-ecn grid: 2 runs' in done.stdout
