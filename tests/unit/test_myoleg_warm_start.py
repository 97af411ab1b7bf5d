"""Warm start of a MyoLeg PPO run from the committed policy export, then a resumed train()."""

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip('myo_sim')
pytest.importorskip('stable_baselines3')

ROOT = Path(__file__).resolve().parents[2]
POLICY = ROOT / 'models' / 'human_policy_myoleg'
MCN = ROOT / 'models' / 'mcn_myoleg'


@pytest.mark.skipif(not ((POLICY / 'policy_card.json').is_file()
                         and (MCN / 'model_card.json').is_file()),
                    reason='no MyoLeg policy or MCN')
def test_warm_start_keeps_the_actor_and_train_hcn_resumes_from_it(tmp_path):
    from exo_sim.core.hcn.train import train, TrainConfig
    from exo_sim.core.mcn.myoleg_policy import load_myoleg_policy
    from exo_sim.core.mcn.myoleg_warm_start import warm_start
    policy = load_myoleg_policy(POLICY)
    steps0 = policy.card['training']['steps']
    run = tmp_path / 'run'
    state = warm_start(POLICY, run, warmup_steps=128, n_envs=2, workers=1, n_steps=64)
    assert state['steps'] == steps0 + 128
    assert json.loads((run / 'train_state.json').read_text()) == state
    # the critic-only fit left the actor as exported: same actions on random observations
    _assert_actor_is_the_export(state, policy, seed=0)
    # train-hcn --resume continues from it in the committed run's last curriculum stage
    summary = train(TrainConfig(out_dir=str(run), total_steps=steps0 + 256, n_envs=2,
                                n_steps=64, batch_size=128, n_epochs=1, human='myoleg',
                                log_std_init=-1.5, resume=True, checkpoint_s=1e9),
                    progress=False)
    assert summary['steps'] == steps0 + 256
    card = json.loads((run / 'policy_latest' / 'policy_card.json').read_text())
    assert card['training']['stage'] == 4


def _assert_actor_is_the_export(state: dict, policy, seed: int) -> None:
    """The warm-started checkpoint's actor mean equals the exported policy on random inputs."""
    from stable_baselines3 import PPO
    import torch
    model = PPO.load(state['last_checkpoint'], device='cpu')
    vn = json.loads(Path(state['last_vecnorm']).read_text())
    raw = np.random.default_rng(seed).normal(policy.obs_mean, 0.3, (5, len(policy.obs_mean)))
    x = np.clip((raw - np.array(vn['obs_mean'])) / np.sqrt(np.array(vn['obs_var']) + 1e-8),
                -10, 10)
    with torch.no_grad():
        mean = model.policy.get_distribution(
            torch.as_tensor(x, dtype=torch.float32)).distribution.mean.numpy()
    policy_on_x = [policy.weights[-1][0] @ _hidden(policy, xi) + policy.weights[-1][1]
                   for xi in x]
    np.testing.assert_allclose(mean, policy_on_x, atol=1e-4)


def _hidden(policy, x):
    for w, b in policy.weights[:-1]:
        x = np.tanh(w @ x + b)
    return x


PLANAR_POLICY = ROOT / 'models' / 'human_policy'


@pytest.mark.skipif(not (PLANAR_POLICY / 'policy_card.json').is_file(),
                    reason='no planar policy')
def test_a_planar_policy_warm_starts_with_its_training_settings(tmp_path):
    from exo_sim.core.hcn.policy import load_policy
    from exo_sim.core.hcn.train import train, TrainConfig
    from exo_sim.core.mcn.myoleg_warm_start import warm_start
    policy = load_policy(PLANAR_POLICY)
    steps0 = policy.card['training']['steps']
    run = tmp_path / 'run'
    state = warm_start(PLANAR_POLICY, run, warmup_steps=128, n_envs=2, workers=1, n_steps=64,
                       human='planar', reward_version=7, speed_regulation=True)
    assert state['steps'] == steps0 + 128 and state['speed_regulation'] is True
    assert state['curriculum_steps'] == policy.card['training']['curriculum_steps']
    _assert_actor_is_the_export(state, policy, seed=1)
    summary = train(TrainConfig(out_dir=str(run), total_steps=steps0 + 256, n_envs=2,
                                n_steps=64, batch_size=128, n_epochs=1, reward_version=7,
                                speed_regulation=True, log_std_init=-1.5, resume=True,
                                checkpoint_s=1e9), progress=False)
    assert summary['steps'] == steps0 + 256
