"""Ensemble tables (Winter layout): parsing, signs, stride time from power, tiled trials."""

from __future__ import annotations

import numpy as np
import pytest

from exo_eval.cli import main
from exo_eval.core import ensemble_table as et
from exo_eval.core.bags import read_trial
from exo_eval.core.errors import InputFileError
from fixtures.ensemble_files import STRIDE_S, write_table as _write_table
from helpers.dev_data import dev_data_root

def test_signs_units_and_stride_time_from_power(tmp_path):
    table = et.read_ensemble_table(_write_table(tmp_path / 'w.csv'))
    # extensor-positive moments become flexion-positive; degrees become radians
    assert table.moment_nm_kg['hip'][0] == pytest.approx(-0.5 * np.sin(0.2), abs=1e-5)
    assert table.angle_rad['hip'][0] == pytest.approx(np.deg2rad(35.0), abs=1e-6)
    assert et.estimate_stride_time_s(table) == pytest.approx(STRIDE_S, rel=0.02)


def test_tiled_trial_repeats_the_stride_at_its_time(tmp_path):
    table = et.read_ensemble_table(_write_table(tmp_path / 'w.csv'))
    trial = et.ensemble_trial(table, subject='W', duration_s=10.0)
    period = int(round(trial.metadata['stride_time_s'] * 100))
    assert abs(period - 110) <= 2
    # right leg half a stride behind the left; both legs carry the table's hip curve
    half = int(round(trial.metadata['stride_time_s'] * 50))
    np.testing.assert_allclose(trial.angle_rad[half:half + 50, 1], trial.angle_rad[:50, 0],
                               atol=0.02)
    assert trial.condition == f"level_{round(trial.metadata['speed_mps_estimate'], 1):.1f}"
    given = et.ensemble_trial(table, subject='W', cadence_steps_min=120.0, speed_mps=1.3)
    assert given.metadata['stride_time_s'] == pytest.approx(1.0)
    assert given.condition == 'level_1.3'


def test_bad_tables_are_refused_with_the_column(tmp_path):
    with pytest.raises(InputFileError, match='power columns'):
        et.ensemble_trial(et.read_ensemble_table(_write_table(tmp_path / 'a.csv', power=False)),
                          subject='W')
    with pytest.raises(InputFileError, match='angle outside') as err:
        et.read_ensemble_table(_write_table(tmp_path / 'b.csv', hip_scale=60.0))
    assert err.value.column == 'angle_deg_hip_mean'
    with pytest.raises(InputFileError, match='too few rows'):
        et.read_ensemble_table(_write_table(tmp_path / 'c.csv', n=5))
    with pytest.raises(ValueError, match='cadence'):
        et.ensemble_trial(et.read_ensemble_table(_write_table(tmp_path / 'd.csv')),
                          subject='W', cadence_steps_min=1000.0)


def test_cli_converts_and_refuses(tmp_path, capsys):
    csv = _write_table(tmp_path / 'w.csv')
    assert main(['convert', 'ensemble', '--csv', str(csv), '--subject', 'W1',
                 '--out', str(tmp_path / 'bags')]) == 0
    bag = next((tmp_path / 'bags').iterdir())
    trial = read_trial(bag)
    assert trial.subject == 'W1' and trial.metadata['cadence_source'].startswith('estimated')
    assert main(['convert', 'ensemble', '--csv', str(csv), '--subject', '../x',
                 '--out', str(tmp_path / 'bags')]) == 2
    assert 'plain file name' in capsys.readouterr().err


def test_winter_tables_give_plausible_adult_cadences():
    root = dev_data_root()
    cadences = {}
    for name in ('slow', 'natural', 'fast'):
        table = et.read_ensemble_table(root / 'winter_adult' / f'winter_{name}.csv')
        cadences[name] = 120.0 / et.estimate_stride_time_s(table)
    assert 80 < cadences['slow'] < cadences['natural'] < cadences['fast'] < 140
