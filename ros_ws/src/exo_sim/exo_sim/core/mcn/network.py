"""Muscle coordination network (MCN): desired joint torques -> muscle activations.

Paper Fig. 2 and Lee et al. 2019: the HCN's desired (biological) joint torques are turned into
muscle activations by a network trained through the muscles' torque map. Here the map is the
exact affine map of :mod:`exo_sim.core.sim.muscles`, ``tau = L(q, qd) a + b(q, qd)``.

Network (:func:`make_mcn`, torch; :class:`NumpyMcn` for inference): inputs (18) = joint
angles (6, rad, / ``ANGLE_SCALE_RAD``), joint velocities (6, rad/s, /
``VELOCITY_SCALE_RAD_S``) and desired joint torques (6, N*m, divided by ``TORQUE_SCALE_NM``
times the body's :func:`~exo_sim.core.sim.muscles.strength_scale`), all in LEG_JOINTS order
(model angles: hip = thigh relative to the upright HAT); hidden 128-128 tanh; output 18
activations through a sigmoid, MUSCLE_NAMES order. Because every body's torque map is
``strength_scale`` times the reference body's, one network serves all body sizes.

Training (:func:`train_mcn`): states sampled from the Schwartz reference gait (speed uniform
0.65-2.0 m/s, phase uniform, body size uniform over the paper's range) plus noise, desired
torques = reference moments (hips, knees, ankles) x body mass plus noise; the map (L, b) is
computed with MuJoCo at every sampled state; loss (Adam, minibatches)
``mean_samples( sum_joints ((L a + b - tau_des) / M)^2 + w_effort * sum_muscles a^2 )``
(torque error in N*m/kg). Fixed seeds, ``torch.set_num_threads(1)``.

Files (:func:`save_mcn` / :func:`load_mcn`): ``model_card.json`` + ``weights.safetensors``
(``layers.<i>.weight`` (out, in), ``layers.<i>.bias``, float32); nothing is unpickled; the card
carries the weights' sha256 (files written and read by :mod:`exo_controller.core.mlp_folder`).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
import json
import math
import os
from pathlib import Path
import time
from typing import Callable

import numpy as np

from exo_controller.core.mlp_folder import card_value, environment_versions, layer_stack, \
    load_mlp_folder, MlpFolderSpec, require_equal, save_mlp_folder
from exo_sim.core.sim.anthropometry import make_anthropometry, MAX_HEIGHT_M, MAX_MASS_KG, \
    MEDIAN_HEIGHT_M, MEDIAN_MASS_KG, MIN_HEIGHT_M, MIN_MASS_KG
from exo_sim.core.errors import McnFileError
from exo_sim.core.sim.model_builder import JOINT_RANGE_DEG, joint_kind, LEG_JOINTS
from exo_sim.core.sim.muscles import ACTIVATION_TIME_CONSTANTS_S, DEFAULT_VMAX, MUSCLE_GROUPS, \
    MUSCLE_NAMES, MuscleModel, MuscleOptions, OPERATING_RANGE, REFERENCE_HEIGHT_M, \
    REFERENCE_MASS_KG
from exo_sim.core.sim.reference import ReferenceLibrary

CARD_FILE = 'model_card.json'
WEIGHTS_FILE = 'weights.safetensors'
MCN_FORMAT_VERSION = 1
ANGLE_SCALE_RAD = 1.0
VELOCITY_SCALE_RAD_S = 5.0
TORQUE_SCALE_NM = 100.0
HIDDEN_SIZES = (128, 128)
INPUT_NAMES = tuple([f'{j}_rad' for j in LEG_JOINTS] + [f'{j}_rad_s' for j in LEG_JOINTS]
                    + [f'{j}_desired_nm' for j in LEG_JOINTS])
SPEED_RANGE_MPS = (0.65, 2.0)
FOLDER_SPEC = MlpFolderSpec(kind='MCN', card_file=CARD_FILE, weights_file=WEIGHTS_FILE,
                            error=McnFileError)


# ----------------------------------------------------------------------------- inputs
def mcn_inputs(angles_rad: np.ndarray, velocities_rad_s: np.ndarray, torque_nm: np.ndarray,
               strength: float | np.ndarray) -> np.ndarray:
    """Build the normalized input (..., 18) from (..., 6) angles, velocities, desired torques.

    :param strength: :func:`~exo_sim.core.sim.muscles.strength_scale` of the body (scalar or
        (...)).
    """
    s = np.asarray(strength, dtype=float)[..., None] if np.ndim(strength) else float(strength)
    return np.concatenate([np.asarray(angles_rad) / ANGLE_SCALE_RAD,
                           np.asarray(velocities_rad_s) / VELOCITY_SCALE_RAD_S,
                           np.asarray(torque_nm) / (TORQUE_SCALE_NM * s)], axis=-1)


# ----------------------------------------------------------------------------- network
def make_mcn(seed: int = 0):
    """Return a fresh torch MCN (18-128-128-18, tanh, sigmoid) with seeded initial weights."""
    import torch
    torch.manual_seed(seed)
    return _mlp_class()()


def _mlp_class():
    import torch

    class _McnMlp(torch.nn.Module):
        """18 -> 128 -> 128 -> 18 tanh MLP with sigmoid output (activations in (0, 1))."""

        def __init__(self) -> None:
            super().__init__()
            sizes = (len(INPUT_NAMES),) + HIDDEN_SIZES + (len(MUSCLE_NAMES),)
            self.layers = torch.nn.ModuleList(
                torch.nn.Linear(sizes[i], sizes[i + 1]) for i in range(len(sizes) - 1))

        def forward(self, x):
            for layer in self.layers[:-1]:
                x = torch.tanh(layer(x))
            return torch.sigmoid(self.layers[-1](x))

    return _McnMlp


class NumpyMcn:
    """Numpy inference of an MCN: ``mcn(angles, velocities, torque_nm, strength) -> a``."""

    def __init__(self, weights: list[tuple[np.ndarray, np.ndarray]],
                 card: dict | None = None) -> None:
        self.weights = [(np.asarray(w, np.float64), np.asarray(b, np.float64))
                        for w, b in weights]
        self.card = card or {}

    @classmethod
    def from_torch(cls, net, card: dict | None = None) -> 'NumpyMcn':
        """Copy the weights of a torch MCN (:func:`make_mcn`)."""
        return cls([(lay.weight.detach().double().numpy(), lay.bias.detach().double().numpy())
                    for lay in net.layers], card)

    def forward_inputs(self, x: np.ndarray) -> np.ndarray:
        """Activations (..., 18) from normalized inputs (..., 18)."""
        h = np.asarray(x, np.float64)
        for w, b in self.weights[:-1]:
            h = np.tanh(h @ w.T + b)
        w, b = self.weights[-1]
        return 1.0 / (1.0 + np.exp(-(h @ w.T + b)))

    def __call__(self, angles_rad: np.ndarray, velocities_rad_s: np.ndarray,
                 torque_nm: np.ndarray, strength: float | np.ndarray) -> np.ndarray:
        return self.forward_inputs(mcn_inputs(angles_rad, velocities_rad_s, torque_nm,
                                              strength))


# ----------------------------------------------------------------------------- data
@dataclass(frozen=True)
class SampleConfig:
    """How training / held-out states are drawn.

    :param n_samples: number of states. :param seed: RNG seed.
    :param n_bodies: body sizes (evenly spaced over the paper's range, compiled once each).
    :param angle_noise_rad: std of Gaussian noise on the reference angles.
    :param velocity_noise_rad_s: std of the additive velocity noise (plus 10 % relative).
    :param torque_noise_nm_kg: std of additive torque noise, N*m/kg (plus 20 % relative).
    """

    n_samples: int = 40000
    seed: int = 0
    n_bodies: int = 5
    speed_range_mps: tuple[float, float] = SPEED_RANGE_MPS
    angle_noise_rad: float = 0.1
    velocity_noise_rad_s: float = 0.5
    torque_noise_nm_kg: float = 0.3


@dataclass
class McnDataset:
    """Sampled states with their torque maps. Shapes: N samples, 6 joints, n muscles.

    :param angles_rad, velocities_rad_s, torque_des_nm, torque_ref_nm: (N, 6); the reference
        moment x mass before noise is ``torque_ref_nm``.
    :param big_l: (N, 6, n) N*m per activation. :param b: (N, 6) N*m.
    :param mass_kg, strength: (N,) body mass and strength scale.
    """

    angles_rad: np.ndarray
    velocities_rad_s: np.ndarray
    torque_des_nm: np.ndarray
    torque_ref_nm: np.ndarray
    big_l: np.ndarray
    b: np.ndarray
    mass_kg: np.ndarray
    strength: np.ndarray

    def __len__(self) -> int:
        return len(self.mass_kg)

    def inputs(self) -> np.ndarray:
        """(N, 18) normalized network inputs."""
        return mcn_inputs(self.angles_rad, self.velocities_rad_s, self.torque_des_nm,
                          self.strength)


def moment_profiles(gait, n: int = 200) -> dict[str, np.ndarray]:
    """Right-leg reference moment curves of ``gait`` at ``n`` phases in [0, 1), N*m/kg.

    Keys hip, knee, ankle; the input of :func:`_reference_moments`.
    """
    p = gait.profiles(n + 1)
    return {k: p[f'{k}_moment_nm_kg'][:n] for k in ('hip', 'knee', 'ankle')}


def _reference_moments(prof: dict[str, np.ndarray], phase: float) -> np.ndarray:
    """Moments (6,) LEG_JOINTS order, flexion-positive N*m/kg, at gait ``phase``.

    :param prof: :func:`moment_profiles` of the gait (linear interpolation between its points).
    """
    n = len(prof['hip'])
    out = np.empty(6)
    for side, ph in ((0, phase + 0.5), (1, phase)):
        x = (ph % 1.0) * n
        i = int(x) % n
        f = x - int(x)
        for k, name in enumerate(('hip', 'knee', 'ankle')):
            v = prof[name]
            out[2 * k + side] = (1 - f) * v[i] + f * v[(i + 1) % n]
    return out


def body_sizes(n_bodies: int) -> list[tuple[float, float]]:
    """(height m, mass kg) of ``n_bodies`` evenly spaced from the smallest to the largest."""
    ts = [0.5] if n_bodies == 1 else list(np.linspace(0.0, 1.0, n_bodies))
    return [(MIN_HEIGHT_M + t * (MAX_HEIGHT_M - MIN_HEIGHT_M),
             MIN_MASS_KG + t * (MAX_MASS_KG - MIN_MASS_KG)) for t in ts]


def perturbed_state(rng: np.random.Generator, config: SampleConfig, gait,
                    prof: dict[str, np.ndarray], lo: np.ndarray, hi: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Draw one training state of the MCN around a reference gait (6 leg joints each).

    A uniform gait phase; the reference angles plus ``config.angle_noise_rad`` noise, clipped to
    ``lo``..``hi`` rad; the reference velocities scaled by 1 + N(0, 0.1) plus
    ``config.velocity_noise_rad_s`` noise; the reference moment at that phase (N*m/kg,
    ``prof`` from :func:`moment_profiles`) and the desired moment, scaled by 1 + N(0, 0.2) plus
    ``config.torque_noise_nm_kg`` noise. Returns (q rad, qd rad/s, m_ref, m_des N*m/kg).
    """
    phase = float(rng.uniform())
    q, qd = gait.joint_targets(phase)
    q = np.clip(q + rng.normal(0.0, config.angle_noise_rad, 6), lo, hi)
    qd = qd * (1.0 + 0.1 * rng.normal(size=6)) + rng.normal(
        0.0, config.velocity_noise_rad_s, 6)
    m_ref = _reference_moments(prof, phase)
    m_des = m_ref * (1.0 + 0.2 * rng.normal(size=6)) + rng.normal(
        0.0, config.torque_noise_nm_kg, 6)
    return q, qd, m_ref, m_des


def sample_dataset(config: SampleConfig, *,
                   progress: Callable[[str], None] | None = None) -> McnDataset:
    """Draw states around the reference gait and compute their torque maps with MuJoCo."""
    rng = np.random.default_rng(config.seed)
    library = ReferenceLibrary()
    bodies = [make_anthropometry(h, m) for h, m in body_sizes(config.n_bodies)]
    models = [MuscleModel(a) for a in bodies]
    lo = np.array([math.radians(JOINT_RANGE_DEG[joint_kind(j)][0]) for j in LEG_JOINTS])
    hi = np.array([math.radians(JOINT_RANGE_DEG[joint_kind(j)][1]) for j in LEG_JOINTS])
    n = config.n_samples
    nm = len(MUSCLE_NAMES)
    out = McnDataset(angles_rad=np.empty((n, 6)), velocities_rad_s=np.empty((n, 6)),
                     torque_des_nm=np.empty((n, 6)), torque_ref_nm=np.empty((n, 6)),
                     big_l=np.empty((n, 6, nm)), b=np.empty((n, 6)), mass_kg=np.empty(n),
                     strength=np.empty(n))
    gaits: dict[tuple[int, int], tuple[object, dict[str, np.ndarray]]] = {}
    t0 = time.monotonic()
    for i in range(n):
        k = int(rng.integers(len(models)))
        mm = models[k]
        speed = float(rng.uniform(*config.speed_range_mps))
        key = (k, int(round(speed * 100)))  # 1 cm/s speed grid keeps the gait cache small
        if key not in gaits:
            g = library.gait(key[1] / 100.0, mm.body.leg_length_m)
            gaits[key] = (g, moment_profiles(g))
        gait, prof = gaits[key]
        q, qd, m_ref, m_des = perturbed_state(rng, config, gait, prof, lo, hi)
        mass = mm.body.mass_kg
        out.angles_rad[i], out.velocities_rad_s[i] = q, qd
        out.torque_ref_nm[i], out.torque_des_nm[i] = m_ref * mass, m_des * mass
        out.big_l[i], out.b[i] = mm.torque_map(q, qd)
        out.mass_kg[i], out.strength[i] = mass, mm.strength_scale
        if progress and (i + 1) % 10000 == 0:
            progress(f'sampled {i + 1}/{n} states ({time.monotonic() - t0:.1f} s)')
    return out


def reference_cycle(speed_mps: float = 1.2, height_m: float = MEDIAN_HEIGHT_M,
                    mass_kg: float = MEDIAN_MASS_KG, n_points: int = 101) -> McnDataset:
    """Return one body's noise-free reference gait cycle (right heel strike at 0) as a dataset."""
    a = make_anthropometry(height_m, mass_kg)
    mm = MuscleModel(a)
    gait = ReferenceLibrary().gait(speed_mps, a.leg_length_m)
    prof = moment_profiles(gait)
    n, nm = n_points, len(MUSCLE_NAMES)
    out = McnDataset(angles_rad=np.empty((n, 6)), velocities_rad_s=np.empty((n, 6)),
                     torque_des_nm=np.empty((n, 6)), torque_ref_nm=np.empty((n, 6)),
                     big_l=np.empty((n, 6, nm)), b=np.empty((n, 6)),
                     mass_kg=np.full(n, mass_kg), strength=np.full(n, mm.strength_scale))
    for i, phase in enumerate(np.linspace(0.0, 1.0, n)):
        q, qd = gait.joint_targets(phase)
        out.angles_rad[i], out.velocities_rad_s[i] = q, qd
        out.torque_ref_nm[i] = out.torque_des_nm[i] = _reference_moments(prof, phase) * mass_kg
        out.big_l[i], out.b[i] = mm.torque_map(q, qd)
    return out


# ----------------------------------------------------------------------------- metrics
def achieved_torque(data: McnDataset, activation: np.ndarray) -> np.ndarray:
    """(N, 6) N*m: ``L a + b`` for activations (N, n)."""
    return np.einsum('njm,nm->nj', data.big_l, activation) + data.b


def mcn_loss(data: McnDataset, activation: np.ndarray, w_effort: float) -> float:
    """Return the training loss on a dataset (numpy, float64)."""
    err = (achieved_torque(data, activation) - data.torque_des_nm) / data.mass_kg[:, None]
    return float(np.mean((err ** 2).sum(1) + w_effort * (activation ** 2).sum(1)))


def optimal_activations(data: McnDataset, w_effort: float, limit: int | None = None
                        ) -> np.ndarray:
    """Per-sample exact minimizer of the MCN loss (bounded least squares, scipy).

    The best any network could do on these states; ``limit`` = first N samples only.
    """
    from scipy.optimize import lsq_linear
    n = len(data) if limit is None else min(limit, len(data))
    nm = data.big_l.shape[2]
    out = np.empty((n, nm))
    eye = math.sqrt(w_effort) * np.eye(nm)
    for i in range(n):
        m = data.mass_kg[i]
        a_mat = np.vstack([data.big_l[i] / m, eye])
        rhs = np.concatenate([(data.torque_des_nm[i] - data.b[i]) / m, np.zeros(nm)])
        out[i] = lsq_linear(a_mat, rhs, bounds=(0.0, 1.0), method='bvls').x
    return out


def tracking_metrics(data: McnDataset, activation: np.ndarray) -> dict:
    """Held-out tracking of the desired torques per joint (LEG_JOINTS names).

    Per joint: ``rms_error_nm``; ``rms_error_pct_of_ref_rms`` (RMS error / RMS of the
    noise-free reference moment x mass, %); ``desired_rms_nm``; ``achievable_fraction``
    (fraction of samples whose desired torque lies in that joint's achievable range at the
    state, activations in [0, 1]); ``rms_error_pct_of_range`` (RMS error / mean achievable
    range width, %); ``mean_activation`` overall.
    """
    tau = achieved_torque(data, activation)
    lo = data.b + np.minimum(data.big_l, 0.0).sum(-1)
    hi = data.b + np.maximum(data.big_l, 0.0).sum(-1)
    err = tau - data.torque_des_nm
    inside = (data.torque_des_nm >= lo) & (data.torque_des_nm <= hi)
    joints = {}
    for j, name in enumerate(LEG_JOINTS):
        rms = float(np.sqrt(np.mean(err[:, j] ** 2)))
        ref_rms = float(np.sqrt(np.mean(data.torque_ref_nm[:, j] ** 2)))
        joints[name] = {
            'rms_error_nm': rms,
            'rms_error_pct_of_ref_rms': 100.0 * rms / ref_rms if ref_rms > 0 else None,
            'desired_rms_nm': float(np.sqrt(np.mean(data.torque_des_nm[:, j] ** 2))),
            'reference_rms_nm': ref_rms,
            'achievable_fraction': float(inside[:, j].mean()),
            'rms_error_pct_of_range': 100.0 * rms / float(np.mean(hi[:, j] - lo[:, j])),
        }
    return {'joints': joints, 'n_samples': len(data),
            'rms_error_all_nm': float(np.sqrt(np.mean(err ** 2))),
            'mean_activation': float(np.mean(activation))}


# ----------------------------------------------------------------------------- training
@dataclass(frozen=True)
class TrainMcnConfig:
    """MCN training settings.

    :param samples: training states. :param heldout_samples: held-out states (other seed).
    :param steps: Adam steps. :param batch_size: minibatch. :param lr: Adam learning rate.
    :param w_effort: activation effort weight of the loss. :param seed: all seeds.
    :param log_every: progress line every N steps. :param command: recorded in the card.
    """

    samples: int = 80000
    heldout_samples: int = 5000
    steps: int = 20000
    batch_size: int = 1024
    lr: float = 2e-3
    w_effort: float = 1e-3
    seed: int = 0
    n_bodies: int = 5
    log_every: int = 1000
    optimal_check_samples: int = 500
    command: str = ''
    sample: SampleConfig = field(default_factory=SampleConfig)


def fit_mcn(net, train: McnDataset, held: McnDataset, config, history: list[dict], *,
            label: str, say: Callable[[str], None], t0: float,
            on_checkpoint: Callable[[int, object], None] | None = None,
            checkpoint_every: int = 0) -> None:
    """Fit the torch MCN ``net`` in place on ``train`` with the loss of :func:`mcn_loss`.

    Adam (``config.lr``, cosine schedule down to 5 %), ``config.steps`` minibatches of
    ``config.batch_size`` drawn with a generator seeded by ``config.seed``; ``config.w_effort``
    weighs the activation effort. Appends to ``history`` the held-out loss before training
    (step 0) and every ``config.log_every`` steps and at the end (with the batch loss), and
    says a progress line each time, prefixed by ``label`` (``t0``: monotonic start, s).
    ``on_checkpoint(step, net)`` is called every ``checkpoint_every`` steps before the last.
    """
    import torch
    opt = torch.optim.Adam(net.parameters(), lr=config.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=max(config.steps, 1),
                                                       eta_min=config.lr * 0.05)
    x = torch.tensor(train.inputs(), dtype=torch.float32)
    big_l = torch.tensor(train.big_l, dtype=torch.float32)
    b = torch.tensor(train.b, dtype=torch.float32)
    tau = torch.tensor(train.torque_des_nm, dtype=torch.float32)
    inv_m = torch.tensor(1.0 / train.mass_kg, dtype=torch.float32)[:, None]
    gen = torch.Generator().manual_seed(config.seed)
    np_net = NumpyMcn.from_torch(net)
    initial = mcn_loss(held, np_net.forward_inputs(held.inputs()), config.w_effort)
    say(f'{label}: initial held-out loss {initial:.5f}')
    history.append({'step': 0, 'heldout_loss': initial})
    for step in range(1, config.steps + 1):
        idx = torch.randint(0, len(train), (config.batch_size,), generator=gen)
        a = net(x[idx])
        err = (torch.einsum('njm,nm->nj', big_l[idx], a) + b[idx] - tau[idx]) * inv_m[idx]
        loss = ((err ** 2).sum(1) + config.w_effort * (a ** 2).sum(1)).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if step % config.log_every == 0 or step == config.steps:
            np_net = NumpyMcn.from_torch(net)
            held_loss = mcn_loss(held, np_net.forward_inputs(held.inputs()), config.w_effort)
            history.append({'step': step, 'train_batch_loss': loss.item(),
                            'heldout_loss': held_loss})
            say(f'{label}: step {step}/{config.steps} batch loss {loss.item():.5f} '
                f'held-out {held_loss:.5f} ({time.monotonic() - t0:.0f} s)')
        if on_checkpoint is not None and step % checkpoint_every == 0 and step < config.steps:
            on_checkpoint(step, net)


def train_mcn(config: TrainMcnConfig, *, progress: Callable[[str], None] | None = print
              ) -> tuple[NumpyMcn, dict]:
    """Train an MCN; returns the numpy network and its card (training record, results)."""
    import torch
    torch.set_num_threads(1)
    say = progress or (lambda _msg: None)
    t0 = time.monotonic()
    base = config.sample
    train_cfg = SampleConfig(**{**asdict(base), 'n_samples': config.samples,
                                'seed': config.seed, 'n_bodies': config.n_bodies})
    held_cfg = SampleConfig(**{**asdict(base), 'n_samples': config.heldout_samples,
                               'seed': config.seed + 100_003, 'n_bodies': config.n_bodies})
    say(f'train-mcn: sampling {config.samples} training + {config.heldout_samples} held-out '
        'states')
    train = sample_dataset(train_cfg, progress=say)
    held = sample_dataset(held_cfg, progress=say)
    t_data = time.monotonic() - t0
    net = make_mcn(config.seed)
    history: list[dict] = []
    fit_mcn(net, train, held, config, history, label='train-mcn', say=say, t0=t0)
    initial = history[0]['heldout_loss']
    np_net = NumpyMcn.from_torch(net)
    train_act = np_net.forward_inputs(train.inputs())
    held_act = np_net.forward_inputs(held.inputs())
    n_opt = min(config.optimal_check_samples, len(held))
    sub = subset(held, n_opt)
    opt_act = optimal_activations(sub, config.w_effort) if n_opt else np.zeros((0, 18))
    cycle = reference_cycle()
    card = {
        'training': {
            'command': config.command, 'samples': config.samples,
            'heldout_samples': config.heldout_samples, 'steps': config.steps,
            'batch_size': config.batch_size, 'lr': config.lr, 'w_effort': config.w_effort,
            'seed': config.seed, 'n_bodies': config.n_bodies,
            'sampling': {k: v for k, v in asdict(train_cfg).items()
                         if k not in ('n_samples', 'seed')},
            'data_s': round(t_data, 2), 'wall_s': round(time.monotonic() - t0, 2),
            'history': history, 'versions': environment_versions(),
        },
        'results': {
            'final_train_loss': mcn_loss(train, train_act, config.w_effort),
            'final_heldout_loss': mcn_loss(held, held_act, config.w_effort),
            'initial_heldout_loss': initial,
            'optimal_heldout_loss': (mcn_loss(sub, opt_act, config.w_effort)
                                     if n_opt else None),
            'mcn_loss_on_optimal_subset': (mcn_loss(sub, held_act[:n_opt], config.w_effort)
                                           if n_opt else None),
            'optimal_subset_samples': n_opt,
            'heldout_tracking': tracking_metrics(held, held_act),
            'heldout_tracking_optimal': (tracking_metrics(sub, opt_act) if n_opt else None),
            'reference_cycle_1p2_mps_median_body': tracking_metrics(
                cycle, np_net.forward_inputs(cycle.inputs())),
        },
    }
    np_net.card = card
    r = card['results']
    say(f'train-mcn: done in {card["training"]["wall_s"]:.0f} s; held-out loss '
        f'{r["final_heldout_loss"]:.5f} (optimum on {n_opt} states '
        f'{r["optimal_heldout_loss"] if n_opt else float("nan"):.5f}), RMS error '
        f'{r["heldout_tracking"]["rms_error_all_nm"]:.2f} N*m')
    return np_net, card


def subset(d: McnDataset, n: int) -> McnDataset:
    """Return the first ``n`` samples of a dataset."""
    return McnDataset(**{k: v[:n] for k, v in d.__dict__.items()})


# ----------------------------------------------------------------------------- files
def _muscle_record() -> dict:
    return {'muscle_names': list(MUSCLE_NAMES),
            'groups': {g: {'moment_arms_m': arms, 'fmax_n': f}
                       for g, (arms, f) in MUSCLE_GROUPS.items()},
            'reference_body': {'mass_kg': REFERENCE_MASS_KG, 'height_m': REFERENCE_HEIGHT_M},
            'operating_range': list(OPERATING_RANGE), 'vmax': DEFAULT_VMAX,
            'activation_time_constants_s': list(ACTIVATION_TIME_CONSTANTS_S)}


_CARD_CODE_KEYS = ('format_version', 'kind', 'architecture', 'input_names', 'input_scales',
                   'output_names', 'muscles', 'strength_scale')


def save_mcn(folder: str | os.PathLike, net: NumpyMcn, card: dict | None = None) -> Path:
    """Write ``model_card.json`` + ``weights.safetensors`` into ``folder`` (created).

    :param card: extra card fields (training record, results; default ``net.card``); the
        fields this code computes (format, inputs, outputs, muscles) are always its own.
    """
    tensors = {}
    for i, (w, b) in enumerate(net.weights):
        tensors[f'layers.{i}.weight'] = np.ascontiguousarray(w, np.float32)
        tensors[f'layers.{i}.bias'] = np.ascontiguousarray(b, np.float32)
    extra = {k: v for k, v in (card if card is not None else net.card).items()
             if k not in ('path',)}
    full = {
        'format_version': MCN_FORMAT_VERSION,
        'kind': 'exo_sim muscle coordination network (MCN): desired joint torques -> '
                'muscle activations',
        'architecture': {'layer_sizes': [int(net.weights[0][0].shape[1])]
                         + [int(w.shape[0]) for w, _ in net.weights],
                         'activation': 'tanh', 'output': 'sigmoid'},
        'input_names': list(INPUT_NAMES),
        'input_scales': _input_scales(),
        'strength_scale': '(mass_kg / 80) * (height_m / 1.80); torque input = '
                          'tau_nm / (torque_nm_per_strength * strength_scale)',
        'output_names': list(MUSCLE_NAMES),
        'muscles': _muscle_record(),
        **{k: v for k, v in extra.items() if k not in _CARD_CODE_KEYS},
    }
    return save_mlp_folder(folder, FOLDER_SPEC, full, tensors)


def load_mcn(folder: str | os.PathLike) -> NumpyMcn:
    """Load an MCN folder, validated against this code's inputs and muscle model.

    :raises McnFileError: (a :class:`~exo_controller.core.errors.ModelError`) folder or files
        missing, unreadable card, format/inputs/scales/muscles differ from the code, a bad
        ``architecture.layer_sizes``, missing or misshaped tensors, weights that do not match
        the card's digest, non-finite weights.
    :warns UnverifiedWeightsWarning: the card has no weights digest (loaded unchecked).
    """
    loaded = load_mlp_folder(folder, FOLDER_SPEC, check_card=_check_card,
                             check_tensors=_check_tensors)
    card = loaded.card
    weights = layer_stack(loaded.tensors, card['architecture']['layer_sizes'],
                          loaded.path / WEIGHTS_FILE, FOLDER_SPEC)
    card['path'] = str(loaded.path)
    return NumpyMcn(weights, card)


def _input_scales() -> dict:
    return {'angle_rad': ANGLE_SCALE_RAD, 'velocity_rad_s': VELOCITY_SCALE_RAD_S,
            'torque_nm_per_strength': TORQUE_SCALE_NM}


def _check_card(card: dict, card_path: Path) -> None:
    require_equal(card, card_path, {
        'format_version': MCN_FORMAT_VERSION, 'input_names': list(INPUT_NAMES),
        'output_names': list(MUSCLE_NAMES), 'muscles': json.loads(json.dumps(_muscle_record())),
        'input_scales': _input_scales()}, FOLDER_SPEC)
    sizes = card_value(card, card_path, 'architecture.layer_sizes', list, FOLDER_SPEC)
    if len(sizes) < 2 or not all(isinstance(n, int) and not isinstance(n, bool) and n > 0
                                 for n in sizes) \
            or sizes[0] != len(INPUT_NAMES) or sizes[-1] != len(MUSCLE_NAMES):
        raise McnFileError(str(card_path), 'card does not match the code',
                           'architecture.layer_sizes', f'positive integers from '
                           f'{len(INPUT_NAMES)} to {len(MUSCLE_NAMES)}', sizes)


def _check_tensors(tensors: dict[str, np.ndarray], card: dict, weights_path: Path) -> None:
    layer_stack(tensors, card['architecture']['layer_sizes'], weights_path, FOLDER_SPEC)


__all__ = ['McnDataset', 'McnFileError', 'NumpyMcn', 'SampleConfig', 'TrainMcnConfig',
           'achieved_torque', 'load_mcn', 'make_mcn', 'mcn_inputs', 'mcn_loss',
           'optimal_activations', 'reference_cycle', 'sample_dataset', 'save_mcn', 'subset',
           'tracking_metrics', 'train_mcn', 'MuscleOptions']
