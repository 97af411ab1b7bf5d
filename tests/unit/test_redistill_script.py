"""scripts/redistill.py: a fresh student for a run's saved teachers, with other settings."""

from __future__ import annotations

import json
from pathlib import Path
import sys

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / 'scripts'))

import redistill  # noqa: E402


def test_redistill_writes_a_student_of_the_saved_teachers(tmp_path, capsys):
    from exo_controller.core.ecn_torch import make_network
    from exo_controller.core.model_io import load_model, save_model
    run = tmp_path / 'run'
    for seed in (0, 1):
        save_model(run / 'teachers' / f'seed_{seed}', make_network(seed), name='ecn_level',
                   terrain='level', training={'command': 'pytest'})
    out = tmp_path / 'out'
    assert redistill.main(['--run', str(run), '--input-noise', '0', '--steps', '20',
                           '--episodes', '1', '--episode-s', '1.5', '--out', str(out)]) == 0
    card = load_model(out / 'ecn_level').card
    assert card['training']['distillation']['input_noise'] == 0.0
    assert len(card['training']['teachers']) == 2
    assert 'redistill' in capsys.readouterr().out
    assert json.loads((out / 'ecn_level' / 'model_card.json').read_text())['name'] == 'ecn_level'


def test_redistill_refuses_a_run_without_teachers(tmp_path, capsys):
    assert redistill.main(['--run', str(tmp_path), '--input-noise', '1',
                           '--out', str(tmp_path / 'o')]) == 2
    assert 'no teachers' in capsys.readouterr().err
