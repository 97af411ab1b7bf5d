"""Schwartz 2008 normative curves, tiled sample trials and the shipped sample bags."""

from __future__ import annotations

import json
from pathlib import Path

from exo_eval.core import bags, normative
from exo_eval.core.errors import InputFileError
import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
JSON = REPO / 'data' / 'schwartz2008' / 'Schwartz2008.json'
SAMPLES = REPO / 'data' / 'samples'


def raw_mean(cls: str, var: str) -> np.ndarray:
    arr = np.asarray(json.loads(JSON.read_text())['Schwartz2008'][cls][var]['X'])
    return 0.5 * (arr[:, 1] + arr[:, 2])


@pytest.mark.parametrize('cls', list(normative.SPEED_CLASSES))
def test_cycle_units_and_signs(cls):
    cycle = normative.normative_cycle(cls, JSON)
    assert cycle['phase'].shape == (51,) and cycle['phase'][-1] == 1.0
    np.testing.assert_allclose(cycle['knee_angle_rad'], np.deg2rad(raw_mean(cls, 'KneeAngles')))
    # extensor-positive N*mm/kg -> flexion-positive N*m/kg
    np.testing.assert_allclose(cycle['hip_moment_nm_kg'], -raw_mean(cls, 'HipMoment') / 1000)
    np.testing.assert_allclose(cycle['knee_moment_nm_kg'], -raw_mean(cls, 'KneeMoment') / 1000)
    assert np.all(cycle['hip_angle_sd_rad'] > 0)
    # physiology: knee flexes 40-75 deg in swing (least when very slow); hip moment flexor
    # in late stance (~50 %)
    assert 40 < np.rad2deg(cycle['knee_angle_rad'].max()) < 75
    assert cycle['hip_moment_nm_kg'][20:30].max() > 0.2
    assert cycle['ankle_moment_nm_kg'].min() < -0.8  # plantarflexor push-off
    kin = normative.reference_kinematics(cls)
    assert set(kin) == {'phase', 'hip_angle_rad', 'knee_angle_rad', 'ankle_angle_rad',
                        'hip_moment_nm_kg', 'knee_moment_nm_kg', 'ankle_moment_nm_kg'}


def test_speed_classes_are_ordered_and_plausible():
    classes = list(normative.SPEED_CLASSES.values())
    speeds = [c.speed_mps for c in classes]
    cadences = [c.cadence_steps_min for c in classes]
    assert speeds == sorted(speeds) and cadences == sorted(cadences)
    free = normative.SPEED_CLASSES['Free']
    assert 100 < free.cadence_steps_min < 115 and 0.35 < free.dimensionless_speed < 0.45
    # walk ratio holds: step length / cadence
    for c in classes:
        step_m = c.speed_mps * 60 / c.cadence_steps_min
        assert step_m / c.cadence_steps_min == pytest.approx(normative.WALK_RATIO_M_MIN)


def test_tiled_trial_is_periodic_with_half_cycle_between_legs():
    trial = normative.normative_trial('Fast', duration_s=10.0)
    spec = normative.SPEED_CLASSES['Fast']
    assert trial.condition == 'level_1.5' and trial.slope_deg == 0.0
    assert len(trial.time_s) == 1001 and trial.valid.all()
    cycle = normative.normative_cycle('Fast')
    # heel strike of the left leg at t = 0: the curve's 0 % value (endpoints averaged)
    k0 = cycle['knee_angle_rad']
    assert trial.angle_rad[0, 2] == pytest.approx(0.5 * (k0[0] + k0[-1]))
    t = trial.time_s
    spline = normative.periodic_spline(cycle['phase'], cycle['hip_moment_nm_kg'])
    np.testing.assert_allclose(trial.moment_nm_kg[:, 0], spline((t / spec.stride_time_s) % 1))
    np.testing.assert_allclose(trial.moment_nm_kg[:, 1],
                               spline((t / spec.stride_time_s + 0.5) % 1))
    np.testing.assert_allclose(trial.velocity_rad_s, np.gradient(trial.angle_rad, 0.01, axis=0))
    # the dominant frequency of the knee angle is the stride frequency
    spectrum = np.abs(np.fft.rfft(trial.angle_rad[:, 2] - trial.angle_rad[:, 2].mean()))
    freqs = np.fft.rfftfreq(len(t), 0.01)
    assert freqs[np.argmax(spectrum)] == pytest.approx(1 / spec.stride_time_s, abs=0.1)
    assert trial.metadata['synthetic'] is True and trial.metadata['licence'] == 'CC-BY-SA'
    assert 'children' in trial.metadata['description']


def test_missing_json_is_a_clear_error(tmp_path):
    with pytest.raises(InputFileError, match='not the Schwartz'):
        bad = tmp_path / 'x.json'
        bad.write_text('{}')
        normative.normative_cycle('Free', bad)
    with pytest.raises(KeyError, match='Medium'):
        normative.normative_cycle('Medium')


def test_shipped_sample_bags_match_the_generator():
    found = bags.find_bags(SAMPLES)
    assert [p.name for p in found] == ['SCHWARTZ_level_0.6', 'SCHWARTZ_level_0.9',
                                       'SCHWARTZ_level_1.2', 'SCHWARTZ_level_1.5',
                                       'SCHWARTZ_level_1.8']
    total = sum(f.stat().st_size for p in found for f in p.iterdir())
    assert total < 6e6
    for path, cls in zip(found, normative.SPEED_CLASSES):
        shipped = bags.read_trial(path)
        fresh = normative.normative_trial(cls)
        assert shipped.condition == fresh.condition and shipped.mass_kg == 70.0
        assert np.array_equal(shipped.angle_rad, fresh.angle_rad)
        assert np.array_equal(shipped.moment_nm_kg, fresh.moment_nm_kg)
        assert shipped.metadata == fresh.metadata
    assert 'CC-BY-SA' in (SAMPLES / 'LICENCE').read_text()
    assert 'exo-eval sample-bags' in (SAMPLES / 'README.md').read_text()
