"""MyoLegWalkEnv: spaces, reset/step shapes, seeded determinism, falls, assistance, train-hcn."""

from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('myo_sim')

from exo_sim.core.errors import ConfigError  # noqa: E402
from exo_sim.core.hcn.env import TaskRanges  # noqa: E402
from exo_sim.core.hcn.reward import MYOLEG_REWARD_SPEC, TERMS  # noqa: E402

MCN = Path(__file__).resolve().parents[2] / 'models' / 'mcn_myoleg'
pytestmark = pytest.mark.skipif(not (MCN / 'model_card.json').is_file(),
                                reason='no MyoLeg MCN')


@pytest.fixture(scope='module')
def env():
    from exo_sim.core.hcn.myoleg_env import MyoLegWalkEnv
    return MyoLegWalkEnv(TaskRanges(speed_mps=(1.0, 1.4), size=(0.4, 0.6)))


def _rollout(env, seed, n, action=None):
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    out = [obs]
    for _ in range(n):
        a = rng.uniform(-1, 1, 6) if action is None else action
        obs, reward, term, trunc, _ = env.step(a)
        out.append(np.append(obs, reward))
        if term:
            break
    return info, out


def test_reset_and_step_shapes_follow_the_tables(env):
    from exo_sim.core.hcn.myoleg_env import ACTION_NAMES, OBS_NAMES
    obs, info = env.reset(seed=3)
    assert obs.shape == (27,) == env.observation_space.shape == (len(OBS_NAMES),)
    assert env.action_space.shape == (6,) == (len(ACTION_NAMES),)
    assert obs.dtype == np.float32 and np.isfinite(obs).all()
    assert 1.0 <= info['speed_mps'] <= 1.4 and obs[19] == pytest.approx(info['speed_mps'])
    obs, reward, term, trunc, step_info = env.step(np.zeros(6))
    assert obs.shape == (27,) and 0.0 <= reward <= 1.0
    # every term its reward weighs (the planar heel term has weight 0 there and is not scored)
    assert set(step_info['reward_terms']) == {name for name, w in MYOLEG_REWARD_SPEC.weights if w}
    assert set(step_info['reward_terms']) <= set(TERMS)
    assert all(0.0 <= v <= 1.0 for v in step_info['reward_terms'].values())
    assert not term and not trunc


def test_a_seed_gives_the_same_episode(env):
    info_a, a = _rollout(env, 11, 30)
    info_b, b = _rollout(env, 11, 30)
    _, c = _rollout(env, 12, 30)
    assert info_a == info_b
    assert len(a) == len(b) and all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))


def test_the_controller_alone_falls_and_the_fall_ends_the_episode():
    from exo_sim.core.hcn.myoleg_env import MyoLegWalkEnv, NO_ASSISTANCE, time_walked_s
    env = MyoLegWalkEnv(assistance=NO_ASSISTANCE, max_episode_steps=500)
    walked = time_walked_s(env, None, duration_s=3.0, speed_mps=1.2)
    # the reference-tracking controller alone falls within ~1 s (docs/musculoskeletal.md)
    assert 0.3 < walked < 2.0
    env.reset(seed=0, options={'speed_mps': 1.2, 'slope_deg': 0.0})
    for _ in range(500):
        _, reward, term, trunc, info = env.step(np.zeros(6))
        if term:
            break
    assert term and info['fell'] and reward == 0.0 and not trunc
    assert env.sim.fallen()


def test_assistance_commands_a_share_of_the_reference_moment(env):
    env.reset(seed=0, options={'assist_gain': 0.4, 'speed_mps': 1.2, 'slope_deg': 0.0})
    for _ in range(10):  # past the 25 ms actuation delay
        obs, *_ = env.step(np.zeros(6))
    expected = 0.4 * env.gait.moment_targets(env.phase() - 0.01 / env.gait.stride_period_s)
    assert np.abs(obs[23:27]).max() > 0.05
    np.testing.assert_allclose(obs[23:27], expected, atol=0.12)
    env.reset(seed=0, options={'assist_gain': 0.0})
    obs, *_ = env.step(np.zeros(6))
    assert np.all(obs[23:27] == 0.0)


def test_residual_changes_the_motion(env):
    _, zero = _rollout(env, 5, 20, action=np.zeros(6))
    _, push = _rollout(env, 5, 20, action=np.array([1.0, 1.0, 0, 0, 0, 0]))
    assert not np.allclose(zero[-1][5:7], push[-1][5:7], atol=1e-3)


def test_bad_assistance_range_is_refused():
    from exo_sim.core.hcn.myoleg_env import AssistanceRanges
    with pytest.raises(ConfigError, match='assistance gain'):
        AssistanceRanges(gain=(0.5, 0.2))


def test_myoleg_reward_spec_weights_every_term():
    assert [n for n, _ in MYOLEG_REWARD_SPEC.weights] == list(TERMS)
    assert MYOLEG_REWARD_SPEC.weight('moment') > 0.0


def test_train_config_refuses_myoleg_with_speed_regulation(tmp_path):
    from exo_sim.core.hcn.train import TrainConfig
    with pytest.raises(ConfigError, match='myoleg'):
        TrainConfig(out_dir=str(tmp_path), human='myoleg', speed_regulation=True)
    with pytest.raises(ConfigError, match='human must be one of'):
        TrainConfig(out_dir=str(tmp_path), human='opensim')


def test_train_hcn_myoleg_smoke_writes_a_policy(tmp_path):
    import json
    from exo_sim.cli import main
    out = tmp_path / 'run'
    assert main(['train-hcn', '--human', 'myoleg', '--smoke', '--workers', '1',
                 '--out', str(out)]) == 0
    card = json.loads((out / 'policy_latest' / 'policy_card.json').read_text())
    assert card['training']['config']['human'] == 'myoleg'
    from exo_sim.core.errors import PolicyFileError
    from exo_sim.core.hcn import myoleg_env
    from exo_sim.core.hcn.policy import load_policy
    assert card['observation_names'] == list(myoleg_env.OBS_NAMES)
    policy = load_policy(out / 'policy_latest', observation_names=myoleg_env.OBS_NAMES,
                         action_names=myoleg_env.ACTION_NAMES)
    assert policy(np.zeros(27)).shape == (6,)
    with pytest.raises(PolicyFileError, match='observation_names'):
        load_policy(out / 'policy_latest')  # the planar layout is refused
    from exo_sim.core.hcn.publish import publish_policy
    published = publish_policy(out, tmp_path / 'models' / 'hcn_myoleg', table=None,
                               command='exo-sim train-hcn --human myoleg --smoke')
    card = json.loads((published / 'policy_card.json').read_text())
    assert card['training']['total_env_steps'] >= 512
    assert card['observation_names'] == list(myoleg_env.OBS_NAMES)
    state = json.loads((out / 'train_state.json').read_text())
    assert state['steps'] >= 512 and Path(state['last_checkpoint']).is_file()


POLICY = Path(__file__).resolve().parents[2] / 'models' / 'human_policy_myoleg'


@pytest.mark.skipif(not (POLICY / 'policy_card.json').is_file(), reason='no MyoLeg policy')
def test_the_committed_policy_walks_longer_than_the_controller_alone():
    from exo_sim.core.hcn import myoleg_env as me
    from exo_sim.core.hcn.policy import load_policy
    policy = load_policy(POLICY, observation_names=me.OBS_NAMES, action_names=me.ACTION_NAMES)
    env = me.MyoLegWalkEnv(assistance=me.NO_ASSISTANCE)
    alone = me.time_walked_s(env, None, 3.0, speed_mps=1.2)
    walked = me.time_walked_s(env, policy, 5.0, speed_mps=1.2)
    # docs/musculoskeletal.md: 0.90 s alone, 3.51 s with the policy (median body, 1.2 m/s;
    # the previous 280,980-step policy: 1.63 s)
    assert alone == pytest.approx(0.90, abs=0.02)
    assert walked > alone + 2.0
