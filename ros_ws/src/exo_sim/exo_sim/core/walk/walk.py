"""One headless walk (``exo-sim walk``): SimRunner + optional in-process ECN -> summary dict.

The ECN is the real controller core (exo_controller.core.controller.EcnController, message
mode), fed with the simulated hip/knee angles and velocities every 10 ms (stamps = sim time);
its command goes through the simulator's actuation delay line before it is applied.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
import time
from typing import Callable

import numpy as np

from exo_sim.core.sim.model_builder import EXO_JOINTS, LEG_JOINTS
from exo_sim.core.hcn.policy import WalkPolicy
from exo_sim.core.walk.runner import SimRunner, StepRecord, WalkConfig
from exo_sim.core.walk.summary import build_summary

_EXO_IN_LEG = [LEG_JOINTS.index(j) for j in EXO_JOINTS]


@dataclass
class WalkResult:
    """Summary dict and the step records of a walk."""

    summary: dict
    records: list[StepRecord]


def make_ecn_controller(model: str):
    """Build an EcnController of a saved ECN (name under models/ or folder); also the model."""
    from exo_controller.core.controller import ControllerConfig, EcnController
    from exo_controller.core.model_io import load_model

    loaded = load_model(model)
    ctrl = EcnController(loaded.numpy_net, ControllerConfig(
        delay_s=float(loaded.card.get('default_delay_s', 0.025)),
        max_torque_nm=loaded.max_torque_nm))
    return ctrl, loaded


def drive_walk(runner: SimRunner, duration_s: float, *, ecn: str | None = None,
               progress: Callable[[float, float], None] | None = None
               ) -> tuple[list[StepRecord], float, dict | None]:
    """Step ``runner`` for ``duration_s`` simulated seconds or until a fall.

    With ``ecn`` (model name or folder) the real controller core runs in message mode on the
    runner's sensed hip/knee angles and velocities every control step and its command goes to
    the runner (through the actuation delay). Used by :func:`run_walk` and the muscle walk.
    :returns: (step records, wall time s, {'name', 'path'} of the ECN or None).
    """
    ctrl = None
    ecn_info = None
    if ecn is not None:
        from exo_controller.core.controller import JointSample
        ctrl, loaded = make_ecn_controller(ecn)
        ecn_info = {'name': loaded.name, 'path': str(loaded.path)}
    n_steps = int(round(duration_s / runner.config.control_dt_s))
    records: list[StepRecord] = []
    t0 = time.perf_counter()
    for k in range(n_steps):
        if ctrl is not None:
            q, qd = runner.joint_state()
            stamp_ns = int(round(runner.time_s * 1e9))
            cmd = ctrl.step(JointSample(stamp_ns=stamp_ns, angle_rad=q[_EXO_IN_LEG],
                                        velocity_rad_s=qd[_EXO_IN_LEG]))
            runner.set_exo_command(cmd.torque_nm)
        rec = runner.step()
        records.append(rec)
        if progress is not None and k % 100 == 99:
            progress(rec.time_s, duration_s)
        if rec.fell:
            break
    return records, time.perf_counter() - t0, ecn_info


def run_walk(config: WalkConfig, duration_s: float, *, policy: WalkPolicy | None,
             ecn: str | None = None,
             progress: Callable[[float, float], None] | None = None) -> WalkResult:
    """Walk for ``duration_s`` simulated seconds or until the human falls.

    :param ecn: ECN model name or folder; None = exo torque zero.
    :param progress: called as progress(time_s, duration_s) about once per simulated second.
    """
    runner = SimRunner(config, policy)
    records, wall, ecn_info = drive_walk(runner, duration_s, ecn=ecn, progress=progress)
    summary = walk_summary(runner, records, wall, duration_s=duration_s, policy=policy,
                           ecn_info=ecn_info)
    return WalkResult(summary=summary, records=records)


def walk_summary(runner: SimRunner, records: list[StepRecord], wall_s: float, *,
                 duration_s: float, policy: WalkPolicy | None, ecn_info: dict | None,
                 extra: dict | None = None) -> dict:
    """``summary.json`` of a walk driven by :func:`drive_walk` (settings from the runner).

    :param extra: more top-level fields (e.g. the muscle walk's model settings).
    """
    config = runner.config
    gait = runner.command_gait
    inputs = [r.speed_input_mps for r in records]
    return build_summary(
        records, commanded_speed_mps=config.speed_mps, slope_deg=config.slope_deg,
        body_mass_kg=round(runner.body_mass_kg, 3), body_height_m=config.height_m,
        wall_time_s=wall_s, reference=gait,
        extra={'duration_s': duration_s, 'actuation_delay_s': config.actuation_delay_s,
               'seed': config.seed, 'control_rate_hz': 1.0 / config.control_dt_s,
               'physics_dt_s': config.physics_dt_s, 'ecn': ecn_info,
               'speed_regulation': config.speed_regulation,
               'speed_input_mean_mps': (round(float(np.mean(inputs)), 4) if inputs
                                        else config.speed_mps),
               'policy': (policy.card.get('path') if policy is not None else None),
               # the torque-driven planar human; a muscle model's extra overrides these
               'human_model': 'planar', 'muscle_count': 0,
               'effort': {'activation_sq_mean': None},
               **(extra or {}),
               'stride_period_reference_s': round(gait.stride_period_s, 4),
               'wall_time_s': round(wall_s, 3)})


def records_arrays(records: list[StepRecord]) -> dict[str, np.ndarray]:
    """Stack records into arrays (for files and tests)."""
    return {
        'time_s': np.array([r.time_s for r in records]),
        'angle_rad': np.array([r.angle_rad for r in records]),
        'velocity_rad_s': np.array([r.velocity_rad_s for r in records]),
        'bio_nm': np.array([r.bio_nm for r in records]),
        'total_nm': np.array([r.total_nm for r in records]),
        'exo_nm': np.array([r.exo_nm for r in records]),
        'grf_n': np.array([r.grf_n for r in records]),
    }


#: Bodies of the walk table: smallest, median, largest of the paper's range (height m, mass kg).
TABLE_BODIES = {'small': (1.55, 53.6), 'median': (1.745, 75.35), 'large': (1.94, 97.1)}
TABLE_SPEEDS_MPS = (0.65, 1.2, 2.0)
TABLE_SLOPES_DEG = (-10.0, -5.0, 0.0, 5.0, 10.0)


@dataclass(frozen=True)
class TableWalk:
    """One walk of the walk table.

    Body name, height m, mass kg, speed m/s, slope deg, simulated duration s, human policy
    (None = reference PD only), ECN model name or folder (None = exo off), human model
    ('planar' or 'myoleg': the MyoLeg human with its reference-tracking controller and the
    MCN folder ``mcn``, None = models/mcn_myoleg; ``policy`` is not used there).
    """

    body: str
    height_m: float
    mass_kg: float
    speed_mps: float
    slope_deg: float
    duration_s: float
    policy: WalkPolicy | None
    ecn: str | None = None
    speed_regulation: bool = True
    human: str = 'planar'
    mcn: str | None = None


def table_walks(duration_s: float, *, policy: WalkPolicy | None, ecn: str | None = None,
                speeds=TABLE_SPEEDS_MPS, slopes=TABLE_SLOPES_DEG, bodies=None,
                speed_regulation: bool = True, human: str = 'planar',
                mcn: str | None = None) -> list[TableWalk]:
    """Return the walks of the table in row order: bodies, then speeds, then slopes."""
    return [TableWalk(body=body, height_m=height, mass_kg=mass, speed_mps=speed,
                      slope_deg=slope, duration_s=duration_s, policy=policy, ecn=ecn,
                      speed_regulation=speed_regulation, human=human, mcn=mcn)
            for body, (height, mass) in (bodies or TABLE_BODIES).items()
            for speed in speeds for slope in slopes]


def walk_table_row(walk: TableWalk) -> dict:
    """Walk one table entry (seed 0, deterministic); its row (keys: :func:`run_walk_table`)."""
    cfg = WalkConfig(speed_mps=walk.speed_mps, slope_deg=walk.slope_deg,
                     height_m=walk.height_m, mass_kg=walk.mass_kg,
                     speed_regulation=walk.speed_regulation)
    extra = {}
    if walk.human == 'myoleg':
        from exo_sim.core.mcn.myoleg_mcn import default_myoleg_mcn_dir, load_myoleg_mcn
        from exo_sim.core.mcn.myoleg_walk import HUMAN_MODEL, run_myoleg_walk
        mcn = load_myoleg_mcn(walk.mcn or default_myoleg_mcn_dir())
        s = run_myoleg_walk(cfg, walk.duration_s, mcn=mcn, ecn=walk.ecn).summary
        extra = {'human_model': HUMAN_MODEL,
                 'effort_activation_sq_mean': s['effort']['activation_sq_mean']}
    else:
        s = run_walk(cfg, walk.duration_s, policy=walk.policy, ecn=walk.ecn).summary
    return {**extra, 'body': walk.body, 'height_m': walk.height_m, 'mass_kg': walk.mass_kg,
            'speed_mps': walk.speed_mps, 'slope_deg': walk.slope_deg, 'fell': s['fell'],
            'time_walked_s': s['time_walked_s'],
            'mean_speed_mps': s['mean_speed_mps'],
            'speed_error_fraction': s.get('speed_error_fraction'),
            'speed_input_mean_mps': s['speed_input_mean_mps'],
            'real_time_factor': s['real_time_factor'],
            'pelvis_assist_force_max_n': s['pelvis_assist_force_max_n'],
            'hip_r_moment_r': s['reference_correlation'].get('hip_r'),
            'knee_r_moment_r': s['reference_correlation'].get('knee_r'),
            'hip_r_angle_r': s['reference_correlation'].get('hip_r_angle'),
            'knee_r_angle_r': s['reference_correlation'].get('knee_r_angle')}


def run_walk_table(duration_s: float, *, policy: WalkPolicy | None, ecn: str | None = None,
                   speeds=TABLE_SPEEDS_MPS, slopes=TABLE_SLOPES_DEG, bodies=None,
                   speed_regulation: bool = True,
                   progress: Callable[[str], None] | None = None, workers: int = 1,
                   ray_address: str | None = None, human: str = 'planar',
                   mcn: str | None = None) -> list[dict]:
    """Walk every (body, speed, slope) of the 45-walk target table; one row dict per walk.

    ``speed_regulation``: see :class:`~exo_sim.core.walk.runner.WalkConfig`. The walks run in
    ``workers`` processes, or as Ray tasks with ``ray_address``
    (:func:`exo_sim.core.scale.parallel.map_jobs`); the rows come back in table order and are the
    same whatever runs them, except ``real_time_factor`` (wall time). ``progress`` gets one
    line per walk as it finishes. An ECN folder given by a relative path is resolved here, so
    that workers elsewhere find it. ``human`` 'myoleg' walks the MyoLeg human
    (:func:`~exo_sim.core.mcn.myoleg_walk.run_myoleg_walk`, MCN folder ``mcn``); its rows
    add ``human_model`` and ``effort_activation_sq_mean``.

    Row keys: body, height_m, mass_kg, speed_mps, slope_deg, fell, time_walked_s,
    mean_speed_mps, speed_error_fraction, real_time_factor, hip_r / knee_r moment and angle
    correlations with the reference.
    """
    from exo_sim.core.scale.parallel import map_jobs
    if ecn is not None and Path(ecn).is_dir():
        ecn = str(Path(ecn).resolve())
    walks = table_walks(duration_s, policy=policy, ecn=ecn, speeds=speeds, slopes=slopes,
                        bodies=bodies, speed_regulation=speed_regulation, human=human,
                        mcn=str(Path(mcn).resolve()) if mcn else None)

    def report(_index: int, row: dict) -> None:
        if progress is not None:
            progress(f"{row['body']} {row['speed_mps']} m/s {row['slope_deg']:+.0f} deg: walked "
                     f"{row['time_walked_s']:.1f} s, fell={row['fell']}, mean speed "
                     f"{row['mean_speed_mps']:.2f} m/s")

    return map_jobs(walk_table_row, walks, workers=workers, ray_address=ray_address,
                    on_result=report)


#: A walk tracks its command when the mean speed is within this fraction of it.
SPEED_TOLERANCE_FRACTION = 0.10


def tracks_speed(row: dict) -> bool:
    """Tell whether a walk-table row kept its mean speed within the tolerance of the command."""
    error = row.get('speed_error_fraction')
    return error is not None and abs(error) <= SPEED_TOLERANCE_FRACTION


def walk_table_markdown(rows: list[dict], duration_s: float) -> str:
    """Markdown table: one line per body and speed, one column per slope (time walked, speed)."""
    slopes = sorted({r['slope_deg'] for r in rows})
    head = '| body | speed (m/s) | ' + ' | '.join(f'{s:+.0f} deg' for s in slopes) + ' |'
    lines = [head, '|' + '---|' * (2 + len(slopes))]
    keys = []
    for r in rows:
        if (r['body'], r['speed_mps']) not in keys:
            keys.append((r['body'], r['speed_mps']))
    for body, speed in keys:
        cells = []
        for s in slopes:
            r = next(x for x in rows if x['body'] == body and x['speed_mps'] == speed
                     and x['slope_deg'] == s)
            ok = not r['fell'] and r['time_walked_s'] >= duration_s - 1e-6
            cells.append(f"{'ok' if ok else 'fell'} {r['time_walked_s']:.1f} s, "
                         f"{r['mean_speed_mps']:.2f} m/s")
        lines.append(f'| {body} | {speed} | ' + ' | '.join(cells) + ' |')
    completed = [r for r in rows
                 if not r['fell'] and r['time_walked_s'] >= duration_s - 1e-6]
    n_speed = sum(1 for r in completed if tracks_speed(r))
    lines.append('')
    lines.append(f'{len(completed)} of {len(rows)} walks reached {duration_s:g} s without '
                 f'falling, {n_speed} of them within 10 % of the commanded speed; cells: '
                 'outcome, time walked, mean speed.')
    return '\n'.join(lines) + '\n'
