"""``exo-eval transfer-spread``: transfer runs of one method side by side, and the worst run."""

from __future__ import annotations

import json

import pytest

from exo_eval.cli import main
from exo_eval.core.transfer_spread import DEV_TARGETS, run_summary, spread_markdown, worst


def _trial(subject: str, model: str, hip: float, knee: float, power: float = 0.9) -> dict:
    return {'subject': subject, 'condition': 'level_1.2', 'model': model,
            'model_role': 'baseline' if model.startswith('baseline_') else 'terrain',
            'delay_s': 0.0, 'xcorr': {'hip_torque': hip, 'knee_torque': knee,
                                      'hip_power': power, 'knee_power': power}}


def _document(ecn: list[tuple[float, float]], ridge: tuple[float, float] = (0.9, 0.8)) -> dict:
    trials = []
    for k, (hip, knee) in enumerate(ecn):
        trials += [_trial(f'SET{k}', 'ecn_level', hip, knee),
                   _trial(f'SET{k}', 'baseline_ridge', *ridge),
                   # another delay must not count
                   dict(_trial(f'SET{k}', 'ecn_level', 0.0, 0.0), delay_s=0.05)]
    return {'trials': trials}


def test_run_summary_means_targets_and_ridge_comparisons():
    s = run_summary('a', _document([(0.95, 0.85), (0.91, 0.70)]), 'ecn_level')
    assert s['mean']['hip_torque'] == pytest.approx(0.93)
    assert s['mean']['knee_torque'] == pytest.approx(0.775)
    assert (s['ridge_won'], s['ridge_compared']) == (3, 4)  # both hips; knee 0.85 > 0.8 only
    assert s['targets'] == {k: True for k in DEV_TARGETS}
    assert not s['meets_all']  # the ridge still wins one comparison
    assert run_summary('b', _document([(0.95, 0.85)], ridge=(0.5, 0.5)), 'ecn_level')['meets_all']


def test_worst_is_the_minimum_over_the_runs_and_the_table_says_so():
    runs = [run_summary('good', _document([(0.95, 0.85)], ridge=(0.5, 0.5)), 'ecn_level'),
            run_summary('bad', _document([(0.80, 0.40)], ridge=(0.5, 0.5)), 'ecn_level')]
    w = worst(runs)
    assert (w['hip_torque'], w['knee_torque'], w['ridge_won']) == (0.80, 0.40, 1)
    text = spread_markdown(runs, 'ecn_level')
    assert '| **worst** |' in text and '0.80 / 0.40' in text
    assert 'does not meet every target in every run' in text


def test_a_model_missing_from_a_run_is_refused():
    with pytest.raises(ValueError, match='no trials of model'):
        run_summary('a', _document([(0.9, 0.7)]), 'ecn_incline_5')


def test_cli_writes_the_table_and_refuses_a_folder_without_metrics(tmp_path, capsys):
    for name, ecn in (('r1', [(0.95, 0.85)]), ('r2', [(0.92, 0.66)])):
        (tmp_path / name).mkdir()
        (tmp_path / name / 'metrics.json').write_text(json.dumps(_document(ecn)))
    out = tmp_path / 'spread.md'
    assert main(['transfer-spread', str(tmp_path / 'r1'), str(tmp_path / 'r2'),
                 '--out', str(out)]) == 0
    assert '0.92 / 0.66' in out.read_text() and '2 runs' in capsys.readouterr().out
    assert main(['transfer-spread', str(tmp_path / 'r1'), str(tmp_path / 'nothing')]) == 2
    assert 'metrics.json' in capsys.readouterr().err
    assert main(['transfer-spread', str(tmp_path / 'r1'), '--model', 'ecn_x']) == 2
    assert 'no trials of model' in capsys.readouterr().err
