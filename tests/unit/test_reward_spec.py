"""Frozen reward specs: every version steps the environment exactly as the recorded reference."""

import dataclasses

import numpy as np
import pytest

from exo_sim.core.errors import ConfigError
from exo_sim.core.hcn.env import ExoWalkEnv
from exo_sim.core.hcn.reward import (REWARD_VERSION, REWARD_VERSIONS, reward_spec, RewardSpec,
                                     TERMS)
from tests.fixtures.reward_reference import REFERENCE_NPZ, run_scenario, SCENARIOS, VERSIONS


@pytest.fixture(scope='module')
def reference():
    import mujoco
    data = np.load(REFERENCE_NPZ)
    recorded = str(data['mujoco_version'])
    if recorded != mujoco.__version__:
        pytest.skip(f'reward_reference.npz was recorded with mujoco {recorded}, this is '
                    f'{mujoco.__version__}: bitwise comparison needs the same physics '
                    '(regenerate: python -m tests.fixtures.reward_reference)')
    return data


def test_the_reference_covers_every_version():
    assert tuple(sorted(REWARD_VERSIONS)) == VERSIONS
    assert REWARD_VERSION in REWARD_VERSIONS


#: The reward and its terms may differ from the recording in the last bits on another CPU:
#: the same code gave observations and end flags bit-identical but terms within 1.4e-13 of the
#: recorded values on an AVX2 machine (numpy's vectorized math picks its kernels by CPU). A
#: changed spec moves them by far more than this.
REWARD_ATOL = 1e-12
#: what must match bit for bit on any machine (the physics and the episode ends)
BITWISE_KEYS = ('obs', 'ended')


@pytest.mark.parametrize('version', VERSIONS)
def test_every_version_steps_identically_to_the_reference(reference, version):
    for name in SCENARIOS:
        got = run_scenario(version, name)
        for key, value in got.items():
            want = reference[f'v{version}/{name}/{key}']
            assert value.dtype == want.dtype and value.shape == want.shape, (name, key)
            if key in BITWISE_KEYS:
                # bitwise, NaN included: the same bytes
                assert value.tobytes() == want.tobytes(), (
                    f'version {version}, {name}: {key} differs (max |diff| '
                    f'{np.max(np.abs(value.astype(float) - want.astype(float)))})')
            else:
                np.testing.assert_allclose(value, want, rtol=0, atol=REWARD_ATOL,
                                           equal_nan=True,
                                           err_msg=f'version {version}, {name}: {key}')


def test_the_versions_differ_where_their_specs_do(reference):
    # the reference is not one reward six times: v1 vs v3 speed terms, v5 on +10 deg
    level_1 = reference['v1/level/terms'][:, TERMS.index('speed')]
    level_3 = reference['v3/level/terms'][:, TERMS.index('speed')]
    assert not np.array_equal(level_1, level_3)
    moment_5 = reference['v5/incline_10/terms'][:, TERMS.index('moment')]
    moment_3 = reference['v3/incline_10/terms'][:, TERMS.index('moment')]
    assert np.all(moment_5 == 1.0) and np.all(moment_3 < 1.0)
    # v8 is v7 with the heel term spared on slopes steeper than 5 deg
    heel = TERMS.index('heel')
    assert np.all(reference['v8/incline_10/terms'][:, heel] == 1.0)
    assert np.any(reference['v7/incline_10/terms'][:, heel] < 1.0)
    assert np.any(reference['v8/level/terms'][:, heel] < 1.0)
    assert reward_spec(8).heel_scored(5.0) and not reward_spec(8).heel_scored(-10.0)
    assert reward_spec(7).heel_scored(10.0)
    spec_8, spec_9 = reward_spec(8), reward_spec(9)
    assert (spec_9.weight('grf'), spec_9.weight('velocity'), spec_9.weight('pose')) == (
        0.15, 0.0, 0.20)
    assert dataclasses.replace(spec_9, version=8, weights=spec_8.weights) == spec_8


def test_specs_are_frozen_and_the_table_is_read_only():
    spec = reward_spec(3)
    with pytest.raises(dataclasses.FrozenInstanceError):
        spec.speed_sharpness = 4.0
    with pytest.raises(TypeError):
        REWARD_VERSIONS[7] = spec
    assert ExoWalkEnv(reward_version=6).reward_spec is REWARD_VERSIONS[6]


def test_weights_name_every_term_and_sum_to_one():
    for version, spec in REWARD_VERSIONS.items():
        assert spec.version == version
        assert tuple(name for name, _ in spec.weights) == TERMS
        assert sum(w for _, w in spec.weights) == pytest.approx(1.0)
    assert reward_spec(5).weight('effort') == 0.0 and reward_spec(1).weight('moment') == 0.0


def test_bad_specs_and_versions_are_refused_with_what_was_found():
    good = reward_spec(3)
    with pytest.raises(ConfigError, match='must name the terms'):
        dataclasses.replace(good, weights=good.weights[1:] + good.weights[:1])
    with pytest.raises(ConfigError, match='sum to 1, got 1.1'):
        dataclasses.replace(good, weights=(('pose', 0.4),) + good.weights[1:])
    with pytest.raises(ConfigError, match='>= 0'):
        dataclasses.replace(good, weights=(('pose', -0.1), ('velocity', 0.45))
                            + good.weights[2:])
    with pytest.raises(ConfigError, match=r'one of \[1, 2, 3, 4, 5, 6, 7, 8, 9, 10\], got 11'):
        reward_spec(11)
    with pytest.raises(ConfigError, match='reward_version'):
        ExoWalkEnv(reward_version=0)
    assert isinstance(good, RewardSpec)


def test_moment_slope_rule():
    assert reward_spec(3).moment_imitated(10.0)
    assert reward_spec(6).moment_imitated(5.0) and reward_spec(6).moment_imitated(-5.0)
    assert not reward_spec(5).moment_imitated(-5.5)


def test_heel_term_scores_the_landing_legs_only():
    from exo_sim.core.hcn.reward import heel_first_score, HEEL_WINDOW
    landing, mid_stance = HEEL_WINDOW[0] + 0.01, 0.3
    # right leg landing heel first (toe 3 cm higher), left in mid stance (not scored)
    heel_first = heel_first_score((mid_stance, landing), (0.0, 0.0), (0.0, 0.03))
    toe_first = heel_first_score((mid_stance, landing), (0.0, 0.03), (0.0, 0.0))
    assert heel_first > 0.95 and toe_first < 0.05
    assert heel_first_score((landing, landing), (0.0, 0.0), (0.0, 0.0)) == 0.5  # flat
    assert heel_first_score((mid_stance, 0.5), (0.0, 0.1), (0.1, 0.0)) == 1.0  # none landing
    # the window wraps: just after heel strike still counts
    assert heel_first_score((mid_stance, 0.01), (0.0, 0.03), (0.0, 0.0)) < 0.05


def test_the_heel_term_counts_only_in_version_7():
    terms = {name: 0.0 for name in TERMS}
    terms['heel'] = 1.0
    assert reward_spec(6).total(terms) == 0.0
    assert reward_spec(7).total(terms) == pytest.approx(0.10)


def test_version_9_weighs_the_same_terms_as_version_8_otherwise():
    # the same actions give the same terms; only their sum differs (landing load 0.15)
    envs = [ExoWalkEnv(reward_version=v, max_episode_steps=30) for v in (8, 9)]
    for env in envs:
        env.reset(seed=5, options={'speed_mps': 1.3, 'slope_deg': 0.0})
    rng = np.random.default_rng(9)
    differ = 0
    for _ in range(30):
        action = rng.uniform(-1.0, 1.0, 6)
        (_, r8, fell8, _, i8), (_, r9, fell9, _, i9) = (env.step(action) for env in envs)
        assert i8['reward_terms'] == i9['reward_terms'] and fell8 == fell9
        assert r9 == reward_spec(9).total(i9['reward_terms'])
        differ += r8 != r9
        if fell8:
            break
    assert differ > 0


def test_version_10_grf_term_keeps_a_slope_where_the_landings_are():
    # k_g = 4 is flat above about 2.3 body weights; version 10's 0.5 still falls at 3-4
    spec_8, spec_10 = reward_spec(8), reward_spec(10)
    assert spec_8.grf_sharpness == 4.0 and spec_10.grf_sharpness == 0.5
    assert (spec_10.weight('grf'), spec_10.weight('pose'), spec_10.weight('velocity')) == (
        0.10, 0.20, 0.05)
    assert spec_8.grf_term(3.0, True) < 1e-4 and spec_8.grf_term(4.0, True) < 1e-4
    assert (spec_10.grf_term(2.0, True) > spec_10.grf_term(3.0, True)
            > spec_10.grf_term(4.0, True) > 0.02)
    assert spec_10.grf_term(1.2, True) == 1.0 and spec_10.grf_term(1.0, False) == 0.0
