"""Segment lengths, masses and inertias of a planar human from height and mass.

Fractions follow Winter (2009), "Biomechanics and Motor Control of Human Movement", Table 4.1
(segment mass / body mass, centre of mass and radius of gyration / segment length) and the
segment-length fractions of body height of Winter's Fig. 4.1 (Drillis & Contini). The trunk,
head and arms are one rigid segment (HAT), as in Winter's table. All lengths m, masses kg,
moments of inertia kg*m^2 about the segment centre of mass (sagittal axis).
"""

from __future__ import annotations

from dataclasses import dataclass

from exo_sim.core.errors import ConfigError

#: Body size range of the paper (smallest and largest simulated human).
MIN_MASS_KG = 53.6
MAX_MASS_KG = 97.1
MIN_HEIGHT_M = 1.55
MAX_HEIGHT_M = 1.94
#: A median body between the two ends (used as default).
MEDIAN_MASS_KG = 75.35
MEDIAN_HEIGHT_M = 1.745

# name: (mass fraction, length fraction of height, com fraction from proximal, rog fraction)
WINTER_TABLE: dict[str, tuple[float, float, float, float]] = {
    'hat': (0.678, 0.288, 0.626, 0.496),    # greater trochanter .. glenohumeral joint
    'thigh': (0.100, 0.245, 0.433, 0.323),  # greater trochanter .. femoral condyles
    'shank': (0.0465, 0.246, 0.433, 0.302),  # femoral condyles .. medial malleolus
    'foot': (0.0145, 0.152, 0.500, 0.475),  # heel .. toe (length = foot length)
}
#: Ankle joint height above the sole, fraction of height (Winter Fig. 4.1: 0.039 H).
ANKLE_HEIGHT_FRACTION = 0.039
#: Ankle position along the foot, fraction of foot length from the heel.
ANKLE_FROM_HEEL_FRACTION = 0.25


@dataclass(frozen=True)
class Segment:
    """One rigid segment.

    :param mass_kg: segment mass.
    :param length_m: proximal-to-distal joint distance (foot: heel-to-toe length).
    :param com_from_proximal_m: centre of mass distance from the proximal joint along the segment.
    :param inertia_kgm2: moment of inertia about the centre of mass (sagittal axis).
    """

    mass_kg: float
    length_m: float
    com_from_proximal_m: float
    inertia_kgm2: float


@dataclass(frozen=True)
class Anthropometry:
    """Segments of one body; legs are identical left and right.

    :param height_m: standing height.
    :param mass_kg: total mass (sum of the segment masses, exactly).
    """

    height_m: float
    mass_kg: float
    hat: Segment
    thigh: Segment
    shank: Segment
    foot: Segment
    ankle_height_m: float

    @property
    def leg_length_m(self) -> float:
        """Hip joint to sole distance in upright stance, m."""
        return self.thigh.length_m + self.shank.length_m + self.ankle_height_m

    @property
    def total_segment_mass_kg(self) -> float:
        """Sum of all segment masses (HAT + 2 legs), kg."""
        return self.hat.mass_kg + 2.0 * (
            self.thigh.mass_kg + self.shank.mass_kg + self.foot.mass_kg)


def _segment(name: str, height_m: float, mass_kg: float) -> Segment:
    mass_f, length_f, com_f, rog_f = WINTER_TABLE[name]
    length = length_f * height_m
    mass = mass_f * mass_kg
    return Segment(mass_kg=mass, length_m=length, com_from_proximal_m=com_f * length,
                   inertia_kgm2=mass * (rog_f * length) ** 2)


def make_anthropometry(height_m: float, mass_kg: float, *, strict: bool = True) -> Anthropometry:
    """Scale Winter's tables to a body.

    :param height_m: standing height, m.
    :param mass_kg: body mass, kg.
    :param strict: if True, reject sizes outside the paper's range
        (MIN_HEIGHT_M..MAX_HEIGHT_M, MIN_MASS_KG..MAX_MASS_KG); if False accept 0.5-2.5 m,
        10-200 kg (tests with tiny bodies).
    :raises ConfigError: size out of range.
    """
    lo_h, hi_h, lo_m, hi_m = ((MIN_HEIGHT_M, MAX_HEIGHT_M, MIN_MASS_KG, MAX_MASS_KG) if strict
                              else (0.5, 2.5, 10.0, 200.0))
    if not lo_h - 1e-9 <= height_m <= hi_h + 1e-9:
        raise ConfigError(f'body height {height_m} m outside [{lo_h}, {hi_h}] m')
    if not lo_m - 1e-9 <= mass_kg <= hi_m + 1e-9:
        raise ConfigError(f'body mass {mass_kg} kg outside [{lo_m}, {hi_m}] kg')
    # Winter's mass fractions sum to 1.0 for HAT + 2 x (thigh, shank, foot).
    return Anthropometry(
        height_m=height_m, mass_kg=mass_kg,
        hat=_segment('hat', height_m, mass_kg), thigh=_segment('thigh', height_m, mass_kg),
        shank=_segment('shank', height_m, mass_kg), foot=_segment('foot', height_m, mass_kg),
        ankle_height_m=ANKLE_HEIGHT_FRACTION * height_m)
