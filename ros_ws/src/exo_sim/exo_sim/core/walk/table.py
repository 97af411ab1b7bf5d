"""The walk table (``exo-sim walk-table``): every body x speed x slope, one row per walk.

Each walk is :func:`~exo_sim.core.walk.walk.run_walk` (planar human) or
:func:`~exo_sim.core.mcn.myoleg_walk.run_myoleg_walk` (``human`` 'myoleg'); the rows run in
worker processes or as Ray tasks through :func:`exo_sim.core.scale.parallel.map_jobs`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Callable

from exo_sim.core.hcn.policy import WalkPolicy
from exo_sim.core.walk.runner import WalkConfig
from exo_sim.core.walk.walk import run_walk


#: Bodies of the walk table: smallest, median, largest of the paper's range (height m, mass kg).
TABLE_BODIES = {'small': (1.55, 53.6), 'median': (1.745, 75.35), 'large': (1.94, 97.1)}
TABLE_SPEEDS_MPS = (0.65, 1.2, 2.0)
TABLE_SLOPES_DEG = (-10.0, -5.0, 0.0, 5.0, 10.0)


@dataclass(frozen=True)
class TableWalk:
    """One walk of the walk table.

    Body name, height m, mass kg, speed m/s, slope deg, simulated duration s, human policy
    (None = reference PD only; for 'myoleg' a MyoLeg policy, None = its controller alone),
    ECN model name or folder (None = exo off), human model ('planar' or 'myoleg': the MyoLeg
    human, its policy's residual on the reference-tracking controller, and the MCN folder
    ``mcn``, None = models/mcn_myoleg).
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
        s = run_myoleg_walk(cfg, walk.duration_s, mcn=mcn, ecn=walk.ecn,
                            policy=walk.policy).summary
        moments = s['moments']
        extra = {'human_model': HUMAN_MODEL,
                 'effort_activation_sq_mean': s['effort']['activation_sq_mean'],
                 'hip_r_bio_rms_nm': moments.get('hip_r', {}).get('bio_rms_nm'),
                 'knee_r_bio_rms_nm': moments.get('knee_r', {}).get('bio_rms_nm')}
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
    (:func:`~exo_sim.core.mcn.myoleg_walk.run_myoleg_walk` with ``policy`` a MyoLeg policy or
    None, MCN folder ``mcn``); its rows add ``human_model``, ``effort_activation_sq_mean``
    and the right hip's and knee's biological moment RMS (``hip_r_bio_rms_nm``,
    ``knee_r_bio_rms_nm``, N*m, over the walk's kept steps).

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
