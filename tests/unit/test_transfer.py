"""``exo-eval transfer`` on the real development data: the shipped ECN beside the baselines."""

from __future__ import annotations

import json
from pathlib import Path

from exo_eval.cli import main
from exo_eval.core.dev_data import DEV_SETS
from exo_eval.core.transfer_report import verdicts
from helpers.dev_data import dev_data_root

REPO = Path(__file__).resolve().parents[2]


def test_transfer_evaluates_every_set_with_both_baselines(tmp_path, capsys):
    root = dev_data_root()
    out = tmp_path / 'transfer'
    assert main(['transfer', '--data', str(root), '--models', str(REPO / 'models'),
                 '--no-figures', '--quiet', '--out', str(out)]) == 0
    doc = json.loads((out / 'metrics.json').read_text())
    subjects = {t['subject'] for t in doc['trials']}
    assert subjects == {d.name.upper() for d in DEV_SETS}
    for subject in subjects:
        models = {t['model'] for t in doc['trials'] if t['subject'] == subject}
        assert models == {'ecn_level', 'baseline_ridge', 'baseline_phase'}
    text = (out / 'transfer.md').read_text()
    assert 'comparisons won by the model' in text
    assert set(verdicts([t for t in doc['trials']])) == subjects
    assert 'transfer:' in capsys.readouterr().out
    # a second run into the same folder does not overwrite the converted bags
    assert main(['transfer', '--data', str(root), '--models', str(REPO / 'models'),
                 '--no-figures', '--quiet', '--out', str(out)]) == 2


def test_transfer_without_data_is_a_clear_error(tmp_path, capsys):
    assert main(['transfer', '--data', str(tmp_path), '--models', str(REPO / 'models'),
                 '--quiet', '--out', str(tmp_path / 'o')]) == 2
    assert 'no development data set found' in capsys.readouterr().err
