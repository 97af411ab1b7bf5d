"""Planar (sagittal x-z) MuJoCo model of a human with ideal hip/knee exoskeleton motors.

The MJCF is generated from :class:`~exo_sim.core.sim.anthropometry.Anthropometry`. World frame: x
forward along the ground, z normal to the ground, y to the left. The ground plane is always z = 0;
a slope is modelled by rotating gravity (incline = uphill walking toward +x):
``gravity = 9.81 * (-sin(slope), 0, -cos(slope))``, which is physically identical to a tilted plane
and lets one compiled model serve every slope (``set_slope``).

Joints (all hinge axes are chosen so that the MuJoCo joint angle IS the project's
flexion-positive angle; contract name in brackets):

| MJCF joint       | type  | axis      | range (deg)  | meaning (positive)                   |
|------------------|-------|-----------|--------------|--------------------------------------|
| root_x           | slide | +x        | free         | forward position along the ground, m |
| root_z           | slide | +z        | free         | pelvis (hip centre) height, m        |
| root_pitch       | hinge | +y        | free         | trunk forward lean, rad              |
| hip_flexion_l/r  | hinge | -y        | -40 .. 120   | hip flexion [hip_flexion_l/r]        |
| knee_flexion_l/r | hinge | +y        | -5 .. 140    | knee flexion [knee_flexion_l/r]      |
| ankle_dorsi_l/r  | hinge | -y        | -50 .. 35    | ankle dorsiflexion (optional topic)  |

Actuators (ctrl units): ``bio_<joint>`` is a general PD actuator (the human: force =
kp * (ctrl - q) - kd * qdot, N*m, bounded by ``forcerange`` = the human torque limit);
``exo_<joint>`` for hips and knees is an ideal motor, gear 1, ctrl = torque in N*m within
+/-50 N*m. See :mod:`exo_sim.core.sim.simulator` for how targets and exo torque are combined so
that the total joint torque equals the PD torque.

Contacts: only the feet collide, with the ground only. Two foot models (``ModelOptions.foot``):
``'capsule'`` (the default), one rigid capsule from heel to toe at the sole; ``'toes'``, the same
sole split at the metatarsophalangeal joint (:data:`MTP_FRACTION` of the foot length from the
heel) into a rear-foot capsule and a toe segment on a passive hinge ``mtp_l/r`` (spring
:data:`MTP_STIFFNESS_PER_KG`, damping :data:`MTP_DAMPING_PER_KG`, range :data:`MTP_RANGE_DEG`,
toes up positive): the forefoot stays on the ground while the heel rises, as a human foot rolls
over its toes in terminal stance, where the rigid capsule pivots on its tip. The toe segment
takes :data:`TOE_MASS_FRACTION` of the foot's mass; the mtp joint has no actuator.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import mujoco

from exo_sim.core.errors import ConfigError
from exo_sim.core.sim.anthropometry import Anthropometry

SIDES = ('l', 'r')
#: Human joint names in MJCF (= contract names for hips/knees) in the order used everywhere.
LEG_JOINTS = ('hip_flexion_l', 'hip_flexion_r', 'knee_flexion_l', 'knee_flexion_r',
              'ankle_dorsi_l', 'ankle_dorsi_r')
#: Joints with an exoskeleton motor, in exo_controller's JOINT_NAMES order.
EXO_JOINTS = ('hip_flexion_l', 'hip_flexion_r', 'knee_flexion_l', 'knee_flexion_r')
JOINT_RANGE_DEG = {'hip': (-40.0, 120.0), 'knee': (-5.0, 140.0), 'ankle': (-50.0, 35.0)}
#: The foot models (see the module docstring).
FOOT_MODELS = ('capsule', 'toes')
#: Toe-joint (MTP) position along the sole, fraction of the foot length from the heel.
MTP_FRACTION = 0.72
#: Passive MTP spring per kg body mass, N*m/rad/kg, and damping, N*m*s/rad/kg.
MTP_STIFFNESS_PER_KG = 0.5
MTP_DAMPING_PER_KG = 0.02
#: MTP range, deg (toes up positive).
MTP_RANGE_DEG = (-20.0, 70.0)
#: Share of the foot's mass in the toe segment.
TOE_MASS_FRACTION = 0.1
#: Exoskeleton motor limit, N*m (paper).
EXO_MAX_TORQUE_NM = 50.0
#: PD gains per kg body mass: kp in N*m/rad/kg, kd in N*m*s/rad/kg.
KP_PER_KG = {'hip': 8.0, 'knee': 8.0, 'ankle': 6.0}
KD_PER_KG = {'hip': 0.6, 'knee': 0.6, 'ankle': 0.4}
#: Human (biological) torque limit per kg, N*m/kg (about 2-3x the peak walking moments).
BIO_LIMIT_PER_KG = {'hip': 3.0, 'knee': 3.0, 'ankle': 3.5}
GRAVITY_MPS2 = 9.81
HIP_HALF_WIDTH_M = 0.09
FOOT_RADIUS_M = 0.02


@dataclass(frozen=True)
class ModelOptions:
    """Compile options.

    :param physics_dt_s: MuJoCo timestep, s (control timestep is a multiple, see simulator).
    :param slope_deg: ground slope, deg, incline positive.
    :param friction: sliding friction of foot-ground contact.
    :param foot: foot model, one of :data:`FOOT_MODELS`.
    """

    physics_dt_s: float = 0.002
    slope_deg: float = 0.0
    friction: float = 1.0
    foot: str = 'capsule'

    def __post_init__(self) -> None:
        if self.foot not in FOOT_MODELS:
            raise ConfigError(f'foot must be one of {FOOT_MODELS}, got {self.foot!r}')


def joint_kind(joint: str) -> str:
    """'hip', 'knee' or 'ankle' for a leg joint name."""
    return joint.split('_')[0]


def gravity_vector(slope_deg: float) -> tuple[float, float, float]:
    """Gravity in the ground frame for a slope (incline positive), m/s^2."""
    s = math.radians(slope_deg)
    return (-GRAVITY_MPS2 * math.sin(s), 0.0, -GRAVITY_MPS2 * math.cos(s))


def _inertial(mass: float, pos: tuple[float, float, float], iyy: float) -> str:
    # Only Iyy matters in the plane; the other two axes get the same value for a sane compile.
    return (f'<inertial pos="{pos[0]:.5f} {pos[1]:.5f} {pos[2]:.5f}" mass="{mass:.5f}" '
            f'diaginertia="{iyy:.6f} {iyy:.6f} {iyy:.6f}"/>')


def _sole_xml(a: Anthropometry, side: str, foot: str) -> str:
    """Return the sole geoms and the heel / toe sites of one foot body (module docstring)."""
    ft = a.foot
    heel_x = -0.25 * ft.length_m
    toe_x = heel_x + ft.length_m
    sole_z = -a.ankle_height_m + FOOT_RADIUS_M
    site_z = sole_z - FOOT_RADIUS_M
    geom = ('<geom name="{name}" type="capsule" size="' + f'{FOOT_RADIUS_M}' + '"\n'
            '                fromto="{x0:.4f} 0 {z:.4f} {x1:.4f} 0 {z:.4f}"\n'
            '                contype="2" conaffinity="1" condim="3" rgba="0.3 0.3 0.8 1"/>')
    heel_site = f'<site name="heel_{side}" pos="{heel_x:.4f} 0 {site_z:.4f}"/>'
    if foot == 'capsule':
        return (geom.format(name=f'foot_{side}', x0=heel_x, x1=toe_x, z=sole_z)
                + f'\n          {heel_site}'
                + f'\n          <site name="toe_{side}" pos="{toe_x:.4f} 0 {site_z:.4f}"/>')
    mtp_x = heel_x + MTP_FRACTION * ft.length_m
    toe_len = toe_x - mtp_x
    toe_mass = TOE_MASS_FRACTION * ft.mass_kg  # a thin rod about its centre
    lo, hi = MTP_RANGE_DEG
    return (geom.format(name=f'foot_{side}', x0=heel_x, x1=mtp_x, z=sole_z)
            + f'\n          {heel_site}'
            + f'''
          <body name="toes_{side}" pos="{mtp_x:.4f} 0 {sole_z:.4f}">
            {_inertial(toe_mass, (0.5 * toe_len, 0, 0), toe_mass * toe_len ** 2 / 12.0)}
            <joint name="mtp_{side}" type="hinge" axis="0 -1 0" range="{lo} {hi}"
                   stiffness="{MTP_STIFFNESS_PER_KG * a.mass_kg:.4f}"
                   damping="{MTP_DAMPING_PER_KG * a.mass_kg:.4f}"/>
            {geom.format(name=f'toes_{side}', x0=0.0, x1=toe_len, z=0.0)}
            <site name="toe_{side}" pos="{toe_len:.4f} 0 {-FOOT_RADIUS_M:.4f}"/>
          </body>''')


def _leg_xml(a: Anthropometry, side: str, foot: str = 'capsule') -> str:
    y = HIP_HALF_WIDTH_M if side == 'l' else -HIP_HALF_WIDTH_M
    th, sh, ft = a.thigh, a.shank, a.foot
    heel_x = -0.25 * ft.length_m
    com_x = heel_x + ft.com_from_proximal_m
    kept = 1.0 if foot == 'capsule' else 1.0 - TOE_MASS_FRACTION  # the toes take the rest
    r = JOINT_RANGE_DEG
    return f'''
    <body name="thigh_{side}" pos="0 {y:.4f} 0">
      {_inertial(th.mass_kg, (0, 0, -th.com_from_proximal_m), th.inertia_kgm2)}
      <joint name="hip_flexion_{side}" type="hinge" axis="0 -1 0"
             range="{r['hip'][0]} {r['hip'][1]}"/>
      <geom name="thigh_{side}" type="capsule" fromto="0 0 0 0 0 {-th.length_m:.4f}"
            size="0.05" contype="0" conaffinity="0" rgba="0.8 0.6 0.5 1"/>
      <body name="shank_{side}" pos="0 0 {-th.length_m:.5f}">
        {_inertial(sh.mass_kg, (0, 0, -sh.com_from_proximal_m), sh.inertia_kgm2)}
        <joint name="knee_flexion_{side}" type="hinge" axis="0 1 0"
               range="{r['knee'][0]} {r['knee'][1]}"/>
        <geom name="shank_{side}" type="capsule" fromto="0 0 0 0 0 {-sh.length_m:.4f}"
              size="0.04" contype="0" conaffinity="0" rgba="0.8 0.6 0.5 1"/>
        <body name="foot_{side}" pos="0 0 {-sh.length_m:.5f}">
          {_inertial(kept * ft.mass_kg, (com_x, 0, -0.5 * a.ankle_height_m),
                     kept * ft.inertia_kgm2)}
          <joint name="ankle_dorsi_{side}" type="hinge" axis="0 -1 0"
                 range="{r['ankle'][0]} {r['ankle'][1]}"/>
          {_sole_xml(a, side, foot)}
        </body>
      </body>
    </body>'''


def _actuator_xml(a: Anthropometry) -> str:
    lines = []
    for joint in LEG_JOINTS:
        kind = joint_kind(joint)
        kp = KP_PER_KG[kind] * a.mass_kg
        kd = KD_PER_KG[kind] * a.mass_kg
        lim = BIO_LIMIT_PER_KG[kind] * a.mass_kg
        lines.append(
            f'<general name="bio_{joint}" joint="{joint}" gaintype="fixed" biastype="affine" '
            f'gainprm="{kp:.4f}" biasprm="0 {-kp:.4f} {-kd:.4f}" ctrllimited="false" '
            f'forcelimited="true" forcerange="{-lim:.3f} {lim:.3f}"/>')
    for joint in EXO_JOINTS:
        lines.append(f'<motor name="exo_{joint}" joint="{joint}" gear="1" ctrllimited="true" '
                     f'ctrlrange="{-EXO_MAX_TORQUE_NM} {EXO_MAX_TORQUE_NM}"/>')
    return '\n    '.join(lines)


def build_mjcf(a: Anthropometry, options: ModelOptions = ModelOptions()) -> str:
    """MJCF text of the planar human; the pelvis (hip centre) starts at the standing height."""
    hat = a.hat
    gx, gy, gz = gravity_vector(options.slope_deg)
    return f'''<mujoco model="planar_human_{a.height_m:.3f}m_{a.mass_kg:.1f}kg">
  <compiler angle="degree" inertiafromgeom="false"/>
  <option timestep="{options.physics_dt_s}" gravity="{gx:.6f} {gy:.6f} {gz:.6f}"
          integrator="implicitfast"/>
  <default>
    <joint damping="0.5" armature="0.01" limited="true"/>
  </default>
  <worldbody>
    <geom name="ground" type="plane" size="0 0 0.1" contype="1" conaffinity="1"
          friction="{options.friction} 0.005 0.0001" rgba="0.7 0.7 0.7 1"/>
    <body name="pelvis" pos="0 0 {a.leg_length_m:.5f}">
      {_inertial(hat.mass_kg, (0, 0, hat.com_from_proximal_m), hat.inertia_kgm2)}
      <joint name="root_x" type="slide" axis="1 0 0" limited="false" damping="0" armature="0"/>
      <joint name="root_z" type="slide" axis="0 0 1" limited="false" damping="0" armature="0"/>
      <joint name="root_pitch" type="hinge" axis="0 1 0" limited="false" damping="0"
             armature="0"/>
      <geom name="trunk" type="capsule" fromto="0 0 0 0 0 {hat.length_m:.4f}" size="0.12"
            contype="0" conaffinity="0" rgba="0.5 0.6 0.8 1"/>
      <site name="pelvis_site" pos="0 0 0"/>
      {_leg_xml(a, 'l', options.foot)}
      {_leg_xml(a, 'r', options.foot)}
    </body>
  </worldbody>
  <actuator>
    {_actuator_xml(a)}
  </actuator>
</mujoco>
'''


def build_model(a: Anthropometry, options: ModelOptions = ModelOptions()) -> mujoco.MjModel:
    """Compile the MJCF of :func:`build_mjcf`."""
    return mujoco.MjModel.from_xml_string(build_mjcf(a, options))


def set_slope(model: mujoco.MjModel, slope_deg: float) -> None:
    """Change the slope of a compiled model in place (rotates gravity)."""
    model.opt.gravity[:] = gravity_vector(slope_deg)
