"""Terrain selector training pieces: walk lists, stride joins, the classifier fit and choice."""

import numpy as np

from exo_controller.core.terrain_selector import STRIDE_FEATURES
from exo_sim.core.terrain.data import (concatenate_at_strides, default_walks, terrain_walks,
                                       TERRAINS)
from exo_sim.core.terrain.train import (balanced_accuracy, choose_settings, confusion,
                                        fit_classifier, StrideSet)


def test_walk_lists_are_deterministic_and_splits_do_not_share_tasks():
    walks = default_walks()
    again = default_walks()
    assert walks == again
    by_split = {}
    for w in walks:
        by_split.setdefault(w.split, set()).add(w.episode.seed)
    assert not by_split['train'] & by_split['test']
    assert not by_split['train'] & by_split['transition']
    assert {w.terrain for w in walks if w.split == 'train'} == set(TERRAINS)
    triples = [w for w in walks if w.split == 'transition']
    for q in {w.sequence for w in triples}:
        parts = sorted((w for w in triples if w.sequence == q), key=lambda w: w.part)
        assert [p.terrain for p in parts][::2] == ['level', 'level']
        assert parts[1].terrain != 'level'
        assert len({(p.episode.speed_mps, p.episode.mass_kg, p.policy) for p in parts}) == 1


def test_every_other_walk_has_its_ecn_in_the_loop():
    walks = terrain_walks((0,), 'train', 4, 5.0)
    assert [w.ecn is not None for w in walks if w.terrain == 'incline_5'] == [True, False] * 2
    assert {w.ecn for w in walks if w.terrain == 'decline_10'} == {'ecn_decline_10', None}


def _sinusoid_walk(n_strides, terrain, period_s=1.0):
    t = np.arange(int(n_strides * period_s * 100)) / 100.0
    ph = 2 * np.pi * t / period_s
    angle = np.stack([0.2 - 0.4 * np.sin(ph), 0.2 + 0.4 * np.sin(ph), 0.5 + 0 * t,
                      0.5 + 0 * t], axis=1)
    velocity = np.gradient(angle, 0.01, axis=0)
    return {'angle_rad': angle, 'velocity_rad_s': velocity, 'bio_nm': np.zeros_like(angle),
            'meta': {'terrain': terrain}}


def test_concatenation_joins_at_right_hip_maxima():
    parts = [_sinusoid_walk(6, 'level'), _sinusoid_walk(6, 'incline_5'),
             _sinusoid_walk(6, 'level')]
    data, starts = concatenate_at_strides(parts)
    assert len(starts) == 2
    hip_r = data['angle_rad'][:, 1]
    for s in starts:
        assert hip_r[s] > 0.59 and data['terrain'][s] != data['terrain'][s - 1]
    assert data['terrain'][starts[0]] == 'incline_5'
    assert concatenate_at_strides([_sinusoid_walk(2, 'level')] * 3) is None


def test_fit_separates_separable_terrains_and_the_choice_is_valid():
    rng = np.random.default_rng(0)
    n_per = 40
    labels = np.repeat(np.arange(len(TERRAINS)), n_per)
    features = rng.normal(size=(len(labels), len(STRIDE_FEATURES)))
    features[:, 0] += 8.0 * labels
    clf = fit_classifier(features, labels, hidden=0)
    pred = clf.probabilities(features).argmax(axis=1)
    assert balanced_accuracy(labels, pred) > 0.95
    assert confusion(labels, pred).sum() == len(labels)
    seeds = np.tile([0, 1], len(labels) // 2)
    (hidden, decay), scores = choose_settings(StrideSet(features, labels, seeds, seeds))
    assert hidden in (0, 16) and decay > 0 and len(scores) == 6
