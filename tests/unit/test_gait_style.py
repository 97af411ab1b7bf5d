"""Gait styles: varied reference gaits for the simulated human (exo_sim.core.sim.reference)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from exo_sim.core.ecn.dataset import draw_episode_specs
from exo_sim.core.errors import ConfigError
from exo_sim.core.hcn.env import ExoWalkEnv, TaskRanges
from exo_sim.core.hcn.train import ranges_for, ranges_per_env, TrainConfig
from exo_sim.core.sim.reference import (GaitStyle, GaitStyleRanges, ReferenceDataError,
                                        ReferenceLibrary, STYLE_RANGES)
from exo_sim.core.walk.runner import SimRunner, WalkConfig

LEG_M = 0.92


def test_default_style_is_the_unvaried_reference():
    lib = ReferenceLibrary()
    plain = lib.gait(1.2, LEG_M)
    styled = lib.gait(1.2, LEG_M, GaitStyle())
    assert styled.stride_period_s == plain.stride_period_s
    np.testing.assert_array_equal(styled.angle_coef, plain.angle_coef)


def test_style_changes_each_curve_as_documented():
    lib = ReferenceLibrary()
    plain = lib.gait(1.2, LEG_M).profiles(101)
    style = GaitStyle(hip_offset_rad=0.05, hip_range_scale=1.2, knee_scale=0.9,
                      ankle_offset_rad=-0.04, stride_period_scale=1.1)
    gait = lib.gait(1.2, LEG_M, style)
    styled = gait.profiles(101)
    # one cycle without its repeated end point, so the sample mean is the cycle mean
    hip, hip0 = styled['hip_angle_rad'][:-1], plain['hip_angle_rad'][:-1]
    # hip: scaled about its cycle mean, then offset
    np.testing.assert_allclose(hip - hip.mean(), 1.2 * (hip0 - hip0.mean()), atol=1e-12)
    assert hip.mean() == pytest.approx(hip0.mean() + 0.05, abs=1e-12)
    np.testing.assert_allclose(styled['knee_angle_rad'], 0.9 * plain['knee_angle_rad'],
                               atol=1e-12)
    np.testing.assert_allclose(styled['ankle_angle_rad'], plain['ankle_angle_rad'] - 0.04,
                               atol=1e-12)
    assert gait.stride_period_s == pytest.approx(1.1 * lib.gait(1.2, LEG_M).stride_period_s)
    # the moments the reward imitates are not varied
    np.testing.assert_array_equal(styled['knee_moment_nm_kg'], plain['knee_moment_nm_kg'])
    # velocities follow the styled angles and period
    q0, qd0 = lib.gait(1.2, LEG_M).joint_targets(0.3)
    q, qd = gait.joint_targets(0.3)
    assert qd[2] == pytest.approx(0.9 * qd0[2] / 1.1)


@pytest.mark.parametrize('bad', [dict(knee_scale=0.3), dict(stride_period_scale=float('nan')),
                                 dict(hip_offset_rad=0.7), dict(ankle_offset_rad=-0.6)])
def test_style_out_of_range_is_refused(bad):
    with pytest.raises(ReferenceDataError):
        GaitStyle(**bad)


def test_ranges_draw_within_bounds_and_refuse_bad_bounds():
    ranges = GaitStyleRanges(hip_offset_rad=(-0.1, 0.1), knee_scale=(0.9, 1.25),
                             stride_period_scale=(0.9, 1.1))
    rng = np.random.default_rng(0)
    styles = [ranges.draw(rng) for _ in range(200)]
    knee = np.array([s.knee_scale for s in styles])
    assert 0.9 <= knee.min() < 0.95 and 1.2 < knee.max() <= 1.25
    assert all(s.hip_range_scale == 1.0 and s.ankle_offset_rad == 0.0 for s in styles)
    with pytest.raises(ReferenceDataError):
        GaitStyleRanges(knee_scale=(1.2, 1.0))
    with pytest.raises(ReferenceDataError):
        GaitStyleRanges(knee_scale=(0.1, 1.0))


def test_episode_styles_leave_the_other_draws_unchanged():
    ranges = GaitStyleRanges(knee_scale=(0.9, 1.25), hip_offset_rad=(-0.1, 0.1))
    plain = draw_episode_specs(12, slope_deg=0.0, duration_s=5.0, seed=4)
    styled = draw_episode_specs(12, slope_deg=0.0, duration_s=5.0, seed=4,
                                style_ranges=ranges)
    assert styled == draw_episode_specs(12, slope_deg=0.0, duration_s=5.0, seed=4,
                                        style_ranges=ranges)
    assert all(s.style == GaitStyle() for s in plain)
    assert len({s.style for s in styled}) == 12
    assert [replace(s, style=GaitStyle()) for s in styled] == plain


def test_env_and_runner_follow_the_style():
    style = GaitStyle(knee_scale=1.2, stride_period_scale=0.9)
    env = ExoWalkEnv()
    env.reset(seed=0, options={'speed_mps': 1.2, 'slope_deg': 0.0, 'style': style})
    expected = ReferenceLibrary().gait(1.2, env.sim.body.leg_length_m, style)
    assert env.gait.stride_period_s == expected.stride_period_s
    np.testing.assert_array_equal(env.gait.angle_coef, expected.angle_coef)
    # the speed loop rebuilds the reference with the episode's style
    env._apply_speed_input(1.4)
    rebuilt = ReferenceLibrary().gait(1.4, env.sim.body.leg_length_m, style)
    np.testing.assert_array_equal(env.gait.angle_coef, rebuilt.angle_coef)
    runner = SimRunner(WalkConfig(speed_mps=1.2, style=style, speed_regulation=False))
    np.testing.assert_array_equal(runner.env.gait.angle_coef, expected.angle_coef)
    runner.reset()
    np.testing.assert_array_equal(runner.env.gait.angle_coef, expected.angle_coef)
    plain = SimRunner(WalkConfig(speed_mps=1.2, speed_regulation=False))
    assert plain.env.gait.stride_period_s == pytest.approx(expected.stride_period_s / 0.9)


def test_task_ranges_draw_a_style_per_episode():
    ranges = TaskRanges(styles=GaitStyleRanges(knee_scale=(0.9, 1.25)))
    env = ExoWalkEnv(ranges)
    knee = set()
    for seed in range(4):
        env.reset(seed=seed)
        assert 0.9 <= env.style.knee_scale <= 1.25 and env.style.hip_range_scale == 1.0
        knee.add(env.style.knee_scale)
        expected = ReferenceLibrary().gait(env.speed_mps, env.sim.body.leg_length_m, env.style)
        np.testing.assert_array_equal(env.gait.angle_coef, expected.angle_coef)
    assert len(knee) == 4
    # an explicit style wins; without ranges the reference is unvaried
    env.reset(seed=0, options={'style': GaitStyle(knee_scale=1.1)})
    assert env.style == GaitStyle(knee_scale=1.1)
    plain = ExoWalkEnv()
    plain.reset(seed=0)
    assert plain.style == GaitStyle()


def test_hcn_training_ranges_carry_the_styles():
    styled = TrainConfig(out_dir='unused', gait_styles=True, corner_envs=1)
    plain = TrainConfig(out_dir='unused', corner_envs=1)
    for p in (0.0, 0.5, 1.0):
        assert all(r.styles == STYLE_RANGES for r in ranges_per_env(p, styled))
        assert all(r.styles is None for r in ranges_per_env(p, plain))
        assert ranges_for(p, plain) == replace(ranges_for(p, styled), styles=None)
    with pytest.raises(ConfigError):
        TrainConfig(out_dir='unused', gait_styles=True, human='myoleg')
