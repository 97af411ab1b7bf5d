"""In-simulation effect of the ECNs: walks with vs without each terrain's ECN.

For every terrain and speed one walk without and one with ``<models>/ecn_<terrain>`` (median
body, 25 ms actuation delay, seed 0, speed loop on: the ``exo-sim walk`` defaults; the human
the ECN was trained with unless one policy is given), each written
as ``<out>/<terrain>/<speed>/{none,ecn}/`` (:mod:`exo_sim.core.walk.files`). Per joint (hip,
knee; both legs), after the first second: RMS and peak biological moment (N*m), positive
biological joint work (J per leg: sum of max(tau_bio * omega, 0) * 10 ms), the exo RMS torque;
and the gait change between the two walks (RMS of the hip / knee angle difference, deg, over
the samples both walked). The statistics are computed from the written timeseries, so a table
rebuilt from kept walks (``reuse``) is the same. A kept walk is reused only when its
``summary.json`` records the same walk: duration, speed, slope, actuation delay, foot, the
human policy's and the ECN's weights (sha256); any other kept walk is walked again.
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np

#: Slope of each terrain's ECN, deg.
TERRAINS = {'level': 0.0, 'incline_5': 5.0, 'incline_10': 10.0, 'decline_5': -5.0,
            'decline_10': -10.0}
WARMUP_S = 1.0
DT_S = 0.01
ACTUATION_DELAY_S = 0.025
#: A field a kept summary lacks (never equal to a value expected of it).
_MISSING = object()


def joint_stats(ts: dict[str, np.ndarray], joint: str) -> dict[str, float]:
    """RMS / peak bio moment (N*m), positive bio work per leg (J), exo RMS of 'hip' or 'knee'."""
    keep = ts['time_s'] > WARMUP_S
    bio = np.stack([ts[f'{joint}_{s}_bio_nm'][keep] for s in 'lr'])
    vel = np.stack([ts[f'{joint}_{s}_velocity_rad_s'][keep] for s in 'lr'])
    exo = np.stack([ts[f'{joint}_{s}_exo_nm'][keep] for s in 'lr'])
    power = bio * vel
    return {'bio_rms_nm': float(np.sqrt(np.mean(bio ** 2))),
            'bio_peak_nm': float(np.max(np.abs(bio))),
            'bio_positive_work_j': float(np.mean(np.sum(np.maximum(power, 0.0), axis=1)) * DT_S),
            'exo_rms_nm': float(np.sqrt(np.mean(exo ** 2)))}


def angle_difference_deg(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> float:
    """RMS hip/knee angle difference (deg) over the samples both walks have."""
    n = min(len(a['time_s']), len(b['time_s']))
    cols = [f'{j}_{s}_angle_rad' for j in ('hip', 'knee') for s in 'lr']
    diff = np.stack([a[c][:n] - b[c][:n] for c in cols])
    return float(np.degrees(np.sqrt(np.mean(diff ** 2))))


def table_row(terrain: str, speed_mps: float, duration_s: float, s0: dict, t0: dict, s1: dict,
              t1: dict) -> dict:
    """One row from the summaries and timeseries of the walk without (0) and with (1) the ECN."""
    row = {'terrain': terrain, 'slope_deg': TERRAINS[terrain], 'speed_mps': speed_mps,
           'duration_s': duration_s, 'policy': s0.get('policy'),
           'walked_s': {'none': s0['time_walked_s'], 'ecn': s1['time_walked_s']},
           'fell': {'none': s0['fell'], 'ecn': s1['fell']},
           'angle_rms_difference_deg': round(angle_difference_deg(t0, t1), 3)}
    for joint in ('hip', 'knee'):
        a, b = joint_stats(t0, joint), joint_stats(t1, joint)
        row[joint] = {'none': {k: round(v, 3) for k, v in a.items()},
                      'ecn': {k: round(v, 3) for k, v in b.items()},
                      'bio_rms_change_pct': round(
                          100 * (b['bio_rms_nm'] / a['bio_rms_nm'] - 1), 1),
                      'bio_peak_change_pct': round(
                          100 * (b['bio_peak_nm'] / a['bio_peak_nm'] - 1), 1),
                      'bio_positive_work_change_pct': round(
                          100 * (b['bio_positive_work_j'] / a['bio_positive_work_j'] - 1), 1)
                      if a['bio_positive_work_j'] > 0 else None}
    return row


def training_policy_dir(training: dict) -> str:
    """Return the folder of the human policy an ECN card's ``training`` names ('' = none named).

    A relative ``models/...`` path that is not found from the working directory is looked up
    in the repository (:func:`~exo_sim.core.walk.runner.default_policy_dir`).

    :raises ConfigError: the folder's weights are not the ones the ECN was trained with.
    """
    from exo_controller.core.mlp_folder import file_sha256
    from exo_sim.core.errors import ConfigError
    from exo_sim.core.walk.runner import default_policy_dir
    named = training.get('human_policy') or {}
    path = named.get('path') or ''
    if not path:
        return ''
    folder = Path(path)
    if not folder.is_dir() and not folder.is_absolute() and folder.parts[0] == 'models':
        folder = default_policy_dir(str(Path(*folder.parts[1:]))) or folder
    want = named.get('sha256_policy_safetensors')
    weights = folder / 'policy.safetensors'
    got = file_sha256(weights) if want and weights.is_file() else want
    if got != want:
        raise ConfigError(f'{folder}: not the human policy the ECN was trained with (sha256 '
                          f'{got[:12]}, the card names {want[:12]})')
    return str(folder)


def kept_walk_matches(summary: dict, expected: dict) -> bool:
    """Return whether a kept walk's ``summary.json`` records the walk ``expected`` describes.

    :param expected: ``duration_s``, ``commanded_speed_mps``, ``slope_deg``,
        ``actuation_delay_s``, ``policy_weights_sha256``, ``ecn_weights_sha256`` (None = no
        ECN) and ``foot`` (None = the policy's, not compared). A summary written before these
        were recorded does not match.
    """
    ecn = summary.get('ecn')
    recorded = {k: summary.get(k, _MISSING) for k in expected}
    recorded['ecn_weights_sha256'] = ecn.get('weights_sha256', _MISSING) if ecn else None
    return all(recorded[k] == v for k, v in expected.items()
               if not (k == 'foot' and v is None))


def walk_pair_files(out: Path, models: Path, terrain: str, speed_mps: float, duration_s: float,
                    policy, *, reuse: bool = False) -> tuple[dict, dict, dict, dict]:
    """Walk (or, with ``reuse``, read the kept walk) without and with the terrain's ECN.

    Both walks use the foot model the ECN was trained with (its card's ``training.foot``;
    none recorded = the policy's) and, with ``policy`` None, the human it was trained with
    (its card's ``training.human_policy.path``; none recorded = the committed one): an ECN
    belongs to the human policy it was trained with (docs/ecn_training.md). With ``reuse`` a
    kept walk is read only if it is the same walk (:func:`kept_walk_matches`).

    :param policy: the human policy (``exo_sim.core.walk.runner.resolve_policy``) of both
        walks, or None (the ECN's own).

    :returns: (summary, timeseries) without the ECN, then with it.
    :raises ExoControllerError: the terrain's ECN cannot be loaded.
    """
    import json
    from exo_controller.core.model_io import load_model
    from exo_sim.core.walk.files import read_timeseries, write_walk_files
    from exo_sim.core.walk.runner import resolve_policy, WalkConfig
    from exo_sim.core.walk.walk import run_walk
    ecn_dir = str(models / f'ecn_{terrain}')
    card = load_model(ecn_dir).card
    training = card.get('training') or {}
    foot = training.get('foot')
    if policy is None:
        policy = resolve_policy(training_policy_dir(training))
    expected = {'duration_s': duration_s, 'commanded_speed_mps': speed_mps,
                'slope_deg': TERRAINS[terrain], 'actuation_delay_s': ACTUATION_DELAY_S,
                'foot': foot, 'policy_weights_sha256': (
                    policy.card.get('weights_sha256') if policy is not None else None)}
    found = []
    for ecn in (None, ecn_dir):
        folder = out / terrain / f'{speed_mps:g}' / ('ecn' if ecn else 'none')
        kept = folder / 'summary.json'
        want = dict(expected, ecn_weights_sha256=card.get('weights_sha256') if ecn else None)
        if not (reuse and kept.is_file() and kept_walk_matches(json.loads(kept.read_text()),
                                                               want)):
            config = WalkConfig(speed_mps=speed_mps, slope_deg=TERRAINS[terrain],
                                actuation_delay_s=ACTUATION_DELAY_S, foot=foot)
            write_walk_files(folder, run_walk(config, duration_s, policy=policy, ecn=ecn))
        found += [json.loads(kept.read_text()), read_timeseries(folder / 'timeseries.csv')]
    return found[0], found[1], found[2], found[3]


def sim_table(out: str | Path, models: str | Path, terrains: list[str], speeds: list[float],
              duration_s: float, policy, *, reuse: bool = False,
              progress: Callable[[dict], None] | None = None) -> list[dict]:
    """Return one row per terrain x speed (walking each pair, see :func:`walk_pair_files`).

    :param policy: the human policy (``exo_sim.core.walk.runner.resolve_policy``) of every
        walk, or None (each ECN's own, :func:`walk_pair_files`).
    :param progress: called with each row as it is done.
    """
    rows = []
    for terrain in terrains:
        for speed in speeds:
            s0, t0, s1, t1 = walk_pair_files(Path(out), Path(models), terrain, speed, duration_s,
                                             policy, reuse=reuse)
            rows.append(table_row(terrain, speed, duration_s, s0, t0, s1, t1))
            if progress is not None:
                progress(rows[-1])
    return rows


def markdown(rows: list[dict]) -> str:
    """Markdown table: one line per terrain and speed."""
    head = ('| terrain | speed (m/s) | walked s (no exo / ECN) | hip RMS (N*m) | hip peak | '
            'hip W+ (J/leg) | knee RMS | knee peak | knee W+ | exo RMS hip / knee | '
            'angle diff (deg) |')
    lines = [head, '|' + '---|' * 11]

    def cell(r, j, k):
        a, b = r[j]['none'][k], r[j]['ecn'][k]
        return f'{a:.1f} -> {b:.1f} ({100 * (b / a - 1):+.0f} %)' if a else f'{a} -> {b}'

    for r in rows:
        w = r['walked_s']
        lines.append(
            f"| {r['terrain']} | {r['speed_mps']:g} | {w['none']:.1f} / {w['ecn']:.1f} | "
            f"{cell(r, 'hip', 'bio_rms_nm')} | {cell(r, 'hip', 'bio_peak_nm')} | "
            f"{cell(r, 'hip', 'bio_positive_work_j')} | {cell(r, 'knee', 'bio_rms_nm')} | "
            f"{cell(r, 'knee', 'bio_peak_nm')} | {cell(r, 'knee', 'bio_positive_work_j')} | "
            f"{r['hip']['ecn']['exo_rms_nm']:.1f} / {r['knee']['ecn']['exo_rms_nm']:.1f} | "
            f"{r['angle_rms_difference_deg']:.2f} |")
    return '\n'.join(lines) + '\n'


def write_cards(models: str | Path, doc: dict, command: str) -> list[str]:
    """Store each terrain's rows in ``models/ecn_<terrain>`` under ``metrics.in_simulation``.

    The card is saved again with its weights unchanged. :returns: the terrains written.
    :raises ModelError: a model folder is not valid (exo_controller.core.model_io).
    """
    from exo_controller.core.model_io import load_model, save_model
    terrains = sorted({r['terrain'] for r in doc['rows']})
    for terrain in terrains:
        folder = Path(models) / f'ecn_{terrain}'
        m = load_model(folder)
        metrics = dict(m.card.get('metrics', {}))
        rows = [r for r in doc['rows'] if r['terrain'] == terrain]
        metrics['in_simulation'] = {
            'command': command, 'policy': rows[0].get('policy') or doc['policy'],
            'duration_s': doc['duration_s'],
            'actuation_delay_s': doc['actuation_delay_s'],
            'rows': rows}
        save_model(folder, m.network, name=m.card['name'], terrain=m.card['terrain'],
                   training=m.card['training'], metrics=metrics,
                   max_torque_nm=m.card['max_torque_nm'],
                   default_delay_s=m.card['default_delay_s'],
                   description=m.card.get('description', ''))
    return terrains
