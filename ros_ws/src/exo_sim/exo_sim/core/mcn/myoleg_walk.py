"""Headless MyoLeg walk (``exo-sim walk --human myoleg``): controller -> MCN -> muscles.

At every physics step (2 ms):

    tau_des = clip(tau_human - tau_exo, +/- BIO_LIMIT_PER_KG x mass)      (N*m, LEG_JOINTS)

``tau_human`` is the desired biological torque of the human controller: the reference-tracking
controller (:class:`~exo_sim.core.sim.myoleg_control.ReferenceTrackingController`) plus,
with a trained MyoLeg policy (``models/human_policy_myoleg``, PPO in
:mod:`exo_sim.core.hcn.myoleg_env`), the policy's residual torque, recomputed every control
step from the observation of :func:`~exo_sim.core.mcn.myoleg_policy.policy_observation`
exactly as in training; ``tau_exo`` the exo torque at hips and knees after the
actuation delay (the exo motors are ideal +/-50 N*m motors), so the muscles are asked for the
rest. The MyoLeg MCN (``models/mcn_myoleg``) maps ``(q, qd, tau_des)`` to 80 activations; with
MuJoCo's activation dynamics on, the excitation is the one that moves each activation to the
MCN's output in one step where it can (the inverse of MuJoCo's first-order dynamics, as
:meth:`exo_sim.core.mcn.walk.MuscleHumanSim._compensated`), clipped to [0, 1].

The achieved biological torque is MuJoCo's actuator force on the six leg joints (through the
knee couplings, :meth:`MyoLegModel.task_jacobian`) minus the exo torque. :class:`MyoLegRunner`
has the interface of :class:`~exo_sim.core.walk.runner.SimRunner` that
:func:`~exo_sim.core.walk.walk.drive_walk` and :func:`~exo_sim.core.walk.walk.walk_summary`
use, so ``summary.json`` has the fields of ``exo-sim walk`` plus ``human_model`` ('myoleg'),
``muscle_count``, ``effort.activation_sq_mean`` (mean over the kept control steps of the sum
over muscles of the squared activation), ``muscle`` (tracking error per joint), ``policy``
(the MyoLeg policy's folder or null) and ``human_controller`` (which controller ran).

A fall: pelvis below 0.6 x its standing height above the ground, or |pitch| > 1 rad.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import mujoco
import numpy as np

from exo_sim.core.mcn.network import ANGLE_SCALE_RAD, NumpyMcn, TORQUE_SCALE_NM, \
    VELOCITY_SCALE_RAD_S
from exo_sim.core.mcn.walk import muscle_summary
from exo_sim.core.sim.delay import DelayLine
from exo_sim.core.sim.model_builder import BIO_LIMIT_PER_KG, EXO_JOINTS, EXO_MAX_TORQUE_NM, \
    joint_kind, LEG_JOINTS
from exo_sim.core.hcn.policy import WalkPolicy
from exo_sim.core.mcn.myoleg_policy import CONTROLLER_NAME, controller_description, \
    foot_contact, policy_observation, RESIDUAL_NM_PER_KG, ResidualController
from exo_sim.core.sim.muscles import ACTIVATION_TIME_CONSTANTS_S
from exo_sim.core.sim.myoleg import MyoLegModel, MyoLegOptions
from exo_sim.core.sim.myoleg_control import ReferenceTrackingController, TrackingGains
from exo_sim.core.sim.reference import ReferenceLibrary
from exo_sim.core.walk.runner import StepRecord, WalkConfig

_EXO_IN_LEG = np.array([LEG_JOINTS.index(j) for j in EXO_JOINTS])
#: fall when the pelvis drops below this fraction of its standing height, or tilts past 1 rad
FALL_HEIGHT_FRACTION = 0.6
FALL_PITCH_RAD = 1.0
HUMAN_MODEL = 'myoleg'


@dataclass
class MyoLegStepRecord(StepRecord):
    """:class:`StepRecord` plus muscle data, means over the physics steps of a control step.

    :param desired_nm: (6,) desired biological torque given to the MCN, N*m.
    :param error_sq_nm2: (6,) mean squared tracking error (achieved - desired), N*m^2.
    :param activation: (n_muscles,) activation state, 0..1.
    :param clipped: (6,) fraction of physics steps whose desired torque hit the human limit.
    :param activation_sq_sum: mean over the physics steps of sum_muscles a^2.
    """

    desired_nm: np.ndarray = field(default_factory=lambda: np.zeros(6))
    error_sq_nm2: np.ndarray = field(default_factory=lambda: np.zeros(6))
    activation: np.ndarray = field(default_factory=lambda: np.zeros(0))
    clipped: np.ndarray = field(default_factory=lambda: np.zeros(6))
    activation_sq_sum: float = 0.0


class MyoLegHumanSim:
    """One MyoLeg human stepped at the control rate (see the module docstring).

    :param options: body, slope, physics step, sagittal, activation dynamics.
    :param mcn: MyoLeg MCN (:func:`~exo_sim.core.mcn.myoleg_mcn.load_myoleg_mcn`).
    :param control_dt_s: control step (a multiple of the physics step), s.
    :param actuation_delay_s: exo command to torque delay, s.
    :param compensate_activation: drive the excitation so the activation reaches the MCN's
        output (dynamics on); False = excitation = MCN output.
    """

    def __init__(self, options: MyoLegOptions, mcn: NumpyMcn, *, control_dt_s: float = 0.01,
                 actuation_delay_s: float = 0.025, compensate_activation: bool = True) -> None:
        self.body = MyoLegModel(options)
        self.model, self.options = self.body.model, options
        self.data = mujoco.MjData(self.model)
        self.mcn = mcn
        self.n_substeps = int(round(control_dt_s / options.physics_dt_s))
        self.control_dt_s = self.n_substeps * options.physics_dt_s
        self.delay = DelayLine(actuation_delay_s, options.physics_dt_s, len(EXO_JOINTS))
        self.compensate_activation = compensate_activation
        self.limit_nm = np.array([BIO_LIMIT_PER_KG[joint_kind(j)] for j in LEG_JOINTS]) \
            * self.body.mass_kg
        tau_act, tau_deact = ACTIVATION_TIME_CONSTANTS_S
        self._k_act = tau_act / options.physics_dt_s
        self._k_deact = tau_deact / options.physics_dt_s
        adr = self.body.act_adr
        # the muscles' activation states as a slice when contiguous (cheaper than an index)
        self._act = (slice(int(adr[0]), int(adr[-1]) + 1)
                     if adr is not None and np.array_equal(adr, np.arange(adr[0], adr[-1] + 1))
                     else adr)
        self.time_s = 0.0
        self.standing_pelvis_z_m = 0.0
        self._grf = np.zeros(2)
        self._fresh = True

    # ----- state
    def root_state(self) -> tuple[np.ndarray, np.ndarray]:
        """(x m, z m, pitch rad) of the root and their rates (sagittal model)."""
        b = self.body
        return self.data.qpos[b.root_qadr].copy(), self.data.qvel[b.root_dadr].copy()

    def pelvis_height_m(self) -> float:
        """Pelvis origin height above the ground, m."""
        return float(self.data.xpos[self.body.pelvis_body][2])

    def reset_to(self, angles_rad: np.ndarray, velocities_rad_s: np.ndarray, *,
                 speed_mps: float = 0.0, pitch_rad: float = 0.0) -> None:
        """Pose the legs, put the lowest foot point on the ground, move forward at a speed."""
        m, d, b = self.model, self.data, self.body
        mujoco.mj_resetData(m, d)
        b.set_joints(d, np.asarray(angles_rad, float), np.asarray(velocities_rad_s, float))
        d.qpos[b.root_qadr[2]] = pitch_rad
        mujoco.mj_kinematics(m, d)
        d.qpos[b.root_qadr[1]] -= b.lowest_foot_z(d) - 1e-4
        d.qvel[b.root_dadr[0]] = speed_mps
        mujoco.mj_forward(m, d)
        upright = mujoco.MjData(m)
        mujoco.mj_kinematics(m, upright)
        self.standing_pelvis_z_m = float(upright.xpos[b.pelvis_body][2]
                                         - b.lowest_foot_z(upright))
        self.delay.reset()
        self.time_s = 0.0
        self._fresh = True
        b.foot_normal_forces(d, self._grf)

    def fallen(self) -> bool:
        """Tell whether the pelvis is too low or the trunk tilted too far."""
        pitch = float(self.data.qpos[self.body.root_qadr[2]])
        return (self.pelvis_height_m() < FALL_HEIGHT_FRACTION * self.standing_pelvis_z_m
                or abs(pitch) > FALL_PITCH_RAD)

    def _excitation(self, act: np.ndarray, target: np.ndarray) -> np.ndarray:
        # MuJoCo's muscle time constant: tau_act (0.5 + 1.5 a) rising, tau_deact / (0.5 + 1.5 a)
        # falling; ctrl = a + tau (target - a) / dt reaches the target in one step
        f = 0.5 + 1.5 * act
        gain = np.where(target > act, self._k_act * f, self._k_deact / f)
        e = act + gain * (target - act)
        return np.minimum(np.maximum(e, 0.0, out=e), 1.0, out=e)

    # ----- stepping
    def step(self, controller: ReferenceTrackingController | ResidualController,
             exo_command_nm: np.ndarray | None = None) -> dict[str, np.ndarray]:
        """Advance one control step; return means over its physics steps.

        Keys: ``bio_nm`` (6,), ``exo_nm`` (4,), ``grf_n`` (2,) (at the end of the step),
        ``desired_nm`` (6,),
        ``error_sq_nm2`` (6,), ``activation`` (n_muscles,), ``clipped`` (6,),
        ``activation_sq_sum`` (1,).
        """
        cmd = np.zeros(len(EXO_JOINTS)) if exo_command_nm is None else np.asarray(
            exo_command_nm, dtype=float)
        self.delay.push(self.time_s, np.clip(np.nan_to_num(cmd), -EXO_MAX_TORQUE_NM,
                                             EXO_MAX_TORQUE_NM))
        m, d, b = self.model, self.data, self.body
        nm = b.n_muscles
        sums = {'bio_nm': np.zeros(6), 'exo_nm': np.zeros(4),
                'desired_nm': np.zeros(6), 'error_sq_nm2': np.zeros(6),
                'activation': np.zeros(nm), 'clipped': np.zeros(6),
                'activation_sq_sum': np.zeros(1)}
        dt = self.options.physics_dt_s
        x = np.empty(18)
        torque_in = 1.0 / (TORQUE_SCALE_NM * b.strength)
        (_, _, pitch), (vx, _, pitch_rate) = self.root_state()
        bias = controller.torque_bias(self.time_s, pitch, pitch_rate, vx, self._grf)
        for i in range(self.n_substeps):
            exo = self.delay.value_at(self.time_s + i * dt)
            q, qd = d.qpos[b.qadr], d.qvel[b.dadr]
            raw = controller.desired_torque(bias, q, qd)
            raw[_EXO_IN_LEG] -= exo
            des = np.minimum(np.maximum(raw, -self.limit_nm), self.limit_nm)
            # the MCN's input (network.mcn_inputs) written into one buffer
            x[:6] = q * (1.0 / ANGLE_SCALE_RAD)
            x[6:12] = qd * (1.0 / VELOCITY_SCALE_RAD_S)
            x[12:] = des * torque_in
            a = self.mcn.forward_inputs(x)
            if b.act_adr is not None:
                if self._fresh:
                    d.act[self._act] = a
                d.ctrl[b.muscle_ids] = (self._excitation(d.act[self._act], a)
                                        if self.compensate_activation else a)
            else:
                d.ctrl[b.muscle_ids] = a
            self._fresh = False
            d.ctrl[b.exo_ids] = exo
            mujoco.mj_step(m, d)
            # qfrc_actuator and act are those of the pre-step state (forward of mj_step);
            # q is a copy of the pre-step angles
            bio = b.leg_torque(q, d.qfrc_actuator)
            bio[_EXO_IN_LEG] -= exo
            act = d.act[self._act] if b.act_adr is not None else a
            sums['bio_nm'] += bio
            sums['exo_nm'] += exo
            sums['desired_nm'] += des
            sums['error_sq_nm2'] += (bio - des) ** 2
            sums['activation'] += act
            sums['clipped'] += raw != des
            sums['activation_sq_sum'] += float(act @ act)
        self.time_s += self.control_dt_s
        out = {k: v / self.n_substeps for k, v in sums.items()}
        # contact forces once per control step (the controller reads them at that rate)
        out['grf_n'] = b.foot_normal_forces(d, self._grf).copy()
        return out


class MyoLegRunner:
    """Steps one MyoLeg walk with the interface of ``SimRunner`` used by ``drive_walk``.

    :param policy: trained MyoLeg policy (:func:`~exo_sim.core.mcn.myoleg_policy.
        resolve_myoleg_policy`) whose residual is added to the controller's torque every
        control step; None = the controller alone.
    """

    joint_names = LEG_JOINTS
    exo_joint_names = EXO_JOINTS

    def __init__(self, config: WalkConfig, mcn: NumpyMcn, *, policy: WalkPolicy | None = None,
                 gains: TrackingGains = TrackingGains(), sagittal: bool = True,
                 activation_dynamics: bool = True, compensate_activation: bool = True) -> None:
        self.config = config
        self.policy = policy
        self.sim = MyoLegHumanSim(
            MyoLegOptions(height_m=config.height_m, mass_kg=config.mass_kg,
                          slope_deg=config.slope_deg, physics_dt_s=config.physics_dt_s,
                          sagittal=sagittal, activation_dynamics=activation_dynamics),
            mcn, control_dt_s=config.control_dt_s, actuation_delay_s=config.actuation_delay_s,
            compensate_activation=compensate_activation)
        leg_length_m = 0.530 * config.height_m  # Winter's hip-to-sole fraction of height
        #: reference gait of the commanded speed (summaries compare with it)
        self.command_gait = ReferenceLibrary().gait(config.speed_mps, leg_length_m,
                                                    config.style)
        self.controller = ResidualController(ReferenceTrackingController(
            self.command_gait, self.sim.body.mass_kg, gains))
        self._exo_cmd = np.zeros(len(EXO_JOINTS))
        # the policy's observation of the last control step's contacts and exo torque
        self._contact = np.zeros(2)
        self._exo_nm = np.zeros(len(EXO_JOINTS))
        self.fell = False
        #: called with the runner after every control step (e.g. to render frames)
        self.after_step: Callable[['MyoLegRunner'], None] | None = None
        self.reset()

    def reset(self) -> None:
        """Start at the reference pose of phase 0 with the commanded forward speed."""
        q, qd = self.command_gait.joint_targets(0.0)
        self.sim.reset_to(q, qd, speed_mps=self.config.speed_mps)
        self.controller.reset()
        self._contact = np.zeros(2)
        self._exo_nm = np.zeros(len(EXO_JOINTS))
        self.fell = False

    @property
    def time_s(self) -> float:
        """Simulated time since the reset, s."""
        return self.sim.time_s

    @property
    def body_mass_kg(self) -> float:
        """Simulated body mass, kg."""
        return self.sim.body.mass_kg

    @property
    def muscle_count(self) -> int:
        """Number of muscles of the human model."""
        return self.sim.body.n_muscles

    def set_exo_command(self, torque_nm: np.ndarray) -> None:
        """Exo torque command (4,) N*m, EXO_JOINTS order; applied after the actuation delay."""
        self._exo_cmd = np.asarray(torque_nm, dtype=float).copy()

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Return the (6,) sensed angles rad and velocities rad/s, LEG_JOINTS order."""
        d = self.sim.data
        return self.sim.body.joint_angles(d), self.sim.body.joint_velocities(d)

    def step(self) -> MyoLegStepRecord:
        """Advance one control step; the policy's residual is computed first, from the state."""
        if self.policy is not None:
            cfg = self.config
            obs = policy_observation(self.sim, self.controller.phase(self.sim.time_s),
                                     cfg.speed_mps, cfg.slope_deg, self._contact, self._exo_nm)
            self.controller.residual_nm = RESIDUAL_NM_PER_KG * self.body_mass_kg \
                * self.policy(obs)
        out = self.sim.step(self.controller, self._exo_cmd)
        self._contact = foot_contact(out['grf_n'])
        self._exo_nm = out['exo_nm']
        self.fell = self.sim.fallen()
        (x, _, _), (vx, _, _) = self.sim.root_state()
        q, qd = self.joint_state()
        if self.after_step is not None:
            self.after_step(self)
        total = out['bio_nm'].copy()
        total[_EXO_IN_LEG] += out['exo_nm']
        return MyoLegStepRecord(
            time_s=self.sim.time_s, angle_rad=q, velocity_rad_s=qd, bio_nm=out['bio_nm'],
            total_nm=total, exo_nm=out['exo_nm'], pelvis_x_m=float(x),
            pelvis_vx_mps=float(vx), grf_n=out['grf_n'], fell=self.fell, assist_force_n=0.0,
            phase=self.controller.phase(self.sim.time_s), speed_input_mps=self.config.speed_mps,
            desired_nm=out['desired_nm'], error_sq_nm2=out['error_sq_nm2'],
            activation=out['activation'], clipped=out['clipped'],
            activation_sq_sum=float(out['activation_sq_sum'][0]))


def effort_summary(records: list[MyoLegStepRecord], warmup_s: float) -> dict:
    """``effort`` of summary.json: mean over the kept steps of sum_muscles a^2."""
    if not records:
        return {'activation_sq_mean': None}
    t = np.array([r.time_s for r in records])
    keep = t > warmup_s if t[-1] > 2 * warmup_s else np.ones(len(t), bool)
    sq = np.array([r.activation_sq_sum for r in records])[keep]
    return {'activation_sq_mean': round(float(sq.mean()), 5),
            'units': 'mean over control steps of the sum over muscles of activation^2'}


@dataclass
class MyoLegWalkResult:
    """Summary dict and the step records of a MyoLeg walk."""

    summary: dict
    records: list[MyoLegStepRecord]


def run_myoleg_walk(config: WalkConfig, duration_s: float, *, mcn: NumpyMcn,
                    ecn: str | None = None, policy: WalkPolicy | None = None,
                    gains: TrackingGains = TrackingGains(),
                    compensate_activation: bool = True,
                    progress: Callable[[float, float], None] | None = None,
                    after_step: Callable[[MyoLegRunner], None] | None = None
                    ) -> MyoLegWalkResult:
    """Walk the MyoLeg human for ``duration_s`` simulated seconds or until it falls.

    :param ecn: ECN model name or folder in the loop (as ``exo-sim walk``); None = exo off.
    :param policy: trained MyoLeg policy (residual on the controller); None = controller alone.
    :param after_step: called with the runner after every control step (frames).
    :returns: ``exo-sim walk``'s summary fields plus ``human_model``, ``muscle_count``,
        ``effort``, ``muscle`` (tracking per joint, activations), ``human_controller``.
    """
    from exo_sim.core.walk.summary import WARMUP_S
    from exo_sim.core.walk.walk import drive_walk, walk_summary
    runner = MyoLegRunner(config, mcn, policy=policy, gains=gains,
                          compensate_activation=compensate_activation)
    runner.after_step = after_step
    records, wall, ecn_info = drive_walk(runner, duration_s, ecn=ecn, progress=progress)
    summary = walk_summary(runner, records, wall, duration_s=duration_s, policy=policy,
                           ecn_info=ecn_info, extra={
                               'human_model': HUMAN_MODEL,
                               'muscle_count': runner.muscle_count,
                               'effort': effort_summary(records, WARMUP_S),
                               'model': 'MyoLeg (myo-sim myolegs, sagittal pelvis), MCN',
                               'human_controller': controller_description(policy),
                               'mcn': mcn.card.get('path'),
                               'activation_dynamics': runner.sim.options.activation_dynamics,
                               'activation_compensation': compensate_activation})
    summary['muscle'] = {k: v for k, v in muscle_summary(records).items()
                         if k not in ('mean_activation',)}
    summary['muscle']['mean_activation_all'] = (
        round(float(np.mean([r.activation for r in records])), 4) if records else None)
    return MyoLegWalkResult(summary=summary, records=records)


__all__ = ['CONTROLLER_NAME', 'FALL_HEIGHT_FRACTION', 'HUMAN_MODEL', 'MyoLegHumanSim',
           'MyoLegRunner', 'MyoLegStepRecord', 'MyoLegWalkResult', 'effort_summary',
           'run_myoleg_walk']
