"""OpenSim converter: angle units without inDegrees, partial time spans, range checks, names."""

from __future__ import annotations

import numpy as np
import pytest

from exo_eval.cli import main
from exo_eval.core import opensim
from exo_eval.core.errors import InputFileError
from exo_eval.core.ranges import check_trial_ranges
from fixtures import opensim_files as of
from helpers.dev_data import dev_data_root

MASS = 80.0


def simm_ik(path, **kwargs):
    """An IK file in degrees with an old SIMM header instead of inDegrees."""
    of.write_ik(path, in_degrees='yes', **kwargs)
    text = path.read_text().replace('inDegrees=yes\n', '# SIMM Motion File Header:\n'
                                    'datacolumns 10\nrange 0.5 3.5\n')
    path.write_text(text)
    return path


def test_simm_header_means_degrees_and_an_option_overrides(tmp_path):
    ik, idf = simm_ik(tmp_path / 's.mot'), of.write_id(tmp_path / 's.sto')
    trial = opensim.read_opensim_trial(ik, idf, MASS)
    ref = opensim.read_opensim_trial(of.write_ik(tmp_path / 'd.mot'), idf, MASS)
    np.testing.assert_allclose(trial.angle_rad, ref.angle_rad)
    assert trial.metadata['angle_units_source'].startswith('SIMM')
    as_rad = opensim.read_opensim_trial(ik, idf, MASS, angle_units='rad')
    np.testing.assert_allclose(as_rad.angle_rad, np.rad2deg(ref.angle_rad), rtol=1e-6)
    # and the range check refuses degrees read as radians
    with pytest.raises(InputFileError, match='physiological range') as err:
        check_trial_ranges(as_rad, ik)
    assert err.value.column.startswith('angle ')


def test_plain_file_without_units_names_the_option(tmp_path):
    ik = of.write_ik(tmp_path / 'n.mot', in_degrees=None)
    with pytest.raises(InputFileError, match='give the angle units'):
        opensim.read_opensim_trial(ik, of.write_id(tmp_path / 'n.sto'), MASS)


def test_overlap_converts_the_common_span_and_records_the_trim(tmp_path):
    ik = of.write_ik(tmp_path / 'a.mot', t0_s=0.5, duration_s=3.0)
    idf = of.write_id(tmp_path / 'a.sto', t0_s=0.4, duration_s=1.2)
    with pytest.raises(InputFileError, match='time_span overlap'):
        opensim.read_opensim_trial(ik, idf, MASS)
    trial = opensim.read_opensim_trial(ik, idf, MASS, time_span='overlap')
    assert trial.time_s[-1] == pytest.approx(1.1, abs=0.011)
    assert trial.metadata['trimmed_s']['ik'] == pytest.approx(1.9, abs=0.01)
    assert trial.metadata['trimmed_s']['id'] == pytest.approx(0.1, abs=0.01)


def test_cli_refuses_absurd_mass_bad_subject_and_accepts_on_purpose(tmp_path, capsys):
    ik, idf = of.write_ik(tmp_path / 'a.mot'), of.write_id(tmp_path / 'a.sto')
    base = ['convert', 'opensim', '--ik', str(ik), '--id', str(idf), '--out', str(tmp_path / 'o')]
    assert main(base + ['--mass', '1e-300']) == 2
    assert 'mass' in capsys.readouterr().err
    assert main(base + ['--mass', '80', '--subject', '../../x']) == 2
    assert not (tmp_path / 'x_level_1.2').exists()
    rad = simm_ik(tmp_path / 'b.mot')
    deg_as_rad = ['convert', 'opensim', '--ik', str(rad), '--id', str(idf), '--mass', '80',
                  '--angle-units', 'rad', '--out', str(tmp_path / 'o')]
    assert main(deg_as_rad) == 2
    assert 'physiological range' in capsys.readouterr().err
    assert main(deg_as_rad + ['--no-range-check', '--subject', 'forced']) == 0


def test_real_3d_trial_converts_with_simm_rule_and_overlap(tmp_path):
    root = dev_data_root() / 'opensim_subject01'
    trial = opensim.read_opensim_trial(root / 'walk1_3d_IK.mot', root / 'walk1_3d_ID.sto',
                                       72.6, time_span='overlap')
    check_trial_ranges(trial, 'walk1_3d')
    assert 1.0 < trial.time_s[-1] < 1.2
    assert 0.3 < np.nanmax(trial.angle_rad[:, 0]) < 0.8      # hip flexion peak 20-45 deg


def test_crafted_condition_in_a_bag_cannot_reach_outside_models(tmp_path):
    """A bag whose condition names a path is refused when read; names never leave --models."""
    import json

    import yaml

    from exo_eval.core.bags import read_trial, write_trial
    from exo_eval.core.evaluate import ModelLibrary
    from exo_controller.core.errors import ModelError

    trial = opensim.read_opensim_trial(of.write_ik(tmp_path / 'a.mot'),
                                       of.write_id(tmp_path / 'a.sto'), MASS)
    bag = write_trial(trial, tmp_path / 'bag')
    meta = bag / 'metadata.yaml'
    info = yaml.safe_load(meta.read_text())
    custom = info['rosbag2_bagfile_information']['custom_data']
    key = next(iter(custom))
    for bad in ('level_1.2/../../../x', 'incline_80', 'incline_inf', 'level_1e6'):
        doc = json.loads(custom[key])
        doc['condition'] = bad
        custom[key] = json.dumps(doc)
        meta.write_text(yaml.safe_dump(info))
        with pytest.raises(InputFileError, match='condition'):
            read_trial(bag)
    doc['condition'], doc['mass_kg'] = 'level_1.2', 'heavy'
    custom[key] = json.dumps(doc)
    meta.write_text(yaml.safe_dump(info))
    with pytest.raises(InputFileError, match='mass_kg'):
        read_trial(bag)
    with pytest.raises(ModelError, match='directly under'):
        ModelLibrary(tmp_path).get('../models')
