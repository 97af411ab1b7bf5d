"""Reward of the walking environment: one frozen :class:`RewardSpec` per reward version.

Every term lies in [0, 1] and the weights of a version sum to 1, so staying alive pays. The
terms (``TERMS`` order; q, qd joint angles and velocities, ``_ref`` the reference gait at the
current phase, v_cmd the episode's commanded speed, tau_bio the biological joint torques):

- pose: ``exp(-2 * sum (q - q_ref)^2)``;
- velocity: ``exp(-0.1 * sum (qd - qd_ref)^2)``;
- speed: ``exp(-k_v * (v - v_cmd)^2)``, v = the pelvis forward velocity or its stride average;
- upright: ``exp(-10 * (pitch - pitch_ref)^2)``, ``pitch_ref = uphill_lean * max(slope, 0)``
  rad;
- contact: the fraction of the two feet whose contact state equals the reference stance/swing;
- grf: ``exp(-k_g * max(0, GRF_total / body weight - 1.3)^2)`` if any foot carries load, else 0
  (k_g = 4 but in version 10: 0.5; :meth:`RewardSpec.grf_term`);
- effort: ``exp(-0.05 * sum (tau_bio / mass)^2)``;
- moment: ``exp(-k_m * sum over hips, knees (tau_bio / mass - M_ref(phase))^2)`` (N*m/kg),
  held at 1 where |slope| exceeds ``moment_max_slope_deg`` (the reference moments are
  level-ground moments: no target there);
- heel: heel-first foot landing, from :func:`heel_first_score`: over the legs whose reference
  phase is in the landing window (terminal swing to early loading), the mean of
  ``sigmoid((z_toe - z_heel) / 0.01 m)``: 1 when the heel is the lower end of the sole, 0.5
  flat, near 0 toe-first; 1 when no leg is landing. No data curve is imitated: heel-first
  landing is what makes the ground reaction start behind the ankle in loading response.
  Held at 1 where |slope| exceeds ``heel_max_slope_deg``.

The versions: version 1 pose 0.40, contact 0.15, no moment term,
instantaneous speed with k_v = 4, upright without lean; version 2 adds the moment term 0.10
(pose 0.35, contact 0.10); version 3 (the default) weighs pose 0.30 and moment 0.15 and uses
the stride-averaged speed with k_v = 25 and a forward trunk lean uphill (0.5 rad per rad of
incline); version 4 has version 3's speed and posture terms with version 2's weights; version
5 has version 3's terms with moment 0.25, pose 0.25, no effort term and no moment target on
slopes steeper than 5 deg; version 6 has version 3's weights, version 5's slope rule and a 4x
sharper moment term (k_m = 4; at a typical 0.3 N*m/kg error per joint version 3's term is still
0.70); version 7 is version 6 with the heel term 0.10 (pose 0.25, contact 0.05); version 8 is
version 7 with the heel term held at 1 on slopes steeper than 5 deg, like the moment term (a
heel-first landing on every slope made version 7's policy fall on 10 deg inclines); version 9
is version 8 with the grf term 0.15 (pose 0.20, velocity 0): version 8's heel landing peaks at
2.8 body weights (the committed policy's toe landing 1.8), and the hip extension moment that
follows is twice the committed policy's. Measured, not adopted: with k_g = 4 the term is flat
(about 0) above 2.3 body weights, so the weight alone could not lower the landing and the
policy, with less pose imitation, landed harder (docs/validation.md). Version 10 is version 8
with the grf term 0.10 (pose 0.20) and k_g = 0.5: 0.78 at 2, 0.24 at 3 and 0.04 at 4 body
weights, so a softer landing pays over the whole range the policies land in; its fine-tune
walked 44 of the 45 table walks with a softer landing but moments less like the adults', and
its ECN transferred worse (measured, not adopted; docs/validation.md). The versions before 7
give the heel term weight 0.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from types import MappingProxyType
from typing import Mapping

from exo_sim.core.errors import ConfigError

#: The reward terms, in the order they are computed and summed.
TERMS = ('pose', 'velocity', 'speed', 'upright', 'contact', 'grf', 'effort', 'moment',
         'heel')
#: The version ``ExoWalkEnv`` and ``exo-sim train-hcn`` use unless told otherwise.
REWARD_VERSION = 3
#: Total ground force above which the grf term falls, body weights.
GRF_LIMIT_BW = 1.3


@dataclass(frozen=True)
class RewardSpec:
    """The terms and weights of one reward version.

    :param version: the version number (key of :data:`REWARD_VERSIONS`).
    :param weights: (term, weight) for every name of :data:`TERMS`, in that order; weights
        >= 0, summing to 1.
    :param speed_from_stride_average: the speed term compares the stride-averaged forward
        speed (True) or the instantaneous pelvis forward velocity (False) with the command.
    :param speed_sharpness: k_v of the speed term, 1 / (m/s)^2.
    :param uphill_lean: trunk pitch reference per rad of incline (0 = upright everywhere).
    :param moment_sharpness: k_m of the moment term, 1 / (N*m/kg)^2.
    :param moment_max_slope_deg: |slope| above which the moment term is held at 1, deg;
        None = the moment term is imitated on every slope.
    :param heel_max_slope_deg: |slope| above which the heel term is held at 1, deg; None = it
        is scored on every slope.
    :param grf_sharpness: k_g of the grf term, 1 / (body weight)^2.
    """

    version: int
    weights: tuple[tuple[str, float], ...]
    speed_from_stride_average: bool
    speed_sharpness: float
    uphill_lean: float
    moment_sharpness: float = 1.0
    moment_max_slope_deg: float | None = None
    heel_max_slope_deg: float | None = None
    grf_sharpness: float = 4.0

    def __post_init__(self) -> None:
        names = tuple(name for name, _ in self.weights)
        if names != TERMS:
            raise ConfigError(f'reward version {self.version}: weights must name the terms '
                              f'{TERMS} in that order, got {names}')
        if any(w < 0.0 for _, w in self.weights):
            raise ConfigError(f'reward version {self.version}: weights must be >= 0, got '
                              f'{self.weights}')
        total = sum(w for _, w in self.weights)
        if not math.isclose(total, 1.0, abs_tol=1e-9):
            raise ConfigError(f'reward version {self.version}: weights must sum to 1, got '
                              f'{total}')

    def weight(self, term: str) -> float:
        """Return the weight of one term (a name of TERMS)."""
        return dict(self.weights)[term]

    def moment_imitated(self, slope_deg: float) -> bool:
        """Tell whether the moment term is imitated on this slope (deg, incline +)."""
        return self.moment_max_slope_deg is None or abs(slope_deg) <= self.moment_max_slope_deg

    def heel_scored(self, slope_deg: float) -> bool:
        """Tell whether the heel term is scored on this slope (deg, incline +)."""
        return self.heel_max_slope_deg is None or abs(slope_deg) <= self.heel_max_slope_deg

    def grf_term(self, grf_bw: float, loaded: bool) -> float:
        """Return the grf term of one step.

        :param grf_bw: total normal ground force of both feet, body weights.
        :param loaded: whether any foot carries load (else the term is 0).
        """
        if not loaded:
            return 0.0
        return math.exp(-self.grf_sharpness * max(0.0, grf_bw - GRF_LIMIT_BW) ** 2)

    def total(self, terms: Mapping[str, float]) -> float:
        """Return the reward of one step: the weighted sum of ``terms``.

        :param terms: a value for every term of non-zero weight (a zero-weight term adds
            exactly 0, so leaving it out changes no bit of the sum).
        """
        return sum(w * terms[name] for name, w in self.weights if w != 0.0)


def _weights(pose: float, contact: float, effort: float, moment: float,
             heel: float = 0.0, grf: float = 0.05, velocity: float = 0.05
             ) -> tuple[tuple[str, float], ...]:
    """Return version weights: speed 0.20, upright 0.10; velocity, grf 0.05 unless given."""
    return (('pose', pose), ('velocity', velocity), ('speed', 0.20), ('upright', 0.10),
            ('contact', contact), ('grf', grf), ('effort', effort), ('moment', moment),
            ('heel', heel))


#: Leg phase window of the heel term (stride fraction, 0 = that leg's heel strike): from
#: terminal swing through the first part of loading response.
HEEL_WINDOW = (0.94, 0.08)
#: Heel-toe height difference that moves the heel term's sigmoid by one e-fold, m.
HEEL_SCALE_M = 0.01


def heel_first_score(leg_phase: tuple[float, float], heel_z_m: tuple[float, float],
                     toe_z_m: tuple[float, float]) -> float:
    """Return the heel term in [0, 1] for the left and right leg.

    :param leg_phase: each leg's reference phase, stride fractions in [0, 1) (0 = its heel
        strike). :param heel_z_m, toe_z_m: heights of each sole's heel and toe points above
        the ground plane, m.
    """
    lo, hi = HEEL_WINDOW
    scores = [1.0 / (1.0 + math.exp(-(toe - heel) / HEEL_SCALE_M))
              for ph, heel, toe in zip(leg_phase, heel_z_m, toe_z_m) if ph >= lo or ph < hi]
    return sum(scores) / len(scores) if scores else 1.0


_INSTANT_SPEED = {'speed_from_stride_average': False, 'speed_sharpness': 4.0, 'uphill_lean': 0.0}
_STRIDE_SPEED = {'speed_from_stride_average': True, 'speed_sharpness': 25.0, 'uphill_lean': 0.5}

_VERSION_7 = RewardSpec(
    7, _weights(pose=0.25, contact=0.05, effort=0.05, moment=0.15, heel=0.10), **_STRIDE_SPEED,
    moment_sharpness=4.0, moment_max_slope_deg=5.0)
_VERSION_8 = replace(_VERSION_7, version=8, heel_max_slope_deg=5.0)

#: Every reward version, by number.
REWARD_VERSIONS: Mapping[int, RewardSpec] = MappingProxyType({spec.version: spec for spec in (
    RewardSpec(1, _weights(pose=0.40, contact=0.15, effort=0.05, moment=0.0), **_INSTANT_SPEED),
    RewardSpec(2, _weights(pose=0.35, contact=0.10, effort=0.05, moment=0.10), **_INSTANT_SPEED),
    RewardSpec(3, _weights(pose=0.30, contact=0.10, effort=0.05, moment=0.15), **_STRIDE_SPEED),
    RewardSpec(4, _weights(pose=0.35, contact=0.10, effort=0.05, moment=0.10), **_STRIDE_SPEED),
    RewardSpec(5, _weights(pose=0.25, contact=0.10, effort=0.0, moment=0.25), **_STRIDE_SPEED,
               moment_max_slope_deg=5.0),
    RewardSpec(6, _weights(pose=0.30, contact=0.10, effort=0.05, moment=0.15), **_STRIDE_SPEED,
               moment_sharpness=4.0, moment_max_slope_deg=5.0),
    _VERSION_7,
    _VERSION_8,
    replace(_VERSION_8, version=9, weights=_weights(
        pose=0.20, velocity=0.0, contact=0.05, grf=0.15, effort=0.05, moment=0.15, heel=0.10)),
    replace(_VERSION_8, version=10, weights=_weights(
        pose=0.20, contact=0.05, grf=0.10, effort=0.05, moment=0.15, heel=0.10),
        grf_sharpness=0.5),
)})


#: The MyoLeg environment's reward (:mod:`exo_sim.core.hcn.myoleg_env`): version 3's stride
#: speed and posture terms, the moment term 0.10 on the joint's total (biological + exo)
#: moment, and pose 0.35, velocity 0.05, speed 0.20, upright 0.10, contact 0.10, grf 0.05,
#: effort 0.05; its version number is its own (not one of REWARD_VERSIONS).
MYOLEG_REWARD_SPEC = RewardSpec(1, _weights(pose=0.35, contact=0.10, effort=0.05, moment=0.10),
                                **_STRIDE_SPEED, moment_max_slope_deg=5.0)


def reward_spec(version: int) -> RewardSpec:
    """Return the frozen spec of a reward version.

    :raises ConfigError: no such version.
    """
    try:
        return REWARD_VERSIONS[version]
    except (KeyError, TypeError):
        raise ConfigError(f'reward_version must be one of {sorted(REWARD_VERSIONS)}, '
                          f'got {version!r}') from None
