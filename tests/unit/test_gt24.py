"""GT24 Parsed-release converter on folders in the real layout, and the real moment files."""

from __future__ import annotations

import argparse
from pathlib import Path

from exo_eval import cli_convert
from exo_eval.core import bags, gt24
from exo_eval.core.errors import InputFileError
from fixtures.gt24_layout import make_release, MOMENT_HEADER, write_trial_folder
import numpy as np
import pytest

SAMPLES = Path(__file__).resolve().parents[1] / 'fixtures' / 'gt24_samples'
REAL_FILES = sorted(SAMPLES.glob('*_Joint_Moments_Filt.csv'))


def run_convert(argv: list[str]) -> int:
    parser = argparse.ArgumentParser()
    cli_convert.add_parser(parser.add_subparsers(dest='command', required=True))
    args = parser.parse_args(argv)
    return args.func(args)


@pytest.mark.parametrize('folder, condition, powered', [
    ('normal_walk_3_1-2_off', 'level_1.2', False),      # BT01: one index field
    ('normal_walk_1_2_1-2_off', 'level_1.2', False),    # BT02: two index fields
    ('normal_walk_1_1_2-5_on', 'level_2.5', True),
    ('incline_walk_1_up10_off', 'incline_10', False),
    ('incline_walk_2_1_down5_off', 'decline_5', False),
])
def test_trial_names(folder, condition, powered):
    name = gt24.parse_trial_name(folder)
    assert name is not None and name.condition == condition and name.powered is powered


@pytest.mark.parametrize('folder', ['normal_walk_1_2_shuffle_off', 'stairs_1_1_up_off',
                                    'normal_walk_1-2_off', 'normal_walk_1_2_1-2_hilo',
                                    'normal_walk_1_2_3_4_1-2_off'])
def test_other_folders_do_not_parse(folder):
    assert gt24.parse_trial_name(folder) is None


def test_condition_filter_accepts_tokens_and_labels():
    assert gt24.parse_conditions('1-2, up5,decline_10') == {'level_1.2', 'incline_5',
                                                            'decline_10'}
    assert gt24.parse_conditions(None) is None
    with pytest.raises(ValueError, match='3-0'):
        gt24.parse_conditions('3-0')


def test_masses_and_default_subjects():
    assert gt24.subject_mass_kg('BT02') == 72.24
    assert gt24.subject_mass_kg('BT02', 'with_exo') == 79.09
    assert gt24.DEFAULT_SUBJECTS == ('BT02', 'BT03', 'BT06', 'BT07', 'BT08', 'BT09', 'BT10',
                                     'BT11', 'BT12')


def test_trial_conversion_resamples_converts_signs_and_masks(tmp_path):
    sig = write_trial_folder(tmp_path / 'BT02', 'normal_walk_1_2_1-2_off', n_rows=801,
                             t0_s=56.0, nan_runs={'knee_angle_l_moment': (100, 161)})
    trial = gt24.read_gt24_trial(tmp_path / 'BT02' / 'normal_walk_1_2_1-2_off')
    assert trial.subject == 'BT02' and trial.condition == 'level_1.2'
    assert trial.speed_mps == 1.2 and trial.slope_deg == 0.0 and trial.mass_kg == 72.24
    assert len(trial.time_s) == 401 and trial.time_s[0] == 0.0 and trial.time_s[-1] == 4.0
    assert np.allclose(np.diff(trial.time_s), 0.01)
    rows = slice(0, None, 2)  # 200 -> 100 Hz on an aligned grid: every second row
    np.testing.assert_allclose(trial.angle_rad[:, 0],
                               np.deg2rad(sig.angles_deg['hip_flexion_l'][rows]))
    np.testing.assert_allclose(trial.angle_rad[:, 3],
                               -np.deg2rad(sig.angles_deg['knee_angle_r'][rows]))
    assert trial.angle_rad[:, 2].max() > np.deg2rad(55)  # knee flexion is positive now
    np.testing.assert_allclose(trial.velocity_rad_s,
                               np.gradient(trial.angle_rad, 0.01, axis=0))
    np.testing.assert_allclose(trial.moment_nm_kg[:, 1],
                               sig.moments_nm_kg['hip_flexion_r_moment'][rows])
    ok = trial.valid[:, 3]
    np.testing.assert_allclose(trial.moment_nm_kg[ok, 3],
                               -sig.moments_nm_kg['knee_angle_r_moment'][rows][ok])
    # rows 100..160 at 200 Hz are samples 50..80 at 100 Hz, left knee only, not bridged
    assert np.flatnonzero(~trial.valid[:, 2]).tolist() == list(range(50, 81))
    assert np.all(np.isnan(trial.moment_nm_kg[50:81, 2]))
    assert trial.valid[:, [0, 1, 3]].all()
    md = trial.metadata
    assert md['masked_runs_s'] == {'knee_flexion_l': [[0.5, 0.81]]}
    assert md['session_time_offset_s'] == 56.0 and md['moment_source'] == 'moment_filt_bio'
    assert md['source_files']['moment'] == 'BT02_normal_walk_1_2_1-2_off_moment_filt_bio.csv'


def test_missing_bio_file_falls_back_and_says_so(tmp_path):
    # full-size treadmill trial: 20 s, 4001 rows at 200 Hz -> 2001 samples at 100 Hz
    write_trial_folder(tmp_path / 'BT03', 'normal_walk_1_1_0-6_off', bio=False, n_rows=4001,
                       t0_s=1234.5)
    trial = gt24.read_gt24_trial(tmp_path / 'BT03' / 'normal_walk_1_1_0-6_off')
    assert len(trial.time_s) == 2001 and trial.time_s[-1] == 20.0
    assert trial.condition == 'level_0.6' and trial.mass_kg == 95.29
    assert trial.metadata['moment_source'] == 'moment_filt'
    assert 'moment_filt_bio' in trial.metadata['notes'][0]


def test_mismatched_time_column_is_an_error(tmp_path):
    write_trial_folder(tmp_path / 'BT02', 'normal_walk_1_2_1-2_off', moment_time_shift_s=0.5)
    with pytest.raises(InputFileError, match='moment_filt_bio.csv') as err:
        gt24.read_gt24_trial(tmp_path / 'BT02' / 'normal_walk_1_2_1-2_off')
    assert err.value.column == 'time'


def test_missing_column_is_named(tmp_path):
    write_trial_folder(tmp_path / 'BT02', 'normal_walk_1_2_1-2_off',
                       drop_moment_columns=('knee_angle_r_moment',))
    with pytest.raises(InputFileError, match="column 'knee_angle_r_moment'"):
        gt24.read_gt24_trial(tmp_path / 'BT02' / 'normal_walk_1_2_1-2_off')


def test_empty_and_ragged_files(tmp_path):
    write_trial_folder(tmp_path / 'BT02', 'normal_walk_1_2_1-2_off')
    angle_file = (tmp_path / 'BT02' / 'normal_walk_1_2_1-2_off'
                  / 'BT02_normal_walk_1_2_1-2_off_angle_filt.csv')
    text = angle_file.read_text()
    angle_file.write_text(text[:len(text) // 2])  # cut mid-row
    with pytest.raises(InputFileError, match='truncated'):
        gt24.read_gt24_trial(angle_file.parent)
    angle_file.write_text('')
    with pytest.raises(InputFileError, match='empty'):
        gt24.read_gt24_trial(angle_file.parent)


def test_non_200hz_time_is_an_error(tmp_path):
    folder = tmp_path / 'BT02' / 'normal_walk_1_2_1-2_off'
    write_trial_folder(tmp_path / 'BT02', 'normal_walk_1_2_1-2_off')
    for f in folder.glob('*.csv'):
        lines = f.read_text().splitlines()
        f.write_text('\n'.join(lines[:1] + lines[1::2]) + '\n')  # 100 Hz
    with pytest.raises(InputFileError, match='200 Hz') as err:
        gt24.read_gt24_trial(folder)
    assert err.value.column == 'time'


@pytest.mark.parametrize('layout', ['Parsed', 'Parsed/Phase1', 'Phase1And2_Parsed', '.'])
def test_plan_accepts_all_layouts_and_skips_with_reasons(tmp_path, layout):
    make_release(tmp_path, layout=layout, n_rows=41)
    plan = gt24.plan_conversion(tmp_path)
    assert [t.bag_name for t in plan.trials] == ['BT02_incline_5', 'BT02_level_1.2',
                                                 'BT03_level_0.6']
    reasons = dict(plan.skipped)
    assert reasons['BT02/normal_walk_1_2_1-2_on'].startswith('powered')
    assert reasons['BT02/normal_walk_1_2_shuffle_off'] == 'shuffle/skip trial'
    assert reasons['BT06'] == 'subject folder not found'
    assert 'BT01' not in str(plan.trials)  # Phase 1 without BT01 by default
    plan = gt24.plan_conversion(tmp_path, ['BT01', 'BT02'], {'level_1.2'})
    assert [t.bag_name for t in plan.trials] == ['BT01_level_1.2', 'BT02_level_1.2']


def test_plan_rejects_a_root_without_subjects(tmp_path):
    with pytest.raises(InputFileError, match='no BT## subject folders'):
        gt24.plan_conversion(tmp_path)


def test_cli_converts_release_to_bags(tmp_path, capsys):
    signals = make_release(tmp_path / 'gt24', layout='Phase1And2_Parsed', n_rows=401)
    out = tmp_path / 'bags'
    rc = run_convert(['convert', 'gt24', '--root', str(tmp_path / 'gt24'), '--out', str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert [p.name for p in bags.find_bags(out)] == ['BT02_incline_5', 'BT02_level_1.2',
                                                     'BT03_level_0.6']
    assert 'skipped BT02/normal_walk_1_2_1-2_on: powered' in text
    assert 'skipped BT02/normal_walk_1_2_shuffle_off: shuffle/skip trial' in text
    assert text.strip().splitlines()[-1].startswith('convert gt24: 3 bag(s) written')
    trial = bags.read_trial(out / 'BT02_level_1.2')
    sig = signals['BT02/normal_walk_1_2_1-2_off']
    np.testing.assert_allclose(trial.angle_rad[:, 2],
                               -np.deg2rad(sig.angles_deg['knee_angle_l'][::2]))
    assert trial.metadata['source_trial'] == 'normal_walk_1_2_1-2_off'
    assert bags.read_trial_metadata(out / 'BT02_level_1.2')['masked_samples'][
        'knee_flexion_l'] == 31
    # a second run keeps the existing bags and says why
    assert run_convert(['convert', 'gt24', '--root', str(tmp_path / 'gt24'), '--out',
                        str(out), '--conditions', '1-2']) == 0
    assert 'exists' in capsys.readouterr().out
    # subjects that are not there: nothing to convert is an error, not a silent success
    assert run_convert(['convert', 'gt24', '--root', str(tmp_path / 'gt24'), '--out',
                        str(out), '--subjects', 'BT09']) == 2
    assert 'BT09: subject folder not found' in capsys.readouterr().out


def test_cli_bad_input_exits_2_and_leaves_no_bag(tmp_path, capsys):
    root = tmp_path / 'gt24'
    write_trial_folder(root / 'BT02', 'normal_walk_1_2_1-2_off', n_rows=41)
    write_trial_folder(root / 'BT02', 'normal_walk_1_2_1-8_off', n_rows=41,
                       drop_moment_columns=('hip_flexion_l_moment',))
    out = tmp_path / 'bags'
    rc = run_convert(['convert', 'gt24', '--root', str(root), '--out', str(out),
                      '--subjects', 'BT02'])
    err = capsys.readouterr().err
    assert rc == 2
    assert "BT02_normal_walk_1_2_1-8_off_moment_filt_bio.csv" in err
    assert "column 'hip_flexion_l_moment'" in err
    assert [p.name for p in out.iterdir()] == ['BT02_level_1.2']  # earlier bag complete


@pytest.mark.parametrize('path', REAL_FILES, ids=lambda p: p.name[:4])
def test_real_moment_files(path):
    assert len(REAL_FILES) == 2
    header = path.read_text().splitlines()[0].split(',')
    assert header == MOMENT_HEADER  # our fixtures use the real column names and order
    time_s, moment = gt24.read_moment_file(path)
    assert len(time_s) == 400 and time_s[0] == 0.0
    gt24.check_time_column(path, time_s, rate_hz=200.0)
    with pytest.raises(InputFileError, match='not uniformly'):
        gt24.check_time_column(path, time_s, rate_hz=100.0)
    assert np.all(np.isfinite(moment)) and np.abs(moment).max() < 5.0  # N*m/kg, not N*m
    raw = gt24.read_csv_columns(path, ['hip_flexion_l_moment', 'knee_angle_l_moment',
                                       'knee_angle_r_moment'])
    np.testing.assert_array_equal(moment[:, 0], raw['hip_flexion_l_moment'])
    np.testing.assert_array_equal(moment[:, 2], -raw['knee_angle_l_moment'])
    np.testing.assert_array_equal(moment[:, 3], -raw['knee_angle_r_moment'])
