"""Reference-tracking human controller for the MyoLeg human (not a trained HCN).

No PPO-trained human control network exists for MyoLeg yet. This controller stands in for it:
it gives the desired biological leg torques (N*m, LEG_JOINTS order, flexion positive) that the
MCN turns into muscle activations, from

* the reference gait of :mod:`exo_sim.core.sim.reference` (Schwartz 2008 angles time-scaled to
  the commanded speed; phase from a clock, 0 = right heel strike), tracked by a joint PD with
  the planar model's gains (``model_builder.KP_PER_KG`` / ``KD_PER_KG`` x mass) plus the
  reference moments x mass as feed-forward (``feedforward`` weight);
* trunk balance as in SIMBICON (Yin et al. 2007): the trunk torque
  ``-(kp_trunk pitch + kd_trunk pitch_rate)`` (pitch = pelvis forward lean; a hip flexion
  torque pitches the pelvis forward in reaction). In single support (one leg in stance by the
  phase and loaded) the stance hip gives the trunk torque minus the swing hip's torque
  (``simbicon_stance``); otherwise both hips track their reference and the loaded ones add
  the trunk torque, shared by their normal ground forces;
* foot placement as in SIMBICON: the swing hip's target is moved by
  ``c_v (v - v_cmd)`` (rad per m/s), stepping further forward when too fast.

Pure numpy; the state comes from :class:`~exo_sim.core.sim.myoleg.MyoLegModel`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from exo_sim.core.sim.model_builder import joint_kind, KD_PER_KG, KP_PER_KG, LEG_JOINTS
from exo_sim.core.sim.reference import ReferenceGait

_HIPS = np.array([LEG_JOINTS.index('hip_flexion_l'), LEG_JOINTS.index('hip_flexion_r')])


@dataclass(frozen=True)
class TrackingGains:
    """Gains of :class:`ReferenceTrackingController`.

    :param kp_scale, kd_scale: multipliers of the planar model's joint PD gains per kg.
    :param feedforward: weight of the reference moment x mass (0 = PD only).
    :param kp_trunk_nm_rad_kg, kd_trunk_nms_rad_kg: trunk pitch PD per kg body mass.
    :param foot_placement_rad_per_mps: ``c_v`` of the swing-hip target.
    :param contact_n: a foot is loaded above this normal force, N.
    :param phase_reset_window: a touchdown within this many cycles of a leg's expected heel
        strike moves the gait phase to it (0 = clock only).
    :param simbicon_stance: the loaded hips give only the trunk torque minus the swing hip's
        torque (SIMBICON) instead of tracking the reference plus the trunk torque.
    """

    kp_scale: float = 0.5
    kd_scale: float = 0.5
    feedforward: float = 1.0
    kp_trunk_nm_rad_kg: float = 10.0
    kd_trunk_nms_rad_kg: float = 1.0
    foot_placement_rad_per_mps: float = 0.3
    contact_n: float = 20.0
    simbicon_stance: bool = False
    phase_reset_window: float = 0.0


class ReferenceTrackingController:
    """Desired leg torques from the reference gait, trunk balance and foot placement.

    :param gait: reference gait of the commanded speed and the body's leg length.
    :param mass_kg: body mass (gains and feed-forward scale with it).
    """

    def __init__(self, gait: ReferenceGait, mass_kg: float,
                 gains: TrackingGains = TrackingGains()) -> None:
        self.gait = gait
        self.mass_kg = mass_kg
        self.gains = gains
        self.kp = np.array([KP_PER_KG[joint_kind(j)] for j in LEG_JOINTS]) * mass_kg \
            * gains.kp_scale
        self.kd = np.array([KD_PER_KG[joint_kind(j)] for j in LEG_JOINTS]) * mass_kg \
            * gains.kd_scale
        self._moments = _moment_curves(gait)
        self._single = -1
        self._trunk_nm = 0.0
        self.reset()

    def reset(self) -> None:
        """Forget the phase corrections and the contact history (a new walk)."""
        self._phase_offset = 0.0
        self._was_loaded: np.ndarray | None = None

    def phase(self, time_s: float) -> float:
        """Gait phase in cycles since the start (0 = right heel strike).

        The clock's phase plus the corrections made at heel strikes (``phase_reset``).
        """
        return time_s / self.gait.stride_period_s + self._phase_offset

    def _reset_phase_at_heel_strike(self, time_s: float, loaded: np.ndarray) -> None:
        """Move the phase so that a leg touching down is at its heel strike (own phase 0).

        Only touchdowns within ``phase_reset_window`` of the expected one count.
        """
        w = self.gains.phase_reset_window
        if self._was_loaded is not None:
            for side, lead in ((0, 0.5), (1, 0.0)):  # left runs half a cycle later
                if loaded[side] and not self._was_loaded[side]:
                    own = (self.phase(time_s) + lead) % 1.0
                    if own >= 1.0 - w:
                        self._phase_offset += 1.0 - own
                    elif own <= w:
                        self._phase_offset -= own
        self._was_loaded = loaded.copy()

    def torque_bias(self, time_s: float, pitch_rad: float, pitch_rate_rad_s: float,
                    forward_speed_mps: float, foot_force_n: np.ndarray) -> np.ndarray:
        """Return the state-independent part of the desired torque (6,), N*m.

        The desired torque at joint state (q, qd) is ``bias - kp q - kd qd``
        (:meth:`desired_torque`); the bias holds the reference, feed-forward, trunk balance
        and foot placement, evaluated once per control step.

        :param pitch_rad, pitch_rate_rad_s: pelvis forward lean and its rate.
        :param forward_speed_mps: pelvis forward speed.
        :param foot_force_n: (2,) left, right normal ground force, N.
        """
        g = self.gains
        force = np.asarray(foot_force_n, dtype=float)
        loaded = force > g.contact_n
        if g.phase_reset_window > 0.0:
            self._reset_phase_at_heel_strike(time_s, loaded)
        phase = self.phase(time_s)
        q_ref, qd_ref = self.gait.joint_targets(phase)
        # the reference hip is the thigh relative to an upright trunk; the hip joint is
        # relative to the pelvis, which leans forward by pitch: the swing thigh keeps its
        # angle in the world (add the lean), the stance hip balances the trunk instead
        q_ref = q_ref.copy()
        stance = self.gait.in_stance(phase)
        swing_shift = g.foot_placement_rad_per_mps * (forward_speed_mps - self.gait.speed_mps)
        q_ref[_HIPS[~stance]] += pitch_rad + swing_shift
        bias = self.kp * q_ref + self.kd * qd_ref
        bias += g.feedforward * self.mass_kg * _moments_at(self._moments, phase)
        self._single = -1
        self._trunk_nm = -(g.kp_trunk_nm_rad_kg * pitch_rad + g.kd_trunk_nms_rad_kg
                           * pitch_rate_rad_s) * self.mass_kg
        # single support (one leg in stance by the phase and loaded): SIMBICON's stance hip
        # if chosen; otherwise both hips track and the loaded ones share the trunk torque
        if g.simbicon_stance and stance.sum() == 1 and loaded[stance].all():
            self._single = int(np.flatnonzero(stance)[0])
        elif loaded.any():
            share = np.where(loaded, force, 0.0)
            bias[_HIPS] += self._trunk_nm * share / share.sum()
        return bias

    def desired_torque(self, bias_nm: np.ndarray, angles_rad: np.ndarray,
                       velocities_rad_s: np.ndarray) -> np.ndarray:
        """Return the desired biological torques (6,), N*m, LEG_JOINTS order.

        :param bias_nm: :meth:`torque_bias` of this control step.
        :param angles_rad, velocities_rad_s: (6,) leg joint state (hip relative to the pelvis).
        """
        tau = bias_nm - self.kp * angles_rad - self.kd * velocities_rad_s
        if self._single >= 0:
            # SIMBICON: the stance hip gives the trunk torque minus the swing hip's reaction
            tau[_HIPS[self._single]] = self._trunk_nm - tau[_HIPS[1 - self._single]]
        return tau


def _moment_curves(gait: ReferenceGait, n: int = 200) -> np.ndarray:
    """(3, n) right-leg hip, knee, ankle reference moments, N*m/kg, phases k / n."""
    p = gait.profiles(n + 1)
    return np.stack([p[f'{k}_moment_nm_kg'][:n] for k in ('hip', 'knee', 'ankle')])


def _moments_at(curves: np.ndarray, phase: float) -> np.ndarray:
    """(6,) LEG_JOINTS order reference moments at ``phase`` (left leg half a cycle later)."""
    n = curves.shape[1]
    out = np.empty(6)
    for side, ph in ((0, phase + 0.5), (1, phase)):
        x = (ph % 1.0) * n
        i = int(x) % n
        f = x - int(x)
        out[side::2] = (1 - f) * curves[:, i] + f * curves[:, (i + 1) % n]
    return out


__all__ = ['ReferenceTrackingController', 'TrackingGains']
