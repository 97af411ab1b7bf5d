"""``exo-eval ros-replay`` as a user runs it: the bundled sample bag, outputs and exit codes."""

from __future__ import annotations

import json
from pathlib import Path
import subprocess

from helpers.ros_env import ros_env
import pytest
from rosbags.rosbag2 import Reader

from exo_eval.core.bags import read_trial, write_trial
from exo_eval.core.synthetic import synthetic_trial

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / 'data' / 'samples' / 'SCHWARTZ_level_1.2'


def ros_replay(args: list[str], env: dict[str, str], timeout_s: float = 400.0):
    return subprocess.run(['exo-eval', 'ros-replay', *args], env=env, capture_output=True,
                          text=True, timeout=timeout_s)


@pytest.mark.slow
def test_replays_the_sample_bag_evaluates_and_records_it(ros_domain, tmp_path):
    """Exit 0; metrics.json of the sample trial, no sample lost; the recording holds the run."""
    n = len(read_trial(SAMPLE).time_s)
    out, rec = tmp_path / 'out', tmp_path / 'rec'
    proc = ros_replay(['--bag', str(SAMPLE), '--model', 'ecn_level', '--rate', '2',
                       '--record', str(rec), '--out', str(out)], ros_env(ros_domain))
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert 'Traceback' not in proc.stderr
    summary = proc.stdout.strip().splitlines()[-1]
    assert summary.startswith('ros-replay: SCHWARTZ/level_1.2 at 2x: ') and '0 lost' in summary
    metrics = json.loads((out / 'metrics.json').read_text())
    trial = metrics['trials'][0]
    assert (trial['subject'], trial['condition'], trial['model']) == (
        'SCHWARTZ', 'level_1.2', 'ecn_level')
    assert trial['n_samples'] == n and trial['incomplete'] is False
    assert (out / 'table1.md').is_file()
    assert sorted(p.name for p in (out / 'logs').iterdir()) == [
        'ecn_node.log', 'evaluator_node.log', 'recorder_node.log', 'replay_node.log']
    with Reader(rec) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts['/joint_states'] == counts['/biomech/joint_moments'] == n
    assert counts['/exo/torque_command'] >= n
    assert counts['/replay/status'] >= 1 and counts['/recorder/status'] >= 1  # for the layout


@pytest.mark.slow
def test_a_failing_node_makes_it_exit_1_naming_the_node(ros_domain, tmp_path):
    """A bag whose metadata reads but whose MCAP is cut: replay_node exits 2, the command 1."""
    bag = write_trial(synthetic_trial(duration_s=2.0), tmp_path / 'cut')
    mcap_file = next(bag.glob('*.mcap'))
    mcap_file.write_bytes(mcap_file.read_bytes()[: mcap_file.stat().st_size // 2])
    proc = ros_replay(['--bag', str(bag), '--model', 'ecn_level', '--out',
                       str(tmp_path / 'out')], ros_env(ros_domain))
    assert proc.returncode == 1, proc.stderr[-3000:]
    assert '--- replay_node (exit 2)' in proc.stderr
    assert 'exo-eval ros-replay: failed' in proc.stderr
    assert 'Traceback' not in proc.stderr.split('--- replay_node')[0]


@pytest.mark.parametrize('case', ['no_bag', 'bad_model', 'rate_0', 'record_exists',
                                  'out_not_empty'])
def test_bad_input_exits_2_with_one_line(ros_domain, tmp_path, case):
    """Checked before any node starts: exit 2, the last line names the option."""
    (tmp_path / 'taken').mkdir()
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'x').write_text('')
    args = {'--bag': str(SAMPLE), '--model': 'ecn_level', '--out': str(tmp_path / 'out')}
    option = {'no_bag': '--bag', 'bad_model': '--model', 'rate_0': '--rate',
              'record_exists': '--record', 'out_not_empty': '--out'}[case]
    args[option] = {'no_bag': str(tmp_path / 'missing'), 'bad_model': 'no_such_model',
                    'rate_0': '0', 'record_exists': str(tmp_path / 'taken'),
                    'out_not_empty': str(tmp_path / 'full')}[case]
    proc = ros_replay([x for kv in args.items() for x in kv], ros_env(ros_domain), 120.0)
    assert proc.returncode == 2, proc.stderr
    assert 'Traceback' not in proc.stderr
    assert option in proc.stderr.strip().splitlines()[-1], proc.stderr  # (after argparse usage)
    assert not (tmp_path / 'out').exists()
