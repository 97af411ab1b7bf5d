"""Distillation of trained ECNs (a seed ensemble) into one fresh EcnMlp.

:func:`exo_sim.core.ecn.training.train_ecn` trains the network of Eq. 2 for several seeds (the
*teachers*, each fitted to noisy per-sample targets: simulated biological moments with contact
transients). The *student* is a freshly initialized
:class:`~exo_controller.core.ecn_torch.EcnMlp` fitted, by mean squared error, to the teachers'
mean output on states walked with that mean in the loop: the ensemble's function on the
simulated states, without the label noise, in the shipped single-network format. Why and what
it changes on real data: docs/ecn_training.md "Seed ensemble and distillation".

Units: features are the 33 raw ECN inputs (rad, rad/s, s); outputs and targets are normalized
torques (x 50 N*m, in [-1, 1]).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np
import torch

from exo_controller.core.ecn_torch import EcnMlp, make_network
from exo_controller.core.features import MAX_TORQUE_NM
from exo_sim.core.ecn.dataset import collect_episode, draw_episode_specs, mirror
from exo_sim.core.ecn.fit import fit_ecn, fold_scaler, InputScaler
from exo_sim.core.errors import ConfigError
from exo_sim.core.hcn.policy import WalkPolicy
from exo_sim.core.sim.reference import GaitStyleRanges

#: a forward pass: (33,) or (B, 33) raw features -> (4,) or (B, 4) normalized torques
EcnFunction = Callable[[np.ndarray], np.ndarray]


class MeanEcn:
    """Mean output of several ECN forward passes: (33,) or (B, 33) -> (4,) or (B, 4)."""

    def __init__(self, members: Sequence[EcnFunction]) -> None:
        if not members:
            raise ConfigError('MeanEcn needs at least one network')
        self.members = list(members)

    def __call__(self, features: np.ndarray) -> np.ndarray:
        return np.mean([m(features) for m in self.members], axis=0)


@dataclass(frozen=True)
class DistillConfig:
    """Settings of the distillation stage.

    :param episodes: collection episodes (teacher in the loop), cycling through the policies.
    :param episode_s: simulated seconds per episode.
    :param steps: Adam steps of the student fit. :param batch_size: minibatch size.
    :param learning_rate: Adam step size (cosine-decayed to 5 % of it).
    :param seed: student initialization (``make_network(seed)``); episode draws and minibatches
        use ``1000 * seed + 900`` (apart from the training iterations' ``1000 * seed + i``).
    :param mirror: also fit the left/right mirrored states (teacher outputs on them).
    :param hip_offset_range_rad: as in the training (added to the sensed hip angle).
    :param input_noise: Gaussian noise on the student's standardized kinematic inputs, in
        feature standard deviations, against the teacher's outputs at the clean inputs: the
        student learns the teacher smoothed as the trained networks were (0 = plain fit).
    """

    episodes: int = 30
    episode_s: float = 15.0
    steps: int = 6000
    batch_size: int = 512
    learning_rate: float = 1e-3
    seed: int = 0
    mirror: bool = True
    hip_offset_range_rad: tuple[float, float] = (0.0, 0.0)
    input_noise: float = 0.0
    style_ranges: GaitStyleRanges | None = None
    #: the foot model of the distillation walks (None = the policy's)
    foot: str | None = None

    def __post_init__(self) -> None:
        if self.episodes < 1 or self.steps < 1 or self.batch_size < 1:
            raise ConfigError('distillation episodes, steps and batch size must be >= 1, got '
                              f'{self.episodes}, {self.steps}, {self.batch_size}')

    @property
    def data_seed(self) -> int:
        """Seed of the episode draws and of the minibatches."""
        return 1000 * self.seed + 900


@dataclass
class DistillResult:
    """The student (float64, raw features) and how well it matches the teacher."""

    network: EcnMlp
    samples: int
    episodes: int
    falls: int
    mse: float
    rms_error_nm: float
    teacher_rms_output_nm: float

    def summary(self) -> dict:
        """JSON-ready figures (the model card's ``distillation`` block adds the settings)."""
        return {'samples': self.samples, 'episodes': self.episodes, 'falls': self.falls,
                'mse_normalized': round(self.mse, 6),
                'rms_error_nm': round(self.rms_error_nm, 3),
                'teacher_rms_output_nm': round(self.teacher_rms_output_nm, 3)}


def collect_states(teacher: EcnFunction, policies: Sequence[WalkPolicy], slope_deg: float,
                   cfg: DistillConfig, progress: Callable[[str], None] = print
                   ) -> tuple[np.ndarray, int]:
    """Raw (N, 33) features of walks with the teacher in the loop, and the number of falls."""
    specs = draw_episode_specs(cfg.episodes, slope_deg=slope_deg, duration_s=cfg.episode_s,
                               seed=cfg.data_seed,
                               hip_offset_range_rad=cfg.hip_offset_range_rad,
                               style_ranges=cfg.style_ranges, foot=cfg.foot)
    parts, falls = [], 0
    for e, spec in enumerate(specs):
        episode = collect_episode(spec, policies[e % len(policies)], teacher)
        parts.append(episode.features)
        falls += episode.falls
        progress(f'distill episode {e + 1}/{len(specs)}: {spec.speed_mps:.2f} m/s, '
                 f'{spec.mass_kg:.1f} kg, delay {spec.delay_s * 1000:.0f} ms, '
                 f'{len(episode.features)} samples, falls {episode.falls}')
    return np.concatenate(parts), falls


def fit_student(teacher: EcnFunction, features: np.ndarray, cfg: DistillConfig
                ) -> tuple[EcnMlp, float]:
    """Fit ``make_network(cfg.seed)`` to ``teacher`` on (N, 33) raw features; (student, MSE).

    Inputs are standardized for the fit and the scaling is folded into the first layer, as in
    training, so the student is a plain EcnMlp on raw features (float64, eval mode). The fit is
    training's :func:`~exo_sim.core.ecn.fit.fit_ecn` with ``w_reg`` = 0 and ``cfg.input_noise``
    (Eq. 2's loss reduces to the MSE). MSE = mean over samples of the sum over the 4 joints of
    the squared normalized difference, of the folded float64 student on the raw features.
    """
    x = np.asarray(features, dtype=np.float64)
    if cfg.mirror:
        x = np.concatenate([x, mirror(x, np.zeros((len(x), 4)))[0]])
    y = teacher(x)
    scaler = InputScaler.fit(x)
    net = make_network(cfg.seed)
    fit_ecn(net, scaler(x), y, steps=cfg.steps, batch_size=cfg.batch_size,
            learning_rate=cfg.learning_rate, w_reg=0.0, seed=cfg.data_seed,
            input_noise=cfg.input_noise)
    student = fold_scaler(net, scaler)
    with torch.no_grad():
        pred = student(torch.as_tensor(x, dtype=torch.float64)).numpy()
    return student, float(np.mean(np.sum((pred - y) ** 2, axis=1)))


def distill_ecn(teacher: EcnFunction, policies: Sequence[WalkPolicy], slope_deg: float,
                cfg: DistillConfig, progress: Callable[[str], None] = print) -> DistillResult:
    """Collect states with ``teacher`` in the loop and fit a fresh student to its outputs."""
    features, falls = collect_states(teacher, policies, slope_deg, cfg, progress)
    student, mse = fit_student(teacher, features, cfg)
    n = len(features) * (2 if cfg.mirror else 1)
    teacher_rms = float(np.sqrt(np.mean(np.square(teacher(features))))) * MAX_TORQUE_NM
    result = DistillResult(network=student, samples=n, episodes=cfg.episodes, falls=falls,
                           mse=mse, rms_error_nm=float(np.sqrt(mse / 4.0)) * MAX_TORQUE_NM,
                           teacher_rms_output_nm=teacher_rms)
    progress(f'distill: {n} samples, student vs teacher RMS error {result.rms_error_nm:.2f} '
             f'N*m per joint (teacher output RMS {teacher_rms:.2f} N*m)')
    return result
