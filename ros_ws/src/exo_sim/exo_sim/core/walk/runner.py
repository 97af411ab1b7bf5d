"""``SimRunner``: one simulated walk stepped at 100 Hz (``exo-sim walk`` and sim_node).

The runner owns an :class:`~exo_sim.core.hcn.env.ExoWalkEnv` fixed to one task (no randomization,
reference-state start at phase 0, no pelvis support), a human policy (or none: zero residual =
plain reference PD tracking, which falls within about a second) and the exo torque command that
the caller sets (from an ECN in-process or from ROS). ``step()`` advances 10 ms and returns a
:class:`StepRecord` with everything a summary or a message needs.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import os
from pathlib import Path
from typing import Callable

import numpy as np

from exo_sim.core.sim.anthropometry import MEDIAN_HEIGHT_M, MEDIAN_MASS_KG
from exo_sim.core.hcn.env import ExoWalkEnv, FULL_RANGES, TaskRanges
from exo_sim.core.errors import ConfigError
from exo_sim.core.sim.model_builder import EXO_JOINTS, LEG_JOINTS
from exo_sim.core.hcn.policy import load_policy, WalkPolicy
from exo_sim.core.sim.reference import GaitStyle
from exo_sim.core.sim.sensors import sensed_angles
from exo_sim.core.sim.simulator import HumanSim, SimConfig
from exo_sim.core.sim.speed_regulator import SpeedRegulatorConfig

DEFAULT_POLICY_NAME = 'human_policy'


@dataclass(frozen=True)
class WalkConfig:
    """One walk: task, body, timing.

    :param speed_mps: commanded speed (0.3-3.0). :param slope_deg: incline positive.
    :param height_m: body height. :param mass_kg: body mass.
    :param actuation_delay_s: exo command to torque delay. :param seed: env seed.
    :param control_dt_s: control period (100 Hz default). :param physics_dt_s: MuJoCo step.
    :param speed_regulation: an outer PI loop sets the policy's speed input so that the mean
        speed follows ``speed_mps`` (:mod:`exo_sim.core.sim.speed_regulator`), within the speed
        input range the policy was trained on (:func:`speed_input_range_mps`); False = the
        policy gets ``speed_mps`` unchanged.
    :param style: variation of the reference gait the human follows
        (:class:`~exo_sim.core.sim.reference.GaitStyle`; the default changes nothing).
    :param foot: the foot model (``model_builder.FOOT_MODELS``); None = the one the policy was
        trained with (:func:`policy_foot`).
    """

    speed_mps: float = 1.2
    slope_deg: float = 0.0
    height_m: float = MEDIAN_HEIGHT_M
    mass_kg: float = MEDIAN_MASS_KG
    actuation_delay_s: float = 0.025
    seed: int = 0
    control_dt_s: float = 0.01
    physics_dt_s: float = 0.002
    speed_regulation: bool = True
    style: GaitStyle = GaitStyle()
    foot: str | None = None

    def __post_init__(self) -> None:
        if not 0.3 <= self.speed_mps <= 3.0:
            raise ConfigError(f'speed_mps must be in [0.3, 3.0], got {self.speed_mps}')
        SimConfig(height_m=self.height_m, mass_kg=self.mass_kg, slope_deg=self.slope_deg,
                  physics_dt_s=self.physics_dt_s, control_dt_s=self.control_dt_s,
                  actuation_delay_s=self.actuation_delay_s, foot=self.foot or 'capsule')


@dataclass
class StepRecord:
    """State after one control step. Angles rad, velocities rad/s, torques N*m.

    :param time_s: simulated time since the start (or last reset).
    :param angle_rad, velocity_rad_s: (6,) LEG_JOINTS order (flexion/dorsiflexion positive);
        sensed angles (hip relative to the pelvis, :mod:`exo_sim.core.sim.sensors`).
    :param bio_nm, total_nm: (6,) LEG_JOINTS order. :param exo_nm: (4,) EXO_JOINTS order.
    :param pelvis_x_m, pelvis_vx_mps: forward position and velocity along the ground.
    :param grf_n: (2,) left, right normal force. :param fell: the human fell this step.
    :param assist_force_n: pelvis support force magnitude (0 unless a curriculum aid is on).
    :param phase: reference gait phase, cycles since the start (0 = right heel strike).
    :param speed_input_mps: the policy's speed input during this step (the commanded speed,
        or the speed regulator's output).
    """

    time_s: float
    angle_rad: np.ndarray
    velocity_rad_s: np.ndarray
    bio_nm: np.ndarray
    total_nm: np.ndarray
    exo_nm: np.ndarray
    pelvis_x_m: float
    pelvis_vx_mps: float
    grf_n: np.ndarray
    fell: bool
    assist_force_n: float
    phase: float = 0.0
    speed_input_mps: float = 0.0


def speed_input_range_mps(policy: WalkPolicy | None) -> tuple[float, float]:
    """Return the (lo, hi) speed inputs in m/s that the policy was trained on.

    That is its card's ``speed_input_range_mps`` (written by a training run with the speed
    loop in the environment), else the commanded range of the task distribution, 0.65-2.0.
    """
    card = getattr(policy, 'card', None) or {}
    lo, hi = card.get('speed_input_range_mps', FULL_RANGES.speed_mps)
    return float(lo), float(hi)


def policy_foot(policy: WalkPolicy | None) -> str:
    """Return the foot model the policy was trained with: its card's ``foot_model``.

    A card without it (every policy trained before the toes existed) means ``'capsule'``.
    """
    card = getattr(policy, 'card', None) or {}
    return str(card.get('foot_model', 'capsule'))


def default_policy_dir(name: str = DEFAULT_POLICY_NAME) -> Path | None:
    """models/<name> of the repository, if present (EXO_REPO_ROOT or above this file).

    :param name: the policy folder under models/ (default the planar human's).
    """
    roots = [Path(os.environ['EXO_REPO_ROOT'])] if os.environ.get('EXO_REPO_ROOT') else []
    roots += list(Path(__file__).resolve().parents)
    for root in roots:
        cand = root / 'models' / name
        if (cand / 'policy_card.json').is_file():
            return cand
    return None


def resolve_policy(policy: str | os.PathLike | WalkPolicy | None) -> WalkPolicy | None:
    """Load a policy folder; '' / None = the default (None if absent); 'none' = no policy."""
    if isinstance(policy, WalkPolicy):
        return policy
    if policy is None or str(policy) == '':
        folder = default_policy_dir()
        return load_policy(folder) if folder else None
    if str(policy).lower() == 'none':
        return None
    return load_policy(policy)


class SimRunner:
    """Steps one walk; the exo command is set by the caller (:meth:`set_exo_command`)."""

    joint_names = LEG_JOINTS
    exo_joint_names = EXO_JOINTS

    def __init__(self, config: WalkConfig = WalkConfig(),
                 policy: WalkPolicy | None = None, *,
                 sim_factory: Callable[[SimConfig], HumanSim] = HumanSim) -> None:
        self.config = config
        self.policy = policy
        sim_cfg = replace(SimConfig(), physics_dt_s=config.physics_dt_s,
                          control_dt_s=config.control_dt_s,
                          actuation_delay_s=config.actuation_delay_s,
                          foot=config.foot or policy_foot(policy))
        ranges = TaskRanges(speed_mps=(config.speed_mps, config.speed_mps))
        lo, hi = speed_input_range_mps(policy)
        regulator = (SpeedRegulatorConfig(min_input_mps=lo, max_input_mps=hi)
                     if config.speed_regulation else None)
        self.env = ExoWalkEnv(ranges, max_episode_steps=2 ** 62, assist_scale=0.0,
                              sim_config=sim_cfg, random_phase_init=False,
                              sim_factory=sim_factory, speed_regulator=regulator)
        self.resets = 0
        self.reset()
        #: reference gait of the commanded speed (summaries compare with it)
        self.command_gait = self.env.gait

    def reset(self) -> np.ndarray:
        """Start again at the reference pose (phase 0); returns the observation."""
        c = self.config
        self.obs, _ = self.env.reset(seed=c.seed + self.resets, options={
            'speed_mps': c.speed_mps, 'slope_deg': c.slope_deg, 'height_m': c.height_m,
            'mass_kg': c.mass_kg, 'phase': 0.0, 'style': c.style})
        self.resets += 1
        self.fell = False
        return self.obs

    @property
    def time_s(self) -> float:
        """Simulated time since the last reset, s."""
        return self.env.sim.time_s

    @property
    def body_mass_kg(self) -> float:
        """Simulated body mass, kg."""
        return self.env.sim.body.mass_kg

    def set_exo_command(self, torque_nm: np.ndarray) -> None:
        """Exo torque command (4,) N*m, EXO_JOINTS order; applied after the actuation delay."""
        self.env.set_exo_command(torque_nm)

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the current (6,) sensed angles rad and velocities rad/s (LEG_JOINTS order).

        Hip angles are relative to the pelvis (model angle + ``PELVIS_TILT_RAD``).
        """
        return sensed_angles(self.env.sim.joint_angles()), self.env.sim.joint_velocities()

    def step(self) -> StepRecord:
        """Advance one control step with the policy's action (zeros without a policy)."""
        action = self.policy(self.obs) if self.policy is not None else np.zeros(6)
        speed_input = self.env.speed_mps
        # the env's speed regulator (if on) sets the input for the next step
        self.obs, _, terminated, _, info = self.env.step(action)
        self.fell = bool(terminated)
        sim = self.env.sim
        (x, _, _), (vx, _, _) = sim.root_state()
        st = self.env.last_info
        return StepRecord(time_s=sim.time_s, angle_rad=sensed_angles(sim.joint_angles()),
                          velocity_rad_s=sim.joint_velocities(), bio_nm=st.bio_nm,
                          total_nm=st.total_nm, exo_nm=st.exo_nm, pelvis_x_m=float(x),
                          pelvis_vx_mps=float(vx), grf_n=st.grf_n, fell=self.fell,
                          assist_force_n=info['assist_force_n'], phase=self.env.phase,
                          speed_input_mps=speed_input)
