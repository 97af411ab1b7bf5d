"""``exo-sim`` pipeline steps: ecn-sim-table, train-ecn-all, select-hcn (average-ppo: test_sim_train)."""

from __future__ import annotations

import json
from pathlib import Path
import shutil

import pytest

from exo_sim.cli import main

ROOT = Path(__file__).resolve().parents[2]
POOL = ROOT / 'models' / 'human_policy_pool'


@pytest.mark.parametrize('command', ('select-hcn', 'average-ppo', 'ecn-sim-table',
                                     'train-ecn-all'))
def test_help_of_every_pipeline_subcommand(command, capsys):
    with pytest.raises(SystemExit) as exc:
        main([command, '--help'])
    assert exc.value.code == 0
    assert f'exo-sim {command}' in capsys.readouterr().out


def test_ecn_sim_table_walks_reuses_and_writes_cards(tmp_path, untrained_models_dir, capsys):
    from exo_controller.core.model_io import load_model
    models = tmp_path / 'models'
    shutil.copytree(untrained_models_dir / 'ecn_level', models / 'ecn_level')
    out = tmp_path / 'sim'
    argv = ['ecn-sim-table', '--models', str(models), '--terrains', 'level', '--speeds', '1.2',
            '--duration', '2', '--out', str(out)]
    assert main(argv + ['--write-cards']) == 0
    doc = json.loads((out / 'sim_table.json').read_text())
    (row,) = doc['rows']
    assert row['terrain'] == 'level' and row['walked_s'] == {'none': 2.0, 'ecn': 2.0}
    # without --policy each ECN walks with the human its card names (here none: the default)
    from exo_sim.core.walk.runner import default_policy_dir
    assert Path(row['policy']).resolve() == default_policy_dir().resolve()
    assert row['hip']['none']['exo_rms_nm'] == 0.0 and row['hip']['ecn']['exo_rms_nm'] > 0.0
    for side in ('none', 'ecn'):
        assert (out / 'level' / '1.2' / side / 'timeseries.csv').is_file()
    card = load_model(models / 'ecn_level').card
    assert card['metrics']['in_simulation']['rows'] == doc['rows']
    assert '| level | 1.2 |' in (out / 'sim_table.md').read_text()
    # --reuse rebuilds the same table from the kept walks
    (out / 'sim_table.json').unlink()
    assert main(argv + ['--reuse']) == 0
    assert json.loads((out / 'sim_table.json').read_text())['rows'] == doc['rows']
    assert 'level 1.2 m/s: RMS bio hip' in capsys.readouterr().out


def test_reuse_walks_again_what_changed(tmp_path, untrained_models_dir):
    from exo_controller.core.ecn_torch import make_network
    from exo_controller.core.model_io import load_model, save_model
    from exo_sim.core.ecn.sim_table import kept_walk_matches
    models = tmp_path / 'models'
    shutil.copytree(untrained_models_dir / 'ecn_level', models / 'ecn_level')
    out = tmp_path / 'sim'
    argv = ['ecn-sim-table', '--models', str(models), '--terrains', 'level', '--speeds', '1.2',
            '--duration', '1.5', '--out', str(out), '--reuse']
    assert main(argv) == 0  # nothing kept yet: both walked
    walks = {side: out / 'level' / '1.2' / side / 'summary.json' for side in ('none', 'ecn')}
    first = {side: path.read_text() for side, path in walks.items()}
    summary = json.loads(first['ecn'])
    assert summary['ecn']['weights_sha256'] == load_model(models / 'ecn_level').card[
        'weights_sha256'] and summary['policy_weights_sha256']
    for side in walks:  # mark the kept walks: a walk again rewrites its summary
        walks[side].write_text(json.dumps(dict(json.loads(first[side]), marker=True)))
    assert main(argv) == 0
    assert all('marker' in json.loads(path.read_text()) for path in walks.values())
    # another network under the same name: its walk is walked again, the walk without is kept
    m = load_model(models / 'ecn_level')
    save_model(models / 'ecn_level', make_network(5), name=m.card['name'],
               terrain=m.card['terrain'], training=m.card['training'], metrics={},
               max_torque_nm=m.card['max_torque_nm'], default_delay_s=m.card['default_delay_s'])
    assert main(argv) == 0
    assert 'marker' in json.loads(walks['none'].read_text())
    again = json.loads(walks['ecn'].read_text())
    assert 'marker' not in again and again['ecn']['weights_sha256'] != summary['ecn'][
        'weights_sha256']
    # a summary of another duration, or one written before the digests were recorded
    expected = {'duration_s': 1.5, 'commanded_speed_mps': 1.2, 'slope_deg': 0.0,
                'actuation_delay_s': 0.025, 'foot': None,
                'policy_weights_sha256': again['policy_weights_sha256'],
                'ecn_weights_sha256': again['ecn']['weights_sha256']}
    assert kept_walk_matches(again, expected)
    assert not kept_walk_matches(again, dict(expected, duration_s=30.0))
    assert not kept_walk_matches(again, dict(expected, foot='toes'))
    old = {k: v for k, v in again.items() if k != 'policy_weights_sha256'}
    assert not kept_walk_matches(old, expected)
    assert not kept_walk_matches(dict(again, ecn={'name': 'ecn_level'}), expected)


def test_the_sim_table_walks_each_ecn_with_the_human_its_card_names(tmp_path, monkeypatch,
                                                                    untrained_models_dir):
    from exo_controller.core.model_io import load_model, save_model
    from exo_sim.core.ecn.sim_table import training_policy_dir
    from exo_sim.core.errors import ConfigError
    from exo_controller.core.mlp_folder import file_sha256
    assert training_policy_dir({}) == '' and training_policy_dir({'human_policy': {}}) == ''
    pool = POOL / 'hcn_v8_21735232'
    named = {'path': 'models/human_policy_pool/hcn_v8_21735232',
             'sha256_policy_safetensors': file_sha256(pool / 'policy.safetensors')}
    monkeypatch.chdir(tmp_path)  # a relative models/ path is found in the repository
    assert Path(training_policy_dir({'human_policy': named})).resolve() == pool.resolve()
    with pytest.raises(ConfigError, match='not the human policy the ECN was trained with'):
        training_policy_dir({'human_policy': dict(named, sha256_policy_safetensors='0' * 64)})
    # an ECN whose card names the pool policy walks with it
    m = load_model(untrained_models_dir / 'ecn_level')
    save_model(tmp_path / 'models' / 'ecn_level', m.network, name=m.card['name'],
               terrain=m.card['terrain'], training=dict(m.card['training'], human_policy=named),
               metrics={}, max_torque_nm=m.card['max_torque_nm'],
               default_delay_s=m.card['default_delay_s'])
    assert main(['ecn-sim-table', '--models', str(tmp_path / 'models'), '--terrains', 'level',
                 '--speeds', '1.2', '--duration', '2', '--out', str(tmp_path / 'sim')]) == 0
    (row,) = json.loads((tmp_path / 'sim' / 'sim_table.json').read_text())['rows']
    assert Path(row['policy']).resolve() == pool.resolve()


def test_ecn_sim_table_bad_input_exits_2(tmp_path, capsys):
    assert main(['ecn-sim-table', '--terrains', 'lunar', '--out', str(tmp_path)]) == 2
    assert '--terrains' in capsys.readouterr().err
    assert main(['ecn-sim-table', '--models', str(tmp_path), '--terrains', 'level', '--speeds',
                 '1.2', '--duration', '2', '--out', str(tmp_path / 'o')]) == 2
    assert 'ecn_level' in capsys.readouterr().err


def test_train_ecn_all_smoke_trains_each_terrain_with_the_method(tmp_path):
    from exo_controller.core.model_io import load_model
    from exo_sim.core.ecn import method
    models, runs = tmp_path / 'models', tmp_path / 'runs'
    assert main(['train-ecn-all', '--smoke', '--terrains', 'level', '--policy',
                 str(POOL / 'hcn10_avg_13862380'), '--models', str(models), '--runs',
                 str(runs)]) == 0
    card = load_model(models / 'ecn_level').card
    assert card['terrain'] == 'level'
    assert card['training']['command'].startswith('exo-sim train-ecn --terrain level --policy')
    assert '--extra-policy' not in card['training']['command']
    settings = json.dumps(card['training'])
    assert f'"input_noise": {method.INPUT_NOISE}' in settings
    assert json.loads((runs / 'level' / 'result.json').read_text())['terrain'] == 'level'
    assert (runs / 'level' / 'train.log').read_text()


def test_train_ecn_all_bad_jobs_exits_2(capsys):
    assert main(['train-ecn-all', '--jobs', '0']) == 2
    assert '--jobs' in capsys.readouterr().err


def test_select_hcn_scores_each_checkpoint_once(tmp_path, capsys):
    run = tmp_path / 'run'
    assert main(['train-hcn', '--smoke', '--out', str(run)]) == 0
    assert main(['select-hcn', '--run', str(run), '--duration', '0.5']) == 0
    rows = json.loads((run / 'select.json').read_text())
    assert len(rows) == 1 and rows[0]['walks'] == 45
    assert 0 <= rows[0]['within_10pct'] <= rows[0]['no_fall'] <= 45
    assert (Path(rows[0]['policy']) / 'policy_card.json').is_file()
    capsys.readouterr()
    assert main(['select-hcn', '--run', str(run), '--duration', '0.5']) == 0  # nothing new
    assert len(json.loads((run / 'select.json').read_text())) == 1
    assert 'ranked' in capsys.readouterr().out


def test_select_hcn_on_a_folder_without_a_run_exits_2(tmp_path, capsys):
    assert main(['select-hcn', '--run', str(tmp_path)]) == 2
    assert 'train_state.json' in capsys.readouterr().err
