"""Closed-loop musculoskeletal walk (``exo-sim mcn-walk``): HCN -> PD torque -> MCN -> muscles.

The paper's second tier (Fig. 2): the human control policy (HCN, ``models/human_policy``) gives
PD targets at 100 Hz exactly as in the torque-driven walk; at every physics step the desired
biological torque is the same PD law as :mod:`exo_sim.core.sim.simulator` minus the exoskeleton
torque,

    tau_des = clip(kp (q_target - q) - kd qdot - tau_exo, +/- human torque limit)   (N*m, 6)

(``tau_exo`` only at hips and knees, after the actuation delay; the limit is
``model_builder.BIO_LIMIT_PER_KG`` x mass, as the torque model's actuator range), the MCN
(``models/mcn``) turns ``(q, qdot, tau_des)`` into 18 activations, and MuJoCo's Hill muscles of
:mod:`exo_sim.core.sim.muscles` produce the biological torque (with or without the 10/40 ms
activation dynamics). The exo motors stay ideal torque motors. Unlike the torque model, the PD
is explicit here (evaluated once per physics step, no implicit damping), which is why the
physics step may need to be 1 ms.

The achieved biological (muscle) torque is MuJoCo's ``qfrc_actuator`` at the leg joints minus
the exo motor torque (exact, no torque map needed per step); the tracking error is
``achieved - desired`` per physics step. Records are :class:`MuscleStepRecord` (a
:class:`~exo_sim.core.walk.runner.StepRecord` with the desired torque, tracking error and
activations), so :func:`~exo_sim.core.walk.summary.build_summary` gives the same summary fields as
``exo-sim walk``; :func:`run_mcn_walk` adds the muscle fields.
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any, Callable

import mujoco
import numpy as np

from exo_sim.core.mcn.network import NumpyMcn
from exo_sim.core.sim.model_builder import BIO_LIMIT_PER_KG, EXO_JOINTS, EXO_MAX_TORQUE_NM, \
    joint_kind, LEG_JOINTS, ModelOptions
from exo_sim.core.sim.muscles import ACTIVATION_TIME_CONSTANTS_S, MUSCLE_NAMES, MuscleModel, \
    MuscleOptions
from exo_sim.core.hcn.policy import WalkPolicy
from exo_sim.core.walk.runner import SimRunner, StepRecord, WalkConfig
from exo_sim.core.sim.simulator import HumanSim, SimConfig, StepInfo
from exo_sim.core.walk.summary import SUMMARY_JOINTS, WARMUP_S

_EXO_IN_LEG = [LEG_JOINTS.index(j) for j in EXO_JOINTS]


@dataclass
class MuscleStepInfo(StepInfo):
    """:class:`StepInfo` plus muscle data, means over the physics steps of a control step.

    :param desired_nm: (6,) desired biological torque given to the MCN, N*m.
    :param error_sq_nm2: (6,) mean squared tracking error (achieved - desired), N*m^2.
    :param activation: (18,) muscle activation state (MUSCLE_NAMES order), 0..1.
    :param clipped: (6,) fraction of physics steps whose PD torque hit the human torque limit.
    """

    desired_nm: np.ndarray = field(default_factory=lambda: np.zeros(6))
    error_sq_nm2: np.ndarray = field(default_factory=lambda: np.zeros(6))
    activation: np.ndarray = field(default_factory=lambda: np.zeros(len(MUSCLE_NAMES)))
    clipped: np.ndarray = field(default_factory=lambda: np.zeros(6))


@dataclass
class MuscleStepRecord(StepRecord):
    """:class:`StepRecord` (``bio_nm`` = achieved muscle torque) plus :class:`MuscleStepInfo`."""

    desired_nm: np.ndarray = field(default_factory=lambda: np.zeros(6))
    error_sq_nm2: np.ndarray = field(default_factory=lambda: np.zeros(6))
    activation: np.ndarray = field(default_factory=lambda: np.zeros(len(MUSCLE_NAMES)))
    clipped: np.ndarray = field(default_factory=lambda: np.zeros(6))


class MuscleHumanSim(HumanSim):
    """:class:`HumanSim` with muscles: PD targets -> desired bio torque -> MCN -> muscles.

    Same interface as HumanSim (state, reset, slope, assist force, ``step``); only the
    biological actuation differs. :param config: simulation settings (body, slope, timing,
    delay). :param mcn: the muscle coordination network. :param muscle_options: activation
    dynamics, muscle-strength scale.
    """

    def __init__(self, config: SimConfig, mcn: NumpyMcn,
                 muscle_options: MuscleOptions = MuscleOptions(), anthropometry=None,
                 compensate_activation: bool = False) -> None:
        self.mcn = mcn
        self.muscle_options = muscle_options
        super().__init__(config, anthropometry)  # builds the muscle model (_build_model)
        self._muscle_act = self.muscles.muscle_ids
        self._act_adr = self.muscles.act_adr
        self._limit = np.array([BIO_LIMIT_PER_KG[joint_kind(j)] * self.body.mass_kg
                                for j in LEG_JOINTS])
        self.strength = self.muscles.strength_scale
        self.compensate_activation = compensate_activation
        self._tau_act, self._tau_deact = ACTIVATION_TIME_CONSTANTS_S
        self._fresh = True

    def _build_model(self) -> mujoco.MjModel:
        """Build the muscle variant of the same body (a MuscleModel, kept as ``muscles``)."""
        self.muscles = MuscleModel(self.body, ModelOptions(
            physics_dt_s=self.config.physics_dt_s, slope_deg=self.config.slope_deg),
            self.muscle_options)
        return self.muscles.model

    def _bio_actuator_ids(self) -> np.ndarray:
        """No PD actuators: the muscles produce the biological torque."""
        return np.array([], dtype=int)

    def _compensated(self, act: np.ndarray, target: np.ndarray) -> np.ndarray:
        """Excitation (ctrl) that moves MuJoCo's activation state to ``target`` in one step.

        MuJoCo's muscle dynamics ``act' = (ctrl - act) / tau`` with ``tau = tau_act (0.5 +
        1.5 act)`` when ``ctrl > act``, else ``tau_deact / (0.5 + 1.5 act)``, integrated with
        the physics step ``dt``: ``ctrl = act + tau (target - act) / dt``, clipped to [0, 1]
        (so large changes still take the fastest possible rise / decay).
        """
        up = target > act
        tau = np.where(up, self._tau_act * (0.5 + 1.5 * act),
                       self._tau_deact / (0.5 + 1.5 * act))
        return np.clip(act + tau * (target - act) / self.config.physics_dt_s, 0.0, 1.0)

    def reset_to(self, q: np.ndarray, qd: np.ndarray, **kwargs: Any) -> None:
        """As :meth:`HumanSim.reset_to`; the first step starts the activations at the MCN's."""
        super().reset_to(q, qd, **kwargs)
        self._fresh = True

    def desired_torque(self, target_rad: np.ndarray, exo_nm: np.ndarray) -> np.ndarray:
        """(6,) desired biological torque at the current state, N*m (PD - exo, clipped)."""
        tau = self._kp * (target_rad - self.data.qpos[self._qadr]) \
            - self._kd * self.data.qvel[self._dadr]
        tau[_EXO_IN_LEG] -= exo_nm
        return tau

    def step(self, target_rad: np.ndarray,
             exo_command_nm: np.ndarray | None = None) -> MuscleStepInfo:
        """Advance one control step: means over its physics steps (see the module docstring)."""
        cmd = np.zeros(len(EXO_JOINTS)) if exo_command_nm is None else np.asarray(
            exo_command_nm, dtype=float)
        self.delay.push(self.time_s, np.clip(np.nan_to_num(cmd), -EXO_MAX_TORQUE_NM,
                                             EXO_MAX_TORQUE_NM))
        d, m = self.data, self.model
        target = np.array(target_rad, dtype=float)
        sums = {k: np.zeros(n) for k, n in (('bio', 6), ('exo', 4), ('grf', 2), ('des', 6),
                                            ('err', 6), ('act', len(MUSCLE_NAMES)),
                                            ('clip', 6))}
        n = self.config.n_substeps
        dt = self.config.physics_dt_s
        for i in range(n):
            exo = self.delay.value_at(self.time_s + i * dt)
            raw = self.desired_torque(target, exo)
            des = np.clip(raw, -self._limit, self._limit)
            q, qd = d.qpos[self._qadr], d.qvel[self._dadr]
            a = self.mcn(q, qd, des, self.strength)
            if self._act_adr is not None:
                if self._fresh:
                    d.act[self._act_adr] = a
                d.ctrl[self._muscle_act] = (self._compensated(d.act[self._act_adr], a)
                                            if self.compensate_activation else a)
            else:
                d.ctrl[self._muscle_act] = a
            self._fresh = False
            d.ctrl[self._exo_act] = exo
            mujoco.mj_step(m, d)
            # qfrc_actuator and act were computed at the pre-step state (forward of mj_step).
            bio = d.qfrc_actuator[self._dadr].copy()
            bio[_EXO_IN_LEG] -= exo
            sums['bio'] += bio
            sums['exo'] += exo
            sums['grf'] += self._foot_normal_forces()
            sums['des'] += des
            sums['err'] += (bio - des) ** 2
            sums['act'] += d.act[self._act_adr] if self._act_adr is not None else a
            sums['clip'] += raw != des
        self.time_s += self.config.control_dt_s
        mean = {k: v / n for k, v in sums.items()}
        total = mean['bio'].copy()
        total[_EXO_IN_LEG] += mean['exo']
        return MuscleStepInfo(total_nm=total, bio_nm=mean['bio'], exo_nm=mean['exo'],
                              grf_n=mean['grf'], desired_nm=mean['des'],
                              error_sq_nm2=mean['err'], activation=mean['act'],
                              clipped=mean['clip'])


class MuscleRunner(SimRunner):
    """:class:`SimRunner` on the muscle model; ``step()`` returns :class:`MuscleStepRecord`."""

    def __init__(self, config: WalkConfig, policy: WalkPolicy | None, mcn: NumpyMcn,
                 muscle_options: MuscleOptions = MuscleOptions(),
                 compensate_activation: bool = False) -> None:
        def factory(cfg: SimConfig) -> MuscleHumanSim:
            return MuscleHumanSim(cfg, mcn, muscle_options,
                                  compensate_activation=compensate_activation)
        super().__init__(config, policy, sim_factory=factory)

    def step(self) -> MuscleStepRecord:
        """Advance one control step with the policy's action."""
        rec = super().step()
        st: MuscleStepInfo = self.env.last_info
        return MuscleStepRecord(**rec.__dict__, desired_nm=st.desired_nm,
                                error_sq_nm2=st.error_sq_nm2, activation=st.activation,
                                clipped=st.clipped)


@dataclass
class McnWalkResult:
    """Summary dict and the step records of a muscle walk."""

    summary: dict
    records: list[MuscleStepRecord]


def run_mcn_walk(config: WalkConfig, duration_s: float, *, policy: WalkPolicy | None,
                 mcn: NumpyMcn, muscle_options: MuscleOptions = MuscleOptions(),
                 compensate_activation: bool = False, ecn: str | None = None,
                 progress: Callable[[float, float], None] | None = None) -> McnWalkResult:
    """Walk on the muscle model for ``duration_s`` simulated seconds or until a fall.

    :param compensate_activation: with activation dynamics on, drive each muscle's excitation
        so that its activation reaches the MCN's output in one physics step where it can
        (:meth:`MuscleHumanSim._compensated`); off = excitation = MCN output.
    :param ecn: ECN model name or folder (in-process EcnController, as ``exo-sim walk``);
        None = exo torque zero. :param progress: progress(time_s, duration_s) once per second.
    :returns: the ``exo-sim walk`` summary fields plus ``muscle`` (tracking error per joint,
        mean activation per muscle, clipping) computed after the warm-up like the moments.
    """
    from exo_sim.core.walk.walk import drive_walk, walk_summary
    runner = MuscleRunner(config, policy, mcn, muscle_options, compensate_activation)
    records, wall, ecn_info = drive_walk(runner, duration_s, ecn=ecn, progress=progress)
    summary = walk_summary(runner, records, wall, duration_s=duration_s, policy=policy,
                           ecn_info=ecn_info, extra={
                               'model': 'musculoskeletal (MuJoCo muscles, MCN)',
                               'muscle_count': len(MUSCLE_NAMES),
                               'mcn': mcn.card.get('path'),
                               'activation_dynamics': muscle_options.activation_dynamics,
                               'activation_compensation': (
                                   compensate_activation
                                   and muscle_options.activation_dynamics),
                               'fmax_scale': muscle_options.fmax_scale})
    summary['muscle'] = muscle_summary(records)
    return McnWalkResult(summary=summary, records=records)


def muscle_summary(records: list[MuscleStepRecord]) -> dict:
    """Tracking error per joint (RMS over physics steps, N*m), activations, clipping.

    Steps of the first ``WARMUP_S`` are skipped when the walk is longer than twice that (as
    :func:`build_summary`). Keys: ``tracking_rms_nm`` {LEG_JOINTS name: N*m},
    ``tracking_rms_all_nm``, ``desired_rms_nm``, ``mean_activation`` {muscle: 0..1},
    ``mean_activation_all``, ``desired_clipped_fraction`` {joint: fraction of physics steps
    whose PD torque exceeded the human torque limit}, ``summary_joints`` (hip_l ... names of
    summary.moments mapped to LEG_JOINTS).
    """
    if not records:
        return {'tracking_rms_nm': {}, 'tracking_rms_all_nm': None, 'mean_activation': {}}
    t = np.array([r.time_s for r in records])
    keep = t > WARMUP_S if t[-1] > 2 * WARMUP_S else np.ones(len(t), bool)
    err = np.array([r.error_sq_nm2 for r in records])[keep]
    des = np.array([r.desired_nm for r in records])[keep]
    act = np.array([r.activation for r in records])[keep]
    clip = np.array([r.clipped for r in records])[keep]
    rms = np.sqrt(err.mean(axis=0))
    return {
        'tracking_rms_nm': {j: round(float(v), 3) for j, v in zip(LEG_JOINTS, rms)},
        'tracking_rms_all_nm': round(float(math.sqrt(err.mean())), 3),
        'desired_rms_nm': {j: round(float(v), 3)
                           for j, v in zip(LEG_JOINTS, np.sqrt((des ** 2).mean(axis=0)))},
        'mean_activation': {m: round(float(v), 4) for m, v in zip(MUSCLE_NAMES,
                                                                  act.mean(axis=0))},
        'mean_activation_all': round(float(act.mean()), 4),
        'desired_clipped_fraction': {j: round(float(v), 4)
                                     for j, v in zip(LEG_JOINTS, clip.mean(axis=0))},
        'summary_joints': dict(SUMMARY_JOINTS),
        'units': {'tracking': 'N*m RMS over physics steps of achieved - desired biological '
                  'torque', 'activation': '0..1 mean over the kept steps'},
    }


def timeseries_rows(records: list[MuscleStepRecord]) -> tuple[list[str], list[list[str]]]:
    """CSV header and rows: time, angles, velocities, achieved bio, desired, exo, GRF, act."""
    names = ['hip_l', 'hip_r', 'knee_l', 'knee_r', 'ankle_l', 'ankle_r']
    head = (['time_s'] + [f'{n}_angle_rad' for n in names]
            + [f'{n}_velocity_rad_s' for n in names] + [f'{n}_bio_nm' for n in names]
            + [f'{n}_desired_nm' for n in names] + [f'{n}_exo_nm' for n in names[:4]]
            + ['grf_l_n', 'grf_r_n'] + [f'{m}_activation' for m in MUSCLE_NAMES])
    rows = []
    for r in records:
        rows.append([f'{r.time_s:.3f}'] + [f'{v:.5f}' for v in r.angle_rad]
                    + [f'{v:.4f}' for v in r.velocity_rad_s] + [f'{v:.3f}' for v in r.bio_nm]
                    + [f'{v:.3f}' for v in r.desired_nm] + [f'{v:.3f}' for v in r.exo_nm]
                    + [f'{v:.1f}' for v in r.grf_n] + [f'{v:.4f}' for v in r.activation])
    return head, rows


__all__ = ['McnWalkResult', 'MuscleHumanSim', 'MuscleRunner', 'MuscleStepInfo',
           'MuscleStepRecord', 'muscle_summary', 'run_mcn_walk',
           'timeseries_rows']
