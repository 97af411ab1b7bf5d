"""`exo-sim walk`: summary.json contract fields, ECN in the loop, the committed policy."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from exo_controller.core.ecn_torch import make_network
from exo_controller.core.model_io import save_model
from exo_sim.cli import main
from exo_sim.core.walk.runner import default_policy_dir, resolve_policy, WalkConfig
from exo_sim.core.walk.walk import run_walk

REQUIRED = {'fell', 'time_walked_s', 'commanded_speed_mps', 'mean_speed_mps', 'slope_deg',
            'body_mass_kg', 'body_height_m', 'pelvis_assist_force_max_n', 'real_time_factor',
            'moments', 'profiles', 'grf_peak_bw'}


@pytest.fixture
def ecn_dir(tmp_path):
    return save_model(tmp_path / 'ecn_test', make_network(2), name='ecn_test', terrain='level',
                      training={'note': 'test network, untrained'})


def test_walk_cli_writes_valid_summary(tmp_path, ecn_dir):
    out = tmp_path / 'walk'
    code = main(['walk', '--speed', '1.0', '--slope', '5', '--duration', '2', '--mass', '60',
                 '--height', '1.6', '--ecn', str(ecn_dir), '--policy', 'none',
                 '--out', str(out)])
    assert code == 0
    s = json.loads((out / 'summary.json').read_text())
    assert REQUIRED <= set(s)
    assert s['commanded_speed_mps'] == 1.0 and s['slope_deg'] == 5.0
    assert s['body_mass_kg'] == pytest.approx(60.0) and s['body_height_m'] == 1.6
    assert s['pelvis_assist_force_max_n'] == 0.0
    assert isinstance(s['fell'], bool) and 0 < s['time_walked_s'] <= 2.0
    assert set(s['moments']) == {'hip_l', 'hip_r', 'knee_l', 'knee_r'}
    for m in s['moments'].values():
        assert set(m) == {'bio_rms_nm', 'bio_peak_nm', 'exo_rms_nm'}
        assert m['bio_peak_nm'] >= m['bio_rms_nm'] >= 0
    assert sum(m['exo_rms_nm'] for m in s['moments'].values()) > 0  # ECN torque applied
    assert s['ecn']['name'] == 'ecn_test'
    assert (out / 'timeseries.csv').is_file()


def test_bad_arguments_exit_2(tmp_path):
    assert main(['walk', '--speed', '9', '--out', str(tmp_path / 'x'), '--policy',
                 'none']) == 2
    assert main(['walk', '--speed', '1.2', '--duration', '0.1', '--policy', 'none', '--ecn',
                 str(tmp_path / 'no_such_model'), '--out', str(tmp_path / 'y')]) == 2
    assert not (tmp_path / 'y' / 'summary.json').exists()


@pytest.mark.skipif(default_policy_dir() is None, reason='no committed models/human_policy')
def test_committed_policy_walks_level_without_falling():
    policy = resolve_policy('')
    result = run_walk(WalkConfig(speed_mps=1.2), 5.0, policy=policy)
    s = result.summary
    assert not s['fell'], s['time_walked_s']
    assert s['time_walked_s'] == pytest.approx(5.0)
    assert s['mean_speed_mps'] > 0.5
    assert 1.0 < s['grf_peak_bw'] < 2.5  # body weights; 1.81 at 1.2 m/s over 20 s
    assert s['strides'] >= 2 and len(s['profiles']['hip_r_angle_rad']) == 51
    assert np.isfinite(s['profiles']['knee_r_bio_moment_nm_kg']).all()
    assert Path(policy.card['path']).name == 'human_policy'


def test_walk_bag_is_readable_rosbag2_mcap(tmp_path):
    from rosbags.rosbag2 import Reader
    out = tmp_path / 'walk'
    assert main(['walk', '--speed', '1.2', '--duration', '0.5', '--policy', 'none', '--bag',
                 '--out', str(out)]) == 0
    s = json.loads((out / 'summary.json').read_text())
    n = int(round(s['time_walked_s'] / 0.01))
    with Reader(out / 'bag') as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts == {'joint_states': n, 'biomech/joint_moments': n, 'exo/torque_applied': n}
    meta = (out / 'bag' / 'metadata.yaml').read_text()
    assert 'exo_sim.walk' in meta


def test_walk_table_markdown_counts_successes():
    from exo_sim.core.walk.table import tracks_speed, walk_table_markdown
    errors = {-5.0: 0.10, 0.0: 0.15, 5.0: 0.0}  # the +5 walk falls: not counted either way
    rows = [{'body': 'median', 'speed_mps': 1.2, 'slope_deg': s, 'fell': s > 0,
             'time_walked_s': 3.0 if s <= 0 else 1.5, 'mean_speed_mps': 1.1,
             'speed_error_fraction': errors[s]}
            for s in (-5.0, 0.0, 5.0)]
    md = walk_table_markdown(rows, 3.0)
    assert '| median | 1.2 | ok 3.0 s, 1.10 m/s | ok 3.0 s, 1.10 m/s | fell 1.5 s' in md
    assert '2 of 3 walks' in md and '1 of them within 10 %' in md
    assert not tracks_speed({'speed_error_fraction': None}) and not tracks_speed({})
