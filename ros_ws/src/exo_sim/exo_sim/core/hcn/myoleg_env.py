"""Gymnasium environment ``MyoLegWalkEnv``: the MyoLeg human walks, a policy on its controller.

The MyoLeg human of :mod:`exo_sim.core.mcn.myoleg_walk` (80 muscles, sagittal pelvis, MuJoCo's
activation dynamics on): at every 2 ms physics step the desired biological torque is

    tau_des = clip(tau_ctrl + tau_res - tau_exo, +/- BIO_LIMIT_PER_KG x mass)     (N*m)

``tau_ctrl`` is the reference-tracking controller's torque
(:class:`~exo_sim.core.sim.myoleg_control.ReferenceTrackingController`: reference PD, reference
moments as feed-forward, SIMBICON trunk balance and foot placement), ``tau_res`` the policy's
residual, ``tau_exo`` the exo torque after the actuation delay; the MCN turns ``tau_des`` into
80 activations. Control at 100 Hz, one episode = one body, slope and commanded speed.

**Action** (6, in [-1, 1]): residual torques added to the controller's desired torques,
``tau_res = RESIDUAL_NM_PER_KG x mass x action``, held over the control step (LEG_JOINTS order,
flexion positive). Torque residuals rather than PD target offsets: the controller's PD is soft
(half the planar gains) and its hips carry the trunk balance torque, so a target offset of
the same size moves the torque little and differently per joint, while a torque residual acts
on the MCN's input directly, in the unit the muscles are asked for; action 0 is the controller
alone.

| index | name | unit |
|-------|------|------|
| 0-5   | residual hip_l, hip_r, knee_l, knee_r, ankle_l, ankle_r / (0.5 N*m/kg x mass) | 1 |

The layouts, the observation and the residual are defined once in
:mod:`exo_sim.core.mcn.myoleg_policy` (the walks use the same).

**Observation** (float32, 27):

| index | name | unit |
|-------|------|------|
| 0     | pelvis height minus its standing height | m |
| 1     | trunk pitch (pelvis forward lean +) | rad |
| 2     | pelvis forward velocity | m/s |
| 3     | pelvis vertical velocity | m/s |
| 4     | trunk pitch rate | rad/s |
| 5-10  | angles hip_l, hip_r, knee_l, knee_r, ankle_l, ankle_r (flexion +) | rad |
| 11-16 | joint velocities, same order | rad/s |
| 17    | sin(2 pi phase) (the controller's phase) | 1 |
| 18    | cos(2 pi phase) | 1 |
| 19    | commanded speed | m/s |
| 20    | slope (incline +) | rad |
| 21-22 | foot contact left, right (normal force > 20 N) | 0/1 |
| 23-26 | exo torque hip_l, hip_r, knee_l, knee_r over the last control step / mass | N*m/kg |

**Assistance during training** (the human walks with exo torque so that it learns to
respond to it): at reset, with probability ``AssistanceRanges.probability`` an episode gets an
assistance gain ``g`` drawn uniformly from ``gain`` and commands
``tau_exo = g x mass x M_ref(phase)`` at hips and knees (the reference moments of the
commanded speed, N*m/kg; an ECN-like share of the biological moment), clipped to +/- 50 N*m;
otherwise the exo is off. ``set_exo_command`` overrides it (walks, evaluation).

**Reward**: the weighted terms of :data:`~exo_sim.core.hcn.reward.MYOLEG_REWARD_SPEC`, computed
as the planar environment's imitation terms (:mod:`exo_sim.core.hcn.reward`): pose, velocity,
speed (stride-averaged), upright, contact, grf and effort as there (tau_bio = the achieved
muscle torque); moment compares the joint's total moment (biological + exo) with the
reference, so assistance the muscles give up is not penalized.

**Termination** (fall): :meth:`MyoLegHumanSim.fallen` (pelvis below 0.6 x its standing height
or |pitch| > 1 rad) or a non-finite state. Truncation: ``max_episode_steps``.

**Randomization**: speed, slope and body size from :class:`~exo_sim.core.hcn.env.TaskRanges`;
the size fraction is rounded to ``SIZE_STEP`` so that at most a few bodies are compiled per
environment (each compile takes ~0.4 s; the built bodies are kept). The start is the reference
pose at phase 0 with the commanded speed, as ``exo-sim walk --human myoleg`` starts; the
curriculum's pelvis support (``set_assist_scale``) is a force and pitch torque on the root body
as in the planar environment.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any, Callable

import gymnasium as gym
import numpy as np

from exo_sim.core.errors import ConfigError
from exo_sim.core.hcn.env import body_from_size, TaskRanges
from exo_sim.core.hcn.reward import MYOLEG_REWARD_SPEC, RewardSpec
from exo_sim.core.mcn.myoleg_policy import ACTION_NAMES, foot_contact, OBS_NAMES, \
    policy_observation, RESIDUAL_NM_PER_KG, ResidualController
from exo_sim.core.mcn.network import NumpyMcn
from exo_sim.core.sim.model_builder import EXO_JOINTS, EXO_MAX_TORQUE_NM, gravity_vector
from exo_sim.core.sim.myoleg import MyoLegOptions
from exo_sim.core.sim.myoleg_control import ReferenceTrackingController, TrackingGains
from exo_sim.core.sim.reference import ReferenceGait, ReferenceLibrary

#: body size fraction resolution of the drawn bodies
SIZE_STEP = 0.125
ASSIST_MAX_FORCE_PER_KG = 3.0
ASSIST_MAX_TORQUE_PER_KG = 3.0


@dataclass(frozen=True)
class AssistanceRanges:
    """Random assistance of the training episodes (see the module docstring).

    :param probability: share of the episodes with the exo on, 0..1.
    :param gain: (lo, hi) share of the reference moment the exo gives, 1.
    """

    probability: float = 0.5
    gain: tuple[float, float] = (0.0, 0.5)

    def __post_init__(self) -> None:
        if not 0.0 <= self.probability <= 1.0:
            raise ConfigError(f'assistance probability must be in [0, 1], got '
                              f'{self.probability}')
        lo, hi = self.gain
        if not 0.0 <= lo <= hi <= 1.0:
            raise ConfigError(f'assistance gain must satisfy 0 <= lo <= hi <= 1, got {lo, hi}')


NO_ASSISTANCE = AssistanceRanges(probability=0.0)


def _default_mcn() -> NumpyMcn:
    from exo_sim.core.mcn.myoleg_mcn import default_myoleg_mcn_dir, load_myoleg_mcn
    return load_myoleg_mcn(default_myoleg_mcn_dir())


class MyoLegWalkEnv(gym.Env):
    """MyoLeg human walking env (see the module docstring for layouts and rewards).

    :param ranges: task distribution at reset (speed, slopes, body size).
    :param max_episode_steps: truncation length in control steps (100 Hz).
    :param assist_scale: pelvis support scale in [0, 1] (curriculum; 0 = none).
    :param assistance: random exo assistance of the episodes (:data:`NO_ASSISTANCE` = off).
    :param mcn: the MyoLeg MCN (default ``models/mcn_myoleg``).
    :param gains: the reference-tracking controller's gains.
    :param reward_spec: the reward's terms and weights.
    """

    metadata = {'render_modes': []}

    def __init__(self, ranges: TaskRanges = TaskRanges(), *, max_episode_steps: int = 1000,
                 assist_scale: float = 0.0,
                 assistance: AssistanceRanges = AssistanceRanges(),
                 mcn: NumpyMcn | Callable[[], NumpyMcn] = _default_mcn,
                 gains: TrackingGains = TrackingGains(),
                 reward_spec: RewardSpec = MYOLEG_REWARD_SPEC,
                 control_dt_s: float = 0.01, actuation_delay_s: float = 0.025) -> None:
        super().__init__()
        self.ranges = ranges
        self.max_episode_steps = max_episode_steps
        self.assist_scale = assist_scale
        self.assistance = assistance
        self.mcn = mcn() if callable(mcn) and not isinstance(mcn, NumpyMcn) else mcn
        self.gains = gains
        self.reward_spec = reward_spec
        self.control_dt_s = control_dt_s
        self.actuation_delay_s = actuation_delay_s
        self.library = ReferenceLibrary()
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (len(OBS_NAMES),), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (len(ACTION_NAMES),), np.float32)
        self._sims: dict[tuple[float, float], Any] = {}
        self.sim = None
        self.gait: ReferenceGait | None = None
        self.controller: ResidualController | None = None
        self.command_mps = 1.2
        self.slope_deg = 0.0
        self.stride_speed_mps = 1.2
        self.steps = 0
        self.assist_gain = 0.0
        self.exo_command_nm: np.ndarray | None = None
        self._exo_nm = np.zeros(4)
        self._contact = np.zeros(2)
        self._last: dict[str, np.ndarray] | None = None

    # ----- configuration -----
    def set_ranges(self, ranges: TaskRanges) -> None:
        """Change the task distribution (takes effect at the next reset)."""
        self.ranges = ranges

    def set_assist_scale(self, scale: float) -> None:
        """Pelvis support scale in [0, 1]."""
        self.assist_scale = float(np.clip(scale, 0.0, 1.0))

    def set_exo_command(self, torque_nm: np.ndarray | None) -> None:
        """Fix the exo command (4,) N*m (EXO_JOINTS order; delayed); None = the episode's own."""
        self.exo_command_nm = None if torque_nm is None else np.asarray(torque_nm, dtype=float)

    @property
    def mass_kg(self) -> float:
        """Body mass of the current episode, kg."""
        return self.sim.body.mass_kg

    def _sim_for(self, height_m: float, mass_kg: float):
        from exo_sim.core.mcn.myoleg_walk import MyoLegHumanSim
        key = (round(height_m, 4), round(mass_kg, 3))
        if key not in self._sims:
            self._sims[key] = MyoLegHumanSim(
                MyoLegOptions(height_m=key[0], mass_kg=key[1]), self.mcn,
                control_dt_s=self.control_dt_s, actuation_delay_s=self.actuation_delay_s)
        return self._sims[key]

    # ----- gym API -----
    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """Draw a task, or take it from ``options``.

        Options: speed_mps, slope_deg, height_m, mass_kg, assist_gain. Starts at the
        reference pose of phase 0 moving at the commanded speed.
        """
        super().reset(seed=seed)
        opts = options or {}
        rng = self.np_random
        r = self.ranges
        self.command_mps = float(opts.get('speed_mps', r.draw_speed_mps(rng)))
        self.slope_deg = float(opts.get('slope_deg', rng.choice(np.asarray(r.slopes_deg))))
        size = SIZE_STEP * round(float(rng.uniform(*r.size)) / SIZE_STEP)
        height, mass = body_from_size(min(max(size, r.size[0]), r.size[1]))
        height = float(opts.get('height_m', height))
        mass = float(opts.get('mass_kg', mass))
        a = self.assistance
        on = a.probability > 0.0 and rng.uniform() < a.probability
        gain = float(rng.uniform(*a.gain)) if on else 0.0
        self.assist_gain = float(opts.get('assist_gain', gain))
        self.sim = self._sim_for(height, mass)
        self.sim.model.opt.gravity[:] = gravity_vector(self.slope_deg)
        leg_length_m = 0.530 * height  # Winter's hip-to-sole fraction, as the MyoLeg walk
        self.gait = self.library.gait(self.command_mps, leg_length_m)
        self.controller = ResidualController(
            ReferenceTrackingController(self.gait, self.sim.body.mass_kg, self.gains))
        q, qd = self.gait.joint_targets(0.0)
        self.sim.reset_to(q, qd, speed_mps=self.command_mps)
        self.sim.data.xfrc_applied[:] = 0.0
        self.steps = 0
        self.stride_speed_mps = self.command_mps
        self.exo_command_nm = None
        self._exo_nm = np.zeros(4)
        self._contact = np.zeros(2)
        self._last = None
        return self._observation(), {'speed_mps': self.command_mps, 'slope_deg': self.slope_deg,
                                     'height_m': height, 'mass_kg': mass,
                                     'assist_gain': self.assist_gain}

    def phase(self) -> float:
        """Return the controller's gait phase, cycles (0 = right heel strike)."""
        return self.controller.inner.phase(self.sim.time_s)

    def _exo_command(self) -> np.ndarray:
        if self.exo_command_nm is not None:
            return self.exo_command_nm
        if self.assist_gain == 0.0:
            return np.zeros(len(EXO_JOINTS))
        tau = self.assist_gain * self.mass_kg * self.gait.moment_targets(self.phase())
        return np.clip(tau, -EXO_MAX_TORQUE_NM, EXO_MAX_TORQUE_NM)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Advance 10 ms of simulated time; the action (6,) holds residual torques / scale."""
        sim = self.sim
        a = np.clip(np.nan_to_num(np.asarray(action, dtype=float)), -1.0, 1.0)
        self.controller.residual_nm = RESIDUAL_NM_PER_KG * self.mass_kg * a
        self._apply_support()
        out = sim.step(self.controller, self._exo_command())
        self._last = out
        self._exo_nm = out['exo_nm']
        self.steps += 1
        self._contact = foot_contact(out['grf_n'])
        (_, _, _), (vx, _, _) = sim.root_state()
        stride_fraction = sim.control_dt_s / self.gait.stride_period_s
        self.stride_speed_mps += stride_fraction * (vx - self.stride_speed_mps)
        finite = bool(np.isfinite(sim.data.qpos).all() and np.isfinite(sim.data.qvel).all())
        fell = (not finite) or sim.fallen()
        reward, terms = self._reward(out) if finite else (0.0, {})
        truncated = self.steps >= self.max_episode_steps
        info = {'fell': fell, 'reward_terms': terms, 'time_s': sim.time_s,
                'assist_gain': self.assist_gain,
                'activation_sq_sum': float(out['activation_sq_sum'][0])}
        return (self._observation(), (0.0 if fell else reward), fell, truncated and not fell,
                info)

    # ----- internals -----
    def _apply_support(self) -> None:
        """Pelvis support force and pitch torque on the root body (curriculum), world frame."""
        sim = self.sim
        frc = sim.data.xfrc_applied[sim.body.root_body]
        frc[:] = 0.0
        if self.assist_scale <= 0.0:
            return
        (_, _, pitch), (vx, vz, wp) = sim.root_state()
        m = self.mass_kg
        z_err = sim.standing_pelvis_z_m * 0.97 - sim.pelvis_height_m()
        lim = self.assist_scale * ASSIST_MAX_FORCE_PER_KG * m
        frc[0] = np.clip(m * 4.0 * (self.command_mps - vx), -lim, lim)
        frc[2] = np.clip(m * (60.0 * z_err - 8.0 * vz), 0.0, lim)
        lim_t = self.assist_scale * ASSIST_MAX_TORQUE_PER_KG * m
        # root_pitch is a hinge about world +y, forward lean positive
        frc[4] = np.clip(-m * (8.0 * pitch + 1.0 * wp), -lim_t, lim_t)

    def _observation(self) -> np.ndarray:
        return policy_observation(self.sim, self.phase(), self.command_mps, self.slope_deg,
                                  self._contact, self._exo_nm)

    def _reward(self, out: dict[str, np.ndarray]) -> tuple[float, dict[str, float]]:
        sim = self.sim
        phase = self.phase()
        q_ref, qd_ref = self.gait.joint_targets(phase)
        d = sim.data
        q, qd = d.qpos[sim.body.qadr], d.qvel[sim.body.dadr]
        (_, _, pitch), (vx, _, _) = sim.root_state()
        mass = self.mass_kg
        stance = self.gait.in_stance(phase)
        loaded = self._contact > 0.5
        grf_bw = float(out['grf_n'].sum()) / (mass * 9.81)
        spec = self.reward_spec
        v_mps = self.stride_speed_mps if spec.speed_from_stride_average else vx
        pitch_ref = spec.uphill_lean * max(math.radians(self.slope_deg), 0.0)
        bio = out['bio_nm']
        total = bio[:4] + out['exo_nm']
        terms = {
            'pose': math.exp(-2.0 * float(np.sum((q - q_ref) ** 2))),
            'velocity': math.exp(-0.1 * float(np.sum((qd - qd_ref) ** 2))),
            'speed': math.exp(-spec.speed_sharpness * (v_mps - self.command_mps) ** 2),
            'upright': math.exp(-10.0 * (pitch - pitch_ref) ** 2),
            'contact': float(np.mean(stance == loaded)),
            'grf': spec.grf_term(grf_bw, bool(loaded.any())),
            'effort': math.exp(-0.05 * float(np.sum((bio / mass) ** 2))),
            'moment': (math.exp(-spec.moment_sharpness * float(np.sum(
                (total / mass - self.gait.moment_targets(phase)) ** 2)))
                if spec.moment_imitated(self.slope_deg) else 1.0),
        }
        return spec.total(terms), terms


def time_walked_s(env: MyoLegWalkEnv, act: Callable[[np.ndarray], np.ndarray] | None,
                  duration_s: float = 5.0, **options: Any) -> float:
    """Walk one episode without assistance; return the simulated time before a fall, s.

    :param act: observation (27,) -> action (6,); None = the controller alone (action 0).
    :param options: reset options (speed_mps, slope_deg, height_m, mass_kg).
    """
    obs, _ = env.reset(seed=0, options={'assist_gain': 0.0, 'slope_deg': 0.0, **options})
    zero = np.zeros(len(ACTION_NAMES))
    for _ in range(int(round(duration_s / env.control_dt_s))):
        obs, _, fell, _, info = env.step(zero if act is None else act(obs))
        if fell:
            return float(info['time_s'])
    return float(env.sim.time_s)


__all__ = ['ACTION_NAMES', 'AssistanceRanges', 'MyoLegWalkEnv', 'NO_ASSISTANCE', 'OBS_NAMES',
           'RESIDUAL_NM_PER_KG', 'SIZE_STEP', 'time_walked_s']
