"""Stepping the planar human: PD targets in, joint torques split into biological and exo parts.

Actuation model (paper Fig. 1): the human control policy gives PD targets; the PD torque
``tau_total = kp * (q_target - q) - kd * qdot`` is the TOTAL joint torque; the exoskeleton
torque ``tau_exo`` (hips and knees, +/-50 N*m, after the actuation delay) is part of it, and the
human's biological moment is ``tau_bio = tau_total - tau_exo``. In MuJoCo the exo motor applies
``tau_exo`` and the biological PD actuator gets the shifted target ``q_target - tau_exo / kp``, so
its force is exactly ``tau_total - tau_exo`` at every physics step (the PD is evaluated by
MuJoCo, with the kd term integrated implicitly by ``implicitfast``). The biological actuator is
bounded by the human torque limit (model_builder.BIO_LIMIT_PER_KG); when it saturates,
``tau_total`` is bio + exo (not the unbounded PD). Motion therefore depends on the targets only,
the exo torque changes the split (as in the paper's formulation).

Timing: physics ``physics_dt_s`` (default 2 ms), control ``control_dt_s`` (default 10 ms = 100 Hz,
an integer multiple). Reported torques are means over the physics steps of a control step.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math

import mujoco
import numpy as np

from exo_sim.core.sim.anthropometry import Anthropometry, make_anthropometry, MEDIAN_HEIGHT_M, \
    MEDIAN_MASS_KG
from exo_sim.core.sim.delay import DelayLine, effective_delay_s
from exo_sim.core.errors import ConfigError
from exo_sim.core.sim.model_builder import build_model, EXO_JOINTS, EXO_MAX_TORQUE_NM, \
    joint_kind, KD_PER_KG, KP_PER_KG, LEG_JOINTS, ModelOptions, set_slope

MAX_SLOPE_DEG = 15.0


@dataclass(frozen=True)
class SimConfig:
    """Simulation settings (validated).

    :param height_m: body height, m. :param mass_kg: body mass, kg.
    :param slope_deg: incline positive, deg, |slope| <= 15.
    :param physics_dt_s: MuJoCo step, s. :param control_dt_s: control step, s (multiple of it).
    :param actuation_delay_s: exo command to exo torque delay, s (rounded up to physics steps).
    :param strict_body: restrict the body to the paper's size range.
    :param foot: foot model, one of ``model_builder.FOOT_MODELS`` (``'capsule'``: one rigid sole;
        ``'toes'``: a passive toe joint, :mod:`exo_sim.core.sim.model_builder`).
    """

    height_m: float = MEDIAN_HEIGHT_M
    mass_kg: float = MEDIAN_MASS_KG
    slope_deg: float = 0.0
    physics_dt_s: float = 0.002
    control_dt_s: float = 0.01
    actuation_delay_s: float = 0.025
    strict_body: bool = True
    foot: str = 'capsule'

    def __post_init__(self) -> None:
        ModelOptions(foot=self.foot)  # a foot model that exists
        if abs(self.slope_deg) > MAX_SLOPE_DEG:
            raise ConfigError(f'slope_deg must be within +/-{MAX_SLOPE_DEG}, got '
                              f'{self.slope_deg}')
        ratio = self.control_dt_s / self.physics_dt_s
        if not self.physics_dt_s > 0 or abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ConfigError(f'control_dt_s ({self.control_dt_s}) must be a positive integer '
                              f'multiple of physics_dt_s ({self.physics_dt_s})')
        effective_delay_s(self.actuation_delay_s, self.physics_dt_s)

    @property
    def n_substeps(self) -> int:
        """Physics steps per control step."""
        return int(round(self.control_dt_s / self.physics_dt_s))


@dataclass
class StepInfo:
    """Per control step outputs (N*m, N); arrays in LEG_JOINTS / EXO_JOINTS order.

    :param total_nm: (6,) total joint torque = bio + exo.
    :param bio_nm: (6,) biological moment.
    :param exo_nm: (4,) exo torque actually applied (delayed, clipped; mean over the step).
    :param grf_n: (2,) normal ground reaction force of left, right foot, N (mean over step).
    """

    total_nm: np.ndarray
    bio_nm: np.ndarray
    exo_nm: np.ndarray
    grf_n: np.ndarray = field(default_factory=lambda: np.zeros(2))


class HumanSim:
    """One simulated human: model, data, named-index lookups, delay line, assist force."""

    def __init__(self, config: SimConfig = SimConfig(),
                 anthropometry: Anthropometry | None = None) -> None:
        self.config = config
        self.body = anthropometry or make_anthropometry(config.height_m, config.mass_kg,
                                                        strict=config.strict_body)
        self.model = self._build_model()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._qadr = np.array([m.joint(j).qposadr[0] for j in LEG_JOINTS])
        self._dadr = np.array([m.joint(j).dofadr[0] for j in LEG_JOINTS])
        root = ('root_x', 'root_z', 'root_pitch')
        self._root_q = np.array([m.joint(j).qposadr[0] for j in root])
        self._root_d = np.array([m.joint(j).dofadr[0] for j in root])
        self._bio_act = self._bio_actuator_ids()
        self._exo_act = np.array([m.actuator('exo_' + j).id for j in EXO_JOINTS])
        self._exo_in_leg = np.array([LEG_JOINTS.index(j) for j in EXO_JOINTS])
        self._kp = np.array([KP_PER_KG[joint_kind(j)] * self.body.mass_kg for j in LEG_JOINTS])
        self._kd = np.array([KD_PER_KG[joint_kind(j)] * self.body.mass_kg for j in LEG_JOINTS])
        # the sole geoms of each side (the rear foot, and the toes of the 'toes' foot)
        self._foot_geoms = tuple(
            frozenset(m.geom(name).id for name in (f'foot_{side}', f'toes_{side}')
                      if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name) >= 0)
            for side in ('l', 'r'))
        self._ground = m.geom('ground').id
        self._pelvis = m.body('pelvis').id
        self._site_ids = {s: m.site(s).id for s in ('heel_l', 'toe_l', 'heel_r', 'toe_r')}
        self.delay = DelayLine(config.actuation_delay_s, config.physics_dt_s, len(EXO_JOINTS))
        self.time_s = 0.0
        self._force6 = np.zeros(6)
        mujoco.mj_forward(m, self.data)

    def _build_model(self) -> mujoco.MjModel:
        """Compile this simulator's MJCF (torque-driven; subclasses may build a variant)."""
        return build_model(self.body, ModelOptions(physics_dt_s=self.config.physics_dt_s,
                                                   slope_deg=self.config.slope_deg,
                                                   foot=self.config.foot))

    def _bio_actuator_ids(self) -> np.ndarray:
        """Actuator ids of the biological PD actuators, LEG_JOINTS order."""
        return np.array([self.model.actuator('bio_' + j).id for j in LEG_JOINTS])

    # ----- state -----
    @property
    def kp(self) -> np.ndarray:
        """(6,) PD stiffness, N*m/rad."""
        return self._kp.copy()

    @property
    def kd(self) -> np.ndarray:
        """(6,) PD damping, N*m*s/rad."""
        return self._kd.copy()

    def joint_angles(self) -> np.ndarray:
        """(6,) flexion-positive angles, rad, LEG_JOINTS order."""
        return self.data.qpos[self._qadr].copy()

    def joint_velocities(self) -> np.ndarray:
        """(6,) rad/s."""
        return self.data.qvel[self._dadr].copy()

    def root_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(x m, z m, pitch rad) of the pelvis (hip centre) and their velocities.

        z is the height above the ground; pitch positive = forward lean.
        """
        pos = self.data.qpos[self._root_q].copy()
        pos[1] += self.body.leg_length_m  # the slide joint is relative to the body's pos
        return pos, self.data.qvel[self._root_d].copy()

    def set_slope(self, slope_deg: float) -> None:
        """Change the slope (gravity direction) in place."""
        if abs(slope_deg) > MAX_SLOPE_DEG:
            raise ConfigError(f'slope_deg must be within +/-{MAX_SLOPE_DEG}, got {slope_deg}')
        set_slope(self.model, slope_deg)

    def reset_to(self, q: np.ndarray, qd: np.ndarray, *, speed_mps: float = 0.0,
                 pitch_rad: float = 0.0, stance_side: int | None = None) -> None:
        """Put the human in pose ``q`` (6,) with joint velocities ``qd`` (6,), pitch and speed.

        The root height is set so that the lowest foot point touches the ground (z = 0);
        the root's forward velocity is ``speed_mps``. Clears the delay line and the time.
        """
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[self._qadr] = q
        d.qvel[self._dadr] = qd
        d.qpos[self._root_q] = (0.0, 0.0, pitch_rad)
        mujoco.mj_kinematics(self.model, d)
        lowest = min(d.site_xpos[i][2] for i in self._site_ids.values())
        d.qpos[self._root_q[1]] -= lowest - 1e-4
        # Moving forward; vertical velocity zero (the stance foot carries the body).
        d.qvel[self._root_d[0]] = speed_mps
        mujoco.mj_forward(self.model, d)
        self.delay.reset()
        self.time_s = 0.0

    def set_assist_force(self, force_x_n: float, force_z_n: float,
                         pitch_torque_nm: float = 0.0) -> None:
        """External force (N) and pitch torque (N*m, +y) on the pelvis, ground frame.

        A curriculum aid only; zero in evaluation.
        """
        self.data.xfrc_applied[self._pelvis, 0] = force_x_n
        self.data.xfrc_applied[self._pelvis, 2] = force_z_n
        self.data.xfrc_applied[self._pelvis, 4] = pitch_torque_nm

    # ----- stepping -----
    def step(self, target_rad: np.ndarray, exo_command_nm: np.ndarray | None = None) -> StepInfo:
        """Advance one control step.

        :param target_rad: (6,) PD targets, rad, LEG_JOINTS order.
        :param exo_command_nm: (4,) exo torque command issued now (EXO_JOINTS order), N*m; it
            takes effect after the actuation delay (see delay.py), clipped to +/-50 N*m.
            None = zeros.
        """
        cmd = np.zeros(len(EXO_JOINTS)) if exo_command_nm is None else np.asarray(
            exo_command_nm, dtype=float)
        self.delay.push(self.time_s, np.clip(np.nan_to_num(cmd), -EXO_MAX_TORQUE_NM,
                                             EXO_MAX_TORQUE_NM))
        d, m = self.data, self.model
        target = np.array(target_rad, dtype=float)
        kp_exo = self._kp[self._exo_in_leg]
        bio_sum = np.zeros(6)
        exo_sum = np.zeros(len(EXO_JOINTS))
        grf_sum = np.zeros(2)
        n = self.config.n_substeps
        dt = self.config.physics_dt_s
        for i in range(n):
            exo = self.delay.value_at(self.time_s + i * dt)
            ctrl = target.copy()
            ctrl[self._exo_in_leg] -= exo / kp_exo
            d.ctrl[self._bio_act] = ctrl
            d.ctrl[self._exo_act] = exo
            mujoco.mj_step(m, d)
            bio_sum += d.actuator_force[self._bio_act]
            exo_sum += exo
            grf_sum += self._foot_normal_forces()
        self.time_s += self.config.control_dt_s
        bio = bio_sum / n
        exo_mean = exo_sum / n
        total = bio.copy()
        total[self._exo_in_leg] += exo_mean
        return StepInfo(total_nm=total, bio_nm=bio, exo_nm=exo_mean, grf_n=grf_sum / n)

    def _foot_normal_forces(self) -> np.ndarray:
        d = self.data
        out = np.zeros(2)
        for i in range(d.ncon):
            con = d.contact[i]
            for side in (0, 1):
                if con.geom1 in self._foot_geoms[side] or con.geom2 in self._foot_geoms[side]:
                    mujoco.mj_contactForce(self.model, d, i, self._force6)
                    out[side] += self._force6[0]
        return out

    def pd_torque(self, target_rad: np.ndarray) -> np.ndarray:
        """(6,) unbounded PD torque at the current state for targets ``target_rad``, N*m."""
        return self._kp * (target_rad - self.joint_angles()) - self._kd * self.joint_velocities()

    def foot_positions(self) -> np.ndarray:
        """(4, 3) world positions of heel_l, toe_l, heel_r, toe_r sites, m."""
        return np.stack([self.data.site_xpos[i].copy() for i in self._site_ids.values()])


def standing_pose() -> tuple[np.ndarray, np.ndarray]:
    """Zero joint angles and velocities (upright)."""
    return np.zeros(6), np.zeros(6)


def wrap_angle(x: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (x + math.pi) % (2 * math.pi) - math.pi
