"""ECN training data: the human policy walks with the current ECN in the loop (paper Eq. 2).

One *episode* is ``duration_s`` of simulated walking on one terrain with one commanded speed,
one body size and one actuation delay (drawn by :func:`draw_episode_specs`). The human policy
gives PD targets, the ECN (if any) commands the exo torque through the real controller core
(``EcnController``, message mode, the same path as ``exo-sim walk --ecn``), and the simulator
delays it by the episode's actuation delay. A fall ends a *segment*; the runner restarts at
the reference pose and the episode goes on until ``duration_s`` of simulated time is used.

Recorded per 100 Hz control step ``k`` (decision time ``t_k = k * 10 ms``):

- the ECN input: :func:`exo_controller.core.features.build_feature_windows` of the hip/knee
  angles (rad) and velocities (rad/s) sampled at ``t_k`` (JOINT_NAMES order, which equals
  ``EXO_JOINTS`` and the first four ``LEG_JOINTS``), last 4 samples, and the delay parameter =
  the episode's actuation delay (s);
- the target ``tau_d`` (N*m, (4,), flexion-positive): the biological moment after assistance
  at the time the command issued at ``t_k`` acts, ``t_k + d`` with ``d`` the realised actuation
  delay (rounded up to the 2 ms physics step). Step record ``j`` holds the mean over
  ``[t_j, t_j + 10 ms]``, so ``tau_d[k]`` is the bio series linearly interpolated at the
  fractional record index ``k + d / 10 ms``. The delay input therefore means "how far ahead the
  command acts": the network learns the moment ``d`` seconds after its newest input.

Dropped: the first 3 steps of a segment (no full history), its first ``warmup_s`` (start
transient of the reference-state initialization), the last ``fall_margin_s`` before a fall,
and steps whose target time lies past the end of the segment.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from exo_controller.core.controller import ControllerConfig, EcnController, JointSample
from exo_controller.core.features import (DEFAULT_DELAY_S, FEATURE_LAYOUT, HISTORY_LEN,
                                          JOINT_NAMES, build_feature_windows)
from exo_sim.core.sim.delay import effective_delay_s
from exo_sim.core.hcn.env import body_from_size
from exo_sim.core.errors import ConfigError
from exo_sim.core.sim.model_builder import EXO_JOINTS, LEG_JOINTS
from exo_sim.core.hcn.policy import WalkPolicy
from exo_sim.core.sim.reference import GaitStyle, GaitStyleRanges
from exo_sim.core.walk.runner import SimRunner, WalkConfig

#: Slope of each trained terrain, deg (incline positive); keys are the model_io terrains.
TERRAIN_SLOPES_DEG: dict[str, float] = {
    'level': 0.0, 'incline_5': 5.0, 'incline_10': 10.0, 'decline_5': -5.0,
    'decline_10': -10.0}
#: Commanded speed distribution (paper: 0.65-2.0 m/s, normal): mean, sd, clip range, m/s.
SPEED_MEAN_MPS = 1.3
SPEED_SD_MPS = 0.35
SPEED_RANGE_MPS = (0.65, 2.0)
#: Actuation delay range drawn per episode, s; every 4th episode uses the default 0.025 s.
DELAY_RANGE_S = (0.0, 0.15)
#: Hip angle sensor offset range drawn per episode, rad (both hips the same). The simulated hip
#: angle is the thigh relative to an upright trunk; a real hip exoskeleton (and the Schwartz and
#: GT24 data) measures thigh relative to the pelvis, which is tilted forward by ~0.1-0.25 rad.
HIP_OFFSET_RANGE_RAD = (-0.05, 0.25)
_EXO_IN_LEG = [LEG_JOINTS.index(j) for j in EXO_JOINTS]

#: The ECN used while collecting: (33,) features -> (4,) normalized torques (or None = zero).
EcnPolicy = Callable[[np.ndarray], np.ndarray]


@dataclass(frozen=True)
class EpisodeSpec:
    """One collection episode. Speed m/s, slope deg, height m, mass kg, delay s, duration s.

    ``style``: the variation of the reference gait the human follows (default none).
    ``foot``: the simulated foot model (``model_builder.FOOT_MODELS``); None = the policy's.
    """

    speed_mps: float
    slope_deg: float
    height_m: float
    mass_kg: float
    delay_s: float
    seed: int
    duration_s: float
    hip_angle_offset_rad: float = 0.0
    style: GaitStyle = GaitStyle()
    foot: str | None = None


def draw_episode_specs(n_episodes: int, *, slope_deg: float, duration_s: float,
                       seed: int,
                       hip_offset_range_rad: tuple[float, float] = (0.0, 0.0),
                       style_ranges: GaitStyleRanges | None = None,
                       foot: str | None = None) -> list[EpisodeSpec]:
    """Draw ``n_episodes`` tasks with a fixed seed (same seed, same list).

    Speed ~ Normal(1.3, 0.35) clipped to [0.65, 2.0] m/s; body size fraction uniform in [0, 1]
    (53.6 kg / 1.55 m .. 97.1 kg / 1.94 m, linear); delay uniform in [0, 0.15] s except every
    4th episode (0, 4, 8, ...) at the default 0.025 s; hip angle offset uniform in
    ``hip_offset_range_rad`` (rad, added to both hip angles the ECN sees); with
    ``style_ranges`` a gait style per episode (:meth:`GaitStyleRanges.draw`) from a generator
    of its own, so the other fields are those drawn without styles; ``foot`` for every
    episode (None = the policy's).
    """
    if n_episodes < 1 or duration_s <= 0:
        raise ConfigError(f'need n_episodes >= 1 and duration_s > 0, got {n_episodes}, '
                          f'{duration_s}')
    rng = np.random.default_rng(seed)
    style_rng = np.random.default_rng([seed, 1])
    specs = []
    for i in range(n_episodes):
        speed = float(np.clip(rng.normal(SPEED_MEAN_MPS, SPEED_SD_MPS), *SPEED_RANGE_MPS))
        height, mass = body_from_size(float(rng.uniform(0.0, 1.0)))
        delay = float(rng.uniform(*DELAY_RANGE_S))
        if i % 4 == 0:
            delay = DEFAULT_DELAY_S
        ep_seed = int(rng.integers(0, 2 ** 31 - 1))
        offset = float(rng.uniform(*hip_offset_range_rad))
        specs.append(EpisodeSpec(speed_mps=round(speed, 4), slope_deg=float(slope_deg),
                                 height_m=round(height, 4), mass_kg=round(mass, 3),
                                 delay_s=round(delay, 4), seed=ep_seed,
                                 duration_s=float(duration_s),
                                 hip_angle_offset_rad=round(offset, 4),
                                 style=(style_ranges.draw(style_rng) if style_ranges is not None
                                        else GaitStyle()), foot=foot))
    return specs


@dataclass
class EpisodeData:
    """Kept samples of one episode (all segments). Torques N*m, (N, 4) JOINT_NAMES order.

    :param features: (N, 33) ECN inputs. :param tau_d_nm: biological moment at t + delay.
    :param total_nm: total joint moment at t + delay (bio + exo).
    :param exo_nm: exo torque applied at t + delay (the command issued at t).
    :param falls: falls during the episode. :param time_walked_s: simulated time stepped.
    """

    spec: EpisodeSpec
    features: np.ndarray
    tau_d_nm: np.ndarray
    total_nm: np.ndarray
    exo_nm: np.ndarray
    falls: int = 0
    time_walked_s: float = 0.0
    segments: list[int] = field(default_factory=list)


def _mirror_joint(joint: str) -> str:
    return joint[:-1] + ('r' if joint.endswith('_l') else 'l')


#: Left/right swap of the 33 features and of the (4,) joint arrays (bilateral symmetry).
MIRROR_FEATURES = np.array([
    next(o.index for o in FEATURE_LAYOUT if o.lag == f.lag and o.quantity == f.quantity
         and o.joint == (_mirror_joint(f.joint) if f.joint else None))
    for f in FEATURE_LAYOUT])
MIRROR_JOINTS = np.array([JOINT_NAMES.index(_mirror_joint(j)) for j in JOINT_NAMES])


def mirror(features: np.ndarray, torque: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Left/right mirrored copy of (N, 33) features and (N, 4) torques (same signs)."""
    return features[:, MIRROR_FEATURES], torque[:, MIRROR_JOINTS]


def _shifted(x: np.ndarray, pos: np.ndarray) -> np.ndarray:
    """Linear interpolation of the rows of ``x`` (N, J) at fractional indices ``pos``."""
    base = np.arange(len(x))
    return np.stack([np.interp(pos, base, x[:, j]) for j in range(x.shape[1])], axis=1)


def lowpass(x: np.ndarray, cutoff_hz: float, sample_rate_hz: float) -> np.ndarray:
    """Zero-phase 2nd-order Butterworth low-pass of the rows of ``x`` (N, J) (filtfilt).

    The inverse-dynamics convention of gait labs (Schwartz 2008 and GT24 moments are computed
    from filtered data). Segments too short for the default padding use a shorter pad.
    :raises ConfigError: cutoff not in (0, Nyquist).
    """
    from scipy.signal import butter, sosfiltfilt
    nyquist_hz = sample_rate_hz / 2.0
    if not 0.0 < cutoff_hz < nyquist_hz:
        raise ConfigError(f'target low-pass cutoff must lie in (0, {nyquist_hz}) Hz, got '
                          f'{cutoff_hz}')
    sos = butter(2, cutoff_hz / nyquist_hz, output='sos')
    return sosfiltfilt(sos, x, axis=0, padlen=min(len(x) - 1, 3 * (2 * len(sos) + 1)))


def segment_samples(angle_rad: np.ndarray, velocity_rad_s: np.ndarray, bio_nm: np.ndarray,
                    exo_nm: np.ndarray, *, delay_s: float, effective_delay: float,
                    control_dt_s: float, fell: bool, warmup_s: float, fall_margin_s: float,
                    target_lowpass_hz: float | None = None
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pair the inputs of one segment with their targets (see module docstring).

    :param angle_rad, velocity_rad_s: (N, 4) sampled before each control step.
    :param bio_nm, exo_nm: (N, 4) step means of control step k (record k).
    :param target_lowpass_hz: if set, the biological moment series of the segment is low-pass
        filtered (:func:`lowpass`, zero phase) before the pairing; the inputs stay raw (a
        device sees unfiltered encoder data).
    :returns: features (M, 33), tau_d (M, 4), total (M, 4), exo (M, 4) of the kept steps.
    """
    n = len(angle_rad)
    empty = (np.empty((0, 33)), np.empty((0, 4)), np.empty((0, 4)), np.empty((0, 4)))
    if n < HISTORY_LEN + 1:
        return empty
    if target_lowpass_hz is not None:
        bio_nm = lowpass(np.asarray(bio_nm, dtype=float), target_lowpass_hz,
                         1.0 / control_dt_s)
    shift = effective_delay / control_dt_s
    k = np.arange(n)
    pos = k + shift
    last = (n - 1) - (int(round(fall_margin_s / control_dt_s)) if fell else 0)
    keep = (k >= HISTORY_LEN - 1) & (k * control_dt_s >= warmup_s) & (pos <= last)
    if not keep.any():
        return empty
    features = build_feature_windows(angle_rad, velocity_rad_s, delay_s)[keep]
    tau_d = _shifted(bio_nm, pos[keep])
    exo = _shifted(exo_nm, pos[keep])
    return features, tau_d, tau_d + exo, exo


def collect_episode(spec: EpisodeSpec, policy: WalkPolicy | None, ecn: EcnPolicy | None, *,
                    warmup_s: float = 0.5, fall_margin_s: float = 0.3,
                    target_lowpass_hz: float | None = None) -> EpisodeData:
    """Walk one episode with ``ecn`` in the loop (None = zero exo torque) and keep its samples.

    The ECN runs inside :class:`EcnController` with ``delay_s = spec.delay_s`` (its 33rd
    input) and max torque 50 N*m; the simulator's actuation delay is ``spec.delay_s`` too.
    The angles it sees (and the recorded features) are the sensed ones (hip relative to the
    pelvis, :mod:`exo_sim.core.sim.sensors`), hips plus ``spec.hip_angle_offset_rad``.
    ``target_lowpass_hz``: see :func:`segment_samples` (None = raw targets).
    """
    config = WalkConfig(speed_mps=spec.speed_mps, slope_deg=spec.slope_deg,
                        height_m=spec.height_m, mass_kg=spec.mass_kg,
                        actuation_delay_s=spec.delay_s, seed=spec.seed, style=spec.style,
                        foot=spec.foot)
    runner = SimRunner(config, policy)
    dt = config.control_dt_s
    eff = effective_delay_s(spec.delay_s, config.physics_dt_s)
    n_total = int(round(spec.duration_s / dt))
    offset = np.array([spec.hip_angle_offset_rad] * 2 + [0.0, 0.0])
    parts: list[tuple[np.ndarray, ...]] = []
    falls = 0
    seg_lengths: list[int] = []
    steps_done = 0
    while steps_done < n_total:
        ctrl = (EcnController(ecn, ControllerConfig(delay_s=spec.delay_s))
                if ecn is not None else None)
        ang, vel, bio, exo = [], [], [], []
        fell = False
        while steps_done < n_total:
            q, qd = runner.joint_state()
            q_seen = q[_EXO_IN_LEG] + offset
            ang.append(q_seen)
            vel.append(qd[_EXO_IN_LEG])
            if ctrl is not None:
                cmd = ctrl.step(JointSample(stamp_ns=int(round(runner.time_s * 1e9)),
                                            angle_rad=q_seen,
                                            velocity_rad_s=qd[_EXO_IN_LEG]))
                runner.set_exo_command(cmd.torque_nm)
            rec = runner.step()
            steps_done += 1
            bio.append(rec.bio_nm[_EXO_IN_LEG])
            exo.append(rec.exo_nm)
            if rec.fell:
                fell = True
                break
        parts.append(segment_samples(
            np.array(ang), np.array(vel), np.array(bio), np.array(exo), delay_s=spec.delay_s,
            effective_delay=eff, control_dt_s=dt, fell=fell, warmup_s=warmup_s,
            fall_margin_s=fall_margin_s, target_lowpass_hz=target_lowpass_hz))
        seg_lengths.append(len(ang))
        if fell:
            falls += 1
            runner.reset()
    feats, tau_d, total, exo_t = (np.concatenate([p[i] for p in parts]) for i in range(4))
    return EpisodeData(spec=spec, features=feats, tau_d_nm=tau_d, total_nm=total,
                       exo_nm=exo_t, falls=falls, time_walked_s=round(steps_done * dt, 3),
                       segments=seg_lengths)


@dataclass(frozen=True)
class CollectJob:
    """One episode to collect: its spec, the human policy, the ECN (None = zero torque)."""

    spec: EpisodeSpec
    policy: WalkPolicy | None
    ecn: EcnPolicy | None
    target_lowpass_hz: float | None = None


def collect_job(job: CollectJob) -> EpisodeData:
    """:func:`collect_episode` of one :class:`CollectJob` (a picklable job function)."""
    return collect_episode(job.spec, job.policy, job.ecn,
                           target_lowpass_hz=job.target_lowpass_hz)


def collect_episodes(specs: list[EpisodeSpec], policies: list[WalkPolicy | None],
                     ecn: EcnPolicy | None, *, target_lowpass_hz: float | None = None,
                     workers: int = 1, ray_address: str | None = None,
                     progress: Callable[[int, EpisodeData], None] | None = None
                     ) -> list[EpisodeData]:
    """Collect the episodes of ``specs``; episode ``e`` walks with ``policies[e % len]``.

    The episodes run in ``workers`` processes, or as Ray tasks with ``ray_address``
    (:func:`exo_sim.core.scale.parallel.map_jobs`); each episode is a pure function of its spec,
    policy and ECN, so the list (in spec order) is the same whatever runs it. ``progress(e,
    episode)`` is called as each one finishes (completion order). The ECN must be picklable
    (:class:`~exo_controller.core.network.NumpyEcn` and means of them are).
    """
    from exo_sim.core.scale.parallel import map_jobs
    jobs = [CollectJob(spec=spec, policy=policies[e % len(policies)], ecn=ecn,
                       target_lowpass_hz=target_lowpass_hz) for e, spec in enumerate(specs)]
    return map_jobs(collect_job, jobs, workers=workers, ray_address=ray_address,
                    on_result=progress)
