"""``exo-eval`` study subcommands: bag-classes, delay-input, doc-tables, card-metrics, sample-bags."""

from __future__ import annotations

import json
from pathlib import Path
import shutil

import numpy as np
import pytest

from exo_eval.cli import main

ROOT = Path(__file__).resolve().parents[2]
SAMPLES = ROOT / 'data' / 'samples'
FREE_BAG = SAMPLES / 'SCHWARTZ_level_1.2'
COMMANDS = ('bag-classes', 'delay-input', 'doc-tables', 'card-metrics', 'sample-bags')


@pytest.mark.parametrize('command', COMMANDS)
def test_help_of_every_study_subcommand(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, '--help'])
    assert exc.value.code == 0
    assert f'exo-eval {command}' in capsys.readouterr().out


@pytest.fixture(scope='module')
def one_bag(tmp_path_factory) -> Path:
    """A folder holding only the free-speed sample bag."""
    folder = tmp_path_factory.mktemp('one_bag')
    shutil.copytree(FREE_BAG, folder / FREE_BAG.name)
    return folder


@pytest.fixture(scope='module')
def evaluation(one_bag, untrained_models_dir, tmp_path_factory) -> Path:
    """``exo-eval evaluate`` of the untrained ecn_level on the free-speed bag, delay 0."""
    out = tmp_path_factory.mktemp('eval')
    assert main(['evaluate', '--bags', str(one_bag), '--models', str(untrained_models_dir),
                 '--delays', '0', '--no-figures', '--quiet', '--out', str(out)]) == 0
    return out


def test_bag_classes_equals_the_zero_lag_rows_of_evaluate(one_bag, untrained_models_dir,
                                                          evaluation, capsys):
    model = untrained_models_dir / 'ecn_level'
    capsys.readouterr()
    assert main(['bag-classes', str(model), '--bags', str(one_bag)]) == 0
    head, row = capsys.readouterr().out.splitlines()
    assert head == 'model level_1.2'
    hip, knee = (float(v) for v in row.split()[1].split('/'))
    trial = json.loads((evaluation / 'metrics.json').read_text())['trials'][0]
    assert hip == pytest.approx(trial['xcorr']['hip_torque'], abs=0.005)
    assert knee == pytest.approx(trial['xcorr']['knee_torque'], abs=0.005)


def test_bag_classes_without_bags_exits_2(tmp_path, untrained_models_dir, capsys):
    code = main(['bag-classes', str(untrained_models_dir / 'ecn_level'), '--bags', str(tmp_path)])
    assert code == 2
    assert 'no bags under' in capsys.readouterr().err


def test_delay_input_writes_rows_and_figure(tmp_path, untrained_models_dir):
    out, figure = tmp_path / 'delay', tmp_path / 'fig' / 'delay.png'
    assert main(['delay-input', '--model', str(untrained_models_dir / 'ecn_level'), '--bag',
                 str(FREE_BAG), '--out', str(out), '--figure', str(figure)]) == 0
    doc = json.loads((out / 'delay_input.json').read_text())
    assert [r['delay_input_s'] for r in doc['rows']] == [0.0, 0.025, 0.05, 0.075, 0.1, 0.125,
                                                        0.15]
    first = doc['rows'][0]
    assert abs(first['hip']['lead_ms']) < 1.0 and abs(first['knee']['lead_ms']) < 1.0
    assert all(-1.0 <= r[j]['r_gt_zero_lag'] <= 1.0 for r in doc['rows'] for j in ('hip', 'knee'))
    assert figure.stat().st_size > 10_000
    card = json.loads((untrained_models_dir / 'ecn_level' / 'model_card.json').read_text())
    assert doc['weights_sha256'] == card['weights_sha256']


def test_delay_input_reads_a_walk_timeseries(tmp_path, untrained_models_dir):
    from exo_eval.core.bags import read_trial
    trial = read_trial(FREE_BAG)
    names = ('hip_l', 'hip_r', 'knee_l', 'knee_r')
    cols = ['time_s'] + [f'{n}_{q}' for q in ('angle_rad', 'velocity_rad_s', 'bio_nm')
                         for n in names]
    data = np.column_stack([trial.time_s, trial.angle_rad, trial.velocity_rad_s,
                            trial.moment_nm_kg * 80.0])
    csv = tmp_path / 'timeseries.csv'
    csv.write_text(','.join(cols) + '\n'
                   + '\n'.join(','.join(repr(float(v)) for v in row) for row in data) + '\n')
    out = tmp_path / 'delay'
    assert main(['delay-input', '--model', str(untrained_models_dir / 'ecn_level'),
                 '--timeseries', str(csv), '--mass', '80', '--out', str(out), '--figure',
                 str(tmp_path / 'f.png')]) == 0
    by_csv = json.loads((out / 'delay_input.json').read_text())
    assert main(['delay-input', '--model', str(untrained_models_dir / 'ecn_level'), '--bag',
                 str(FREE_BAG), '--out', str(tmp_path / 'bag'), '--figure',
                 str(tmp_path / 'g.png')]) == 0
    by_bag = json.loads((tmp_path / 'bag' / 'delay_input.json').read_text())
    # the same kinematics and moments: the same study (power differs by the mass only)
    assert [r['hip']['r_gt_zero_lag'] for r in by_csv['rows']] == pytest.approx(
        [r['hip']['r_gt_zero_lag'] for r in by_bag['rows']], abs=1e-3)


def test_delay_input_bad_timeseries_exits_2(tmp_path, untrained_models_dir, capsys):
    bad = tmp_path / 'timeseries.csv'
    bad.write_text('time_s,hip_l_angle_rad\n0,0\n')
    code = main(['delay-input', '--model', str(untrained_models_dir / 'ecn_level'),
                 '--timeseries', str(bad), '--out', str(tmp_path / 'o')])
    assert code == 2
    assert 'missing' in capsys.readouterr().err


def test_doc_tables_from_the_shipped_cards(capsys):
    assert main(['doc-tables', '--models', str(ROOT / 'models')]) == 0
    out = capsys.readouterr().out
    for terrain in ('level', 'incline_5', 'incline_10', 'decline_5', 'decline_10'):
        assert f'| {terrain} |' in out
    assert out.count('| terrain | seeds |') == 1


def test_doc_tables_without_cards_exits_2(tmp_path, capsys):
    assert main(['doc-tables', '--models', str(tmp_path)]) == 2
    assert 'model card not found' in capsys.readouterr().err


def test_card_metrics_stores_rows_and_keeps_the_weights(tmp_path, untrained_models_dir,
                                                        evaluation):
    from exo_controller.core.model_io import load_model
    models = tmp_path / 'models'
    shutil.copytree(untrained_models_dir / 'ecn_level', models / 'ecn_level')
    before = (models / 'ecn_level' / 'weights.safetensors').read_bytes()
    assert main(['card-metrics', '--eval', str(evaluation), '--models', str(models)]) == 0
    card = load_model(models / 'ecn_level').card
    rows = card['metrics']['reference_gait']['rows']
    table = json.loads((evaluation / 'metrics.json').read_text())['table']
    assert [r['xcorr'] for r in rows] == [r['xcorr'] for r in table if r['model'] == 'ecn_level']
    assert (models / 'ecn_level' / 'weights.safetensors').read_bytes() == before


def test_metrics_json_records_each_models_weights_digest(evaluation, untrained_models_dir):
    card = json.loads((untrained_models_dir / 'ecn_level' / 'model_card.json').read_text())
    models = json.loads((evaluation / 'metrics.json').read_text())['models']
    assert models['ecn_level']['weights_sha256'] == card['weights_sha256']
    assert len(card['weights_sha256']) == 64


def _retrained_copy(untrained_models_dir: Path, models: Path) -> bytes:
    """Copy ecn_level under ``models`` with other weights; return its card's bytes."""
    from exo_controller.core.ecn_torch import make_network
    from exo_controller.core.model_io import save_model
    save_model(models / 'ecn_level', make_network(4), name='ecn_level', terrain='level',
               training={'command': 'pytest'}, description='retrained test network')
    return (models / 'ecn_level' / 'model_card.json').read_bytes()


def test_card_metrics_refuses_results_of_other_weights(tmp_path, untrained_models_dir,
                                                       evaluation, capsys):
    models = tmp_path / 'models'
    card_before = _retrained_copy(untrained_models_dir, models)
    assert main(['card-metrics', '--eval', str(evaluation), '--models', str(models)]) == 2
    err = capsys.readouterr().err
    assert 'other weights' in err and 'weights_sha256' in err
    assert (models / 'ecn_level' / 'model_card.json').read_bytes() == card_before


def test_card_metrics_refuses_a_delay_study_of_other_weights(tmp_path, untrained_models_dir,
                                                             evaluation, capsys):
    models = tmp_path / 'models'
    shutil.copytree(untrained_models_dir / 'ecn_level', models / 'ecn_level')
    delay = tmp_path / 'delay_input.json'
    delay.write_text(json.dumps({'model': 'models/ecn_level', 'weights_sha256': '0' * 64,
                                 'bag': 'b', 'rows': []}))
    assert main(['card-metrics', '--eval', str(evaluation), '--models', str(models),
                 '--delay', str(delay)]) == 2
    assert 'delay_input.json' in capsys.readouterr().err


def test_card_metrics_refuses_a_document_without_digests(tmp_path, untrained_models_dir,
                                                         evaluation, capsys):
    models = tmp_path / 'models'
    shutil.copytree(untrained_models_dir / 'ecn_level', models / 'ecn_level')
    doc = json.loads((evaluation / 'metrics.json').read_text())
    for summary in doc['models'].values():
        summary.pop('weights_sha256')
    old = tmp_path / 'old_eval'
    old.mkdir()
    (old / 'metrics.json').write_text(json.dumps(doc))
    assert main(['card-metrics', '--eval', str(old), '--models', str(models)]) == 2
    assert 'records no weights digest for ecn_level' in capsys.readouterr().err


def test_card_metrics_without_metrics_exits_2(tmp_path, capsys):
    assert main(['card-metrics', '--eval', str(tmp_path), '--models', str(tmp_path)]) == 2
    assert 'metrics.json' in capsys.readouterr().err


def test_sample_bags_equal_the_normative_trials_and_are_kept(tmp_path, capsys):
    from exo_eval.core.bags import read_trial
    from exo_eval.core.normative import normative_trial, SPEED_CLASSES
    assert main(['sample-bags', '--out', str(tmp_path), '--duration-s', '2']) == 0
    bags = sorted(p.name for p in tmp_path.iterdir())
    assert len(bags) == len(SPEED_CLASSES)
    trial = read_trial(tmp_path / 'SCHWARTZ_level_1.2')
    assert np.array_equal(trial.angle_rad, normative_trial('Free', duration_s=2).angle_rad)
    capsys.readouterr()
    assert main(['sample-bags', '--out', str(tmp_path), '--duration-s', '2']) == 0
    assert capsys.readouterr().out.count('kept existing') == len(SPEED_CLASSES)


def test_sample_bags_bad_duration_exits_2(tmp_path, capsys):
    assert main(['sample-bags', '--out', str(tmp_path), '--duration-s', '0']) == 2
    assert '--duration-s' in capsys.readouterr().err
