"""The MyoLeg human's trained policy (HCN): its layouts, observation, residual and loading.

One definition serves training (:class:`~exo_sim.core.hcn.myoleg_env.MyoLegWalkEnv`) and the
walks (:class:`~exo_sim.core.mcn.myoleg_walk.MyoLegRunner`: ``exo-sim walk``, ``walk-table``
and ``sim_node`` with human 'myoleg'), so a policy sees in a walk exactly what it saw in
training. The layouts (27 observations, 6 actions) are tabled in
:mod:`exo_sim.core.hcn.myoleg_env`; the policy's action is a residual torque
``RESIDUAL_NM_PER_KG x mass x action`` (N*m) added to the reference-tracking controller's
desired torque and held over the control step; action 0 is the controller alone.
"""

from __future__ import annotations

import math
import os

import numpy as np

from exo_sim.core.hcn.env import CONTACT_THRESHOLD_N, OBS_NAMES as PLANAR_OBS_NAMES
from exo_sim.core.hcn.policy import load_policy, WalkPolicy
from exo_sim.core.sim.model_builder import LEG_JOINTS
from exo_sim.core.sim.myoleg_control import ReferenceTrackingController
from exo_sim.core.walk.runner import default_policy_dir

#: the planar human's observation, then the exo torques the MyoLeg human feels
OBS_NAMES = PLANAR_OBS_NAMES + (
    'exo_hip_l_nm_kg', 'exo_hip_r_nm_kg', 'exo_knee_l_nm_kg', 'exo_knee_r_nm_kg')
ACTION_NAMES = LEG_JOINTS
#: residual torque per unit action, N*m per kg body mass (hips, knees, ankles)
RESIDUAL_NM_PER_KG = np.array([0.5, 0.5, 0.5, 0.5, 0.5, 0.5])
#: the trained MyoLeg policy's folder under models/
DEFAULT_MYOLEG_POLICY_NAME = 'human_policy_myoleg'
#: the controller the residual is added to (summary.json ``human_controller``)
CONTROLLER_NAME = 'reference-tracking PD + SIMBICON trunk balance and foot placement'


class ResidualController:
    """The reference-tracking controller plus a residual torque (6,) N*m held over a step.

    Has the controller's interface (``torque_bias``, ``desired_torque``, ``phase``,
    ``reset``); ``residual_nm`` is added to the torque bias of every physics step.
    """

    def __init__(self, inner: ReferenceTrackingController) -> None:
        self.inner = inner
        self.residual_nm = np.zeros(len(ACTION_NAMES))

    def torque_bias(self, *args, **kwargs) -> np.ndarray:
        """Return the controller's torque bias plus the residual, N*m (6,)."""
        return self.inner.torque_bias(*args, **kwargs) + self.residual_nm

    def desired_torque(self, bias_nm, angles_rad, velocities_rad_s) -> np.ndarray:
        """Return the controller's desired torque at the state, N*m (6,)."""
        return self.inner.desired_torque(bias_nm, angles_rad, velocities_rad_s)

    def phase(self, time_s: float) -> float:
        """Return the controller's gait phase at ``time_s``, cycles."""
        return self.inner.phase(time_s)

    def reset(self) -> None:
        """Reset the controller and zero the residual."""
        self.inner.reset()
        self.residual_nm = np.zeros(len(ACTION_NAMES))


def policy_observation(sim, phase: float, command_mps: float, slope_deg: float,
                       contact: np.ndarray, exo_nm: np.ndarray) -> np.ndarray:
    """Return the policy's observation (27,) float32 (layout: :data:`OBS_NAMES`).

    :param sim: the :class:`~exo_sim.core.mcn.myoleg_walk.MyoLegHumanSim` (its state now).
    :param phase: the controller's gait phase, cycles. :param command_mps: commanded speed.
    :param slope_deg: slope, incline positive.
    :param contact: (2,) foot contact left/right of the last control step, 0/1.
    :param exo_nm: (4,) mean exo torque of the last control step, N*m (EXO_JOINTS order).
    """
    (_, _, pitch), (vx, vz, wp) = sim.root_state()
    ph = 2 * math.pi * phase
    d, body = sim.data, sim.body
    return np.concatenate((
        [sim.pelvis_height_m() - sim.standing_pelvis_z_m, pitch, vx, vz, wp],
        d.qpos[body.qadr], d.qvel[body.dadr],
        [math.sin(ph), math.cos(ph), command_mps, math.radians(slope_deg)],
        contact, np.asarray(exo_nm) / body.mass_kg)).astype(np.float32)


def foot_contact(grf_n: np.ndarray) -> np.ndarray:
    """Return the (2,) contact flags (0/1) of the observation from the feet's normal forces."""
    return (np.asarray(grf_n) > CONTACT_THRESHOLD_N).astype(float)


def load_myoleg_policy(folder: str | os.PathLike) -> WalkPolicy:
    """Load a MyoLeg policy folder, checked against the MyoLeg layouts.

    :raises PolicyFileError: as :func:`~exo_sim.core.hcn.policy.load_policy`.
    """
    return load_policy(folder, observation_names=OBS_NAMES, action_names=ACTION_NAMES)


def resolve_myoleg_policy(policy: str | os.PathLike | WalkPolicy | None) -> WalkPolicy | None:
    """Return the MyoLeg policy to walk with.

    '' / None = ``models/human_policy_myoleg`` when present (None if absent); 'none' = no
    policy (the controller alone); a folder is loaded; a WalkPolicy is returned as it is.
    """
    if isinstance(policy, WalkPolicy):
        return policy
    if policy is None or str(policy) == '':
        folder = default_policy_dir(DEFAULT_MYOLEG_POLICY_NAME)
        return load_myoleg_policy(folder) if folder else None
    if str(policy).lower() == 'none':
        return None
    return load_myoleg_policy(policy)


def controller_description(policy: WalkPolicy | None) -> str:
    """Name the human controller that ran (summary.json ``human_controller``)."""
    if policy is None:
        return CONTROLLER_NAME + ' (no policy)'
    steps = policy.card.get('training', {}).get('steps')
    return (f"PPO residual policy {policy.card.get('path')} ({steps} steps) on "
            + CONTROLLER_NAME)


__all__ = ['ACTION_NAMES', 'CONTROLLER_NAME', 'DEFAULT_MYOLEG_POLICY_NAME', 'OBS_NAMES',
           'RESIDUAL_NM_PER_KG', 'ResidualController', 'controller_description',
           'foot_contact', 'load_myoleg_policy', 'policy_observation',
           'resolve_myoleg_policy']
