"""ExoWalkEnv: spaces, determinism with a seed, task randomization, fall termination."""

from __future__ import annotations

import numpy as np
import pytest

from exo_sim.core.hcn.env import ACTION_NAMES, ExoWalkEnv, FULL_RANGES, OBS_NAMES, TaskRanges
from exo_sim.core.errors import ConfigError


def rollout(env, seed, n=60):
    rng = np.random.default_rng(seed)
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(n):
        obs, reward, term, trunc, info = env.step(rng.uniform(-1, 1, 6))
        out.append(np.append(obs, reward))
        if term or trunc:
            break
    return out


def test_spaces_and_step_shapes():
    env = ExoWalkEnv()
    obs, info = env.reset(seed=0)
    assert obs.shape == (len(OBS_NAMES),) == env.observation_space.shape
    assert env.action_space.shape == (len(ACTION_NAMES),)
    assert obs.dtype == np.float32 and np.isfinite(obs).all()
    assert info['speed_mps'] == 1.2 and info['slope_deg'] == 0.0
    obs, reward, term, trunc, info = env.step(np.zeros(6))
    assert obs.shape == (23,) and 0.0 <= reward <= 1.0
    assert set(info['reward_terms']) == {'pose', 'velocity', 'speed', 'upright', 'contact',
                                         'grf', 'effort', 'moment', 'heel'}
    assert info['assist_force_n'] == 0.0


def test_same_seed_same_trajectory_other_seed_differs():
    a = rollout(ExoWalkEnv(FULL_RANGES), 3)
    b = rollout(ExoWalkEnv(FULL_RANGES), 3)
    c = rollout(ExoWalkEnv(FULL_RANGES), 4)
    assert len(a) == len(b)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])


def test_reset_draws_tasks_within_ranges_and_options_override():
    env = ExoWalkEnv(FULL_RANGES)
    env.reset(seed=1)
    seen = set()
    for _ in range(20):
        _, info = env.reset()
        assert 0.65 <= info['speed_mps'] <= 2.0
        assert 1.55 <= info['height_m'] <= 1.94 and 53.6 <= info['mass_kg'] <= 97.1
        seen.add(info['slope_deg'])
    assert len(seen) >= 3
    _, info = env.reset(options={'speed_mps': 0.7, 'slope_deg': -5.0, 'height_m': 1.6,
                                 'mass_kg': 60.0})
    assert (info['speed_mps'], info['slope_deg']) == (0.7, -5.0)
    assert env.sim.body.mass_kg == pytest.approx(60.0)
    with pytest.raises(ConfigError):
        TaskRanges(speed_mps=(2.0, 1.0))


def test_reference_pd_alone_falls_and_terminates():
    env = ExoWalkEnv()
    env.reset(seed=0)
    for k in range(300):
        _, reward, term, trunc, info = env.step(np.zeros(6))
        if term:
            break
    assert term and info['fell'] and reward == 0.0
    assert k < 299


def test_assist_force_supports_and_is_reported():
    env = ExoWalkEnv(assist_scale=1.0)
    env.reset(seed=0)
    forces = [env.step(np.zeros(6))[4]['assist_force_n'] for _ in range(30)]
    assert max(forces) > 10.0
    env.set_assist_scale(0.0)
    assert env.step(np.zeros(6))[4]['assist_force_n'] == 0.0


def test_slow_fraction_draws_from_the_slow_band():
    rng = np.random.default_rng(0)
    plain = TaskRanges(speed_mps=(0.65, 2.0))
    slow = TaskRanges(speed_mps=(0.65, 2.0), slow_fraction=0.5)
    p = np.array([plain.draw_speed_mps(rng) for _ in range(4000)])
    s = np.array([slow.draw_speed_mps(rng) for _ in range(4000)])
    assert p.min() >= 0.65 and p.max() <= 2.0 and s.min() >= 0.65 and s.max() <= 2.0
    in_band = np.mean(s <= 0.95)
    # 0.5 from the band + 0.5 * 0.3 / 1.35 of the uniform part ~ 0.61; plain ~ 0.22
    assert 0.57 < in_band < 0.65 and 0.18 < np.mean(p <= 0.95) < 0.26
    with pytest.raises(ConfigError, match='slow_fraction'):
        TaskRanges(slow_fraction=1.5)


def test_reward_versions_speed_term_uses_the_stride_average():
    new = ExoWalkEnv(reward_version=3)
    old = ExoWalkEnv(reward_version=2)
    for env in (new, old):
        env.reset(seed=0, options={'speed_mps': 1.2, 'slope_deg': 0.0, 'phase': 0.0})
    assert new.stride_speed_mps == 1.2
    _, _, _, _, info_new = new.step(np.zeros(6))
    _, _, _, _, info_old = old.step(np.zeros(6))
    vx = new.sim.root_state()[1][0]
    # one 10 ms step moves the stride average a fraction dt / stride period toward v_x
    alpha = 0.01 / new.gait.stride_period_s
    assert new.stride_speed_mps == pytest.approx(1.2 + alpha * (vx - 1.2))
    assert info_new['reward_terms']['speed'] == pytest.approx(
        np.exp(-25 * (new.stride_speed_mps - 1.2) ** 2))
    assert info_old['reward_terms']['speed'] == pytest.approx(np.exp(-4 * (vx - 1.2) ** 2))
    from exo_sim.core.hcn.reward import REWARD_VERSIONS
    for spec in REWARD_VERSIONS.values():
        assert sum(w for _, w in spec.weights) == pytest.approx(1.0)
    with pytest.raises(ConfigError, match='reward_version'):
        ExoWalkEnv(reward_version=99)


def test_uphill_trunk_reference_leans_forward():
    env = ExoWalkEnv(reward_version=3)
    env.reset(seed=0, options={'speed_mps': 1.2, 'slope_deg': 10.0, 'phase': 0.0})
    _, _, _, _, info = env.step(np.zeros(6))
    pitch = env.sim.root_state()[0][2]
    ref = 0.5 * np.radians(10.0)
    assert info['reward_terms']['upright'] == pytest.approx(np.exp(-10 * (pitch - ref) ** 2))


def test_version_5_imitates_moments_on_level_and_gentle_slopes_only():
    for slope_deg, free in ((10.0, True), (-10.0, True), (5.0, False), (0.0, False)):
        env = ExoWalkEnv(reward_version=5)
        env.reset(seed=0, options={'speed_mps': 1.2, 'slope_deg': slope_deg, 'phase': 0.0})
        _, reward, _, _, info = env.step(np.zeros(6))
        terms = info['reward_terms']
        if free:
            assert terms['moment'] == 1.0
        else:
            assert terms['moment'] < 1.0
        weights = dict(env.reward_spec.weights)
        assert weights['moment'] == 0.25 and weights['effort'] == 0.0
        assert reward == pytest.approx(sum(weights[k] * v for k, v in terms.items()))


def test_version_6_moment_term_is_version_3s_to_the_fourth_power():
    # same state, same torques: exp(-4 e) = exp(-e) ** 4; on +10 deg no moment target
    terms = {}
    for version in (3, 6):
        env = ExoWalkEnv(reward_version=version)
        env.reset(seed=0, options={'speed_mps': 1.2, 'slope_deg': 0.0, 'phase': 0.0})
        terms[version] = env.step(np.zeros(6))[4]['reward_terms']
    assert terms[3]['moment'] < 1.0
    assert terms[6]['moment'] == pytest.approx(terms[3]['moment'] ** 4, rel=1e-9)
    assert terms[6]['pose'] == pytest.approx(terms[3]['pose'], rel=1e-9)
    env = ExoWalkEnv(reward_version=6)
    env.reset(seed=0, options={'speed_mps': 1.2, 'slope_deg': 10.0, 'phase': 0.0})
    assert env.step(np.zeros(6))[4]['reward_terms']['moment'] == 1.0
