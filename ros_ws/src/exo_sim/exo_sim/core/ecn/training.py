"""ECN training with the human policy in the loop (paper Eq. 2), aggregated over iterations.

Loop (``iterations`` times, or until converged):

1. collect ``episodes`` episodes with the current ECN in the loop (iteration 0: none, zero
   torque; :mod:`exo_sim.core.ecn.dataset`), new fixed-seed tasks every iteration;
2. append them to the data of all earlier iterations (DAgger-style aggregation);
3. fit the ECN (warm start) on all data with the loss of Eq. 2:
   ``mean_samples sum_joints (tau_d_norm - tau_exo)^2 + w_reg tau_exo^2`` with
   ``tau_d_norm = clip(tau_d / 50 N*m, -1, 1)``, ``w_reg = 0.01``; Adam, minibatches.

Why aggregate: ``tau_d = tau_total - tau_exo`` depends on the ECN that collected it. Fitting
only the newest data oscillates (ECN -> tau_total, then -> 0, ...). With all iterations' data
the fit is ``f_{k+1} = tau_total - mean(f_0..f_k)``, whose fixed point is ``tau_exo = tau_d =
tau_total / 2`` (divided by 1 + w_reg): the exo takes about half of the total moment.
Convergence: the hip biological moment as a fraction of the hip total moment (RMS over the
new collection; the fraction removes the effect of the speed/body mix, which differs between
iterations) changes by less than ``tolerance`` (relative) between two iterations.

Seed ensemble and distillation (unless ``distill_episodes`` = 0): the loop runs for
``ensemble`` seeds; the mean of their networks is the teacher of a fresh network fitted to it on
states walked with it in the loop (:mod:`exo_sim.core.ecn.distill`). The student is shipped
(one plain EcnMlp, as without), the teachers are kept in ``log_dir/teachers``.

Input scaling: the network is trained on standardized inputs (the scaler of the first
collection) and the scaling is folded into the first layer before saving
(:mod:`exo_sim.core.ecn.fit`, which also holds the loss and the Adam fit), so the shipped
network is the plain :class:`~exo_controller.core.ecn_torch.EcnMlp` on raw features.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
import json
import math
from pathlib import Path
import time
from typing import Callable

import numpy as np
import torch

from exo_controller.core.ecn_torch import EcnMlp, make_network
from exo_controller.core.features import MAX_TORQUE_NM
from exo_controller.core.mlp_folder import environment_versions, file_sha256
from exo_controller.core.model_io import MODEL_NAMES, save_model
from exo_controller.core.network import NumpyEcn
from exo_sim.core.ecn.dataset import (collect_episodes, draw_episode_specs, EpisodeData,
                                      mirror, TERRAIN_SLOPES_DEG)
from exo_sim.core.ecn.distill import distill_ecn, DistillConfig, MeanEcn
from exo_sim.core.ecn import method
from exo_sim.core.ecn.fit import (evaluate_loss, fit_ecn, fold_scaler, InputScaler,
                                  normalized_target, W_REG)
from exo_sim.core.errors import ConfigError
from exo_sim.core.scale.workers import check_ray_address, check_workers
from exo_sim.core.walk.runner import policy_foot, resolve_policy
from exo_sim.core.sim.model_builder import ModelOptions
from exo_sim.core.sim.reference import GaitStyleRanges
from exo_sim.core.sim.sensors import PELVIS_TILT_RAD


@dataclass(frozen=True)
class TrainEcnConfig:
    """Settings of one terrain's training run.

    :param terrain: key of TERRAIN_SLOPES_DEG. :param out_dir: model folder to write.
    :param log_dir: run folder (train.log, iterations.jsonl, checkpoints/), None = no files.
    :param policy: human policy folder ('' = models/human_policy).
    :param extra_policies: more human policy folders (other gait styles of the same task);
        episode e of an iteration walks with policy ``e mod (1 + len(extra_policies))``, the
        main policy first. () = the main policy only (the paper's setting).
    :param iterations: maximum collect+fit iterations. :param episodes: episodes per iteration.
    :param episode_s: simulated seconds per episode. :param fit_steps: Adam steps per fit.
    :param batch_size: minibatch size. :param learning_rate: Adam step size.
    :param tolerance: relative change of the hip bio fraction that counts as converged.
    :param min_iterations: never stop before this many iterations.
    :param mirror: also fit on the left/right mirrored copy of every sample (the body is
        bilaterally symmetric; without it the ECN picks up the human policy's asymmetry).
    :param hip_offset_range_rad: hip angle offset range drawn per episode, rad, added to the
        sensed hip angles; (0, 0) = none. Default :data:`method.HIP_OFFSET_RANGE_RAD`.
    :param target_lowpass_hz: zero-phase low-pass cutoff of the biological moment series
        before the pairing, Hz (``ecn_dataset.lowpass``); None = raw simulated moments.
        Default :data:`method.TARGET_LOWPASS_HZ`.
    :param foot: the simulated human's foot model (``model_builder.FOOT_MODELS``) for every
        episode, the distillation's too; None = the one the policy was trained with.
    :param style_ranges: gait style ranges drawn per episode (the human follows a varied
        reference gait, :class:`~exo_sim.core.sim.reference.GaitStyleRanges`); None = the
        unvaried reference. Default :func:`method.default_style_ranges`.
    :param input_noise: training-time Gaussian noise on the standardized kinematic inputs
        (:func:`fit_ecn`, and the distillation's student fit), in feature standard deviations;
        0 = none. Default :data:`method.INPUT_NOISE` (the three defaults were chosen on the
        development data: :mod:`exo_sim.core.ecn.method`).
    :param ensemble: networks trained (seeds ``seed .. seed + ensemble - 1``) whose mean is
        distilled; 1 = the first seed's network alone is the teacher.
    :param distill_episodes: episodes of the distillation stage (:mod:`ecn_distill`); 0 = none
        (the trained network is shipped; needs ``ensemble`` = 1).
    :param distill_steps: Adam steps of the student fit.
    :param distill_input_noise: the student fit's input noise (feature standard deviations);
        None = ``input_noise`` (docs/validation.md, "The distillation").
    :param workers: processes collecting the episodes of an iteration (1 = this process); the
        data do not depend on it (:func:`~exo_sim.core.ecn.dataset.collect_episodes`).
    :param ray_address: collect the episodes as Ray tasks on this cluster ('local', 'auto' or
        HOST:PORT); None = no Ray.
    """

    terrain: str
    out_dir: str
    log_dir: str | None = None
    policy: str = ''
    extra_policies: tuple[str, ...] = ()
    iterations: int = 6
    episodes: int = 10
    episode_s: float = 15.0
    seed: int = 0
    fit_steps: int = 4000
    batch_size: int = 512
    learning_rate: float = 1e-3
    w_reg: float = W_REG
    tolerance: float = 0.02
    min_iterations: int = 3
    hip_offset_range_rad: tuple[float, float] = method.HIP_OFFSET_RANGE_RAD
    mirror: bool = True
    target_lowpass_hz: float | None = method.TARGET_LOWPASS_HZ
    input_noise: float = method.INPUT_NOISE
    style_ranges: GaitStyleRanges | None = method.default_style_ranges()
    foot: str | None = None
    ensemble: int = 3
    distill_episodes: int = 30
    distill_steps: int = 6000
    distill_input_noise: float | None = None
    command: str = ''
    workers: int = 1
    ray_address: str | None = None

    def __post_init__(self) -> None:
        check_workers(self.workers)
        check_ray_address(self.ray_address)
        if self.terrain not in TERRAIN_SLOPES_DEG:
            raise ConfigError(f'terrain must be one of {sorted(TERRAIN_SLOPES_DEG)}, got '
                              f'{self.terrain!r}')
        if self.iterations < 1 or self.episodes < 1 or self.fit_steps < 1:
            raise ConfigError('iterations, episodes and fit_steps must be >= 1, got '
                              f'{self.iterations}, {self.episodes}, {self.fit_steps}')
        if self.target_lowpass_hz is not None and not 0.0 < self.target_lowpass_hz < 50.0:
            raise ConfigError('target_lowpass_hz must lie in (0, 50) Hz (the 100 Hz control '
                              f'rate\'s Nyquist), got {self.target_lowpass_hz}')
        if self.foot is not None:
            ModelOptions(foot=self.foot)  # a foot model that exists
        for name, noise in (('input_noise', self.input_noise),
                            ('distill_input_noise', self.student_input_noise)):
            if not (math.isfinite(noise) and 0.0 <= noise <= 2.0):
                raise ConfigError(f'{name} must lie in [0, 2], got {noise}')
        if self.distill_episodes < 0 or self.distill_steps < 1:
            raise ConfigError('distill_episodes must be >= 0 and distill_steps >= 1, got '
                              f'{self.distill_episodes}, {self.distill_steps}')
        if self.ensemble < 1 or (self.ensemble > 1 and self.distill_episodes == 0):
            raise ConfigError('ensemble must be >= 1, and 1 without distillation (an ensemble '
                              f'ships as its distilled student), got ensemble {self.ensemble}, '
                              f'distill_episodes {self.distill_episodes}')

    @property
    def student_input_noise(self) -> float:
        """Return the student fit's input noise: ``distill_input_noise``, else ``input_noise``."""
        return self.input_noise if self.distill_input_noise is None else self.distill_input_noise

    def distill_config(self) -> DistillConfig | None:
        """Return the distillation settings; None when ``distill_episodes`` is 0."""
        if self.distill_episodes == 0:
            return None
        return DistillConfig(episodes=self.distill_episodes, episode_s=self.episode_s,
                             steps=self.distill_steps, batch_size=self.batch_size,
                             learning_rate=self.learning_rate, seed=self.seed,
                             mirror=self.mirror, hip_offset_range_rad=self.hip_offset_range_rad,
                             input_noise=self.student_input_noise,
                             style_ranges=self.style_ranges, foot=self.foot)


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x)))) if x.size else float('nan')


def collection_stats(episodes: list[EpisodeData]) -> dict:
    """RMS moments (N*m) of a collection: hips = columns 0, 1; knees = 2, 3."""
    bio = np.concatenate([e.tau_d_nm for e in episodes])
    tot = np.concatenate([e.total_nm for e in episodes])
    exo = np.concatenate([e.exo_nm for e in episodes])
    s = {'samples': int(len(bio)),
         'episodes': len(episodes),
         'falls': int(sum(e.falls for e in episodes)),
         'time_walked_s': round(float(sum(e.time_walked_s for e in episodes)), 2),
         'rms_bio_hip_nm': _rms(bio[:, :2]), 'rms_bio_knee_nm': _rms(bio[:, 2:]),
         'rms_exo_hip_nm': _rms(exo[:, :2]), 'rms_exo_knee_nm': _rms(exo[:, 2:]),
         'rms_total_hip_nm': _rms(tot[:, :2]), 'rms_total_knee_nm': _rms(tot[:, 2:])}
    s['bio_fraction_hip'] = s['rms_bio_hip_nm'] / s['rms_total_hip_nm']
    s['bio_fraction_knee'] = s['rms_bio_knee_nm'] / s['rms_total_knee_nm']
    s['clipped_target_fraction'] = float(np.mean(np.abs(bio) > MAX_TORQUE_NM))
    return {k: (round(v, 4) if isinstance(v, float) else v) for k, v in s.items()}


@dataclass
class TrainEcnResult:
    """What a run produced: the model folder, per-iteration log, final loss, wall time."""

    model_dir: Path
    iterations: list[dict] = field(default_factory=list)
    final_loss: float = float('nan')
    converged: bool = False
    wall_time_s: float = 0.0
    network: EcnMlp | None = None
    distillation: dict | None = None


@dataclass
class _Member:
    """One trained network of the ensemble: log rows, the float64 export, its numpy twin."""

    seed: int
    rows: list[dict]
    converged: bool
    exported: EcnMlp
    numpy_net: NumpyEcn
    wall_time_s: float


def _train_member(cfg: TrainEcnConfig, seed: int, pool: list, slope: float,
                  log_dir: Path | None, progress: Callable[[str], None]) -> _Member:
    """Run the collect/aggregate/fit loop (module doc) for one seed; log into ``log_dir``."""
    t0 = time.perf_counter()
    if log_dir:
        (log_dir / 'checkpoints').mkdir(parents=True, exist_ok=True)
        (log_dir / 'iterations.jsonl').write_text('')
    net = make_network(seed).float()
    scaler: InputScaler | None = None
    xs: list[np.ndarray] = []
    ys: list[np.ndarray] = []
    current: NumpyEcn | None = None
    rows: list[dict] = []
    converged = False
    prev_frac = None
    tag = f'[{cfg.terrain}]' if seed == cfg.seed else f'[{cfg.terrain} seed {seed}]'
    for it in range(cfg.iterations):
        t_it = time.perf_counter()
        specs = draw_episode_specs(cfg.episodes, slope_deg=slope, duration_s=cfg.episode_s,
                                   seed=seed * 1000 + it,
                                   hip_offset_range_rad=cfg.hip_offset_range_rad,
                                   style_ranges=cfg.style_ranges, foot=cfg.foot)

        def report(e: int, episode: EpisodeData, it: int = it) -> None:
            spec = episode.spec
            progress(f'{tag} iter {it} episode {e + 1}/{len(specs)}: '
                     f'{spec.speed_mps:.2f} m/s, {spec.mass_kg:.1f} kg, delay '
                     f'{spec.delay_s * 1000:.0f} ms, {len(episode.features)} samples, '
                     f'falls {episode.falls}')

        episodes = collect_episodes(specs, pool, current,
                                    target_lowpass_hz=cfg.target_lowpass_hz,
                                    workers=cfg.workers, ray_address=cfg.ray_address,
                                    progress=report)
        stats = collection_stats(episodes)
        t_collect = time.perf_counter() - t_it
        x_new = np.concatenate([e.features for e in episodes])
        y_new = normalized_target(np.concatenate([e.tau_d_nm for e in episodes]))
        if scaler is None:
            scaler = InputScaler.fit(x_new)
        # loss of the ECN that collected the data on its own new targets (0 net = zeros)
        loss_new_before = evaluate_loss(net, scaler(x_new), y_new, cfg.w_reg) if it else None
        if cfg.mirror:
            x_new, y_new = (np.concatenate(p) for p in zip((x_new, y_new),
                                                           mirror(x_new, y_new)))
        xs.append(scaler(x_new))
        ys.append(y_new)
        x_all, y_all = np.concatenate(xs), np.concatenate(ys)
        loss = fit_ecn(net, x_all, y_all, steps=cfg.fit_steps, batch_size=cfg.batch_size,
                       learning_rate=cfg.learning_rate, w_reg=cfg.w_reg,
                       seed=seed * 1000 + it, input_noise=cfg.input_noise)
        frac = stats['bio_fraction_hip']
        change = None if prev_frac is None else abs(frac - prev_frac) / max(prev_frac, 1e-9)
        converged = (it + 1 >= cfg.min_iterations and change is not None
                     and change < cfg.tolerance)
        prev_frac = frac
        row = {'iteration': it, **stats, 'aggregated_samples': int(len(x_all)),
               'loss_collecting_ecn_on_new_data': (round(loss_new_before, 6)
                                                   if loss_new_before is not None else None),
               'loss_after_fit': round(loss, 6),
               'bio_fraction_hip_change': round(change, 4) if change is not None else None,
               'converged': bool(converged), 'collect_s': round(t_collect, 1),
               'fit_s': round(time.perf_counter() - t_it - t_collect, 1)}
        rows.append(row)
        progress(f'{tag} iter {it}: {stats["samples"]} new / {len(x_all)} total '
                 f'samples, falls {stats["falls"]}, RMS bio hip {stats["rms_bio_hip_nm"]:.2f} '
                 f'knee {stats["rms_bio_knee_nm"]:.2f}, exo hip {stats["rms_exo_hip_nm"]:.2f} '
                 f'knee {stats["rms_exo_knee_nm"]:.2f} N*m, bio/total hip {frac:.3f}, loss '
                 f'{loss:.5f}' + (f', change {change:.3f}' if change is not None else ''))
        exported = fold_scaler(net, scaler)
        current = NumpyEcn(exported.state_dict())
        if log_dir:
            with open(log_dir / 'iterations.jsonl', 'a') as f:
                f.write(json.dumps(row) + '\n')
            save_model(log_dir / 'checkpoints' / f'iter_{it}', exported,
                       name=MODEL_NAMES[cfg.terrain], terrain=cfg.terrain,
                       training={'checkpoint_of_iteration': it, 'seed': seed, 'log': row})
        if converged:
            break
    return _Member(seed=seed, rows=rows, converged=converged, exported=exported,
                   numpy_net=current, wall_time_s=round(time.perf_counter() - t0, 1))


def train_ecn(cfg: TrainEcnConfig, progress: Callable[[str], None] = print) -> TrainEcnResult:
    """Train ``cfg.ensemble`` networks (seeds ``seed ..``), distill them, save the model.

    See the module doc. Writes ``cfg.out_dir`` (save_model: weights.safetensors +
    model_card.json) and, with a ``log_dir``, ``iterations.jsonl`` and ``checkpoints/iter_<i>/``
    of the first seed (a model folder per fit), ``member_<seed>/`` the same for the other seeds,
    and ``teachers/seed_<seed>/`` the trained networks that were distilled.
    :raises ConfigError: bad settings; PolicyFileError: unreadable human policy.
    """
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    policy = resolve_policy(cfg.policy)
    if policy is None:
        raise ConfigError('train-ecn needs a human policy (models/human_policy or --policy)')
    policy_dir = Path(policy.card.get('path') or cfg.policy or '')
    policy_file = policy_dir / 'policy.safetensors'
    policy_sha = file_sha256(policy_file) if policy_file.is_file() else None
    pool = [policy] + [resolve_policy(p) for p in cfg.extra_policies]
    if any(p is None for p in pool):
        raise ConfigError(f'extra_policies must be policy folders, got {cfg.extra_policies}')
    slope = TERRAIN_SLOPES_DEG[cfg.terrain]
    log_dir = Path(cfg.log_dir) if cfg.log_dir else None
    members = []
    for k in range(cfg.ensemble):
        seed = cfg.seed + k
        member_log = None if log_dir is None else (log_dir if k == 0
                                                   else log_dir / f'member_{seed}')
        members.append(_train_member(cfg, seed, pool, slope, member_log, progress))
    first = members[0]
    result = TrainEcnResult(model_dir=Path(cfg.out_dir), iterations=first.rows,
                            converged=first.converged,
                            final_loss=first.rows[-1]['loss_after_fit'])
    exported = first.exported
    distill_cfg = cfg.distill_config()
    if distill_cfg is not None:
        teacher_dirs = []
        if log_dir:
            for m in members:
                teacher_dirs.append(log_dir / 'teachers' / f'seed_{m.seed}')
                save_model(teacher_dirs[-1], m.exported, name=MODEL_NAMES[cfg.terrain],
                           terrain=cfg.terrain,
                           training={'teacher_of': str(cfg.out_dir), 'seed': m.seed,
                                     'final_loss': m.rows[-1]['loss_after_fit']})
        t_distill = time.perf_counter()
        teacher = MeanEcn([m.numpy_net for m in members])
        distilled = distill_ecn(teacher, pool, slope, distill_cfg,
                                progress=lambda line: progress(f'[{cfg.terrain}] {line}'))
        exported = distilled.network
        result.distillation = {
            **distilled.summary(), 'teachers': len(members),
            'teacher_seeds': [m.seed for m in members], 'steps': distill_cfg.steps,
            'episode_s': distill_cfg.episode_s, 'seed': distill_cfg.seed,
            'data_seed': distill_cfg.data_seed, 'mirror': distill_cfg.mirror,
            'input_noise': distill_cfg.input_noise,
            'wall_time_s': round(time.perf_counter() - t_distill, 1),
            'teacher_dirs': [str(d) for d in teacher_dirs],
            'method': 'a fresh EcnMlp (seed) fitted by MSE to the mean output of the trained '
                      'networks (seed ensemble) on states walked with that mean in the loop; '
                      'see docs/ecn_training.md "Seed ensemble and distillation"'}
    result.wall_time_s = round(time.perf_counter() - t0, 1)
    result.network = exported
    ensemble = [{'seed': m.seed, 'iterations': len(m.rows), 'converged': m.converged,
                 'final_loss': m.rows[-1]['loss_after_fit'],
                 'aggregated_samples': m.rows[-1]['aggregated_samples'],
                 'bio_fraction_hip_last': m.rows[-1]['bio_fraction_hip'],
                 'wall_time_s': m.wall_time_s} for m in members]
    training = {
        'command': cfg.command,
        'method': 'human policy in the loop, paper Eq. 2 (w_reg 0.01, tau_d / 50 N*m clipped), '
                  'data aggregated over iterations (DAgger-style), warm start; delay input = '
                  'actuation delay of the episode, target = bio moment at t + delay; see '
                  'docs/ecn_training.md',
        'config': asdict(cfg),
        'terrain_slope_deg': slope,
        'iterations': len(result.iterations),
        'converged': result.converged,
        'data_sizes_per_iteration': [r['samples'] for r in result.iterations],
        'aggregated_samples': result.iterations[-1]['aggregated_samples'],
        'iteration_log': result.iterations,
        'final_loss': result.final_loss,
        'seed': cfg.seed,
        'speed_distribution_mps': 'normal(1.3, 0.35) clipped to [0.65, 2.0]',
        'body_size': 'uniform fraction between 53.6 kg/1.55 m and 97.1 kg/1.94 m',
        'delay_distribution_s': 'uniform(0, 0.15), every 4th episode 0.025',
        'hip_angle_input': 'sensed hip angle = thigh vs pelvis (model hip + pelvis tilt '
                           f'{PELVIS_TILT_RAD} rad, exo_sim.core.sim.sensors), as in gait data',
        'hip_angle_offset_rad': f'uniform{tuple(cfg.hip_offset_range_rad)} per episode, both '
                                'hips, added to the sensed hip angle',
        'human_policy': {'path': str(policy_dir), 'sha256_policy_safetensors': policy_sha,
                         'training_steps': policy.card.get('training', {}).get('steps')},
        'extra_human_policies': [
            {'path': str(p.card.get('path')),
             'sha256_policy_safetensors': file_sha256(Path(p.card.get('path'))
                                                      / 'policy.safetensors'),
             'training_steps': p.card.get('training', {}).get('steps'),
             'foot': cfg.foot or policy_foot(p)} for p in pool[1:]],
        'gait_styles': (None if cfg.style_ranges is None else
                        {name: list(r) for name, r in cfg.style_ranges.items()}),
        'foot': cfg.foot or policy_foot(policy),  # the main policy's (extra ones: above)
        'input_scaling': 'standardized during training, folded into layer 1 at export',
        'mirror_augmentation': cfg.mirror,
        'target_lowpass_hz': cfg.target_lowpass_hz,
        'input_noise_std_standardized': cfg.input_noise,
        'ensemble': ensemble,
        'distillation': result.distillation,
        'wall_time_s': result.wall_time_s,
        'hardware': '1 CPU thread (shared 2-core machine)',
        'versions': environment_versions(),
    }
    save_model(cfg.out_dir, exported, name=MODEL_NAMES[cfg.terrain], terrain=cfg.terrain,
               training=training, metrics={},
               description=f'ECN for {cfg.terrain} ({slope:+.0f} deg), trained in exo_sim with '
                           'the human policy in the loop (paper Eq. 2)')
    return result
