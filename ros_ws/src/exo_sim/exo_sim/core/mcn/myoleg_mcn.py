"""MCN of the MyoLeg human: desired leg torques (+ state) -> activations of its 80 muscles.

The same method as the planar tier's MCN (:mod:`exo_sim.core.mcn.network`, after Lee 2019):
the network's inputs are the six leg joint angles (rad), velocities (rad/s, / 5) and desired
biological torques (N*m, / (100 x ``strength_scale``)), LEG_JOINTS order, flexion positive
(:func:`~exo_sim.core.mcn.network.mcn_inputs`); hidden 128-128 tanh; 80 sigmoid outputs in the
model's muscle order. It is trained through MuJoCo's exact affine map of the MyoLeg muscles at
each sampled state, ``tau = L(q, qd) a + b(q, qd)`` (:meth:`MyoLegModel.muscle_map`: muscle
gain and passive force from MuJoCo's Hill curves, moment arms from its tendon paths, projected
on the six leg joints through the knee couplings), with the loss

    mean( sum_joints ((L a + b - tau_des) / M)^2 + w_effort sum_muscles a^2 )

``a`` is the muscles' activation state; the model is built with MuJoCo's activation dynamics
on (``dyntype muscle``), so in the loop the activation lags the excitation, and the walk
(:mod:`exo_sim.core.mcn.myoleg_walk`) drives the excitation that moves it to the MCN's output
where it can. Because the MyoLeg body is scaled uniformly, every body's map is
``strength_scale`` times the nominal one (:mod:`exo_sim.core.sim.myoleg`), so the states are
sampled on the median body and the held-out check adds the smallest and the largest body.

States: the Schwartz 2008 reference gait of :mod:`exo_sim.core.sim.reference` (speed uniform
0.65-2.0 m/s, phase uniform) plus noise (angles + N(0, 0.1 rad), clipped to the MyoLeg joint
ranges; velocities x (1 + N(0, 0.1)) + N(0, 0.5 rad/s)); desired torques = reference moments
x (1 + N(0, 0.2)) + N(0, 0.3 N*m/kg), x body mass (the planar MCN's sampling).

Files: ``models/mcn_myoleg/`` = ``model_card.json`` + ``weights.safetensors`` through
:mod:`exo_controller.core.mlp_folder`; the loader checks the muscle names and inputs against
the code.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
import os
from pathlib import Path
import time
from typing import Callable

import mujoco
import numpy as np

from exo_controller.core.mlp_folder import card_value, environment_versions, layer_stack, \
    load_mlp_folder, MlpFolderSpec, require_equal, save_mlp_folder
from exo_sim.core.errors import McnFileError
from exo_sim.core.mcn.network import _reference_moments, fit_mcn, INPUT_NAMES, McnDataset, \
    mcn_loss, moment_profiles, NumpyMcn, optimal_activations, perturbed_state, SampleConfig, \
    subset, tracking_metrics
from exo_sim.core.sim.anthropometry import MAX_HEIGHT_M, MAX_MASS_KG, MEDIAN_HEIGHT_M, \
    MEDIAN_MASS_KG, MIN_HEIGHT_M, MIN_MASS_KG
from exo_sim.core.sim.model_builder import LEG_JOINTS
from exo_sim.core.sim.myoleg import CONTRACT_TO_MODEL, MYO_MODEL, MyoLegModel, MyoLegOptions
from exo_sim.core.sim.reference import ReferenceLibrary

CARD_FILE = 'model_card.json'
WEIGHTS_FILE = 'weights.safetensors'
FORMAT_VERSION = 1
HIDDEN_SIZES = (128, 128)
FOLDER_SPEC = MlpFolderSpec(kind='MyoLeg MCN', card_file=CARD_FILE, weights_file=WEIGHTS_FILE,
                            error=McnFileError)
#: bodies of the held-out check (height m, mass kg): smallest, median, largest
CHECK_BODIES = {'small': (MIN_HEIGHT_M, MIN_MASS_KG), 'median': (MEDIAN_HEIGHT_M, MEDIAN_MASS_KG),
                'large': (MAX_HEIGHT_M, MAX_MASS_KG)}


def joint_limits_rad(mm: MyoLegModel) -> tuple[np.ndarray, np.ndarray]:
    """(6,) lower and upper joint limits of the leg joints, rad, LEG_JOINTS order."""
    m = mm.model
    rng = np.array([m.jnt_range[m.joint(CONTRACT_TO_MODEL[j]).id] for j in LEG_JOINTS])
    return rng[:, 0], rng[:, 1]


def sample_myoleg_dataset(config: SampleConfig, mm: MyoLegModel, *,
                          progress: Callable[[str], None] | None = None) -> McnDataset:
    """Draw states around the reference gait on one body and compute MuJoCo's map at each."""
    rng = np.random.default_rng(config.seed)
    library = ReferenceLibrary()
    lo, hi = joint_limits_rad(mm)
    leg_m = 0.530 * mm.options.height_m  # Winter's hip-to-sole fraction, as anthropometry
    n, nm = config.n_samples, mm.n_muscles
    mass = mm.mass_kg
    out = McnDataset(angles_rad=np.empty((n, 6)), velocities_rad_s=np.empty((n, 6)),
                     torque_des_nm=np.empty((n, 6)), torque_ref_nm=np.empty((n, 6)),
                     big_l=np.empty((n, 6, nm)), b=np.empty((n, 6)), mass_kg=np.full(n, mass),
                     strength=np.full(n, mm.strength))
    d = mujoco.MjData(mm.model)
    gaits: dict[int, tuple[object, dict[str, np.ndarray]]] = {}
    t0 = time.monotonic()
    for i in range(n):
        speed = float(rng.uniform(*config.speed_range_mps))
        key = int(round(speed * 100))  # 1 cm/s speed grid keeps the gait cache small
        if key not in gaits:
            g = library.gait(key / 100.0, leg_m)
            gaits[key] = (g, moment_profiles(g))
        gait, prof = gaits[key]
        q, qd, m_ref, m_des = perturbed_state(rng, config, gait, prof, lo, hi)
        out.angles_rad[i], out.velocities_rad_s[i] = q, qd
        out.torque_ref_nm[i], out.torque_des_nm[i] = m_ref * mass, m_des * mass
        out.big_l[i], out.b[i] = mm.torque_map(q, qd, d)
        if progress and (i + 1) % 10000 == 0:
            progress(f'sampled {i + 1}/{n} states ({time.monotonic() - t0:.1f} s)')
    return out


def reference_cycle(mm: MyoLegModel, speed_mps: float = 1.2, n_points: int = 101
                    ) -> McnDataset:
    """One noise-free reference gait cycle of the body of ``mm`` as a dataset."""
    lo, hi = joint_limits_rad(mm)
    gait = ReferenceLibrary().gait(speed_mps, 0.530 * mm.options.height_m)
    prof = moment_profiles(gait)
    n, nm, mass = n_points, mm.n_muscles, mm.mass_kg
    out = McnDataset(angles_rad=np.empty((n, 6)), velocities_rad_s=np.empty((n, 6)),
                     torque_des_nm=np.empty((n, 6)), torque_ref_nm=np.empty((n, 6)),
                     big_l=np.empty((n, 6, nm)), b=np.empty((n, 6)), mass_kg=np.full(n, mass),
                     strength=np.full(n, mm.strength))
    d = mujoco.MjData(mm.model)
    for i, phase in enumerate(np.linspace(0.0, 1.0, n)):
        q, qd = gait.joint_targets(phase)
        q = np.clip(q, lo, hi)
        out.angles_rad[i], out.velocities_rad_s[i] = q, qd
        out.torque_ref_nm[i] = out.torque_des_nm[i] = _reference_moments(prof, phase) * mass
        out.big_l[i], out.b[i] = mm.torque_map(q, qd, d)
    return out


# ----------------------------------------------------------------------------- network
def make_myoleg_mcn(n_muscles: int, seed: int = 0):
    """Fresh torch MLP 18 -> 128 -> 128 -> n_muscles (tanh, sigmoid), seeded."""
    import torch

    class _MyoLegMcn(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            sizes = (len(INPUT_NAMES),) + HIDDEN_SIZES + (n_muscles,)
            self.layers = torch.nn.ModuleList(
                torch.nn.Linear(sizes[i], sizes[i + 1]) for i in range(len(sizes) - 1))

        def forward(self, x):
            for layer in self.layers[:-1]:
                x = torch.tanh(layer(x))
            return torch.sigmoid(self.layers[-1](x))

    torch.manual_seed(seed)
    return _MyoLegMcn()


@dataclass(frozen=True)
class TrainMyoLegMcnConfig:
    """Training settings (as the planar MCN's :class:`~exo_sim.core.mcn.network.TrainMcnConfig`).

    :param checkpoint: folder written every ``checkpoint_every`` steps (None = none).
    """

    samples: int = 60000
    heldout_samples: int = 3000
    steps: int = 20000
    batch_size: int = 1024
    lr: float = 2e-3
    w_effort: float = 1e-3
    seed: int = 0
    log_every: int = 1000
    optimal_check_samples: int = 200
    command: str = ''
    checkpoint: str | None = None
    checkpoint_every: int = 2000
    sample: SampleConfig = field(default_factory=SampleConfig)


def _heldout_by_body(net: NumpyMcn, config: TrainMyoLegMcnConfig, say) -> dict:
    """Held-out tracking on the smallest, median and largest bodies (another seed each)."""
    out = {}
    for i, (name, (h, m)) in enumerate(CHECK_BODIES.items()):
        mm = MyoLegModel(MyoLegOptions(height_m=h, mass_kg=m))
        cfg = replace(config.sample, n_samples=max(config.heldout_samples // 3, 1),
                      seed=config.seed + 200_003 + i)
        data = sample_myoleg_dataset(cfg, mm)
        act = net.forward_inputs(data.inputs())
        out[name] = {'height_m': h, 'mass_kg': m, 'strength_scale': mm.strength,
                     'loss': mcn_loss(data, act, config.w_effort),
                     'tracking': tracking_metrics(data, act)}
        say(f'train-mcn-myoleg: {name} body held-out RMS error '
            f"{out[name]['tracking']['rms_error_all_nm']:.2f} N*m")
    return out


def train_myoleg_mcn(config: TrainMyoLegMcnConfig, *,
                     progress: Callable[[str], None] | None = print
                     ) -> tuple[NumpyMcn, dict]:
    """Train the MyoLeg MCN on the median body; returns the numpy network and its card."""
    import torch
    torch.set_num_threads(1)
    say = progress or (lambda _msg: None)
    t0 = time.monotonic()
    mm = MyoLegModel(MyoLegOptions())
    names = list(mm.muscle_names)
    train_cfg = replace(config.sample, n_samples=config.samples, seed=config.seed)
    held_cfg = replace(config.sample, n_samples=config.heldout_samples,
                       seed=config.seed + 100_003)
    say(f'train-mcn-myoleg: sampling {config.samples} training + {config.heldout_samples} '
        f'held-out states, {mm.n_muscles} muscles')
    train = sample_myoleg_dataset(train_cfg, mm, progress=say)
    held = sample_myoleg_dataset(held_cfg, mm, progress=say)
    t_data = time.monotonic() - t0
    say(f'train-mcn-myoleg: data in {t_data:.0f} s')
    net = make_myoleg_mcn(mm.n_muscles, config.seed)
    history: list[dict] = []
    record = {'command': config.command, 'model': MYO_MODEL, 'samples': config.samples,
              'heldout_samples': config.heldout_samples, 'steps': config.steps,
              'batch_size': config.batch_size, 'lr': config.lr, 'w_effort': config.w_effort,
              'seed': config.seed, 'body': {'height_m': mm.options.height_m,
                                            'mass_kg': mm.mass_kg},
              'activation_dynamics': mm.options.activation_dynamics,
              'sampling': {k: v for k, v in asdict(train_cfg).items()
                           if k not in ('n_samples', 'seed', 'n_bodies')},
              'data_s': round(t_data, 2), 'history': history,
              'versions': environment_versions()}

    def checkpoint(step: int, net) -> None:
        save_myoleg_mcn(config.checkpoint, NumpyMcn.from_torch(net), names, {
            'training': {**record, 'checkpoint_step': step}})

    fit_mcn(net, train, held, config, history, label='train-mcn-myoleg', say=say, t0=t0,
            on_checkpoint=checkpoint if config.checkpoint else None,
            checkpoint_every=config.checkpoint_every)
    initial = history[0]['heldout_loss']
    np_net = NumpyMcn.from_torch(net)
    held_act = np_net.forward_inputs(held.inputs())
    n_opt = min(config.optimal_check_samples, len(held))
    sub = subset(held, n_opt)
    say(f'train-mcn-myoleg: exact per-state optimum on {n_opt} held-out states')
    opt_act = optimal_activations(sub, config.w_effort) if n_opt else None
    cycle = reference_cycle(mm)
    record['wall_s'] = round(time.monotonic() - t0, 2)
    card = {
        'output_names': names,
        'training': record,
        'results': {
            'final_train_loss': mcn_loss(train, np_net.forward_inputs(train.inputs()),
                                         config.w_effort),
            'final_heldout_loss': mcn_loss(held, held_act, config.w_effort),
            'initial_heldout_loss': initial,
            'optimal_heldout_loss': (mcn_loss(sub, opt_act, config.w_effort)
                                     if n_opt else None),
            'mcn_loss_on_optimal_subset': (mcn_loss(sub, held_act[:n_opt], config.w_effort)
                                           if n_opt else None),
            'optimal_subset_samples': n_opt,
            'heldout_tracking': tracking_metrics(held, held_act),
            'heldout_tracking_optimal': tracking_metrics(sub, opt_act) if n_opt else None,
            'heldout_by_body': _heldout_by_body(np_net, config, say),
            'reference_cycle_1p2_mps_median_body': tracking_metrics(
                cycle, np_net.forward_inputs(cycle.inputs())),
        },
    }
    np_net.card = card
    r = card['results']
    say(f'train-mcn-myoleg: done in {time.monotonic() - t0:.0f} s; held-out loss '
        f"{r['final_heldout_loss']:.5f}, RMS error "
        f"{r['heldout_tracking']['rms_error_all_nm']:.2f} N*m")
    return np_net, card


# ----------------------------------------------------------------------------- files
def _input_scales() -> dict:
    from exo_sim.core.mcn.network import _input_scales as planar_scales
    return planar_scales()


_CODE_KEYS = ('format_version', 'input_names', 'output_names', 'architecture', 'input_scales')


def save_myoleg_mcn(folder: str | os.PathLike, net: NumpyMcn, muscle_names: list[str],
                    card: dict | None = None) -> Path:
    """Write ``model_card.json`` + ``weights.safetensors`` into ``folder`` (created)."""
    tensors = {}
    for i, (w, b) in enumerate(net.weights):
        tensors[f'layers.{i}.weight'] = np.ascontiguousarray(w, np.float32)
        tensors[f'layers.{i}.bias'] = np.ascontiguousarray(b, np.float32)
    extra = {k: v for k, v in (card if card is not None else net.card).items() if k != 'path'}
    full = {
        'format_version': FORMAT_VERSION,
        'kind': 'exo_sim MyoLeg muscle coordination network: desired leg torques -> '
                'activations of the myo-sim myolegs muscles',
        'human_model': 'myoleg', 'myo_model': MYO_MODEL,
        'architecture': {'layer_sizes': [int(net.weights[0][0].shape[1])]
                         + [int(w.shape[0]) for w, _ in net.weights],
                         'activation': 'tanh', 'output': 'sigmoid'},
        'input_names': list(INPUT_NAMES), 'input_scales': _input_scales(),
        'strength_scale': '(mass_kg / M0) * (height_m / H0) of exo_sim.core.sim.myoleg; '
                          'torque input = tau_nm / (torque_nm_per_strength * strength_scale)',
        'output_names': list(muscle_names),
        **{k: v for k, v in extra.items() if k not in _CODE_KEYS},
    }
    return save_mlp_folder(folder, FOLDER_SPEC, full, tensors)


def default_myoleg_mcn_dir() -> Path:
    """models/mcn_myoleg of the repository (EXO_REPO_ROOT or above this file), else ./models."""
    roots = [Path(os.environ['EXO_REPO_ROOT'])] if os.environ.get('EXO_REPO_ROOT') else []
    roots += list(Path(__file__).resolve().parents)
    for root in roots:
        if (root / 'models' / 'mcn_myoleg' / CARD_FILE).is_file():
            return root / 'models' / 'mcn_myoleg'
    return Path('models') / 'mcn_myoleg'


def load_myoleg_mcn(folder: str | os.PathLike, muscle_names: tuple[str, ...] | None = None
                    ) -> NumpyMcn:
    """Load a MyoLeg MCN folder, checked against the code's inputs and the model's muscles.

    :param muscle_names: the model's muscle order (default: the median body's).
    :raises McnFileError: missing files, a card or tensors that do not match.
    """
    names = list(muscle_names if muscle_names is not None
                 else MyoLegModel(MyoLegOptions()).muscle_names)

    def check_card(card: dict, card_path: Path) -> None:
        require_equal(card, card_path, {
            'format_version': FORMAT_VERSION, 'input_names': list(INPUT_NAMES),
            'output_names': names, 'input_scales': _input_scales()}, FOLDER_SPEC)
        sizes = card_value(card, card_path, 'architecture.layer_sizes', list, FOLDER_SPEC)
        if len(sizes) < 2 or sizes[0] != len(INPUT_NAMES) or sizes[-1] != len(names):
            raise McnFileError(str(card_path), 'card does not match the code',
                               'architecture.layer_sizes',
                               f'from {len(INPUT_NAMES)} to {len(names)}', sizes)

    loaded = load_mlp_folder(folder, FOLDER_SPEC, check_card=check_card,
                             check_tensors=lambda t, c, p: layer_stack(
                                 t, c['architecture']['layer_sizes'], p, FOLDER_SPEC))
    card = loaded.card
    weights = layer_stack(loaded.tensors, card['architecture']['layer_sizes'],
                          loaded.path / WEIGHTS_FILE, FOLDER_SPEC)
    card['path'] = str(loaded.path)
    return NumpyMcn(weights, card)


def main(argv: list[str] | None = None) -> int:
    """``python -m exo_sim.core.mcn.myoleg_mcn --out models/mcn_myoleg [--steps N ...]``."""
    import argparse
    import shlex
    import sys
    p = argparse.ArgumentParser(prog='python -m exo_sim.core.mcn.myoleg_mcn',
                                description='train the MyoLeg MCN')
    p.add_argument('--out', required=True, help='model folder (models/mcn_myoleg)')
    p.add_argument('--samples', type=int, default=60000)
    p.add_argument('--heldout', type=int, default=3000)
    p.add_argument('--steps', type=int, default=20000)
    p.add_argument('--seed', type=int, default=0)
    p.add_argument('--checkpoint', default=None, help='checkpoint folder (every 2000 steps)')
    args = p.parse_args(argv)
    command = 'python -m exo_sim.core.mcn.myoleg_mcn ' + shlex.join(
        sys.argv[1:] if argv is None else argv)
    net, card = train_myoleg_mcn(TrainMyoLegMcnConfig(
        samples=args.samples, heldout_samples=args.heldout, steps=args.steps, seed=args.seed,
        command=command, checkpoint=args.checkpoint), progress=lambda s: print(s, flush=True))
    save_myoleg_mcn(args.out, net, card['output_names'], card)
    print(f'train-mcn-myoleg: wrote {args.out}', flush=True)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())


__all__ = ['CHECK_BODIES', 'TrainMyoLegMcnConfig', 'default_myoleg_mcn_dir',
           'joint_limits_rad', 'load_myoleg_mcn', 'make_myoleg_mcn', 'reference_cycle',
           'sample_myoleg_dataset', 'save_myoleg_mcn', 'train_myoleg_mcn']
