"""Walk summary (``summary.json`` of ``exo-sim walk``) from a list of step records.

Fields (contract): fell, time_walked_s, commanded_speed_mps, mean_speed_mps, slope_deg,
body_mass_kg, body_height_m, pelvis_assist_force_max_n, real_time_factor, moments
(per joint hip_l, hip_r, knee_l, knee_r: bio_rms_nm, bio_peak_nm, exo_rms_nm), profiles
(phase-normalized means over strides, 51 points 0..100 % of the right-leg gait cycle: angles
rad, biological moments N*m/kg, flexion-positive), plus strides, reference_correlation
(Pearson r of the right hip/knee biological moment profile against the Schwartz 2008 reference
moments at the commanded speed), speed_error_fraction and grf_peak_bw (the largest normal
ground force under either foot, control-step means, in body weights: adults load a leg with
about 1.1-1.3 at loading response).

Statistics skip the first ``WARMUP_S`` seconds (start transient) when the walk is longer than
twice that. Strides: right heel strikes = rising edges of the right normal force above
20 N after at least 0.1 s of swing; strides of 0.4-2.5 s are kept. Without two heel strikes the
reference phase clock segments the cycles instead (``profile_source`` says which).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from exo_sim.core.sim.model_builder import GRAVITY_MPS2, LEG_JOINTS
from exo_sim.core.sim.reference import ReferenceGait
from exo_sim.core.walk.runner import StepRecord

WARMUP_S = 1.0
N_PROFILE_POINTS = 51
SUMMARY_JOINTS = {'hip_l': 'hip_flexion_l', 'hip_r': 'hip_flexion_r',
                  'knee_l': 'knee_flexion_l', 'knee_r': 'knee_flexion_r'}
CONTACT_N = 20.0


def _rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(x ** 2))) if x.size else 0.0


def heel_strikes(time_s: np.ndarray, grf_n: np.ndarray, min_swing_s: float = 0.1) -> np.ndarray:
    """Find heel strikes: indices of rising edges of a force after >= min_swing_s unloaded."""
    loaded = grf_n > CONTACT_N
    out = []
    last_unloaded_start = None
    for i in range(1, len(loaded)):
        if not loaded[i] and loaded[i - 1]:
            last_unloaded_start = time_s[i]
        if loaded[i] and not loaded[i - 1] and last_unloaded_start is not None \
                and time_s[i] - last_unloaded_start >= min_swing_s:
            out.append(i)
    return np.array(out, dtype=int)


def _resample(x: np.ndarray, start: int, end: int) -> np.ndarray:
    seg = x[start:end + 1]
    src = np.linspace(0.0, 1.0, len(seg))
    dst = np.linspace(0.0, 1.0, N_PROFILE_POINTS)
    return np.stack([np.interp(dst, src, seg[:, j]) for j in range(seg.shape[1])], axis=1)


def stride_bounds(time_s: np.ndarray, grf_r: np.ndarray, phase: np.ndarray
                  ) -> tuple[list[tuple[int, int]], str]:
    """(start, end) index pairs of whole strides and the method used ('grf' or 'phase_clock')."""
    hs = heel_strikes(time_s, grf_r)
    pairs = [(a, b) for a, b in zip(hs[:-1], hs[1:]) if 0.4 <= time_s[b] - time_s[a] <= 2.5]
    if pairs:
        return pairs, 'grf'
    cycle = np.floor(phase).astype(int)
    starts = np.flatnonzero(np.diff(cycle) > 0) + 1
    return [(a, b) for a, b in zip(starts[:-1], starts[1:])], 'phase_clock'


def build_summary(records: Sequence[StepRecord], *, commanded_speed_mps: float,
                  slope_deg: float, body_mass_kg: float, body_height_m: float,
                  wall_time_s: float, reference: ReferenceGait | None = None,
                  extra: dict | None = None) -> dict:
    """Summary dict of one walk (see module docstring). ``records`` may be empty (fell at once)."""
    n = len(records)
    fell = bool(n and records[-1].fell)
    time_walked = records[-1].time_s if n else 0.0
    summary: dict = {
        'fell': fell, 'time_walked_s': round(float(time_walked), 3),
        'commanded_speed_mps': commanded_speed_mps, 'mean_speed_mps': 0.0,
        'slope_deg': slope_deg, 'body_mass_kg': body_mass_kg, 'body_height_m': body_height_m,
        'pelvis_assist_force_max_n': 0.0, 'grf_peak_bw': 0.0,
        'real_time_factor': round(time_walked / wall_time_s, 2) if wall_time_s > 0 else None,
        'moments': {k: {'bio_rms_nm': 0.0, 'bio_peak_nm': 0.0, 'exo_rms_nm': 0.0}
                    for k in SUMMARY_JOINTS},
        'strides': 0, 'profile_source': None, 'profiles': {}, 'reference_correlation': {},
        'units': {'angles': 'rad, flexion-positive', 'moments': 'N*m (profiles: N*m/kg), '
                  'flexion-positive', 'speed': 'm/s'},
    }
    if extra:
        summary.update(extra)
    if n == 0:
        return summary
    t = np.array([r.time_s for r in records])
    keep = t > WARMUP_S if time_walked > 2 * WARMUP_S else np.ones(n, bool)
    x = np.array([r.pelvis_x_m for r in records])
    idx = np.flatnonzero(keep)
    span = t[idx[-1]] - t[idx[0]]
    summary['mean_speed_mps'] = round(float((x[idx[-1]] - x[idx[0]]) / span), 4) if span > 0 \
        else 0.0
    summary['speed_error_fraction'] = round(
        abs(summary['mean_speed_mps'] - commanded_speed_mps) / commanded_speed_mps, 4)
    summary['pelvis_assist_force_max_n'] = float(max(r.assist_force_n for r in records))
    grf = np.array([r.grf_n for r in records])
    summary['grf_peak_bw'] = round(float(np.max(grf[keep])) / (body_mass_kg * GRAVITY_MPS2), 3)
    bio = np.array([r.bio_nm for r in records])
    exo = np.array([r.exo_nm for r in records])
    ang = np.array([r.angle_rad for r in records])
    for k, joint in SUMMARY_JOINTS.items():
        j = LEG_JOINTS.index(joint)
        e = list(SUMMARY_JOINTS).index(k)
        summary['moments'][k] = {'bio_rms_nm': round(_rms(bio[keep, j]), 3),
                                 'bio_peak_nm': round(float(np.max(np.abs(bio[keep, j]))), 3),
                                 'exo_rms_nm': round(_rms(exo[keep, e]), 3)}
    grf_r = grf[:, 1]
    phase = np.array([r.phase for r in records])
    pairs, source = stride_bounds(t, grf_r, phase)
    pairs = [(a, b) for a, b in pairs if keep[a]]
    summary['strides'] = len(pairs)
    summary['profile_source'] = source
    if not pairs:
        return summary
    prof = {'phase_pct': np.linspace(0, 100, N_PROFILE_POINTS).tolist()}
    bio_kg = bio / body_mass_kg
    for k, joint in SUMMARY_JOINTS.items():
        j = LEG_JOINTS.index(joint)
        a_mean = np.mean([_resample(ang[:, [j]], a, b)[:, 0] for a, b in pairs], axis=0)
        m_mean = np.mean([_resample(bio_kg[:, [j]], a, b)[:, 0] for a, b in pairs], axis=0)
        prof[f'{k}_angle_rad'] = np.round(a_mean, 5).tolist()
        prof[f'{k}_bio_moment_nm_kg'] = np.round(m_mean, 5).tolist()
    summary['profiles'] = prof
    if reference is not None:
        ref = reference.profiles(N_PROFILE_POINTS)
        for k, key in (('hip_r', 'hip_moment_nm_kg'), ('knee_r', 'knee_moment_nm_kg')):
            sim = np.array(prof[f'{k}_bio_moment_nm_kg'])
            if np.std(sim) > 0 and np.std(ref[key]) > 0:
                summary['reference_correlation'][k] = round(
                    float(np.corrcoef(sim, ref[key])[0, 1]), 3)
        for k, key in (('hip_r', 'hip_angle_rad'), ('knee_r', 'knee_angle_rad')):
            sim = np.array(prof[f'{k}_angle_rad'])
            if np.std(sim) > 0:
                summary['reference_correlation'][f'{k}_angle'] = round(
                    float(np.corrcoef(sim, ref[key])[0, 1]), 3)
    return summary
