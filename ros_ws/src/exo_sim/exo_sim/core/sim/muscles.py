"""Musculoskeletal variant of the planar human: MuJoCo Hill-type muscles instead of joint PDs.

Second tier of the simulation. The bodies, joints, contacts and exoskeleton
motors are exactly those of :mod:`exo_sim.core.sim.model_builder` (its MJCF is generated and
post-processed); the six biological PD actuators ``bio_<joint>`` are replaced by 9 sagittal
muscle groups per leg (18 muscles). The exo motors ``exo_<joint>`` stay ideal torque motors at
hips and knees (+/-50 N*m).

Each muscle is a MuJoCo muscle actuator (``gaintype="muscle" biastype="muscle"``; activation
dynamics ``dyntype="muscle"`` with MuJoCo's default 10 ms / 40 ms time constants, or none) on a
``<fixed>`` tendon whose length is ``sum_j coef_j * q_j`` (m), i.e. a constant moment arm per
crossed joint. Tendon coefficient ``coef_j = -r_j``, where ``r_j`` is the signed moment arm in
the project's torque convention (below); MuJoCo muscle forces are tensile = negative, so the
joint torque of a muscle is ``coef_j * force = r_j * |force|``.

Moment arms ``r`` (m, at the reference body 1.80 m; positive = the muscle's tension produces a
FLEXION torque (ankle: DORSIFLEXION), negative = extension / plantarflexion) and maximum
isometric forces ``F_max`` (N, at the reference body 80 kg):

| muscle (group)          | hip r   | knee r  | ankle r | F_max (N) | source                   |
|-------------------------|---------|---------|---------|-----------|--------------------------|
| iliopsoas (HFL)         | +0.10   |         |         | 2000      | Geyer & Herr 2010        |
| gluteus_maximus (GLU)   | -0.10   |         |         | 1500      | Geyer & Herr 2010        |
| hamstrings (HAM)        | -0.08   | +0.05   |         | 3000      | Geyer & Herr 2010        |
| rectus_femoris (RF)     | +0.08   | -0.06   |         | 1200      | Song & Geyer 2015        |
| vasti (VAS)             |         | -0.06   |         | 6000      | Geyer & Herr 2010        |
| biceps_femoris_sh (BFSH)|         | +0.04   |         | 350       | Song & Geyer 2015        |
| gastrocnemius (GAS)     |         | +0.05   | -0.05   | 1500      | Geyer & Herr 2010        |
| soleus (SOL)            |         |         | -0.05   | 4000      | Geyer & Herr 2010        |
| tibialis_anterior (TA)  |         |         | +0.04   | 800       | Geyer & Herr 2010        |

Sources: H. Geyer, H. Herr (2010), "A muscle-reflex model that encodes principles of legged
mechanics produces human walking dynamics and muscle activities", IEEE TNSRE 18(3):263-273,
Table I (80 kg, 1.80 m model; hip moment arms constant there, knee/ankle moment arms are the
maximum values r0 of their angle-dependent levers); S. Song, H. Geyer (2015), "A neural
circuitry that emphasizes spinal feedback generates diverse behaviours of human locomotion",
J. Physiol. 593(16):3493-3511 (RF, BFSH). Checked against the authors' parameter
files as published on GitHub: Geyer's ``nms_model_MechInit.m`` (2006, repository
icoderaven/bio-opt, ``hmodel/``) for HFL, GLU, HAM, VAS, GAS, SOL, TA and Song's
``nms_MechInit.m`` (2014, "modified from Hartmut Geyer") for RF and BFSH: every F_max and
moment arm above matches. Song's set also changes some 2010 values (hip arms of GLU/HFL 0.08,
ankle arms of SOL/GAS up to 0.06); the table keeps the 2010 values for those muscles, so it
mixes the two sets. The paper tables themselves were not accessible here.
Simplifications (ours): constant moment arms (fixed tendons, no wrapping), rigid tendons,
MuJoCo's generic Hill curves.

Scaling to a body of mass M and height H: ``F_max * M / 80 kg`` and ``r * H / 1.80 m``. The
tendon length range (``lengthrange``) is the exact range of ``sum coef_j q_j`` over the joint
ranges, mapped by MuJoCo to the normalized fibre-length operating range ``(0.75, 1.05)``; with
the other curve parameters (lmin 0.5, lmax 1.6, fpmax 1.3, fvmax 1.2, vmax in optimal lengths
per second, :data:`DEFAULT_VMAX`) every normalized quantity is body-independent, so the joint
torque map of any body is ``strength_scale(M, H) = (M / 80) (H / 1.80)`` times the reference
body's (used by the MCN).

Affine activation-to-torque map (:meth:`MuscleModel.torque_map`): at a fixed state (qpos, qvel)
MuJoCo's muscle force is ``force_i = gain_i(l_i, v_i) * a_i + bias_i(l_i)`` (gain from
``mju_muscleGain``: -F0 FL FV, bias from ``mju_muscleBias``: -F0 FP, the passive force), and the
generalized force is ``moment^T force``, so the six leg joint torques (LEG_JOINTS order, N*m,
flexion-positive) are ``tau = L a + b`` with ``L = moment^T diag(gain)`` (6, n_muscles) and
``b = moment^T bias`` (6,). ``a`` is the activation state ``data.act`` (activation dynamics on)
or the control ``data.ctrl`` (off).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
import re

import mujoco
import numpy as np

from exo_sim.core.sim.anthropometry import Anthropometry
from exo_sim.core.errors import ExoSimError
from exo_sim.core.sim.model_builder import build_mjcf, EXO_JOINTS, JOINT_RANGE_DEG, joint_kind, \
    LEG_JOINTS, ModelOptions

#: Reference body of the force and moment-arm table (Geyer & Herr 2010).
REFERENCE_MASS_KG = 80.0
REFERENCE_HEIGHT_M = 1.80
#: Muscle groups: name -> ({joint kind: signed moment arm m at the reference body}, F_max N).
MUSCLE_GROUPS: dict[str, tuple[dict[str, float], float]] = {
    'iliopsoas': ({'hip': 0.10}, 2000.0),
    'gluteus_maximus': ({'hip': -0.10}, 1500.0),
    'hamstrings': ({'hip': -0.08, 'knee': 0.05}, 3000.0),
    'rectus_femoris': ({'hip': 0.08, 'knee': -0.06}, 1200.0),
    'vasti': ({'knee': -0.06}, 6000.0),
    'biceps_femoris_sh': ({'knee': 0.04}, 350.0),
    'gastrocnemius': ({'knee': 0.05, 'ankle': -0.05}, 1500.0),
    'soleus': ({'ankle': -0.05}, 4000.0),
    'tibialis_anterior': ({'ankle': 0.04}, 800.0),
}
MUSCLE_SOURCES = {
    'iliopsoas': 'Geyer & Herr 2010 (HFL)', 'gluteus_maximus': 'Geyer & Herr 2010 (GLU)',
    'hamstrings': 'Geyer & Herr 2010 (HAM)', 'rectus_femoris': 'Song & Geyer 2015 (RF)',
    'vasti': 'Geyer & Herr 2010 (VAS)', 'biceps_femoris_sh': 'Song & Geyer 2015 (BFSH)',
    'gastrocnemius': 'Geyer & Herr 2010 (GAS)', 'soleus': 'Geyer & Herr 2010 (SOL)',
    'tibialis_anterior': 'Geyer & Herr 2010 (TA)'}
SIDES = ('l', 'r')
#: Actuator names in model order: all left-leg muscles, then all right-leg muscles.
MUSCLE_NAMES = tuple(f'{g}_{s}' for s in SIDES for g in MUSCLE_GROUPS)
#: MuJoCo muscle curve parameters (its defaults) and activation time constants, s.
OPERATING_RANGE = (0.75, 1.05)
LMIN, LMAX, FPMAX, FVMAX = 0.5, 1.6, 1.3, 1.2
DEFAULT_VMAX = 1.5
ACTIVATION_TIME_CONSTANTS_S = (0.01, 0.04)


class MuscleModelError(ExoSimError):
    """The muscle model cannot be built (bad options, unexpected base MJCF) or evaluated."""


@dataclass(frozen=True)
class MuscleOptions:
    """Muscle settings.

    :param activation_dynamics: True = ``dyntype="muscle"`` (activation state ``act`` follows
        ``ctrl`` with 10 ms / 40 ms time constants); False = activation = ``ctrl``.
    :param vmax: maximum shortening velocity, optimal lengths per second (MuJoCo's L0 units).
    :param fmax_scale: factor on every muscle's F_max (1 = the table; a muscle-strength scale
        for experiments). The torque map scales by the same factor, and
        :attr:`MuscleModel.strength_scale` includes it.
    """

    activation_dynamics: bool = True
    vmax: float = DEFAULT_VMAX
    fmax_scale: float = 1.0

    def __post_init__(self) -> None:
        if not self.vmax > 0.0:
            raise MuscleModelError(f'vmax must be > 0 optimal lengths/s, got {self.vmax}')
        if not (math.isfinite(self.fmax_scale) and self.fmax_scale > 0.0):
            raise MuscleModelError(f'fmax_scale must be a finite number > 0, got '
                                   f'{self.fmax_scale}')


@dataclass(frozen=True)
class MuscleSpec:
    """One muscle of one body.

    :param name: actuator and tendon name (``<group>_<side>``).
    :param moment_arms_m: {joint name: signed moment arm, m} (flexion/dorsiflexion positive).
    :param fmax_n: maximum isometric force, N.
    :param length_range_m: (min, max) tendon length over the joint ranges, m.
    """

    name: str
    moment_arms_m: dict[str, float]
    fmax_n: float
    length_range_m: tuple[float, float]


def strength_scale(mass_kg: float, height_m: float) -> float:
    """Torque capacity of a body relative to the reference body: (M / 80 kg) (H / 1.80 m)."""
    return (mass_kg / REFERENCE_MASS_KG) * (height_m / REFERENCE_HEIGHT_M)


def muscle_specs(a: Anthropometry, fmax_scale: float = 1.0) -> list[MuscleSpec]:
    """Scaled muscles of a body in :data:`MUSCLE_NAMES` order (F_max also x ``fmax_scale``)."""
    f_scale = fmax_scale * a.mass_kg / REFERENCE_MASS_KG
    r_scale = a.height_m / REFERENCE_HEIGHT_M
    specs = []
    for side in SIDES:
        for group, (arms, fmax) in MUSCLE_GROUPS.items():
            moment_arms = {f'{_JOINT_PREFIX[k]}_{side}': r * r_scale for k, r in arms.items()}
            lo = hi = 0.0
            for joint, r in moment_arms.items():
                q_lo, q_hi = (math.radians(v) for v in JOINT_RANGE_DEG[joint_kind(joint)])
                ends = (-r * q_lo, -r * q_hi)  # tendon coefficient is -r
                lo += min(ends)
                hi += max(ends)
            specs.append(MuscleSpec(name=f'{group}_{side}', moment_arms_m=moment_arms,
                                    fmax_n=fmax * f_scale, length_range_m=(lo, hi)))
    return specs


_JOINT_PREFIX = {'hip': 'hip_flexion', 'knee': 'knee_flexion', 'ankle': 'ankle_dorsi'}
_BIO_LINE = re.compile(r'^\s*<general name="bio_[a-z_]+"[^\n]*/>\n', re.MULTILINE)


def _muscle_xml(specs: list[MuscleSpec], options: MuscleOptions) -> tuple[str, str]:
    tendons, actuators = [], []
    r0, r1 = OPERATING_RANGE
    dyn = ('dyntype="muscle" dynprm="{:g} {:g}"'.format(*ACTIVATION_TIME_CONSTANTS_S)
           if options.activation_dynamics else 'dyntype="none"')
    for s in specs:
        joints = ''.join(f'<joint joint="{j}" coef="{-r:.15g}"/>'
                         for j, r in s.moment_arms_m.items())
        tendons.append(f'<fixed name="{s.name}">{joints}</fixed>')
        prm = (f'{r0} {r1} {s.fmax_n:.15g} 200 {LMIN} {LMAX} {options.vmax:g} {FPMAX} '
               f'{FVMAX}')
        actuators.append(
            f'<general name="{s.name}" tendon="{s.name}" {dyn} gaintype="muscle" '
            f'biastype="muscle" gainprm="{prm}" biasprm="{prm}" ctrllimited="true" '
            f'ctrlrange="0 1" lengthrange="{s.length_range_m[0]:.15g} '
            f'{s.length_range_m[1]:.15g}"/>')
    return '\n    '.join(tendons), '\n    '.join(actuators)


def build_muscle_mjcf(a: Anthropometry, options: ModelOptions = ModelOptions(),
                      muscle_options: MuscleOptions = MuscleOptions()) -> str:
    """MJCF of the muscle variant: model_builder's MJCF, bio PDs replaced by muscles.

    :raises MuscleModelError: the base MJCF does not have the six ``bio_`` actuators.
    """
    base = build_mjcf(a, options)
    stripped, n = _BIO_LINE.subn('', base)
    if n != len(LEG_JOINTS) or '<actuator>' not in stripped:
        raise MuscleModelError(f'model_builder MJCF: expected {len(LEG_JOINTS)} bio_ '
                               f'actuators and an <actuator> block, found {n}')
    tendons, muscles = _muscle_xml(muscle_specs(a, muscle_options.fmax_scale), muscle_options)
    name = re.sub(r'<mujoco model="planar_human', '<mujoco model="planar_muscle_human', stripped)
    return name.replace('  <actuator>\n', f'  <tendon>\n    {tendons}\n  </tendon>\n'
                        f'  <actuator>\n    {muscles}\n', 1)


def build_muscle_model(a: Anthropometry, options: ModelOptions = ModelOptions(),
                       muscle_options: MuscleOptions = MuscleOptions()) -> mujoco.MjModel:
    """Compile :func:`build_muscle_mjcf`."""
    return mujoco.MjModel.from_xml_string(build_muscle_mjcf(a, options, muscle_options))


class MuscleModel:
    """A compiled muscle model with named indices and the affine torque map.

    :param anthropometry: the body. :param options: compile options (timestep, slope).
    :param muscle_options: activation dynamics, vmax.
    """

    muscle_names = MUSCLE_NAMES
    joint_names = LEG_JOINTS

    def __init__(self, anthropometry: Anthropometry, options: ModelOptions = ModelOptions(),
                 muscle_options: MuscleOptions = MuscleOptions()) -> None:
        self.body = anthropometry
        self.options = options
        self.muscle_options = muscle_options
        self.specs = muscle_specs(anthropometry, muscle_options.fmax_scale)
        self.model = build_muscle_model(anthropometry, options, muscle_options)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.muscle_ids = np.array([m.actuator(n).id for n in MUSCLE_NAMES])
        self.exo_ids = np.array([m.actuator('exo_' + j).id for j in EXO_JOINTS])
        self.qadr = np.array([m.joint(j).qposadr[0] for j in LEG_JOINTS])
        self.dadr = np.array([m.joint(j).dofadr[0] for j in LEG_JOINTS])
        self.act_adr = (np.array([m.actuator_actadr[i] for i in self.muscle_ids])
                        if muscle_options.activation_dynamics else None)
        self._moment = np.zeros((m.nu, m.nv))
        self._lengthrange = [np.array(m.actuator_lengthrange[i], dtype=float)
                             for i in self.muscle_ids]
        self._gainprm = [np.array(m.actuator_gainprm[i, :9], dtype=float)
                         for i in self.muscle_ids]
        self._biasprm = [np.array(m.actuator_biasprm[i, :9], dtype=float)
                         for i in self.muscle_ids]
        self._acc0 = [float(m.actuator_acc0[i]) for i in self.muscle_ids]

    @property
    def n_muscles(self) -> int:
        """Number of muscles (18)."""
        return len(MUSCLE_NAMES)

    @property
    def strength_scale(self) -> float:
        """(M / 80 kg) (H / 1.80 m) x ``fmax_scale`` of this model (see module docstring)."""
        return (strength_scale(self.body.mass_kg, self.body.height_m)
                * self.muscle_options.fmax_scale)

    def set_activation(self, data: mujoco.MjData, activation: np.ndarray) -> None:
        """Write activations (n_muscles,) in [0, 1] into ``act`` (dynamics on) or ``ctrl``."""
        a = np.asarray(activation, dtype=float)
        if self.act_adr is not None:
            data.act[self.act_adr] = a
        data.ctrl[self.muscle_ids] = a

    def full_state(self, angles_rad: np.ndarray,
                   velocities_rad_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(qpos (nq,), qvel (nv,)) with the leg joints set and the root at zero."""
        qpos = np.zeros(self.model.nq)
        qvel = np.zeros(self.model.nv)
        qpos[self.qadr] = angles_rad
        qvel[self.dadr] = velocities_rad_s
        return qpos, qvel

    def affine_map(self, qpos: np.ndarray, qvel: np.ndarray,
                   data: mujoco.MjData | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Activation-to-torque map at a full model state: ``tau = L a + b``.

        :param qpos: (nq,) positions. :param qvel: (nv,) velocities.
        :param data: MjData to use (its state is overwritten; default: this model's own).
        :returns: L (6, n_muscles) N*m per unit activation, b (6,) N*m passive muscle torque;
            rows in LEG_JOINTS order, flexion/dorsiflexion positive.
        :raises MuscleModelError: wrong state sizes or non-finite state.
        """
        m = self.model
        d = self.data if data is None else data
        qpos = np.asarray(qpos, dtype=float)
        qvel = np.asarray(qvel, dtype=float)
        if qpos.shape != (m.nq,) or qvel.shape != (m.nv,):
            raise MuscleModelError(f'state must be qpos ({m.nq},), qvel ({m.nv},); got '
                                   f'{qpos.shape}, {qvel.shape}')
        if not (np.isfinite(qpos).all() and np.isfinite(qvel).all()):
            raise MuscleModelError('state is not finite')
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        mujoco.mj_fwdPosition(m, d)   # actuator_length, actuator_moment (transmission)
        mujoco.mj_fwdVelocity(m, d)   # actuator_velocity
        return self._map_from_data(d)

    def _map_from_data(self, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        mujoco.mju_sparse2dense(self._moment, d.actuator_moment, d.moment_rownnz,
                                d.moment_rowadr, d.moment_colind)
        n = self.n_muscles
        gain = np.empty(n)
        bias = np.empty(n)
        for k, i in enumerate(self.muscle_ids):
            length, vel = float(d.actuator_length[i]), float(d.actuator_velocity[i])
            gain[k] = mujoco.mju_muscleGain(length, vel, self._lengthrange[k], self._acc0[k],
                                            self._gainprm[k])
            bias[k] = mujoco.mju_muscleBias(length, self._lengthrange[k], self._acc0[k],
                                            self._biasprm[k])
        moment = self._moment[self.muscle_ids][:, self.dadr]  # (n, 6)
        return moment.T * gain[None, :], moment.T @ bias

    def torque_map(self, angles_rad: np.ndarray,
                   velocities_rad_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`affine_map` at joint angles (6,) rad and velocities (6,) rad/s (root at 0).

        The map does not depend on the root (fixed tendons span leg joints only).
        """
        return self.affine_map(*self.full_state(angles_rad, velocities_rad_s))

    def torque_map_batch(self, angles_rad: np.ndarray,
                         velocities_rad_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorized over states: angles, velocities (N, 6) -> L (N, 6, n), b (N, 6)."""
        q = np.atleast_2d(np.asarray(angles_rad, dtype=float))
        qd = np.atleast_2d(np.asarray(velocities_rad_s, dtype=float))
        if q.shape != qd.shape or q.shape[1:] != (len(LEG_JOINTS),):
            raise MuscleModelError(f'angles and velocities must both be (N, 6), got {q.shape} '
                                   f'and {qd.shape}')
        n = q.shape[0]
        big_l = np.empty((n, len(LEG_JOINTS), self.n_muscles))
        b = np.empty((n, len(LEG_JOINTS)))
        for i in range(n):
            big_l[i], b[i] = self.torque_map(q[i], qd[i])
        return big_l, b

    def torque_bounds(self, big_l: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per-joint achievable torque range at a state: each joint alone, activations in [0, 1].

        :param big_l: (..., 6, n). :param b: (..., 6).
        :returns: (min, max) (..., 6) N*m (extremes of each joint's torque, not jointly).
        """
        return b + np.minimum(big_l, 0.0).sum(-1), b + np.maximum(big_l, 0.0).sum(-1)


def muscle_table(a: Anthropometry) -> list[dict]:
    """Rows for documentation and the MCN card: name, F_max N, moment arms m, source."""
    rows = []
    for s in muscle_specs(a):
        group = s.name.rsplit('_', 1)[0]
        rows.append({'name': s.name, 'fmax_n': round(s.fmax_n, 3),
                     'moment_arms_m': {j: round(r, 5) for j, r in s.moment_arms_m.items()},
                     'source': MUSCLE_SOURCES[group]})
    return rows
