"""Gymnasium environment ``ExoWalkEnv``: the planar human walks, imitating Schwartz 2008.

Control at 100 Hz (``control_dt_s``); physics at 500 Hz. One episode = one body, slope and
commanded speed, drawn from :class:`TaskRanges` at reset (or fixed by ``options``).

Observation (float32, 23):

| index | name                 | unit  |
|-------|----------------------|-------|
| 0     | pelvis height minus leg length | m |
| 1     | trunk pitch (forward lean +) | rad |
| 2     | pelvis forward velocity | m/s |
| 3     | pelvis vertical velocity | m/s |
| 4     | trunk pitch rate     | rad/s |
| 5-10  | angles hip_l, hip_r, knee_l, knee_r, ankle_l, ankle_r (flexion +) | rad |
| 11-16 | joint velocities, same order | rad/s |
| 17    | sin(2 pi phase)      | 1     |
| 18    | cos(2 pi phase)      | 1     |
| 19    | speed input (the commanded speed, or the speed regulator's output) | m/s |
| 20    | slope (incline +)    | rad   |
| 21-22 | foot contact left, right (normal force > 20 N) | 0/1 |

Action (6, in [-1, 1]): residual PD targets on the reference pose, joint order as obs 5-10:
``target = q_ref(phase) + ACTION_SCALE_RAD * action``, ACTION_SCALE_RAD = 0.5 (hips, knees),
0.4 (ankles). The reference phase advances with time at the speed's stride period.

Reward per step: the weighted terms of the reward version's frozen
:class:`~exo_sim.core.hcn.reward.RewardSpec` (terms, weights and every version in
:mod:`exo_sim.core.hcn.reward`; ``ExoWalkEnv(reward_version=...)`` selects one, default 3).
The environment computes the terms the spec names from the step: the stride-averaged speed is an
exponential average of the pelvis forward velocity with a time constant of one stride period,
started at the commanded speed; stance is the first 60 % of each leg's reference cycle; the
reference moments are Schwartz 2008's, N*m/kg.

Speed loop (``speed_regulator``, off by default): the outer PI loop of
:mod:`exo_sim.core.sim.speed_regulator` sets the speed input (obs 19, and the reference gait's
time scaling) every step from the measured forward speed, as walks run it; ``v_cmd`` in the
speed reward and the pelvis support stays the episode's commanded speed.

Termination (fall): pelvis height < 0.7 x leg length or |trunk pitch| > 0.7 rad. Truncation:
``max_episode_steps``.

Curriculum aid: an optional pelvis support force (ground frame, N): vertical
``k (z_ref - z) - d vz`` and horizontal ``k_v (v_cmd - v_x)``, limited to
``assist_scale * ASSIST_MAX_FORCE_PER_KG * mass``, plus a trunk pitch torque
``-(k_p pitch + d_p pitch_rate)`` limited to ``assist_scale * ASSIST_MAX_TORQUE_PER_KG *
mass``; training anneals ``assist_scale`` to 0
(see train.py). ``info['assist_force_n']`` reports its magnitude; it is 0 for evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from exo_sim.core.errors import ConfigError
from exo_sim.core.hcn.reward import heel_first_score, REWARD_VERSION, reward_spec, RewardSpec
from exo_sim.core.sim.anthropometry import MAX_HEIGHT_M, MAX_MASS_KG, MIN_HEIGHT_M, MIN_MASS_KG
from exo_sim.core.sim.reference import (GaitStyle, GaitStyleRanges, ReferenceGait,
                                        ReferenceLibrary)
from exo_sim.core.sim.simulator import HumanSim, SimConfig, StepInfo
from exo_sim.core.sim.speed_regulator import SpeedRegulator, SpeedRegulatorConfig

OBS_NAMES = (
    'pelvis_height_rel_m', 'trunk_pitch_rad', 'pelvis_vx_mps', 'pelvis_vz_mps',
    'trunk_pitch_rate_rad_s',
    'hip_l_rad', 'hip_r_rad', 'knee_l_rad', 'knee_r_rad', 'ankle_l_rad', 'ankle_r_rad',
    'hip_l_rad_s', 'hip_r_rad_s', 'knee_l_rad_s', 'knee_r_rad_s', 'ankle_l_rad_s',
    'ankle_r_rad_s', 'phase_sin', 'phase_cos', 'speed_cmd_mps', 'slope_rad',
    'contact_l', 'contact_r')
ACTION_NAMES = ('hip_flexion_l', 'hip_flexion_r', 'knee_flexion_l', 'knee_flexion_r',
                'ankle_dorsi_l', 'ankle_dorsi_r')
ACTION_SCALE_RAD = np.array([0.5, 0.5, 0.5, 0.5, 0.4, 0.4])
CONTACT_THRESHOLD_N = 20.0
ASSIST_MAX_FORCE_PER_KG = 3.0
ASSIST_MAX_TORQUE_PER_KG = 3.0
FALL_HEIGHT_FRACTION = 0.7
FALL_PITCH_RAD = 0.7
SLOW_BAND_MPS = 0.3


@dataclass(frozen=True)
class TaskRanges:
    """Task distribution a reset draws from (uniform).

    Body: one size fraction t in [size_lo, size_hi] maps linearly from the smallest
    (53.6 kg, 1.55 m) to the largest body (97.1 kg, 1.94 m).

    :param speed_mps: (lo, hi) commanded speed. :param slopes_deg: slopes to choose from.
    :param size: (lo, hi) body size fraction; (0.5, 0.5) = median body.
    :param slow_fraction: probability of drawing the speed from the slowest
        ``SLOW_BAND_MPS`` of the range instead of the whole range (0 = plain uniform).
    :param styles: gait style ranges drawn per episode (the reference the human follows,
        :class:`~exo_sim.core.sim.reference.GaitStyleRanges`); None = the unvaried reference.
    """

    speed_mps: tuple[float, float] = (1.2, 1.2)
    slopes_deg: tuple[float, ...] = (0.0,)
    size: tuple[float, float] = (0.5, 0.5)
    slow_fraction: float = 0.0
    styles: GaitStyleRanges | None = None

    def __post_init__(self) -> None:
        lo, hi = self.speed_mps
        if not 0.3 <= lo <= hi <= 3.0:
            raise ConfigError(f'speed range must satisfy 0.3 <= lo <= hi <= 3.0, got {lo, hi}')
        if not 0.0 <= self.size[0] <= self.size[1] <= 1.0:
            raise ConfigError(f'size range must lie in [0, 1], got {self.size}')
        if not 0.0 <= self.slow_fraction <= 1.0:
            raise ConfigError(f'slow_fraction must lie in [0, 1], got {self.slow_fraction}')

    def draw_speed_mps(self, rng: np.random.Generator) -> float:
        """Commanded speed, m/s: uniform, or from the slow band with ``slow_fraction``."""
        lo, hi = self.speed_mps
        if self.slow_fraction > 0.0 and rng.uniform() < self.slow_fraction:
            hi = min(hi, lo + SLOW_BAND_MPS)
        return float(rng.uniform(lo, hi))


FULL_RANGES = TaskRanges(speed_mps=(0.65, 2.0), slopes_deg=(-10.0, -5.0, 0.0, 5.0, 10.0),
                         size=(0.0, 1.0))


def body_from_size(t: float) -> tuple[float, float]:
    """(height m, mass kg) at size fraction t in [0, 1]."""
    return (MIN_HEIGHT_M + t * (MAX_HEIGHT_M - MIN_HEIGHT_M),
            MIN_MASS_KG + t * (MAX_MASS_KG - MIN_MASS_KG))


class ExoWalkEnv(gym.Env):
    """Planar human walking env (see module docstring for layouts and rewards).

    :param ranges: task distribution at reset.
    :param max_episode_steps: truncation length in control steps (100 Hz).
    :param assist_scale: pelvis support force scale in [0, 1] (curriculum; 0 = none).
    :param sim_config: base simulation settings (body and slope are overwritten per episode).
    :param random_phase_init: reference-state initialization at a random phase (else phase 0).
    :param reward_version: a version of :data:`~exo_sim.core.hcn.reward.REWARD_VERSIONS`; its
        spec is :attr:`reward_spec`.
    :param sim_factory: builds the simulator for a body/slope config (default
        :class:`HumanSim`; the musculoskeletal tier passes its muscle simulator).
    :param speed_regulator: None = the speed input (obs 19) is the commanded speed; else a
        :class:`SpeedRegulator` with these settings sets the input every step from the measured
        speed (training with the outer speed loop in the environment, as walks run it); the
        speed reward always compares with the commanded speed.
    """

    metadata = {'render_modes': []}

    def __init__(self, ranges: TaskRanges = TaskRanges(), *, max_episode_steps: int = 1000,
                 assist_scale: float = 0.0, sim_config: SimConfig = SimConfig(),
                 random_phase_init: bool = True,
                 reward_version: int = REWARD_VERSION,
                 sim_factory: Callable[[SimConfig], HumanSim] = HumanSim,
                 speed_regulator: SpeedRegulatorConfig | None = None) -> None:
        super().__init__()
        self.speed_regulator_config = speed_regulator
        self.regulator: SpeedRegulator | None = None
        self.reward_spec: RewardSpec = reward_spec(reward_version)
        self.sim_factory = sim_factory
        self.reward_version = reward_version
        self.ranges = ranges
        self.max_episode_steps = max_episode_steps
        self.assist_scale = assist_scale
        self.base_config = sim_config
        self.random_phase_init = random_phase_init
        self.library = ReferenceLibrary()
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (len(OBS_NAMES),), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (len(ACTION_NAMES),), np.float32)
        self.sim: HumanSim | None = None
        self.gait: ReferenceGait | None = None
        self.style = GaitStyle()  # the episode's variation of the reference gait
        self.speed_mps = 1.2  # the policy's speed input (obs 19), m/s
        self.command_mps = 1.2  # the commanded speed of the episode, m/s
        self.stride_speed_mps = 1.2
        self.slope_deg = 0.0
        self.phase = 0.0
        self.steps = 0
        self.exo_command_nm = np.zeros(4)
        self.last_info: StepInfo | None = None
        self._contact = np.zeros(2)
        self._body_key: tuple[float, float] | None = None

    # ----- configuration -----
    def set_ranges(self, ranges: TaskRanges) -> None:
        """Change the task distribution (takes effect at the next reset)."""
        self.ranges = ranges

    def set_assist_scale(self, scale: float) -> None:
        """Pelvis support scale in [0, 1]."""
        self.assist_scale = float(np.clip(scale, 0.0, 1.0))

    def set_exo_command(self, torque_nm: np.ndarray) -> None:
        """Exo torque command (4,) N*m for the next steps (EXO_JOINTS order; delayed)."""
        self.exo_command_nm = np.asarray(torque_nm, dtype=float)

    # ----- gym API -----
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Draw (or take from ``options``: speed_mps, slope_deg, height_m, mass_kg, phase) a task.

        ``options['style']`` (a :class:`~exo_sim.core.sim.reference.GaitStyle`) varies the
        reference gait for the episode (default: drawn from ``ranges.styles``, or the unvaried
        reference without them). Initializes at the reference pose and velocities of the drawn
        phase (RSI).
        """
        super().reset(seed=seed)
        opts = options or {}
        rng = self.np_random
        r = self.ranges
        self.speed_mps = float(opts.get('speed_mps', r.draw_speed_mps(rng)))
        self.command_mps = self.speed_mps
        self.regulator = (None if self.speed_regulator_config is None else
                          SpeedRegulator(self.command_mps, self.speed_regulator_config))
        self.slope_deg = float(opts.get('slope_deg', rng.choice(np.asarray(r.slopes_deg))))
        height, mass = body_from_size(rng.uniform(*r.size))
        height = float(opts.get('height_m', height))
        mass = float(opts.get('mass_kg', mass))
        key = (round(height, 4), round(mass, 3))
        if self.sim is None or key != self._body_key:
            cfg = replace(self.base_config, height_m=key[0], mass_kg=key[1],
                          slope_deg=self.slope_deg)
            self.sim = self.sim_factory(cfg)
            self._body_key = key
        self.sim.set_slope(self.slope_deg)
        style = opts.get('style')
        if style is None:
            style = r.styles.draw(rng) if r.styles is not None else GaitStyle()
        self.style = style
        self.gait = self.library.gait(self.speed_mps, self.sim.body.leg_length_m, self.style)
        default_phase = rng.uniform(0.0, 1.0) if self.random_phase_init else 0.0
        self.phase = float(opts.get('phase', default_phase))
        q, qd = self.gait.joint_targets(self.phase)
        self.sim.reset_to(q, qd, speed_mps=self.speed_mps)
        self.sim.set_assist_force(0.0, 0.0)
        self.steps = 0
        self.stride_speed_mps = self.speed_mps
        self.exo_command_nm = np.zeros(4)
        self._contact = np.zeros(2)
        self.last_info = None
        return self._observation(), {'speed_mps': self.speed_mps, 'slope_deg': self.slope_deg,
                                     'height_m': height, 'mass_kg': mass}

    def _apply_speed_input(self, speed_mps: float) -> None:
        """Change the policy's speed input mid-episode (the speed regulator's output).

        The commanded speed (:attr:`command_mps`, the speed reward's target) stays. The
        reference gait is rebuilt for the new speed (stride period, Froude-interpolated
        profiles); the phase (in cycles) continues, so the reference stays continuous. The
        stride-averaged speed and the episode go on unchanged.
        """
        if speed_mps != self.speed_mps:
            self.speed_mps = speed_mps
            self.gait = self.library.gait(speed_mps, self.sim.body.leg_length_m, self.style)

    def reference_targets(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the reference joint angles and velocities (6,) at the current phase."""
        return self.gait.joint_targets(self.phase)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Advance 10 ms of simulated time; the action (6,) holds residual PD targets."""
        sim = self.sim
        a = np.clip(np.asarray(action, dtype=float), -1.0, 1.0)
        q_ref, _ = self.gait.joint_targets(self.phase)
        target = q_ref + ACTION_SCALE_RAD * a
        assist = self._assist_force()
        sim.set_assist_force(*assist)
        assist = assist[:2]
        info_step = sim.step(target, self.exo_command_nm)
        self.last_info = info_step
        stride_fraction = sim.config.control_dt_s / self.gait.stride_period_s
        self.phase += stride_fraction
        self.steps += 1
        self._contact = (info_step.grf_n > CONTACT_THRESHOLD_N).astype(float)
        (x, z, pitch), (vx, _, _) = sim.root_state()
        # exponential average over one stride period (time constant = stride period)
        self.stride_speed_mps += stride_fraction * (vx - self.stride_speed_mps)
        reward, terms = self._reward(info_step)
        if self.regulator is not None:
            self._apply_speed_input(self.regulator.update(float(vx), sim.config.control_dt_s))
        fell = bool(z < FALL_HEIGHT_FRACTION * sim.body.leg_length_m
                    or abs(pitch) > FALL_PITCH_RAD or not np.isfinite(sim.data.qpos).all())
        truncated = self.steps >= self.max_episode_steps
        info = {'fell': fell, 'reward_terms': terms,
                'assist_force_n': float(math.hypot(*assist))}
        return self._observation(), (0.0 if fell else reward), fell, truncated and not fell, info

    # ----- internals -----
    def _assist_force(self) -> tuple[float, float, float]:
        if self.assist_scale <= 0.0:
            return 0.0, 0.0, 0.0
        sim = self.sim
        (x, z, pitch), (vx, vz, wp) = sim.root_state()
        m = sim.body.mass_kg
        z_ref = 0.97 * sim.body.leg_length_m
        fz = m * (60.0 * (z_ref - z) - 8.0 * vz)
        fx = m * 4.0 * (self.command_mps - vx)
        lim = self.assist_scale * ASSIST_MAX_FORCE_PER_KG * m
        fz = float(np.clip(fz, 0.0, lim))
        fx = float(np.clip(fx, -lim, lim))
        lim_t = self.assist_scale * ASSIST_MAX_TORQUE_PER_KG * m
        ty = float(np.clip(-m * (8.0 * pitch + 1.0 * wp), -lim_t, lim_t))
        return fx, fz, ty

    def _observation(self) -> np.ndarray:
        sim = self.sim
        (x, z, pitch), (vx, vz, wp) = sim.root_state()
        ph = 2 * math.pi * self.phase
        return np.concatenate((
            [z - sim.body.leg_length_m, pitch, vx, vz, wp],
            sim.joint_angles(), sim.joint_velocities(),
            [math.sin(ph), math.cos(ph), self.speed_mps, math.radians(self.slope_deg)],
            self._contact)).astype(np.float32)

    def _reward(self, step: StepInfo) -> tuple[float, dict[str, float]]:
        sim = self.sim
        q_ref, qd_ref = self.gait.joint_targets(self.phase)
        q, qd = sim.joint_angles(), sim.joint_velocities()
        (_, _, pitch), (vx, _, _) = sim.root_state()
        mass = sim.body.mass_kg
        stance = self.gait.in_stance(self.phase)
        loaded = self._contact > 0.5
        grf_bw = float(step.grf_n.sum()) / (mass * 9.81)
        spec = self.reward_spec
        v_mps = self.stride_speed_mps if spec.speed_from_stride_average else vx
        speed = math.exp(-spec.speed_sharpness * (v_mps - self.command_mps) ** 2)
        pitch_ref = spec.uphill_lean * max(math.radians(self.slope_deg), 0.0)
        terms = {
            'pose': math.exp(-2.0 * float(np.sum((q - q_ref) ** 2))),
            'velocity': math.exp(-0.1 * float(np.sum((qd - qd_ref) ** 2))),
            'speed': speed,
            'upright': math.exp(-10.0 * (pitch - pitch_ref) ** 2),
            'contact': float(np.mean(stance == loaded)),
            'grf': spec.grf_term(grf_bw, bool(loaded.any())),
            'effort': math.exp(-0.05 * float(np.sum((step.bio_nm / mass) ** 2))),
            'moment': (math.exp(-spec.moment_sharpness * float(np.sum(
                (step.bio_nm[:4] / mass - self.gait.moment_targets(self.phase)) ** 2)))
                if spec.moment_imitated(self.slope_deg) else 1.0),
            'heel': self._heel_term() if spec.heel_scored(self.slope_deg) else 1.0,
        }
        return spec.total(terms), terms

    def _heel_term(self) -> float:
        feet = self.sim.foot_positions()  # heel_l, toe_l, heel_r, toe_r
        leg_phase = ((self.phase + 0.5) % 1.0, self.phase % 1.0)
        return heel_first_score(leg_phase, (feet[0, 2], feet[2, 2]), (feet[1, 2], feet[3, 2]))
