"""Speed regulator: PI law, limits, reset; the env and runner apply it to the speed input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from exo_sim.core.hcn.env import ExoWalkEnv
from exo_sim.core.errors import ConfigError
from exo_sim.core.walk.runner import SimRunner, speed_input_range_mps, WalkConfig
from exo_sim.core.sim.speed_regulator import SpeedRegulator, SpeedRegulatorConfig
from exo_sim.core.hcn.train import TrainConfig


def test_pi_law_raises_the_input_when_too_slow_and_respects_the_limits():
    reg = SpeedRegulator(1.0, SpeedRegulatorConfig(kp=1.0, ki=0.5, tau_s=1.0,
                                                   quantum_mps=1e-9))
    # one 0.1 s step at 0.5 m/s: average 1.0 + 0.1 * (0.5 - 1.0) = 0.95, error 0.05
    v = reg.update(0.5, 0.1)
    assert reg.average_mps == pytest.approx(0.95)
    assert reg.integral_mps == pytest.approx(0.5 * 0.05 * 0.1)
    assert v == pytest.approx(1.0 + 0.05 + 0.0025)
    for _ in range(2000):  # persistently slow: saturates at command + max deviation
        v = reg.update(0.2, 0.01)
    assert v == pytest.approx(1.4)
    assert reg.integral_mps == pytest.approx(0.5)
    top = SpeedRegulator(1.8)  # the trained maximum 2.0 caps the input
    for _ in range(2000):
        w = top.update(0.5, 0.01)
    assert w == pytest.approx(2.0)
    for _ in range(4000):  # persistently fast: never below the trained minimum 0.65
        v = reg.update(2.0, 0.01)
    assert v == pytest.approx(0.65)
    reg.reset()
    assert (reg.input_mps, reg.average_mps, reg.integral_mps) == (1.0, 1.0, 0.0)


def test_input_is_quantized_and_never_above_a_slow_command_without_error():
    reg = SpeedRegulator(0.5)  # below the trained minimum: the lower bound is the command
    assert reg.update(0.5, 0.01) == pytest.approx(0.5)
    reg = SpeedRegulator(2.5)  # above the trained maximum: the upper bound is the command
    assert reg.update(2.5, 0.01) == pytest.approx(2.5)
    reg = SpeedRegulator(1.2)
    v = reg.update(1.1234, 0.01)
    assert abs(v / 0.01 - round(v / 0.01)) < 1e-9
    with pytest.raises(ConfigError):
        SpeedRegulator(0.0)
    with pytest.raises(ConfigError):
        SpeedRegulatorConfig(tau_s=0.0)
    with pytest.raises(ConfigError):
        SpeedRegulatorConfig(kp=-1.0)
    with pytest.raises(ConfigError, match='min_input_mps'):
        SpeedRegulatorConfig(min_input_mps=2.0, max_input_mps=1.0)


def test_runner_feeds_the_regulated_speed_to_the_policy_observation():
    seen = []

    def policy(obs):
        seen.append(float(obs[19]))  # observation 19 = commanded speed input
        return [0.0] * 6

    policy.card = {}
    runner = SimRunner(WalkConfig(speed_mps=1.2), policy)
    records = [runner.step() for _ in range(60)]
    assert seen[0] == pytest.approx(1.2)
    # without a trained policy the body slows down (and falls): the input rises above 1.2
    assert max(seen) > 1.2
    assert records[-1].speed_input_mps == pytest.approx(seen[-1])
    assert runner.command_gait.speed_mps == pytest.approx(1.2)
    fixed = SimRunner(WalkConfig(speed_mps=1.2, speed_regulation=False), policy)
    seen.clear()
    for _ in range(60):
        fixed.step()
    assert all(v == pytest.approx(1.2) for v in seen)


def test_runner_bounds_the_input_to_the_policy_card_range():
    def policy(obs):
        return [0.0] * 6

    policy.card = {}
    assert speed_input_range_mps(policy) == (0.65, 2.0)  # policies trained without the loop
    assert speed_input_range_mps(None) == (0.65, 2.0)
    policy.card = {'speed_input_range_mps': [0.45, 2.4]}
    runner = SimRunner(WalkConfig(speed_mps=2.0), policy)
    assert runner.env.regulator.config.min_input_mps == pytest.approx(0.45)
    # the untrained body falls behind: the input may now rise above 2.0, up to 2.4
    inputs = [runner.step().speed_input_mps for _ in range(80)]
    assert max(inputs) > 2.0
    assert max(inputs) <= 2.4 + 1e-9


def test_env_regulates_the_input_and_rewards_the_commanded_speed():
    env = ExoWalkEnv(speed_regulator=SpeedRegulatorConfig(min_input_mps=0.45,
                                                          max_input_mps=2.4))
    obs, _ = env.reset(seed=0, options={'speed_mps': 1.2, 'phase': 0.0})
    assert obs[19] == pytest.approx(1.2)
    for _ in range(40):  # zero actions: the body slows, the regulator raises the input
        obs, _, terminated, _, info = env.step(np.zeros(6))
        if terminated:
            break
    assert env.command_mps == pytest.approx(1.2)
    assert env.speed_mps > 1.2
    assert obs[19] == pytest.approx(env.speed_mps)
    assert env.gait.speed_mps == pytest.approx(env.speed_mps)
    expected = math.exp(-25.0 * (env.stride_speed_mps - env.command_mps) ** 2)
    assert info['reward_terms']['speed'] == pytest.approx(expected)
    plain = ExoWalkEnv()
    plain.reset(seed=0, options={'speed_mps': 1.2, 'phase': 0.0})
    for _ in range(40):
        obs, *_ = plain.step(np.zeros(6))
    assert plain.speed_mps == 1.2 and obs[19] == pytest.approx(1.2)
    assert TrainConfig(out_dir='x').regulator_config() is None
    cfg = TrainConfig(out_dir='x', speed_regulation=True, speed_input_range_mps=(0.5, 2.3))
    assert cfg.regulator_config().max_input_mps == pytest.approx(2.3)
