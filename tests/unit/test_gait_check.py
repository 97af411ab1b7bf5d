"""Simulator-first check: a walk summary's mean curves against an ensemble table."""

from __future__ import annotations

import json

import numpy as np
import pytest

from exo_eval.cli import main
from exo_eval.core import gait_check
from exo_eval.core.ensemble_table import read_ensemble_table
from fixtures.ensemble_files import write_table as _write_table


def _summary(path, table, *, scale=1.0, shift=0):
    prof = {'phase_pct': (100 * table.phase).tolist()}
    for j in ('hip', 'knee'):
        for side in ('l', 'r'):
            prof[f'{j}_{side}_angle_rad'] = np.roll(table.angle_rad[j], shift).tolist()
            prof[f'{j}_{side}_bio_moment_nm_kg'] = (scale * np.roll(table.moment_nm_kg[j],
                                                                     shift)).tolist()
    path.write_text(json.dumps({'profiles': prof, 'mean_speed_mps': 1.2}))
    return path


def test_identical_curves_meet_the_target_and_scaled_ones_do_not(tmp_path):
    table = read_ensemble_table(_write_table(tmp_path / 't.csv'))
    phase, curves, _ = gait_check.read_walk_profiles(_summary(tmp_path / 's.json', table))
    checks = gait_check.compare(phase, curves, table)
    assert all(c.meets_target for c in checks)
    assert checks[0].r_moment == pytest.approx(1.0)
    phase, curves, _ = gait_check.read_walk_profiles(
        _summary(tmp_path / 'big.json', table, scale=1.5))
    big = gait_check.compare(phase, curves, table)
    assert big[0].r_moment == pytest.approx(1.0)
    assert big[0].peak_ratio['flexion_peak'] == pytest.approx(1.5)
    assert not any(c.meets_target for c in big)
    phase, curves, _ = gait_check.read_walk_profiles(
        _summary(tmp_path / 'late.json', table, shift=12))
    assert gait_check.compare(phase, curves, table)[0].r_moment < 0.5


def test_cli_writes_json_and_figure_and_refuses_a_summary_without_profiles(tmp_path, capsys):
    csv = _write_table(tmp_path / 't.csv')
    table = read_ensemble_table(csv)
    out = tmp_path / 'out'
    assert main(['gait-check', '--walk', str(_summary(tmp_path / 's.json', table)),
                 '--table', str(csv), '--out', str(out)]) == 0
    doc = json.loads((out / 'gait_check.json').read_text())
    assert doc['joints']['knee']['meets_target'] is True
    assert (out / 'gait_check.png').stat().st_size > 1000
    (tmp_path / 'bad.json').write_text(json.dumps({'fell': True}))
    assert main(['gait-check', '--walk', str(tmp_path / 'bad.json'), '--table', str(csv),
                 '--out', str(out)]) == 2
    assert 'profiles' in capsys.readouterr().err
