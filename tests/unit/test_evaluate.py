"""Offline evaluation: trial records, aggregation, outputs, determinism and the CLI."""

import dataclasses
import json

import numpy as np
import pytest

from exo_controller.core.ecn_torch import make_network
from exo_controller.core.model_io import load_model, save_model

from exo_eval import cli
from exo_eval.core import (conditions, document, errors, evaluate as ev, metrics, records,
                           report)
from exo_eval.core.bags import write_trial
from exo_eval.core.inference import delay_torque, predict_torque_nm
from exo_eval.core.synthetic import synthetic_trial


def make_models(folder, names=('ecn_level',)):
    for seed, name in enumerate(names):
        save_model(folder / name, make_network(100 + seed), name=name,
                   terrain=name.removeprefix('ecn_'), training={'command': 'pytest'},
                   description=f'test network {name}')
    return folder


@pytest.fixture(scope='module')
def models_dir(tmp_path_factory):
    return make_models(tmp_path_factory.mktemp('eval') / 'models')


@pytest.fixture(scope='module')
def model(models_dir):
    return load_model(models_dir / 'ecn_level')


def with_moment(trial, moment_nm_kg):
    return dataclasses.replace(trial, moment_nm_kg=moment_nm_kg,
                               valid=np.isfinite(moment_nm_kg))


def test_gt_equal_to_scaled_network_output_gives_xcorr_one(model):
    trial = synthetic_trial('S01', 1.2, duration_s=6.0, mass_kg=80.0, seed=1)
    pred = predict_torque_nm(model, trial)
    gt = 0.7 * pred / trial.mass_kg           # N*m -> N*m/kg, and a different amplitude
    rec = records.evaluate_trial(with_moment(trial, gt), pred, model_name='ecn_level', delay_s=0.0)
    for key in conditions.XCORR_KEYS:
        assert rec['xcorr'][key] == pytest.approx(1.0, abs=1e-6)
        assert rec['xcorr_peak'][key] == {'r': pytest.approx(1.0, abs=1e-6), 'lag_s': 0.0}
    for joint in ('hip', 'knee'):
        for q in ('MP', 'MPP', 'MNP'):
            assert rec['power'][joint]['gt'][q] == pytest.approx(
                0.7 * rec['power'][joint]['pred'][q], abs=2e-6)
    assert rec['model_role'] == 'matched' and rec['incomplete'] is False
    assert rec['coverage'] == 1.0 and rec['n_samples'] == 600 and rec['n_valid'] == 597
    assert rec['n_cycles']['left'] >= 3 and rec['n_cycles']['right'] >= 3


def test_power_is_per_kg(model):
    trial = synthetic_trial('S01', 1.2, duration_s=4.0, mass_kg=50.0, seed=2)
    pred = predict_torque_nm(model, trial)
    rec = records.evaluate_trial(trial, pred, model_name='ecn_level', delay_s=0.0)
    heavy = records.evaluate_trial(dataclasses.replace(trial, mass_kg=100.0), pred,
                                   model_name='ecn_level', delay_s=0.0)
    p = pred[3:, 0] / 50.0 * trial.velocity_rad_s[3:, 0]
    mp = rec['power_by_joint']['hip_flexion_l']['pred']['MP']
    assert mp == pytest.approx(p.mean(), abs=1e-6)
    assert heavy['power']['knee']['pred']['MPP'] == pytest.approx(
        rec['power']['knee']['pred']['MPP'] / 2, abs=1e-6)
    assert heavy['power']['knee']['gt'] == rec['power']['knee']['gt']
    assert heavy['xcorr'] == rec['xcorr']


def test_torque_delay_semantics(model):
    """GT that lags the prediction by 50 ms: lag -0.05 s at delay 0, xcorr 1 at delay 0.05."""
    trial = synthetic_trial('S02', 1.2, duration_s=6.0, seed=3)
    pred = predict_torque_nm(model, trial)
    gt = delay_torque(pred, 0.05) / trial.mass_kg
    trial = with_moment(trial, gt)
    rec0, rec5 = records.evaluate_trial_batch(trial, [pred, delay_torque(pred, 0.05)],
                                              model_name='ecn_level', delays_s=[0.0, 0.05])
    assert rec0['xcorr_peak']['hip_torque']['lag_s'] == pytest.approx(-0.05)
    assert rec0['xcorr_peak']['hip_torque']['r'] == pytest.approx(1.0, abs=1e-6)
    assert rec0['xcorr']['hip_torque'] < 0.999
    assert rec5['xcorr']['hip_torque'] == pytest.approx(1.0, abs=1e-6)
    assert rec5['delay_s'] == 0.05 and rec5['coverage'] == 1.0
    single = records.evaluate_trial(trial, delay_torque(pred, 0.05), model_name='ecn_level',
                                    delay_s=0.05)
    assert single == rec5


def test_missing_commands_flag_incomplete(model):
    trial = synthetic_trial('S03', 1.2, duration_s=6.0, seed=4, nan_run=(100, 130))
    pred = predict_torque_nm(model, trial)
    full = records.evaluate_trial(trial, pred, model_name='ecn_level', delay_s=0.0)
    assert full['incomplete'] is False and full['coverage'] == 1.0
    pred[200:300] = np.nan                                    # 100 of 597 samples missing
    rec = records.evaluate_trial(trial, pred, model_name='ecn_level', delay_s=0.0)
    assert rec['incomplete'] is True
    assert 0.8 < rec['coverage'] < 0.85
    assert all(v is not None for v in rec['xcorr'].values())
    # pooled Eq. 3-5 equal the metric functions on the concatenated legs (common samples)
    gt_p = np.where(trial.valid, trial.moment_nm_kg, np.nan) * trial.velocity_rad_s
    pred_p = pred / trial.mass_kg * trial.velocity_rad_s
    gt_s, pred_s = metrics.paired_power_stats(reference=gt_p[:, 2:4].T.ravel(),
                                              predicted=pred_p[:, 2:4].T.ravel())
    for q, attr in (('MP', 'mp'), ('MPP', 'mpp'), ('MNP', 'mnp')):
        assert rec['power']['knee']['gt'][q] == pytest.approx(getattr(gt_s, attr), abs=1e-6)
        assert rec['power']['knee']['pred'][q] == pytest.approx(getattr(pred_s, attr), abs=1e-6)
    json.dumps(rec, allow_nan=False)                          # JSON-ready, no NaN
    with pytest.raises(errors.ExoEvalError):
        records.evaluate_trial(trial, pred[:10], model_name='ecn_level', delay_s=0.0)


def test_model_role_and_selection():
    assert conditions.model_role('level_1.2', 'ecn_level') == 'matched'
    assert conditions.model_role('incline_5', 'ecn_incline_5') == 'matched'
    assert conditions.model_role('decline_10', 'ecn_level') == 'mismatch'
    assert conditions.model_role('level_1.2', 'ecn_incline_5') == 'forced'
    ramp = synthetic_trial('S', None, 5.0, duration_s=1.0)
    assert ev.models_for_trial(ramp, forced=None, mismatch=True) == ['ecn_incline_5',
                                                                     'ecn_level']
    assert ev.models_for_trial(ramp, forced='ecn_level', mismatch=True) == ['ecn_level']


def fake_record(subject, condition, value, environment='level', delay=0.0, model='ecn_level'):
    return {'subject': subject, 'condition': condition, 'environment': environment,
            'model': model, 'model_role': conditions.model_role(condition, model),
            'delay_s': delay,
            'incomplete': False,
            'xcorr': {k: value for k in conditions.XCORR_KEYS},
            'xcorr_peak': {k: {'r': value, 'lag_s': 0.01} for k in conditions.XCORR_KEYS},
            'power': {j: {w: {'MP': value, 'MPP': value, 'MNP': 0.0} for w in ('pred', 'gt')}
                      for j in ('hip', 'knee')}}


def test_aggregation_per_condition_and_environment():
    records = [fake_record('A', 'level_1.2', 0.5), fake_record('B', 'level_1.2', 0.7),
               fake_record('A', 'level_0.6', 0.2),
               fake_record('A', 'incline_5', 0.9, 'incline', model='ecn_incline_5')]
    doc = document.build_metrics_document(records)
    assert [(t['condition'], t['subject']) for t in doc['trials']] == [
        ('level_0.6', 'A'), ('level_1.2', 'A'), ('level_1.2', 'B'), ('incline_5', 'A')]
    lvl = [e for e in doc['table'] if e['condition'] == 'level_1.2'][0]
    assert lvl['n_subjects'] == 2 and lvl['subjects'] == ['A', 'B']
    assert lvl['xcorr']['hip_torque'] == pytest.approx(0.6)
    sd = lvl['sd']['xcorr']['hip_torque']
    assert sd == pytest.approx(np.std([0.5, 0.7], ddof=1), abs=1e-6)
    assert lvl['xcorr_peak']['knee_power'] == {'r': 0.6, 'lag_s': 0.01}
    assert lvl['power']['hip']['gt']['MP'] == pytest.approx(0.6)
    envs = {e['environment']: e for e in doc['environments']}
    assert envs['level']['xcorr']['hip_power'] == pytest.approx((0.2 + 0.6) / 2)
    assert envs['level']['conditions'] == ['level_0.6', 'level_1.2']
    assert envs['incline']['xcorr']['knee_torque'] == pytest.approx(0.9)
    assert 'decline' not in envs


def test_table1_layout_marks_missing_conditions():
    from exo_eval.core import report
    records = [fake_record('A', 'level_1.2', 0.5), fake_record('B', 'level_1.2', 0.7),
               fake_record('A', 'decline_10', 0.25, 'decline', model='ecn_decline_10'),
               fake_record('A', 'decline_10', 0.1, 'decline', model='ecn_level')]
    doc = document.build_metrics_document(records)
    md = report.table1_markdown(doc)
    hip_row = [line for line in md.splitlines() if line.startswith('| Hip torque')]
    # ours (a), paper (a), ours (b), paper (b), mismatch
    assert hip_row[0] == '| Hip torque | - | 0.60 | - | - | - | - | - | - | 0.25 |'
    assert hip_row[1] == ('| Hip torque | 0.78 | 0.92 | 0.94 | 0.92 | 0.91 | 0.97 | 0.96 | '
                          '0.98 | 0.97 |')
    assert hip_row[2] == '| Hip torque | 0.60 | - | 0.25 |'
    assert hip_row[4] == '| Hip torque | - | - | - | 0.10 |'
    lines = report.table1_csv(doc).splitlines()
    assert lines[0].startswith('part,quantity,0.6 m/s,1.2 m/s')
    assert lines[1] == 'a,Hip torque,-,0.600000,-,-,-,-,-,-,0.250000,,,'
    assert lines[5] == 'b,Hip torque,,,,,,,,,,0.600000,-,0.250000'


def run_offline(trials, models_dir, out, delays=(0.0, 0.1)):
    result = ev.evaluate_trials(trials, models_dir=models_dir, delays_s=delays, mismatch=True)
    doc = document.build_metrics_document(result.records, models=result.models,
                                    skipped=result.skipped, settings={'delays': list(delays)})
    report.write_outputs(doc, out, profiles=result.profiles)
    return result, doc


def test_outputs_are_deterministic(tmp_path, models_dir):
    trials = [synthetic_trial(s, 1.2, duration_s=5.0, seed=i) for i, s in enumerate('AB')]
    trials.append(synthetic_trial('A', None, 5.0, duration_s=5.0, seed=7))
    res1, doc1 = run_offline(trials, models_dir, tmp_path / 'one')
    res2, _ = run_offline(trials, models_dir, tmp_path / 'two')
    assert len(res1.records) == 6        # 2 level trials x 2 delays + mismatch on the ramp
    assert res1.skipped == [{'subject': 'A', 'condition': 'incline_5',
                             'model': 'ecn_incline_5',
                             'reason': "model 'ecn_incline_5' not found"}]
    names = sorted(p.relative_to(tmp_path / 'one').as_posix()
                   for p in (tmp_path / 'one').rglob('*') if p.is_file())
    assert {'metrics.json', 'table1.md', 'table1.csv', 'report.md',
            'figures/fig3_level_profiles.png', 'figures/fig5_mismatch_profiles.png',
            'figures/fig6_power_bars.png', 'figures/fig7_delay_power.png'} <= set(names)
    for name in names:
        assert (tmp_path / 'one' / name).read_bytes() == (tmp_path / 'two' / name).read_bytes(), \
            name
    assert json.loads((tmp_path / 'one' / 'metrics.json').read_text()) == doc1
    report = (tmp_path / 'one' / 'report.md').read_text()
    assert 'W/kg' in report and 'dividing by the' in report
    assert '](figures/fig3_level_profiles.png)' in report


@pytest.fixture(scope='module')
def bag_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp('bags')
    trials = [synthetic_trial('BT02', 1.2, duration_s=5.0, seed=1),
              synthetic_trial('BT03', 1.2, duration_s=5.0, seed=2, nan_run=(40, 80)),
              synthetic_trial('BT02', None, -5.0, duration_s=5.0, seed=3)]
    for t in trials:
        write_trial(t, root / f'{t.subject}_{t.condition}')
    return root


def test_cli_evaluate_end_to_end(tmp_path, bag_dir, models_dir, capsys):
    args = ['evaluate', '--bags', str(bag_dir), '--models', str(models_dir),
            '--delays', '0,0.05', '--mismatch', '--quiet']
    assert cli.main(args + ['--out', str(tmp_path / 'a')]) == 0
    captured = capsys.readouterr()
    assert 'samples/s' in captured.out and 'skipped BT02/decline_5' in captured.err
    assert cli.main(args + ['--out', str(tmp_path / 'b')]) == 0
    for name in ('metrics.json', 'table1.md', 'table1.csv', 'report.md'):
        assert (tmp_path / 'a' / name).read_bytes() == (tmp_path / 'b' / name).read_bytes()
    doc = json.loads((tmp_path / 'a' / 'metrics.json').read_text())
    keys = [(t['subject'], t['condition'], t['model'], t['delay_s']) for t in doc['trials']]
    assert keys == [('BT02', 'level_1.2', 'ecn_level', 0.0),
                    ('BT02', 'level_1.2', 'ecn_level', 0.05),
                    ('BT03', 'level_1.2', 'ecn_level', 0.0),
                    ('BT03', 'level_1.2', 'ecn_level', 0.05),
                    ('BT02', 'decline_5', 'ecn_level', 0.0),
                    ('BT02', 'decline_5', 'ecn_level', 0.05)]
    assert doc['inputs']['bags'] == ['BT02_decline_5', 'BT02_level_1.2', 'BT03_level_1.2']
    assert doc['models']['ecn_level']['description'] == 'test network ecn_level'
    assert doc['skipped'][0]['model'] == 'ecn_decline_5'
    # the bag round trip gives the same numbers as the in-memory trial
    mem = synthetic_trial('BT02', 1.2, duration_s=5.0, seed=1)
    direct = records.evaluate_trial(mem, predict_torque_nm(load_model(models_dir / 'ecn_level'),
                                                      mem),
                               model_name='ecn_level', delay_s=0.0)
    assert doc['trials'][0] == direct


def test_cli_forced_model_and_errors(tmp_path, bag_dir, models_dir, capsys):
    out = tmp_path / 'forced'
    assert cli.main(['evaluate', '--bags', str(bag_dir / 'BT02_decline_5'), '--models',
                     str(models_dir), '--model', 'ecn_level', '--delays', '0', '--no-figures',
                     '--quiet', '--out', str(out)]) == 0
    doc = json.loads((out / 'metrics.json').read_text())
    assert [(t['model'], t['model_role']) for t in doc['trials']] == [('ecn_level',
                                                                       'mismatch')]
    assert not (out / 'figures').exists()
    assert cli.main(['evaluate', '--bags', str(tmp_path / 'nope'), '--models', str(models_dir),
                     '--out', str(tmp_path / 'x'), '--quiet']) == 2
    assert 'nope' in capsys.readouterr().err
    empty_models = tmp_path / 'empty'
    empty_models.mkdir()
    assert cli.main(['evaluate', '--bags', str(bag_dir), '--models', str(empty_models),
                     '--out', str(tmp_path / 'y'), '--quiet']) == 1
    assert 'nothing evaluated' in capsys.readouterr().err
    assert cli.main(['evaluate', '--bags', str(bag_dir), '--models', str(models_dir),
                     '--model', 'ecn_missing', '--out', str(tmp_path / 'z'), '--quiet']) == 2
    with pytest.raises(SystemExit):
        cli.main(['evaluate', '--bags', str(bag_dir), '--models', str(models_dir),
                  '--delays', '0,-1', '--out', str(tmp_path / 'w')])
