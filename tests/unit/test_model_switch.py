"""Bumpless model switching (exo_controller.core.model_switch) on the shipped models."""

from __future__ import annotations

import numpy as np
import pytest

from exo_controller.core.features import build_feature_windows
from exo_controller.core.model_io import load_model
from exo_controller.core.model_switch import (blend_sequences, ModelSwitch, TorqueBlend,
                                              TorqueSource)
from helpers.kinematics import schwartz_kinematics

PERIOD_S = 0.01


@pytest.fixture(scope='module')
def gait():
    """(32-feature kinematic windows (N, 32), sources by name) on 5 s of normative gait."""
    _, angle, velocity = schwartz_kinematics(5.0)
    kin = build_feature_windows(angle, velocity, 0.025)[:, :-1]
    sources = {name: TorqueSource(name, load_model(name).numpy_net, 0.025, 50.0)
               for name in ('ecn_level', 'ecn_incline_5', 'ecn_decline_10')}
    return kin, sources


def _per_period_excess(out, old, new):
    """Largest amount (N*m) by which |d out| exceeds max(|d old|, |d new|), any joint."""
    bound = np.maximum(np.abs(np.diff(old, axis=0)), np.abs(np.diff(new, axis=0)))
    return float((np.abs(np.diff(out, axis=0)) - bound).max())


@pytest.mark.parametrize('new_name', ['ecn_incline_5', 'ecn_decline_10'])
@pytest.mark.parametrize('k0', [100, 117, 133, 150, 171])
def test_blend_keeps_the_per_period_bound_and_ends_on_the_new_model(gait, new_name, k0):
    kin, sources = gait
    old = sources['ecn_level'].torque_nm(kin[k0:])
    new = sources[new_name].torque_nm(kin[k0:])
    out = blend_sequences(old, new, PERIOD_S, 0.1)
    np.testing.assert_array_equal(out[0], old[0])        # period k0 is still the old model
    assert _per_period_excess(out, old, new) <= 0.0
    done = np.flatnonzero((out == new).all(axis=1) & (np.arange(len(out)) > 0))
    assert done.size, 'the blend never ended'
    # never faster than blend_s (10 periods), and within a fraction of a stride on gait
    assert 10 <= done[0] <= 50
    np.testing.assert_array_equal(out[done[0]:], new[done[0]:])


def test_the_linear_ramp_would_break_the_bound(gait):
    # why the weights are limited: the plain ramp moves faster than both models here (by
    # 0.47 N*m per period with the shipped models; any excess breaks the bound)
    kin, sources = gait
    old = sources['ecn_level'].torque_nm(kin[100:160])
    new = sources['ecn_incline_5'].torque_nm(kin[100:160])
    w = np.minimum(1.0, np.arange(60) * PERIOD_S / 0.1)[:, None]
    assert _per_period_excess((1 - w) * old + w * new, old, new) > 0.1


def test_zero_blend_switches_at_once(gait):
    kin, sources = gait
    old = sources['ecn_level'].torque_nm(kin)
    new = sources['ecn_incline_5'].torque_nm(kin)
    np.testing.assert_array_equal(blend_sequences(old, new, PERIOD_S, 0.0), new)


def test_model_switch_runs_the_blend_at_the_next_period(gait):
    kin, sources = gait
    switch = ModelSwitch(sources['ecn_level'], PERIOD_S, 0.1)
    out = [switch.torque_nm(kin[k]) for k in range(100)]
    switch.request(sources['ecn_incline_5'])
    assert switch.pending and switch.target.name == 'ecn_incline_5'
    out += [switch.torque_nm(kin[k]) for k in range(100, len(kin))]
    old = sources['ecn_level'].torque_nm(kin)
    new = sources['ecn_incline_5'].torque_nm(kin)
    # batched and one-row forward passes differ by rounding (~1e-13 N*m) only
    np.testing.assert_allclose(np.array(out[:100]), old[:100], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.array(out[100:]),
                               blend_sequences(old[100:], new[100:], PERIOD_S, 0.1),
                               rtol=0, atol=1e-9)
    assert not (switch.blending or switch.pending) and switch.source.name == 'ecn_incline_5'
    assert switch.switches == 1


def test_a_request_during_a_blend_starts_from_the_output(gait):
    kin, sources = gait
    switch = ModelSwitch(sources['ecn_level'], PERIOD_S, 0.1)
    out = [switch.torque_nm(kin[k]) for k in range(100)]
    switch.request(sources['ecn_incline_5'])
    out += [switch.torque_nm(kin[k]) for k in range(100, 105)]
    switch.request(sources['ecn_decline_10'])
    out += [switch.torque_nm(kin[k]) for k in range(105, len(kin))]
    out = np.array(out)
    new = sources['ecn_decline_10'].torque_nm(kin)
    assert switch.source.name == 'ecn_decline_10' and not switch.blending
    np.testing.assert_allclose(out[-10:], new[-10:], rtol=0, atol=1e-9)
    # each step stays within the larger change of what was blended and the newest model (the
    # one-row and batched forward passes differ by rounding, ~1e-13 N*m)
    steps = np.abs(np.diff(out[100:], axis=0)).max()
    assert steps <= np.abs(np.diff(np.stack([sources[n].torque_nm(kin[100:]) for n in sources]),
                                   axis=1)).max() + 1e-9


def test_finish_ends_a_blend_at_once(gait):
    kin, sources = gait
    switch = ModelSwitch(sources['ecn_level'], PERIOD_S, 0.1)
    switch.request(sources['ecn_incline_5'])
    switch.torque_nm(kin[0])
    switch.finish()
    np.testing.assert_array_equal(switch.torque_nm(kin[1]),
                                  sources['ecn_incline_5'].torque_nm(kin[1]))  # same row


def test_bad_settings_are_refused(gait):
    kin, sources = gait
    with pytest.raises(ValueError, match='blend_s'):
        TorqueBlend(PERIOD_S, -0.1)
    with pytest.raises(ValueError, match='period_s'):
        TorqueBlend(0.0, 0.1)
    with pytest.raises(ValueError, match='32 kinematic features'):
        sources['ecn_level'].torque_nm(np.zeros(33))
    with pytest.raises(ValueError, match=r'\(N, 4\)'):
        blend_sequences(np.zeros((3, 4)), np.zeros((2, 4)), PERIOD_S, 0.1)


def test_weights_reach_exactly_one_after_blend_s():
    # ten steps of 0.1 sum to 1 - 1.1e-16 in floating point: the weight must still end at 1,
    # so the output becomes the new torque itself and not a rounding-level mix of both
    # (both torques rise 1 N*m per period, so the bound lets every step take its full 0.1)
    blend = TorqueBlend(0.01, 0.1)
    outputs = [blend.step(np.full(4, 3.0 + k), np.full(4, 1.0 + k)) for k in range(11)]
    assert blend.done and blend.periods == 11
    np.testing.assert_array_equal(outputs[-1], np.full(4, 11.0))
    assert (blend.weight == 1.0).all()
