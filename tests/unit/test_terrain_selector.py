"""Terrain selector core: stride cutting, hysteresis (no chatter, bounded latency), folders."""

import json
from pathlib import Path

import numpy as np
import pytest

from exo_controller.core.errors import ModelError
from exo_controller.core.features import build_feature_windows
from exo_controller.core.terrain_selector import (SelectionConfig, STRIDE_FEATURES,
                                                  StrideAccumulator, StrideClassifier,
                                                  TerrainSelector, save_selector, stride_table)

NAMES = ('ecn_level', 'ecn_incline_5')
KNEE_MEAN = STRIDE_FEATURES.index('knee_flexion_r.angle.mean')
MODELS = Path(__file__).resolve().parents[2] / 'models'


def _gait(strides_s, knee_offsets_rad, rate_hz=100.0):
    """Angles/velocities (N, 4) of sinusoidal strides; knee mean offset per stride (rad)."""
    angle, velocity = [], []
    phase0 = 0.0
    for period, offset in zip(strides_s, knee_offsets_rad):
        t = np.arange(int(round(period * rate_hz))) / rate_hz
        w = 2 * np.pi / period
        ph = phase0 + w * t
        hip_r = 0.2 + 0.4 * np.sin(ph)
        hip_l = 0.2 + 0.4 * np.sin(ph + np.pi)
        knee_r = offset + 0.5 * np.sin(2 * ph) ** 2
        knee_l = offset + 0.5 * np.sin(2 * ph + np.pi) ** 2
        angle.append(np.stack([hip_l, hip_r, knee_l, knee_r], axis=1))
        velocity.append(np.stack([0.4 * w * np.cos(ph + np.pi), 0.4 * w * np.cos(ph),
                                  0.5 * 2 * w * np.sin(4 * ph + np.pi),
                                  0.5 * 2 * w * np.sin(4 * ph)], axis=1))
        phase0 += w * len(t) / rate_hz
    return np.concatenate(angle), np.concatenate(velocity)


def _classifier(boundary_rad=0.55, gain=40.0):
    """Two classes by the right knee's stride mean: above ``boundary_rad`` = incline."""
    w = np.zeros((2, len(STRIDE_FEATURES)))
    w[1, KNEE_MEAN] = gain
    b = np.array([0.0, -gain * boundary_rad])
    return StrideClassifier(np.zeros(len(STRIDE_FEATURES)), np.ones(len(STRIDE_FEATURES)),
                            [(w, b)])


def _run(selector, angle, velocity):
    features = build_feature_windows(angle, velocity, 0.025)[:, :32]
    return [selector.update(f) for f in features]


def test_stride_features_of_a_sinusoid():
    angle, velocity = _gait([1.1] * 6, [0.2] * 6)
    table, ends = stride_table(angle, velocity)
    assert len(table) == 5  # the first cut starts the first full stride
    assert np.allclose(table[:, STRIDE_FEATURES.index('stride_duration_s')], 1.1, atol=0.011)
    assert np.allclose(table[:, STRIDE_FEATURES.index('hip_flexion_r.angle.mean')], 0.2,
                       atol=0.01)
    assert np.allclose(table[:, STRIDE_FEATURES.index('hip_flexion_r.angle.max')], 0.6,
                       atol=1e-3)
    assert np.allclose(np.diff(ends), 110, atol=1)


def test_long_pause_discards_the_stride():
    acc = StrideAccumulator(min_stride_s=0.5, max_stride_s=2.5)
    angle, velocity = _gait([1.0] * 3, [0.2] * 3)
    samples = np.stack([angle, velocity], axis=-1).reshape(len(angle), -1)
    still = np.repeat(samples[-1:], 400, axis=0)
    still[:, 1::2] = 0.0
    outs = [acc.push(s) for s in np.concatenate([samples, still, samples])]
    durations = [o[-1] for o in outs if o is not None]
    assert all(d <= 2.5 for d in durations)


def test_switches_within_the_stated_strides_on_a_clear_change():
    config = SelectionConfig(hysteresis_strides=2, vote_probability=0.7)
    selector = TerrainSelector(NAMES, _classifier(), config)
    n_level, n_ramp = 8, 8
    angle, velocity = _gait([1.0] * (n_level + n_ramp + n_level),
                            [0.1] * n_level + [0.5] * n_ramp + [0.1] * n_level)
    picks = _run(selector, angle, velocity)
    change_up, change_down = n_level * 100, (n_level + n_ramp) * 100
    assert set(picks[:change_up]) == {'ecn_level'}
    first_up = picks.index('ecn_incline_5')
    assert change_up < first_up <= change_up + (config.hysteresis_strides + 1) * 100 + 5
    back = picks.index('ecn_level', first_up)
    assert change_down < back <= change_down + (config.hysteresis_strides + 1) * 100 + 5
    assert selector.switches == 2


def test_no_chatter_on_a_noisy_boundary():
    rng = np.random.default_rng(3)
    n = 150
    # per-stride knee mean (offset + 0.25) within +/-0.02 rad of the boundary: p 0.31..0.69
    offsets = 0.3 + rng.uniform(-0.02, 0.02, n)
    angle, velocity = _gait(rng.uniform(0.9, 1.3, n), offsets)
    selector = TerrainSelector(NAMES, _classifier(), SelectionConfig(vote_probability=0.7))
    picks = _run(selector, angle, velocity)
    assert selector.strides >= n - 2
    assert set(picks) == {'ecn_level'}


def test_alternating_confident_strides_never_switch():
    n = 60
    offsets = [0.1 if i % 2 else 0.5 for i in range(n)]
    angle, velocity = _gait([1.0] * n, offsets)
    selector = TerrainSelector(NAMES, _classifier(), SelectionConfig(hysteresis_strides=2))
    picks = _run(selector, angle, velocity)
    assert selector.strides >= n - 2 and selector.switches == 0
    assert set(picks) == {'ecn_level'}


def test_non_finite_sample_restarts_the_stride_and_reset_goes_back():
    angle, velocity = _gait([1.0] * 10, [0.5] * 10)
    selector = TerrainSelector(NAMES, _classifier(), SelectionConfig(hysteresis_strides=2))
    features = build_feature_windows(angle, velocity, 0.025)[:, :32]
    picks = [selector.update(f) for f in features[:450]]
    assert picks[-1] == 'ecn_incline_5'
    bad = features[450].copy()
    bad[-2] = np.nan
    assert selector.update(bad) == 'ecn_incline_5'
    selector.reset()
    assert selector.current == 'ecn_level' and selector.strides == 0


def test_wrong_shape_is_a_clear_error():
    selector = TerrainSelector(NAMES, _classifier())
    with pytest.raises(ValueError, match=r'expected \(32,\).*found shape \(8,\)'):
        selector.update(np.zeros(8))
    assert selector.update(np.zeros(33)) == 'ecn_level'


def _save(tmp_path, config=SelectionConfig()):
    clf = _classifier()
    w, b = clf.layers[0]
    return save_selector(tmp_path / 'sel', model_names=NAMES, mean=clf.mean,
                         scale=1.0 / clf.inv_scale, layers=[(w, b)], config=config,
                         training={'command': 'test'})


def test_folder_round_trip(tmp_path):
    folder = _save(tmp_path, SelectionConfig(hysteresis_strides=3))
    loaded = TerrainSelector.from_folder(folder)
    assert loaded.model_names == NAMES
    assert loaded.config.hysteresis_strides == 3
    x = np.random.default_rng(0).normal(size=(5, len(STRIDE_FEATURES)))
    assert np.allclose(loaded.classifier.probabilities(x), _classifier().probabilities(x))


def test_bad_folder_is_a_clear_error(tmp_path):
    with pytest.raises(ModelError, match='not a folder'):
        TerrainSelector.from_folder(tmp_path / 'nothing')
    folder = _save(tmp_path)
    card_path = folder / 'model_card.json'
    card = json.loads(card_path.read_text())
    card['stride_features'] = card['stride_features'][:-1]
    card_path.write_text(json.dumps(card))
    with pytest.raises(ModelError, match="stride_features"):
        TerrainSelector.from_folder(folder)
    card['stride_features'] = list(STRIDE_FEATURES)
    card['selection']['initial_model'] = 'ecn_stairs'
    card_path.write_text(json.dumps(card))
    with pytest.raises(ModelError, match='initial model'):
        TerrainSelector.from_folder(folder)
    card['selection']['initial_model'] = 'ecn_level'
    card['architecture']['layer_sizes'] = [21, 3]
    card_path.write_text(json.dumps(card))
    with pytest.raises(ModelError, match='layer_sizes'):
        TerrainSelector.from_folder(folder)


@pytest.mark.skipif(not (MODELS / 'terrain_selector').is_dir(),
                    reason='no committed models/terrain_selector')
def test_committed_selector_loads():
    selector = TerrainSelector.from_folder(MODELS / 'terrain_selector')
    assert set(selector.model_names) == {'ecn_level', 'ecn_incline_5', 'ecn_incline_10',
                                         'ecn_decline_5', 'ecn_decline_10'}
    assert selector.card['weights_sha256']


def test_strides_far_from_the_training_data_cast_no_vote():
    angle, velocity = _gait([1.0] * 12, [0.5] * 12)
    far = TerrainSelector(NAMES, _classifier(), SelectionConfig(max_input_distance=0.01))
    picks = _run(far, angle, velocity)
    assert set(picks) == {'ecn_level'} and far.rejected == far.strides >= 10
    near = TerrainSelector(NAMES, _classifier(), SelectionConfig(max_input_distance=100.0))
    assert _run(near, angle, velocity)[-1] == 'ecn_incline_5' and near.rejected == 0
