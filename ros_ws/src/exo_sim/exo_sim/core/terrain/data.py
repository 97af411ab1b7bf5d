"""Simulated walks for the terrain selector: five slopes, random speeds, bodies and gait styles.

Every walk is one :class:`~exo_sim.core.walk.runner.SimRunner` trial (the ``exo-sim walk``
code) of the planar human on one slope, with the task drawn as the ECN training draws it
(:func:`exo_sim.core.ecn.dataset.draw_episode_specs`: speed ~ N(1.3, 0.35) clipped to
0.65-2.0 m/s, body size 53.6 kg / 1.55 m .. 97.1 kg / 1.94 m, actuation delay 0-0.15 s, hip
sensor offset -0.05..0.25 rad). Gait styles: the walks cycle through :data:`POLICY_NAMES`.
Every other walk has the terrain's own ECN in the loop (the real controller core, as
``exo-sim walk --ecn``; its delay input is the walk's actuation delay), the others walk with
zero exo torque, so the selector learns kinematics with and without assistance.

Splits: ``train`` and ``test`` walks come from different data seeds (different tasks, bodies,
simulator seeds); ``transition`` walks come in threes (level, ramp, level: same body, speed,
policy and ECN per slope) from their own seeds. The simulator's slope is fixed per walk, so a
level -> ramp -> level sequence is made by :func:`concatenate_at_strides`, which joins the
three walks at right-hip maximum flexion (a stride boundary of both).

Recorded per 100 Hz control step (what the controller sees before the step, JOINT_NAMES
order, flexion-positive): ``angle_rad`` (hips with the walk's sensor offset added, as the ECN
sees them), ``velocity_rad_s``, and ``bio_nm`` (the step's mean biological moment, N*m). A
fall ends the walk; the last 0.3 s before it are dropped.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
import json
import os
from pathlib import Path
import time
from typing import Callable

import numpy as np

from exo_controller.core.model_io import MODEL_NAMES
from exo_controller.core.terrain_selector import stride_table
from exo_sim.core.ecn.dataset import (draw_episode_specs, EpisodeSpec, HIP_OFFSET_RANGE_RAD,
                                      TERRAIN_SLOPES_DEG)
from exo_sim.core.errors import ConfigError
from exo_sim.core.sim.model_builder import EXO_JOINTS, LEG_JOINTS
from exo_sim.core.walk.runner import default_policy_dir, resolve_policy, SimRunner, WalkConfig

#: Terrain labels in class order (the model_io terrains).
TERRAINS: tuple[str, ...] = tuple(MODEL_NAMES)
#: Human policies the walks cycle through (folders under models/): the main one and three of
#: the gait-style pool of the ECN training.
POLICY_NAMES: tuple[str, ...] = ('human_policy', 'human_policy_pool/hcn10_avg_13862380',
                                 'human_policy_pool/hcn_8486736',
                                 'human_policy_pool/hcn4_7483216')
#: Samples dropped before a fall, s.
FALL_MARGIN_S = 0.3
_EXO_IN_LEG = [LEG_JOINTS.index(j) for j in EXO_JOINTS]


@dataclass(frozen=True)
class TerrainWalk:
    """One walk to simulate.

    :param terrain: a :data:`TERRAINS` label. :param split: train, test or transition.
    :param data_seed: seed of the task draw. :param index: walk number within its draw.
    :param episode: task, body, delay, simulator seed, duration.
    :param policy: human policy folder relative to models/.
    :param ecn: ECN name in the loop, or None (zero exo torque).
    :param sequence: transition sequence number (-1 otherwise); :param part: 0, 1, 2 in it.
    """

    terrain: str
    split: str
    data_seed: int
    index: int
    episode: EpisodeSpec
    policy: str
    ecn: str | None
    sequence: int = -1
    part: int = -1

    @property
    def name(self) -> str:
        """File stem: ``<split>_<terrain>_s<seed>_<index>`` (``_p<part>`` in a sequence)."""
        stem = f'{self.split}_{self.terrain}_s{self.data_seed}_{self.index:02d}'
        return stem + (f'_q{self.sequence:02d}_p{self.part}' if self.sequence >= 0 else '')


def terrain_walks(seeds: tuple[int, ...], split: str, walks_per_seed: int,
                  duration_s: float) -> list[TerrainWalk]:
    """List walks of every terrain for each data seed (task draws seeded ``1000 * seed + t``)."""
    walks = []
    for seed in seeds:
        for t_index, terrain in enumerate(TERRAINS):
            specs = draw_episode_specs(walks_per_seed, slope_deg=TERRAIN_SLOPES_DEG[terrain],
                                       duration_s=duration_s, seed=1000 * seed + t_index,
                                       hip_offset_range_rad=HIP_OFFSET_RANGE_RAD)
            for e, spec in enumerate(specs):
                walks.append(TerrainWalk(
                    terrain=terrain, split=split, data_seed=seed, index=e, episode=spec,
                    policy=POLICY_NAMES[(e + seed) % len(POLICY_NAMES)],
                    ecn=MODEL_NAMES[terrain] if e % 2 == 0 else None))
    return walks


def transition_walks(seed: int, per_ramp: int, duration_s: float) -> list[TerrainWalk]:
    """Level -> ramp -> level triples, ``per_ramp`` for each ramp terrain (matched ECNs)."""
    ramps = [t for t in TERRAINS if t != 'level']
    specs = draw_episode_specs(per_ramp * len(ramps), slope_deg=0.0, duration_s=duration_s,
                               seed=seed, hip_offset_range_rad=HIP_OFFSET_RANGE_RAD)
    walks = []
    for q, spec in enumerate(specs):
        ramp = ramps[q % len(ramps)]
        for part, terrain in enumerate(('level', ramp, 'level')):
            episode = replace(spec, slope_deg=TERRAIN_SLOPES_DEG[terrain])
            walks.append(TerrainWalk(terrain=terrain, split='transition', data_seed=seed,
                                     index=q, episode=episode,
                                     policy=POLICY_NAMES[q % len(POLICY_NAMES)],
                                     ecn=MODEL_NAMES[terrain], sequence=q, part=part))
    return walks


def _policy_folder(name: str) -> Path:
    base = default_policy_dir()
    if base is None:
        raise ConfigError('models/human_policy not found (set EXO_REPO_ROOT to the repository)')
    return base.parent / name


def simulate(walk: TerrainWalk) -> dict:
    """Walk once; return the arrays of the module docstring and the walk's settings."""
    from exo_controller.core.controller import ControllerConfig, EcnController, JointSample
    from exo_controller.core.model_io import load_model

    spec = walk.episode
    policy = resolve_policy(str(_policy_folder(walk.policy)))
    config = WalkConfig(speed_mps=spec.speed_mps, slope_deg=spec.slope_deg,
                        height_m=spec.height_m, mass_kg=spec.mass_kg,
                        actuation_delay_s=spec.delay_s, seed=spec.seed)
    runner = SimRunner(config, policy)
    ctrl = None
    if walk.ecn is not None:
        loaded = load_model(walk.ecn)
        ctrl = EcnController(loaded.numpy_net, ControllerConfig(
            delay_s=spec.delay_s, max_torque_nm=loaded.max_torque_nm))
    offset = np.array([spec.hip_angle_offset_rad] * 2 + [0.0, 0.0])
    n_steps = int(round(spec.duration_s / config.control_dt_s))
    angle, velocity, bio = [], [], []
    fell = False
    t0 = time.perf_counter()
    for _ in range(n_steps):
        q, qd = runner.joint_state()
        q_seen = q[_EXO_IN_LEG] + offset
        angle.append(q_seen)
        velocity.append(qd[_EXO_IN_LEG])
        if ctrl is not None:
            cmd = ctrl.step(JointSample(stamp_ns=int(round(runner.time_s * 1e9)),
                                        angle_rad=q_seen, velocity_rad_s=qd[_EXO_IN_LEG]))
            runner.set_exo_command(cmd.torque_nm)
        rec = runner.step()
        bio.append(rec.bio_nm[_EXO_IN_LEG])
        if rec.fell:
            fell = True
            break
    keep = len(angle) - (int(round(FALL_MARGIN_S / config.control_dt_s)) if fell else 0)
    keep = max(keep, 0)
    return {'angle_rad': np.array(angle[:keep]).reshape(-1, 4),
            'velocity_rad_s': np.array(velocity[:keep]).reshape(-1, 4),
            'bio_nm': np.array(bio[:keep]).reshape(-1, 4),
            'fell': fell, 'mass_kg': float(runner.body_mass_kg),
            'wall_s': round(time.perf_counter() - t0, 3)}


def save_walk(folder: Path, walk: TerrainWalk, data: dict) -> Path:
    """Write ``<folder>/<walk.name>.npz`` (arrays) with the walk's settings as JSON inside."""
    meta = {**asdict(walk), 'fell': data['fell'], 'mass_kg': data['mass_kg'],
            'wall_s': data['wall_s']}
    path = folder / f'{walk.name}.npz'
    tmp = folder / f'.{walk.name}.{os.getpid()}.tmp.npz'  # two writers never share a temporary
    np.savez_compressed(tmp, angle_rad=data['angle_rad'], velocity_rad_s=data['velocity_rad_s'],
                        bio_nm=data['bio_nm'], meta=np.array(json.dumps(meta)))
    tmp.replace(path)
    return path


def load_walk(path: str | Path) -> dict:
    """Read a walk file: arrays plus ``meta`` (the :class:`TerrainWalk` fields, fell, mass)."""
    with np.load(path) as f:
        return {'angle_rad': f['angle_rad'], 'velocity_rad_s': f['velocity_rad_s'],
                'bio_nm': f['bio_nm'], 'meta': json.loads(str(f['meta']))}


def _job(args: tuple[TerrainWalk, str]) -> str:
    walk, folder = args
    return str(save_walk(Path(folder), walk, simulate(walk)))


def generate(out_dir: str | Path, walks: list[TerrainWalk], *, workers: int = 1,
             progress: Callable[[str], None] | None = None) -> list[Path]:
    """Simulate ``walks`` into ``out_dir`` (one .npz each); walks already there are kept.

    An interrupted run resumes where it stopped: a finished walk's file is written atomically.
    """
    from exo_sim.core.scale.parallel import map_jobs
    folder = Path(out_dir)
    folder.mkdir(parents=True, exist_ok=True)
    todo = [w for w in walks if not (folder / f'{w.name}.npz').is_file()]
    done = [folder / f'{w.name}.npz' for w in walks if w not in todo]
    t0 = time.perf_counter()

    def report(i: int, path: str) -> None:
        done.append(Path(path))
        if progress is not None:
            progress(f'[{len(done)}/{len(walks)}] {Path(path).name} '
                     f'({time.perf_counter() - t0:.0f} s)')

    map_jobs(_job, [(w, str(folder)) for w in todo], workers=workers, on_result=report)
    return sorted(done)


def concatenate_at_strides(parts: list[dict], *, skip_strides: int = 1
                           ) -> tuple[dict, list[int]] | None:
    """Join walks at right-hip maximum flexion: a level -> ramp -> level sequence.

    From each part the samples from its ``skip_strides``-th stride end to its last stride end
    are kept (the start transient is dropped), so every seam lies at a stride boundary of both
    walks.

    :returns: (arrays angle_rad, velocity_rad_s, bio_nm, terrain per sample (list of labels)),
        and the sample index where each later part starts; None when a part has too few
        strides.
    """
    pieces = []
    for part in parts:
        _, ends = stride_table(part['angle_rad'], part['velocity_rad_s'])
        if len(ends) < skip_strides + 2:
            return None
        lo, hi = ends[skip_strides], ends[-1]
        pieces.append((part, lo, hi))
    out = {k: np.concatenate([p[k][lo:hi] for p, lo, hi in pieces])
           for k in ('angle_rad', 'velocity_rad_s', 'bio_nm')}
    out['terrain'] = [p['meta']['terrain'] for p, lo, hi in pieces for _ in range(hi - lo)]
    starts = list(np.cumsum([hi - lo for _, lo, hi in pieces])[:-1])
    return out, [int(s) for s in starts]


#: Data seeds of the default set: training, held-back test, transition sequences.
TRAIN_SEEDS: tuple[int, ...] = (0, 1, 2)
TEST_SEEDS: tuple[int, ...] = (10,)
TRANSITION_SEED = 20


def default_walks(*, walks_per_seed: int = 5, test_walks_per_seed: int = 3,
                  duration_s: float = 15.0, transitions_per_ramp: int = 2,
                  transition_part_s: float = 10.0) -> list[TerrainWalk]:
    """List the walks of ``exo-sim train-terrain`` (train, test and transition splits).

    Defaults: 3 training seeds x 5 terrains x 5 walks and 1 test seed x 5 terrains x 3 walks,
    15 s each, and 2 level -> ramp -> level triples of 10 s walks per ramp terrain: 114 walks,
    1590 simulated seconds (about 5 min of one free core at ~6x real time; much longer on a
    loaded machine).
    """
    return (terrain_walks(TRAIN_SEEDS, 'train', walks_per_seed, duration_s)
            + terrain_walks(TEST_SEEDS, 'test', test_walks_per_seed, duration_s)
            + transition_walks(TRANSITION_SEED, transitions_per_ramp, transition_part_s))


def write_sequences(data_dir: str | Path) -> list[Path]:
    """Join each complete transition triple (:func:`concatenate_at_strides`) into one file.

    Writes ``<data_dir>/sequences/sequence_q<NN>.npz``: ``angle_rad``, ``velocity_rad_s``,
    ``bio_nm`` (N, 4), ``terrain`` (N,) label per sample, ``starts`` (2,) sample index of the
    ramp and of the second level part, and ``meta`` (JSON: ramp, speed, mass, body, policy,
    walk names). Triples with a fall too early or a missing part are left out.
    """
    folder = Path(data_dir)
    by_sequence: dict[int, list[dict]] = {}
    for path in sorted(folder.glob('transition_*.npz')):
        walk = load_walk(path)
        walk['meta']['file'] = path.name
        by_sequence.setdefault(walk['meta']['sequence'], []).append(walk)
    out_dir = folder / 'sequences'
    out_dir.mkdir(exist_ok=True)
    written = []
    for q, parts in sorted(by_sequence.items()):
        parts = sorted(parts, key=lambda w: w['meta']['part'])
        if [p['meta']['part'] for p in parts] != [0, 1, 2]:
            continue
        joined = concatenate_at_strides(parts)
        if joined is None:
            continue
        data, starts = joined
        ramp = parts[1]['meta']
        meta = {'sequence': q, 'ramp': ramp['terrain'],
                'slope_deg': ramp['episode']['slope_deg'],
                'speed_mps': ramp['episode']['speed_mps'], 'mass_kg': ramp['mass_kg'],
                'height_m': ramp['episode']['height_m'], 'policy': ramp['policy'],
                'walks': [p['meta']['file'] for p in parts]}
        path = out_dir / f'sequence_q{q:02d}.npz'
        np.savez_compressed(path, angle_rad=data['angle_rad'],
                            velocity_rad_s=data['velocity_rad_s'], bio_nm=data['bio_nm'],
                            terrain=np.array(data['terrain']), starts=np.array(starts),
                            meta=np.array(json.dumps(meta)))
        written.append(path)
    return written
