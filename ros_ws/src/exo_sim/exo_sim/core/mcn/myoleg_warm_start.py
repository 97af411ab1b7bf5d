"""Warm-start a PPO run folder from an exported human policy (MyoLeg or planar), to train it on.

``python -m exo_sim.core.mcn.myoleg_warm_start POLICY RUN [--warmup-steps N] [--human planar
--reward-version V --speed-regulation --corner-envs K --gait-styles]`` writes into ``RUN``
what ``exo-sim train-hcn [--human myoleg] --resume --out RUN`` (with the same options)
continues from
(``checkpoints/ppo_<steps>.zip``, ``vecnorm_<steps>.json``, ``train_state.json``; the layout of
:mod:`exo_sim.core.hcn.train`). A committed policy is only the safetensors export (actor mean
and observation statistics), not an SB3 checkpoint, so:

* the actor's mean network is copied from the export (checked: the SB3 actor's mean equals the
  export's action within 1e-4 on the first observations) and its observation normalization
  starts at the export's mean and variance (count = the policy's training steps);
* the value network, which the export does not hold, is fitted alone for ``warmup_steps``
  (PPO updates with the actor's weights and log-std frozen: their gradients are off), so the
  first policy updates of the resumed run use advantages from a fitted critic instead of a
  random one;
* the step counter starts at the policy's training steps and ``curriculum_steps`` is the
  policy's run's curriculum (the card's ``training.curriculum_steps``; MyoLeg default 150,000,
  the committed run's), so the resumed run trains in the curriculum stage the policy ended in
  (:func:`exo_sim.core.hcn.train.stage_for`).

The environments draw stage ``stage_for(steps / curriculum)``'s tasks without pelvis support.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys

import numpy as np

#: the committed MyoLeg run's curriculum length (its first job's target steps)
DEFAULT_CURRICULUM_STEPS = 150_000
#: seeds of the warm-up environments: ENV_SEED_BASE + index
ENV_SEED_BASE = 7000


def warm_start(policy_dir: str | Path, run_dir: str | Path, *, warmup_steps: int = 16384,
               n_envs: int = 4, workers: int = 2, n_steps: int = 512,
               curriculum_steps: int | None = None,
               total_steps: int = 10_000_000, human: str = 'myoleg',
               reward_version: int | None = None, speed_regulation: bool = False,
               corner_envs: int = 0, log_std_init: float = -1.5,
               gait_styles: bool = False, foot: str = 'capsule') -> dict:
    """Write a resumable run folder whose actor is ``policy_dir``'s (see the module docstring).

    :param human: 'myoleg' or 'planar' (the policy's human model).
    :param curriculum_steps: None = the card's ``training.curriculum_steps``, else 150,000.
    :param reward_version, speed_regulation, corner_envs, gait_styles, foot: planar training
        settings, as the resumed ``train-hcn`` gets them (None = the default reward version);
        ``foot`` may differ from the policy's (a fine-tune onto another foot model).
    :param log_std_init: log standard deviation of the new actor's exploration noise (the
        export holds only the mean), in action units; a fine-tune of a converged policy
        wants it small, or the noise makes it fall while it learns.

    :returns: the written ``train_state.json`` content (``steps`` = policy steps + warm-up).
    :raises RuntimeError: the SB3 actor does not reproduce the exported policy.
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize
    from exo_sim.core.hcn import train as T
    from exo_sim.core.scale.vec_env import make_vec_env

    torch.set_num_threads(1)
    run = Path(run_dir)
    if human == 'myoleg':
        from exo_sim.core.mcn.myoleg_policy import load_myoleg_policy
        policy = load_myoleg_policy(policy_dir)
    else:
        from exo_sim.core.hcn.policy import load_policy
        policy = load_policy(policy_dir)
    steps0 = int(policy.card['training']['steps'])
    if curriculum_steps is None:
        curriculum_steps = int(policy.card['training'].get('curriculum_steps')
                               or DEFAULT_CURRICULUM_STEPS)
    extra = {} if reward_version is None else {'reward_version': reward_version}
    cfg = T.TrainConfig(out_dir=str(run), total_steps=total_steps, n_envs=n_envs,
                        workers=workers, n_steps=n_steps, batch_size=min(512, n_steps * n_envs),
                        log_std_init=log_std_init, human=human, speed_regulation=speed_regulation,
                        corner_envs=corner_envs, gait_styles=gait_styles, foot=foot, **extra)
    venv = VecNormalize(make_vec_env([_env_builder(cfg, i) for i in range(n_envs)],
                                     workers=workers),
                        norm_obs=True, norm_reward=True, clip_obs=10.0, gamma=cfg.gamma)
    try:
        venv.env_method('set_ranges', T.ranges_for(steps0 / curriculum_steps, cfg))
        venv.env_method('set_assist_scale', 0.0)
        venv.obs_rms.mean = policy.obs_mean.copy()
        venv.obs_rms.var = 1.0 / policy.obs_scale ** 2 - 1e-8
        venv.obs_rms.count = float(steps0)
        model = PPO('MlpPolicy', venv, n_steps=cfg.n_steps, batch_size=cfg.batch_size,
                    n_epochs=cfg.n_epochs, learning_rate=cfg.learning_rate, gamma=cfg.gamma,
                    gae_lambda=0.95, clip_range=0.2, ent_coef=0.0, seed=cfg.seed, device='cpu',
                    verbose=0,
                    policy_kwargs={'net_arch': {'pi': list(cfg.hidden),
                                                'vf': list(cfg.hidden)},
                                   'log_std_init': cfg.log_std_init})
        sb3 = model.policy
        layers = [m for m in sb3.mlp_extractor.policy_net if hasattr(m, 'weight')]
        with torch.no_grad():
            for m, (w, b) in zip(layers + [sb3.action_net], policy.weights):
                m.weight.copy_(torch.as_tensor(w, dtype=torch.float32))
                m.bias.copy_(torch.as_tensor(b, dtype=torch.float32))
        obs = venv.reset()
        mean = _actor_mean(sb3, obs)
        expected = np.stack([policy(o) for o in venv.get_original_obs()])
        if not np.allclose(np.clip(mean, -1.0, 1.0), expected, atol=1e-4):
            raise RuntimeError('the SB3 actor does not reproduce the exported policy')
        frozen = [*sb3.mlp_extractor.policy_net.parameters(), *sb3.action_net.parameters(),
                  sb3.log_std]
        for p in frozen:
            p.requires_grad_(False)
        model.num_timesteps = steps0
        model.learn(total_timesteps=warmup_steps, reset_num_timesteps=False)
        for p in frozen:
            p.requires_grad_(True)
        ckpt = run / 'checkpoints'
        ckpt.mkdir(parents=True, exist_ok=True)
        steps = int(model.num_timesteps)
        zip_path, vn_path = ckpt / f'ppo_{steps}.zip', ckpt / f'vecnorm_{steps}.json'
        model.save(zip_path)
        vn_path.write_text(json.dumps(T._vecnorm_state(venv)))
        state = {'total_steps': total_steps, 'seed': cfg.seed,
                 'curriculum_steps': curriculum_steps, 'last_checkpoint': str(zip_path),
                 'last_vecnorm': str(vn_path), 'steps': steps,
                 'speed_regulation': speed_regulation,
                 'speed_input_range_mps': list(cfg.speed_input_range_mps),
                 'foot': foot,
                 'warm_start': {'policy': str(policy_dir), 'policy_steps': steps0,
                                'critic_warmup_steps': steps - steps0}}
        (run / 'train_state.json').write_text(json.dumps(state, indent=2))
        return state
    finally:
        venv.close()


def _env_builder(cfg, index: int):
    from exo_sim.core.hcn.train import make_env

    def build():
        env = make_env(cfg)
        env.reset(seed=ENV_SEED_BASE + index)
        return env
    return build


def _actor_mean(sb3_policy, obs: np.ndarray) -> np.ndarray:
    import torch
    with torch.no_grad():
        return sb3_policy.get_distribution(torch.as_tensor(obs)).distribution.mean.numpy()


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    from exo_sim.core.sim.model_builder import FOOT_MODELS
    p = argparse.ArgumentParser(prog='python -m exo_sim.core.mcn.myoleg_warm_start',
                                description=__doc__.splitlines()[0])
    p.add_argument('policy', help='exported MyoLeg policy folder')
    p.add_argument('run', help='run folder to write (then train-hcn --resume --out RUN)')
    p.add_argument('--warmup-steps', type=int, default=16384,
                   help='environment steps of the critic-only fit (default 16384)')
    p.add_argument('--n-envs', type=int, default=4)
    p.add_argument('--workers', type=int, default=2)
    p.add_argument('--curriculum-steps', type=int, default=None,
                   help="default: the card's training.curriculum_steps, else 150000")
    p.add_argument('--human', choices=('myoleg', 'planar'), default='myoleg')
    p.add_argument('--reward-version', type=int, default=None)
    p.add_argument('--speed-regulation', action='store_true')
    p.add_argument('--corner-envs', type=int, default=0)
    p.add_argument('--gait-styles', action='store_true')
    p.add_argument('--foot', choices=FOOT_MODELS, default='capsule',
                   help='planar human foot model of the run (default capsule)')
    p.add_argument('--log-std-init', type=float, default=-1.5,
                   help='log std of the exploration noise, action units (default -1.5)')
    a = p.parse_args(argv)
    state = warm_start(a.policy, a.run, warmup_steps=a.warmup_steps, n_envs=a.n_envs,
                       workers=a.workers, curriculum_steps=a.curriculum_steps, human=a.human,
                       reward_version=a.reward_version, speed_regulation=a.speed_regulation,
                       corner_envs=a.corner_envs, log_std_init=a.log_std_init,
                       gait_styles=a.gait_styles, foot=a.foot)
    print(f"warm start written: {state['last_checkpoint']} at {state['steps']} steps")
    return 0


if __name__ == '__main__':
    sys.exit(main())
