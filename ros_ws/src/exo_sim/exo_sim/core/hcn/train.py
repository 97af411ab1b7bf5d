"""PPO training of the human control policy (stable-baselines3) with a staged curriculum.

``n_envs`` environments in a DummyVecEnv (``workers`` 1) or in ``workers`` processes or Ray
actors (:mod:`exo_sim.core.scale.vec_env`, same results), torch on one thread. Output folder:

| file | content |
|---|---|
| ``progress.csv`` | per rollout: steps, wall s, episodes, mean reward, mean episode s, |
|                  | fall rate, stage, assist scale, fps |
| ``checkpoints/ppo_<steps>.zip``, ``vecnorm_<steps>.json`` | resumable SB3 checkpoint |
| ``policy_latest/`` | exported safetensors policy of the newest checkpoint (see policy.py) |
| ``train_state.json`` | target steps, seed, last checkpoint |

Curriculum (fraction p = steps / curriculum steps; the curriculum length is the first
run's target unless ``curriculum_steps`` is given, and a resumed run keeps it, so continuing
a finished run with more steps trains on in the last stage): stage 0 (p < 0.3): level
ground, 1.0-1.4 m/s,
size 0.4-0.6 (near-median body); stage 1 (p < 0.55): 0.8-1.7 m/s, slopes -5/0/+5, size 0.2-0.8;
stage 2 (p < 1): the full task (0.65-2.0 m/s, five slopes, full body range); stage 3
(1 <= p < 1.59, only in a run resumed with more steps): the full task with -10 and +10 deg drawn
twice as often; stage 4 (p >= 1.59, i.e. from 6.36 M steps of a 4 M curriculum, where the
shipped run switched to reward version 3): as stage 3, and a third of the episodes command a
speed from the slowest 0.3 m/s of the range (0.65-0.95 m/s), which the policy tracked worst.
``late_slopes_deg`` (``--late-slopes``) replaces the slope list of stages 3 and 4;
``corner_envs`` (``--corner-envs N``) makes the last N environments draw from
:data:`CORNER_RANGES` (small bodies, 1.7-2.0 m/s, +5 / +10 deg: the walk table's hardest
corner, ~0.1 % of the full task's episodes) from stage 3 on.
With ``speed_regulation`` (``--speed-regulation``) every environment runs the outer speed loop
of walks (speed_regulator.py), the speed input bounded to ``speed_input_range_mps``
(``--speed-input-range``, default 0.45-2.15 m/s), which the exported card records.
The pelvis support (env.py) is annealed linearly from ``assist_start`` at p = 0 to 0 at
p = ``assist_end_fraction`` and is 0 afterwards, so the final policy trains without it.

The SB3 zip files are pickle-based and stay in the (gitignored) run folder; ``--resume`` reloads
only checkpoints this training job wrote itself. Committed models are the safetensors export.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, replace
import json
import math
import os
from pathlib import Path
import time

import numpy as np

from exo_sim.core.hcn.env import ExoWalkEnv, FULL_RANGES, TaskRanges
from exo_sim.core.sim.reference import STYLE_RANGES
from exo_sim.core.sim.simulator import SimConfig
from exo_sim.core.hcn.reward import REWARD_VERSION
from exo_sim.core.errors import ConfigError
from exo_sim.core.scale.workers import check_ray_address, check_rollout_mode, check_workers
from exo_sim.core.hcn.policy import save_policy, WalkPolicy
from exo_sim.core.sim.speed_regulator import SpeedRegulatorConfig

STAGES = (
    (0.30, TaskRanges(speed_mps=(1.0, 1.4), slopes_deg=(0.0,), size=(0.4, 0.6))),
    (0.55, TaskRanges(speed_mps=(0.8, 1.7), slopes_deg=(-5.0, 0.0, 5.0), size=(0.2, 0.8))),
    (1.0, FULL_RANGES),
    # beyond the curriculum length (a resumed, longer run): the full task with the steep
    # slopes drawn twice as often (they fail most)
    (1.59, TaskRanges(speed_mps=FULL_RANGES.speed_mps,
                      slopes_deg=(-10.0, -10.0, -5.0, 0.0, 5.0, 10.0, 10.0),
                      size=FULL_RANGES.size)),
    # stage 4: and more slow walking (0.65 m/s on slopes failed most in the walk table)
    (math.inf, TaskRanges(speed_mps=FULL_RANGES.speed_mps,
                          slopes_deg=(-10.0, -10.0, -5.0, 0.0, 5.0, 10.0, 10.0),
                          size=FULL_RANGES.size, slow_fraction=1.0 / 3.0)),
)


@dataclass(frozen=True)
class TrainConfig:
    """Training settings; see module docstring."""

    out_dir: str
    total_steps: int = 3_000_000
    seed: int = 0
    n_envs: int = 4
    n_steps: int = 512
    batch_size: int = 512
    n_epochs: int = 5
    learning_rate: float = 3e-4
    gamma: float = 0.99
    hidden: tuple[int, ...] = (128, 128)
    log_std_init: float = -1.0
    max_episode_steps: int = 1000
    assist_start: float = 1.0
    assist_end_fraction: float = 0.4
    checkpoint_s: float = 300.0
    resume: bool = False
    curriculum_steps: int | None = None
    reward_version: int = REWARD_VERSION
    #: the outer speed loop in the environment (env.py ``speed_regulator``), with the speed
    #: input bounded to ``speed_input_range_mps`` (m/s); the gains are SpeedRegulatorConfig's
    speed_regulation: bool = False
    speed_input_range_mps: tuple[float, float] = (0.45, 2.15)
    #: slopes drawn beyond the curriculum (stages 3 and 4; repeat one to draw it more often),
    #: None = the stages' own (-10, -10, -5, 0, 5, 10, 10)
    late_slopes_deg: tuple[float, ...] | None = None
    #: environments (the last ones) that draw from CORNER_RANGES beyond the curriculum
    corner_envs: int = 0
    #: every environment draws a gait style per episode (sim.reference.STYLE_RANGES): the
    #: human learns to follow varied references (planar human)
    gait_styles: bool = False
    #: processes (or Ray actors) stepping the environments, at most n_envs are used; the
    #: trained weights do not depend on it (exo_sim.core.scale.vec_env)
    workers: int = 1
    #: Ray cluster of the environment actors ('local', 'auto' or HOST:PORT), None = no Ray
    ray_address: str | None = None
    #: 'lockstep' (the learner steps the workers' environments; weights independent of
    #: ``workers``), 'worker' (each worker collects its whole rollout segment with a policy
    #: copy: exo_sim.core.scale.rollout; weights depend on ``workers``) or 'overlap' (as
    #: 'worker', the next rollout collected during the PPO update, one update behind)
    rollout: str = 'lockstep'
    #: the human model: 'planar' (ExoWalkEnv) or 'myoleg' (hcn.myoleg_env.MyoLegWalkEnv: a
    #: residual on its reference-tracking controller, random exo assistance; its own reward)
    human: str = 'planar'
    #: the planar human's foot model (sim.model_builder.FOOT_MODELS), recorded in the card:
    #: walks with the exported policy use the same foot
    foot: str = 'capsule'

    def __post_init__(self) -> None:
        check_workers(self.workers)
        SimConfig(foot=self.foot)  # a foot model that exists
        if self.foot != 'capsule' and self.human != 'planar':
            raise ConfigError('foot is a setting of the planar human only')
        check_ray_address(self.ray_address)
        check_rollout_mode(self.rollout)
        if self.human not in HUMANS:
            raise ConfigError(f'human must be one of {HUMANS}, got {self.human!r}')
        if self.human == 'myoleg' and self.speed_regulation:
            raise ConfigError('speed_regulation is not available for the myoleg human (its '
                              'controller takes the commanded speed)')
        if self.gait_styles and self.human != 'planar':
            raise ConfigError('gait_styles is available for the planar human only')
        if not 0 <= self.corner_envs < self.n_envs:
            raise ConfigError(f'corner_envs must be in [0, n_envs - 1] = [0, {self.n_envs - 1}]'
                              f', got {self.corner_envs}')

    def regulator_config(self) -> SpeedRegulatorConfig | None:
        """Return the environment's speed regulator settings (None without regulation)."""
        if not self.speed_regulation:
            return None
        lo, hi = self.speed_input_range_mps
        return SpeedRegulatorConfig(min_input_mps=lo, max_input_mps=hi)


#: the human models train() can train
HUMANS = ('planar', 'myoleg')


def make_env(cfg: TrainConfig):
    """Return a new training environment of ``cfg.human`` at curriculum stage 0."""
    if cfg.human == 'myoleg':
        from exo_sim.core.hcn.myoleg_env import MyoLegWalkEnv
        return MyoLegWalkEnv(STAGES[0][1], max_episode_steps=cfg.max_episode_steps,
                             assist_scale=cfg.assist_start)
    return ExoWalkEnv(STAGES[0][1], max_episode_steps=cfg.max_episode_steps,
                      assist_scale=cfg.assist_start, reward_version=cfg.reward_version,
                      speed_regulator=cfg.regulator_config(),
                      sim_config=SimConfig(foot=cfg.foot))


def stage_for(p: float) -> tuple[int, TaskRanges]:
    """Curriculum stage index and ranges at training fraction p."""
    for i, (end, ranges) in enumerate(STAGES):
        if p < end:
            return i, ranges
    return len(STAGES) - 1, STAGES[-1][1]


#: The hard corner of the walk table: small bodies (size fraction 0-0.3: 53.6-66.6 kg,
#: 1.55-1.67 m) fast (1.7-2.0 m/s) uphill (+5, +10, +10 deg).
CORNER_RANGES = TaskRanges(speed_mps=(1.7, 2.0), slopes_deg=(5.0, 10.0, 10.0), size=(0.0, 0.3))


def ranges_per_env(p: float, cfg: TrainConfig) -> list[TaskRanges]:
    """Task ranges of each environment at training fraction p (see ``corner_envs``)."""
    base = ranges_for(p, cfg)
    corner = cfg.corner_envs if stage_for(p)[0] >= 3 else 0
    corner_ranges = replace(CORNER_RANGES, styles=base.styles)
    return [base] * (cfg.n_envs - corner) + [corner_ranges] * corner


def ranges_for(p: float, cfg: TrainConfig) -> TaskRanges:
    """Task ranges at training fraction p: the stage's, with ``cfg.late_slopes_deg`` from 3 on."""
    stage, ranges = stage_for(p)
    if stage >= 3 and cfg.late_slopes_deg:
        ranges = replace(ranges, slopes_deg=tuple(cfg.late_slopes_deg))
    if cfg.gait_styles:
        ranges = replace(ranges, styles=STYLE_RANGES)
    return ranges


def assist_for(p: float, cfg: TrainConfig) -> float:
    """Pelvis support scale at training fraction p (linear to 0, then 0)."""
    if cfg.assist_end_fraction <= 0:
        return 0.0
    return max(0.0, cfg.assist_start * (1.0 - p / cfg.assist_end_fraction))


def export_policy(model, vecnorm, folder: Path, extra: dict, *,
                  speed_input_range_mps: tuple[float, float] | None = None,
                  human: str = 'planar', foot: str = 'capsule') -> Path:
    """Write the SB3 actor mean + VecNormalize obs stats as a safetensors policy.

    :param speed_input_range_mps: (lo, hi) m/s of a policy trained with the speed loop in the
        environment; recorded in the card, where walks take their regulator's bounds from
        (:func:`exo_sim.core.walk.runner.speed_input_range_mps`).
    :param foot: the foot model it was trained with; a card without ``foot_model`` means
        ``'capsule'`` (:func:`exo_sim.core.walk.runner.policy_foot`).
    """
    pol = model.policy
    layers = [m for m in pol.mlp_extractor.policy_net if hasattr(m, 'weight')]
    weights = [(m.weight.detach().numpy(), m.bias.detach().numpy()) for m in layers]
    weights.append((pol.action_net.weight.detach().numpy(),
                    pol.action_net.bias.detach().numpy()))
    policy = WalkPolicy(weights, activation='tanh', obs_mean=vecnorm.obs_rms.mean,
                        obs_var=vecnorm.obs_rms.var, clip_obs=float(vecnorm.clip_obs))
    if speed_input_range_mps is not None:
        extra = {**extra, 'speed_input_range_mps': [float(v) for v in speed_input_range_mps]}
    if foot != 'capsule':
        extra = {**extra, 'foot_model': foot}
    if human == 'myoleg':
        from exo_sim.core.hcn import myoleg_env
        return save_policy(folder, policy, extra, observation_names=myoleg_env.OBS_NAMES,
                           action_names=myoleg_env.ACTION_NAMES)
    return save_policy(folder, policy, extra)


def _vecnorm_state(vecnorm) -> dict:
    return {'obs_mean': vecnorm.obs_rms.mean.tolist(), 'obs_var': vecnorm.obs_rms.var.tolist(),
            'obs_count': float(vecnorm.obs_rms.count),
            'ret_mean': float(vecnorm.ret_rms.mean), 'ret_var': float(vecnorm.ret_rms.var),
            'ret_count': float(vecnorm.ret_rms.count)}


def _load_vecnorm_state(vecnorm, state: dict) -> None:
    vecnorm.obs_rms.mean = np.array(state['obs_mean'])
    vecnorm.obs_rms.var = np.array(state['obs_var'])
    vecnorm.obs_rms.count = state['obs_count']
    vecnorm.ret_rms.mean = np.array(state['ret_mean'])
    vecnorm.ret_rms.var = np.array(state['ret_var'])
    vecnorm.ret_rms.count = state['ret_count']


def read_train_state(state_path: Path) -> dict:
    """Read a run's ``train_state.json`` for a resume, checked before anything is loaded.

    The checkpoint zip is unpickled by ``PPO.load``, and the state file is plain text anyone
    can edit, so ``last_checkpoint`` and ``last_vecnorm`` must name files inside the run
    folder (the state file's folder) once ``..`` and symbolic links are resolved; relative
    paths are taken from the working directory, as :func:`train` writes them.

    :raises ConfigError: unreadable JSON, no ``total_steps``, a path field that is not a
        string, or a path outside the run folder (the message names the file, the field, the
        run folder and the path found).
    """
    try:
        state = json.loads(state_path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        raise ConfigError(f'{state_path}: not readable JSON ({err})') from err
    if not isinstance(state, dict) or not isinstance(state.get('total_steps'), int):
        raise ConfigError(f'{state_path}: expected a JSON object with an integer '
                          f"'total_steps', found {str(state)[:80]!r}")
    run = state_path.parent.resolve()
    for key in ('last_checkpoint', 'last_vecnorm'):
        value = state.get(key)
        if value is None:
            continue
        if not isinstance(value, str):
            raise ConfigError(f"{state_path}: field '{key}' must be a path string, found "
                              f'{value!r}')
        if not Path(value).resolve().is_relative_to(run):
            raise ConfigError(f"{state_path}: field '{key}' names {value!r}, outside the run "
                              f'folder {run}; refusing to load it (a resume loads only '
                              'checkpoints this run wrote)')
    return state


def train(cfg: TrainConfig, *, progress: bool = True) -> dict:
    """Run (or resume) training; returns a summary dict.

    The summary: ``steps``, ``wall_s``, ``last_checkpoint``, ``policy``, and with
    ``rollout='worker'`` or ``'overlap'`` ``rollout_timings`` (RolloutPPO's, one dict per
    rollout of this job).

    :raises ConfigError: a resume whose ``train_state.json`` is unreadable or names files
        outside the run folder (:func:`read_train_state`).
    """
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.vec_env import VecNormalize
    from exo_sim.core.scale.vec_env import make_vec_env

    torch.set_num_threads(1)
    out = Path(cfg.out_dir)
    ckpt_dir = out / 'checkpoints'
    ckpt_dir.mkdir(parents=True, exist_ok=True)

    def make(i: int):
        def _f():
            env = make_env(cfg)
            env.reset(seed=cfg.seed * 1000 + i)
            return env
        return _f

    state_path = out / 'train_state.json'
    state = read_train_state(state_path) if cfg.resume and state_path.is_file() else None
    algo = PPO
    if cfg.rollout != 'lockstep':
        from exo_sim.core.scale import rollout
        algo = rollout.ALGORITHMS[cfg.rollout]
    venv = VecNormalize(make_vec_env([make(i) for i in range(cfg.n_envs)], workers=cfg.workers,
                                     ray_address=cfg.ray_address,
                                     grouped=cfg.rollout != 'lockstep'), norm_obs=True,
                        norm_reward=True, clip_obs=10.0, gamma=cfg.gamma)
    model = None
    curriculum_steps = cfg.curriculum_steps or cfg.total_steps
    if state is not None:
        curriculum_steps = cfg.curriculum_steps or int(state.get('curriculum_steps',
                                                                 state['total_steps']))
        last = state.get('last_checkpoint')
        if last and Path(last).is_file():
            # a resumed job uses this config's learning rate (constant), e.g. a lower one to
            # settle a long run; the default equals the first job's
            lr = cfg.learning_rate
            model = algo.load(last, env=venv, device='cpu', custom_objects={
                'learning_rate': lr, 'lr_schedule': lambda _progress: lr})
            _load_vecnorm_state(venv, json.loads(Path(state['last_vecnorm']).read_text()))
            if model.seed != cfg.seed:
                # PPO.load reseeds the environments with the checkpoint's seed; a resumed job
                # with another --seed gets other rollouts (e.g. fine-tunes to average)
                model.seed = cfg.seed
                model.set_random_seed(cfg.seed)
            print(f'resumed from {last} at {model.num_timesteps} steps', flush=True)
    if model is None:
        model = algo('MlpPolicy', venv, n_steps=cfg.n_steps, batch_size=cfg.batch_size,
                     n_epochs=cfg.n_epochs, learning_rate=cfg.learning_rate, gamma=cfg.gamma,
                     gae_lambda=0.95, clip_range=0.2, ent_coef=0.0, seed=cfg.seed,
                     device='cpu', verbose=0,
                     policy_kwargs={'net_arch': {'pi': list(cfg.hidden),
                                                 'vf': list(cfg.hidden)},
                                    'log_std_init': cfg.log_std_init})
    t0 = time.time()
    log_path = out / 'progress.csv'
    new_log = not log_path.is_file() or not cfg.resume
    log_file = open(log_path, 'w' if new_log else 'a', newline='')
    writer = csv.writer(log_file)
    if new_log:
        writer.writerow(['steps', 'wall_s', 'episodes', 'mean_reward', 'mean_episode_s',
                         'fall_rate', 'stage', 'assist_scale', 'fps'])

    def checkpoint() -> Path:
        steps = model.num_timesteps
        zip_path = ckpt_dir / f'ppo_{steps}.zip'
        model.save(zip_path)
        vn_path = ckpt_dir / f'vecnorm_{steps}.json'
        vn_path.write_text(json.dumps(_vecnorm_state(venv)))
        p = steps / curriculum_steps
        export_policy(model, venv, out / 'policy_latest', {
            'training': {'steps': int(steps), 'seed': cfg.seed, 'stage': stage_for(p)[0],
                         'assist_scale_at_export': assist_for(p, cfg),
                         'config': {k: (list(v) if isinstance(v, tuple) else v)
                                    for k, v in cfg.__dict__.items()}}},
                      speed_input_range_mps=(cfg.speed_input_range_mps
                                             if cfg.speed_regulation else None),
                      human=cfg.human, foot=cfg.foot)
        state_path.write_text(json.dumps({'total_steps': cfg.total_steps, 'seed': cfg.seed,
                                          'curriculum_steps': curriculum_steps,
                                          'last_checkpoint': str(zip_path),
                                          'last_vecnorm': str(vn_path),
                                          'steps': int(steps),
                                          'speed_regulation': cfg.speed_regulation,
                                          'speed_input_range_mps': list(
                                              cfg.speed_input_range_mps),
                                          'foot': cfg.foot}, indent=2))
        return zip_path

    class Callback(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.ep_rew: list[float] = []
            self.ep_len: list[int] = []
            self.ep_fell: list[bool] = []
            self.cur_rew = np.zeros(cfg.n_envs)
            self.cur_len = np.zeros(cfg.n_envs, dtype=int)
            self.last_ckpt = time.time()
            self.last_steps = model.num_timesteps
            self.last_t = time.time()

        def _on_rollout_start(self) -> None:
            p = self.num_timesteps / curriculum_steps
            for i, ranges in enumerate(ranges_per_env(p, cfg)):
                self.training_env.env_method('set_ranges', ranges, indices=[i])
            self.training_env.env_method('set_assist_scale', assist_for(p, cfg))

        def _on_step(self) -> bool:
            rewards = self.training_env.get_original_reward()
            self.cur_rew += rewards
            self.cur_len += 1
            for i, done in enumerate(self.locals['dones']):
                if done:
                    self.ep_rew.append(float(self.cur_rew[i]))
                    self.ep_len.append(int(self.cur_len[i]))
                    self.ep_fell.append(bool(self.locals['infos'][i].get('fell', False)))
                    self.cur_rew[i] = 0.0
                    self.cur_len[i] = 0
            return True

        def _on_rollout_end(self) -> None:
            now = time.time()
            p = self.num_timesteps / curriculum_steps
            fps = (self.num_timesteps - self.last_steps) / max(now - self.last_t, 1e-9)
            self.last_steps, self.last_t = self.num_timesteps, now
            n = len(self.ep_rew)
            row = [self.num_timesteps, round(now - t0, 1), n,
                   round(float(np.mean(self.ep_rew)), 3) if n else '',
                   round(float(np.mean(self.ep_len)) * 0.01, 3) if n else '',
                   round(float(np.mean(self.ep_fell)), 3) if n else '',
                   stage_for(p)[0], round(assist_for(p, cfg), 3), round(fps)]
            writer.writerow(row)
            log_file.flush()
            if progress:
                print(f'steps {row[0]} wall {row[1]}s eps {n} rew {row[3]} len_s {row[4]} '
                      f'fall {row[5]} stage {row[6]} assist {row[7]} fps {row[8]}', flush=True)
            self.ep_rew, self.ep_len, self.ep_fell = [], [], []
            if now - self.last_ckpt >= cfg.checkpoint_s:
                checkpoint()
                self.last_ckpt = now

    remaining = max(cfg.total_steps - model.num_timesteps, 1)
    try:
        model.learn(total_timesteps=remaining, callback=Callback(),
                    reset_num_timesteps=False)
    finally:
        last = checkpoint()
        log_file.close()
        venv.close()
    wall = time.time() - t0
    summary = {'steps': int(model.num_timesteps), 'wall_s': round(wall, 1),
               'last_checkpoint': str(last), 'policy': str(out / 'policy_latest')}
    if getattr(model, 'rollout_timings', None):
        # rollout-level collection: CPU/wall per rollout of workers, merge and update
        summary['rollout_timings'] = model.rollout_timings
    print(f'train-hcn: {summary["steps"]} steps in {wall:.0f} s, policy -> '
          f'{summary["policy"]}', flush=True)
    return summary


def default_out_dir() -> str:
    """runs/hcn under the repository root (EXO_REPO_ROOT) or the working directory."""
    return str(Path(os.environ.get('EXO_REPO_ROOT', '.')) / 'runs' / 'hcn')
