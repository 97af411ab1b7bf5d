"""MyoLeg musculoskeletal human (``myo-sim``'s ``myolegs``) with ideal hip and knee exo motors.

The model comes from the installed ``myo-sim`` package (MyoSuite's MuJoCo models, Apache-2.0):
``myo_sim.build.compose.build_spec('myolegs')``, 80 Hill-type muscles (Rajagopal 2016 lineage,
40 per leg) on legs with a rigid torso, 2 ms step. Nothing is copied from it; this module edits
the returned ``MjSpec`` and compiles it:

* **World frame** as the planar model (:mod:`exo_sim.core.sim.model_builder`): x forward, y to
  the left, z up. The package's body faces -y; the root body is turned +90 deg about z. The
  package's scene meshes are removed, its floor plane moved to z = 0 (the feet's collision
  geoms are the package's own).
* **Slope** by rotating gravity, exactly as the planar model (``gravity_vector``).
* **Exo motors** ``exo_<hip_flexion|knee_flexion>_<l|r>``: ideal motors, gear 1, ctrl = torque
  N*m within +/-50 N*m, on the joints ``hip_flexion_<s>`` and ``knee_angle_<s>``.
* **Body scaling** from the package's own body (:func:`nominal_body`: 74.98 kg, standing
  height measured head top to sole) to height H and mass M, with ``s = H / H0`` and
  ``k = M / M0``: every length is multiplied by s (body, joint, geom, site and frame
  positions, geom and site sizes, mesh scales, slide-joint ranges, the polynomial couplings of
  the knee's translations, muscle ``lengthrange``); every body mass by k and every inertia by
  ``k s^2`` (all bodies get explicit inertials taken from the compiled nominal model, so the
  mass is exactly M); every muscle's peak isometric force F0 by k. Normalized muscle lengths
  and velocities are then the same at the same joint angles and velocities, so a body's muscle
  torque map is exactly ``strength_scale = k s`` times the nominal one (tested). Not scaled:
  joint damping and armature, contact parameters, activation time constants.
* **Sagittal option** (``MyoLegOptions.sagittal``, default True, the first working tier): the
  root's free joint is replaced by the planar model's three root joints (``root_x`` slide
  forward, ``root_z`` slide up, ``root_pitch`` hinge about +y, forward lean positive), and the
  out-of-plane leg joints ``hip_adduction_*``, ``hip_rotation_*``, ``subtalar_angle_*`` and
  ``mtp_angle_*`` are removed (locked at 0). The knee keeps its coupled translations and
  rotations and the patella (equality-coupled to ``knee_angle``). With ``sagittal=False`` the
  free joint and all joints stay (3-D; no controller for it exists yet).

Joint coordinates are OpenSim's; the model's own signs were checked (tested): ``hip_flexion``
positive moves the knee forward, ``knee_angle`` positive moves the foot backward (flexion),
``ankle_angle`` positive lifts the toes (dorsiflexion). The contract names are mapped at this
boundary only (:data:`CONTRACT_TO_MODEL`): ``hip_flexion_<s>`` = ``hip_flexion_<s>``,
``knee_flexion_<s>`` = ``knee_angle_<s>``, ``ankle_dorsi_<s>`` = ``ankle_angle_<s>``, all
flexion positive, rad. The hip angle is the thigh relative to the pelvis (what a pelvis-cuff
encoder measures), so no offset is added.
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math
import warnings

import mujoco
import numpy as np

from exo_sim.core.errors import ConfigError, ExoSimError
from exo_sim.core.sim.anthropometry import MAX_HEIGHT_M, MAX_MASS_KG, MEDIAN_HEIGHT_M, \
    MEDIAN_MASS_KG, MIN_HEIGHT_M, MIN_MASS_KG
from exo_sim.core.sim.model_builder import EXO_JOINTS, EXO_MAX_TORQUE_NM, gravity_vector, \
    LEG_JOINTS

#: myo-sim model name (80 muscles); 'myolegs26' would be the 26-muscle variant.
MYO_MODEL = 'myolegs'
#: contract joint name -> MyoLeg (OpenSim) coordinate; same sign (flexion positive).
CONTRACT_TO_MODEL = {
    'hip_flexion_l': 'hip_flexion_l', 'hip_flexion_r': 'hip_flexion_r',
    'knee_flexion_l': 'knee_angle_l', 'knee_flexion_r': 'knee_angle_r',
    'ankle_dorsi_l': 'ankle_angle_l', 'ankle_dorsi_r': 'ankle_angle_r',
}
#: leg joints removed in the sagittal option (per side suffix _l / _r).
OUT_OF_PLANE_JOINTS = ('hip_adduction', 'hip_rotation', 'subtalar_angle', 'mtp_angle')
ROOT_BODY = 'Full Body'
SAGITTAL_ROOT_JOINTS = ('root_x', 'root_z', 'root_pitch')
#: collision geoms of each foot (calcaneus and toes), left then right.
FOOT_GEOMS = {s: (f'foot_col1_{s}', f'foot_col3_{s}', f'foot_col4_{s}', f'bofoot_col1_{s}',
                  f'bofoot_col2_{s}') for s in ('l', 'r')}
HEAD_GEOM = 'hat_skull_coll'
# The package's body faces -y; +90 deg about z turns it to +x.
_FACE_X_QUAT = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))


class MyoLegError(ExoSimError):
    """The myo-sim package is missing or its model differs from what this module expects."""


@dataclass(frozen=True)
class MyoLegOptions:
    """Build options.

    :param height_m: standing height, m. :param mass_kg: body mass, kg (paper's range unless
        ``strict_body`` is False).
    :param slope_deg: ground slope, deg, incline positive (rotates gravity).
    :param physics_dt_s: MuJoCo step, s.
    :param sagittal: pelvis in the sagittal plane, out-of-plane leg joints locked (see module).
    :param activation_dynamics: MuJoCo's first-order muscle activation dynamics (10 / 40 ms);
        False = force follows ctrl at once.
    :param friction: foot-ground sliding friction.
    """

    height_m: float = MEDIAN_HEIGHT_M
    mass_kg: float = MEDIAN_MASS_KG
    slope_deg: float = 0.0
    physics_dt_s: float = 0.002
    sagittal: bool = True
    activation_dynamics: bool = True
    friction: float = 1.0
    strict_body: bool = True

    def __post_init__(self) -> None:
        lo_h, hi_h, lo_m, hi_m = ((MIN_HEIGHT_M, MAX_HEIGHT_M, MIN_MASS_KG, MAX_MASS_KG)
                                  if self.strict_body else (1.0, 2.5, 20.0, 200.0))
        if not lo_h - 1e-9 <= self.height_m <= hi_h + 1e-9:
            raise ConfigError(f'body height must be in [{lo_h}, {hi_h}] m, got '
                              f'{self.height_m}')
        if not lo_m - 1e-9 <= self.mass_kg <= hi_m + 1e-9:
            raise ConfigError(f'body mass must be in [{lo_m}, {hi_m}] kg, got {self.mass_kg}')
        if not self.physics_dt_s > 0:
            raise ConfigError(f'physics_dt_s must be > 0, got {self.physics_dt_s}')


@dataclass(frozen=True)
class NominalBody:
    """The package's own body: standing height (head top to sole, m) and mass (kg)."""

    height_m: float
    mass_kg: float


@functools.lru_cache(maxsize=1)
def _package_spec() -> mujoco.MjSpec:
    """Build the package's spec once per process (reading its files takes seconds)."""
    try:
        from myo_sim.build import compose
    except ImportError as err:
        raise MyoLegError('the MyoLeg human needs the myo-sim package (pip install '
                          f'myo-sim==0.2.3): {err}') from err
    with warnings.catch_warnings():
        # myo-sim attaches its legs with an empty prefix; MuJoCo warns about saving only
        warnings.simplefilter('ignore', UserWarning)
        return compose.build_spec(MYO_MODEL)


def _fresh_spec() -> mujoco.MjSpec:
    return _package_spec().copy()


@functools.lru_cache(maxsize=1)
def _nominal_model() -> mujoco.MjModel:
    return _fresh_spec().compile()


def _geom_z_extent(d: mujoco.MjData, m: mujoco.MjModel, g: int) -> tuple[float, float]:
    """Return the lowest and highest world z of a capsule, sphere or ellipsoid geom, m."""
    rot = d.geom_xmat[g].reshape(3, 3)
    size = m.geom_size[g]
    z = d.geom_xpos[g][2]
    kind = m.geom_type[g]
    if kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
        half = math.sqrt(float(np.sum((rot[2] * size) ** 2)))
    elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        half = abs(rot[2, 2]) * size[1] + size[0]
    elif kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        half = size[0]
    else:
        raise MyoLegError(f'geom {m.geom(g).name!r}: unexpected type {kind} for a height')
    return z - half, z + half


def standing_height_m(m: mujoco.MjModel, d: mujoco.MjData) -> float:
    """Measure head top (skull collision geom) minus the lowest foot point, m (posed ``d``)."""
    mujoco.mj_kinematics(m, d)
    top = _geom_z_extent(d, m, m.geom(HEAD_GEOM).id)[1]
    low = min(_geom_z_extent(d, m, m.geom(name).id)[0]
              for names in FOOT_GEOMS.values() for name in names)
    return top - low


@functools.lru_cache(maxsize=1)
def nominal_body() -> NominalBody:
    """Return the height and mass of the package's model at its zero pose."""
    m = _nominal_model()
    return NominalBody(height_m=standing_height_m(m, mujoco.MjData(m)),
                       mass_kg=float(mujoco.mj_getTotalmass(m)))


def _scale_vec(v, factor: float) -> None:
    v[:] = np.asarray(v) * factor


def _scale_spec(spec: mujoco.MjSpec, s: float, k: float) -> None:
    """Scale lengths by ``s`` and masses by ``k`` in place (see the module docstring)."""
    nominal = _nominal_model()
    for body in spec.bodies:
        if body.name == 'world':
            continue
        _scale_vec(body.pos, s)
        b = nominal.body(body.name)
        body.explicitinertial = True
        body.mass = float(b.mass[0]) * k
        body.ipos = np.asarray(b.ipos) * s
        body.iquat = np.asarray(b.iquat)
        body.inertia = np.asarray(b.inertia) * k * s * s
        body.fullinertia = np.full(6, np.nan)
    for frame in spec.frames:
        _scale_vec(frame.pos, s)
    for geom in spec.geoms:
        _scale_vec(geom.pos, s)
        if geom.type not in (mujoco.mjtGeom.mjGEOM_PLANE, mujoco.mjtGeom.mjGEOM_MESH):
            _scale_vec(geom.size, s)
        if not np.isnan(geom.fromto[0]):
            _scale_vec(geom.fromto, s)
    for mesh in spec.meshes:
        _scale_vec(mesh.scale, s)
    for site in spec.sites:
        _scale_vec(site.pos, s)
        _scale_vec(site.size, s)
    for joint in spec.joints:
        _scale_vec(joint.pos, s)
        if joint.type == mujoco.mjtJoint.mjJNT_SLIDE:
            _scale_vec(joint.range, s)
    for eq in spec.equalities:
        if eq.type == mujoco.mjtEq.mjEQ_JOINT \
                and spec.joint(eq.name1).type == mujoco.mjtJoint.mjJNT_SLIDE:
            eq.data[:5] = np.asarray(eq.data[:5]) * s  # metres as a polynomial of an angle
    for act in spec.actuators:
        if act.gaintype == mujoco.mjtGain.mjGAIN_MUSCLE:
            _scale_vec(act.lengthrange, s)
            act.gainprm[2] = act.gainprm[2] * k
            act.biasprm[2] = act.biasprm[2] * k


def _clean_world(spec: mujoco.MjSpec, friction: float) -> None:
    """Remove the package's scene geoms; the floor plane at z = 0."""
    for geom in list(spec.worldbody.geoms):
        if geom.name != 'floor':
            spec.delete(geom)
    floor = spec.geom('floor')
    floor.pos = [0.0, 0.0, 0.0]
    floor.size = [0.0, 0.0, 0.1]
    floor.friction = [friction, 0.005, 0.0001]


def _make_sagittal(spec: mujoco.MjSpec) -> None:
    """Planar root joints; out-of-plane leg joints removed (see the module docstring)."""
    root = spec.body(ROOT_BODY)
    for joint in list(root.joints):
        spec.delete(joint)
    # axes in the root body frame, which is turned +90 deg about z: local -y = world +x,
    # local +x = world +y
    for name, kind, axis in (('root_x', mujoco.mjtJoint.mjJNT_SLIDE, (0, -1, 0)),
                             ('root_z', mujoco.mjtJoint.mjJNT_SLIDE, (0, 0, 1)),
                             ('root_pitch', mujoco.mjtJoint.mjJNT_HINGE, (1, 0, 0))):
        root.add_joint(name=name, type=kind, axis=axis, limited=False, damping=0.0,
                       armature=0.0)
    for base in OUT_OF_PLANE_JOINTS:
        for side in ('l', 'r'):
            spec.delete(spec.joint(f'{base}_{side}'))


def _add_exo_motors(spec: mujoco.MjSpec) -> None:
    for joint in EXO_JOINTS:
        act = spec.add_actuator(name=f'exo_{joint}', target=CONTRACT_TO_MODEL[joint],
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_motor()
        act.ctrllimited = True
        act.ctrlrange = [-EXO_MAX_TORQUE_NM, EXO_MAX_TORQUE_NM]


def build_myoleg_spec(options: MyoLegOptions = MyoLegOptions()) -> mujoco.MjSpec:
    """Return the edited spec (see the module docstring); compile it with ``.compile()``."""
    nominal = nominal_body()
    spec = _fresh_spec()
    spec.option.timestep = options.physics_dt_s
    spec.option.gravity = list(gravity_vector(options.slope_deg))
    _clean_world(spec, options.friction)
    _scale_spec(spec, options.height_m / nominal.height_m, options.mass_kg / nominal.mass_kg)
    root = spec.body(ROOT_BODY)
    root.quat = list(_FACE_X_QUAT)
    if options.sagittal:
        _make_sagittal(spec)
    if not options.activation_dynamics:
        for act in spec.actuators:
            if act.gaintype == mujoco.mjtGain.mjGAIN_MUSCLE:
                act.dyntype = mujoco.mjtDyn.mjDYN_NONE
    _add_exo_motors(spec)
    return spec


def strength_scale(height_m: float, mass_kg: float) -> float:
    """Return the muscle torque scale of a body relative to the nominal one, ``k s``."""
    nominal = nominal_body()
    return (mass_kg / nominal.mass_kg) * (height_m / nominal.height_m)


class MyoLegModel:
    """A compiled MyoLeg with its named indices resolved once.

    Arrays over the six leg joints are in LEG_JOINTS (contract) order; muscles in the
    model's actuator order (:attr:`muscle_names`).
    """

    def __init__(self, options: MyoLegOptions = MyoLegOptions()) -> None:
        self.options = options
        with warnings.catch_warnings():
            warnings.simplefilter('ignore', UserWarning)
            self.model = build_myoleg_spec(options).compile()
        m = self.model
        self.strength = strength_scale(options.height_m, options.mass_kg)
        self.mass_kg = float(mujoco.mj_getTotalmass(m))
        model_joints = [CONTRACT_TO_MODEL[j] for j in LEG_JOINTS]
        self.qadr = np.array([m.joint(j).qposadr[0] for j in model_joints])
        self.dadr = np.array([m.joint(j).dofadr[0] for j in model_joints])
        self.muscle_ids = np.array([i for i in range(m.nu)
                                    if m.actuator_gaintype[i] == mujoco.mjtGain.mjGAIN_MUSCLE])
        self.muscle_names = tuple(m.actuator(int(i)).name for i in self.muscle_ids)
        self.exo_ids = np.array([m.actuator(f'exo_{j}').id for j in EXO_JOINTS])
        self.act_adr = (np.array([m.actuator_actadr[i] for i in self.muscle_ids])
                        if options.activation_dynamics else None)
        self.root_body = m.body(ROOT_BODY).id
        self.pelvis_body = m.body('pelvis').id
        self.foot_geoms = [np.array([m.geom(g).id for g in FOOT_GEOMS[s]]) for s in ('l', 'r')]
        self.floor_geom = m.geom('floor').id
        self._couplings = self._knee_couplings()
        # the couplings as arrays, for the per-step leg torque (:meth:`leg_torque`)
        self._c_col = np.array([c[0] for c in self._couplings], dtype=int)
        self._c_dof = np.array([c[2] for c in self._couplings], dtype=int)
        self._c_coef = np.array([c[3] for c in self._couplings]).reshape(-1, 5)
        self._c_sum = np.zeros((6, len(self._couplings)))
        self._c_sum[self._c_col, np.arange(len(self._couplings))] = 1.0
        # geom id -> 0 (left foot), 1 (right foot), -1 (other)
        self._foot_side = np.full(m.ngeom, -1, dtype=int)
        for side, ids in enumerate(self.foot_geoms):
            self._foot_side[ids] = side
        if options.sagittal:
            self.root_qadr = np.array([m.joint(j).qposadr[0] for j in SAGITTAL_ROOT_JOINTS])
            self.root_dadr = np.array([m.joint(j).dofadr[0] for j in SAGITTAL_ROOT_JOINTS])
        else:
            root = m.body(ROOT_BODY).jntadr[0]
            self.root_qadr = np.arange(m.jnt_qposadr[root], m.jnt_qposadr[root] + 7)
            self.root_dadr = np.arange(m.jnt_dofadr[root], m.jnt_dofadr[root] + 6)
        self._moment = np.zeros((m.nu, m.nv))

    @property
    def n_muscles(self) -> int:
        """Return the number of muscle actuators (80)."""
        return len(self.muscle_ids)

    def _knee_couplings(self) -> list[tuple[int, int, int, np.ndarray]]:
        """List (task column, dependent qpos adr, dependent dof adr, polycoef (5,)) each."""
        m = self.model
        out = []
        for e in range(m.neq):
            if m.eq_type[e] != mujoco.mjtEq.mjEQ_JOINT or m.eq_obj2id[e] < 0:
                continue
            indep = m.joint(int(m.eq_obj2id[e])).name
            dep = int(m.eq_obj1id[e])
            if indep not in CONTRACT_TO_MODEL.values():
                raise MyoLegError(f'joint coupling of {m.joint(dep).name!r} to {indep!r}: '
                                  'expected a coupling to a leg joint')
            col = [CONTRACT_TO_MODEL[j] for j in LEG_JOINTS].index(indep)
            out.append((col, int(m.jnt_qposadr[dep]), int(m.jnt_dofadr[dep]),
                        m.eq_data[e, :5].copy()))
        return out

    # ----- state
    def joint_angles(self, d: mujoco.MjData) -> np.ndarray:
        """Return the (6,) contract joint angles, flexion positive, rad (the sensed angles)."""
        return d.qpos[self.qadr].copy()

    def joint_velocities(self, d: mujoco.MjData) -> np.ndarray:
        """Return the (6,) joint velocities, rad/s, LEG_JOINTS order."""
        return d.qvel[self.dadr].copy()

    def set_joints(self, d: mujoco.MjData, angles_rad: np.ndarray,
                   velocities_rad_s: np.ndarray) -> None:
        """Set the six leg joints and their coupled knee coordinates (no forward call)."""
        d.qpos[self.qadr] = angles_rad
        d.qvel[self.dadr] = velocities_rad_s
        for col, qa, da, c in self._couplings:
            x = angles_rad[col]
            d.qpos[qa] = c[0] + x * (c[1] + x * (c[2] + x * (c[3] + x * c[4])))
            d.qvel[da] = (c[1] + x * (2 * c[2] + x * (3 * c[3] + x * 4 * c[4]))) \
                * velocities_rad_s[col]

    def task_jacobian(self, angles_rad: np.ndarray) -> np.ndarray:
        """Return (nv, 6): d(dof velocity) / d(leg joint velocity) through the knee couplings.

        A generalized force f (nv,) acts on the six leg joints as ``task_jacobian.T @ f``
        (virtual work), N*m.
        """
        jac = np.zeros((self.model.nv, 6))
        jac[self.dadr, np.arange(6)] = 1.0
        for col, _qa, da, c in self._couplings:
            x = angles_rad[col]
            jac[da, col] = c[1] + x * (2 * c[2] + x * (3 * c[3] + x * 4 * c[4]))
        return jac

    def leg_torque(self, angles_rad: np.ndarray, qfrc: np.ndarray) -> np.ndarray:
        """Return ``task_jacobian(angles).T @ qfrc`` (6,), N*m, without building the matrix."""
        x = angles_rad[self._c_col]
        c = self._c_coef
        deriv = c[:, 1] + x * (2 * c[:, 2] + x * (3 * c[:, 3] + x * 4 * c[:, 4]))
        return qfrc[self.dadr] + self._c_sum @ (deriv * qfrc[self._c_dof])

    def muscle_map(self, d: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """Compute the affine map at the state of ``d``: leg torques ``tau = L a + b``, N*m.

        ``L`` (6, n_muscles) N*m per unit activation, ``b`` (6,) N*m (passive muscle force),
        LEG_JOINTS order, flexion positive, through the knee couplings. Runs
        ``mj_fwdPosition``, ``mj_fwdVelocity`` and twice ``mj_fwdActuation`` on ``d``
        (its activations / controls are restored).
        """
        m = self.model
        mujoco.mj_fwdPosition(m, d)
        mujoco.mj_fwdVelocity(m, d)
        ids = self.muscle_ids
        source = d.act if self.act_adr is not None else d.ctrl
        adr = self.act_adr if self.act_adr is not None else ids
        saved = source[adr].copy()
        source[adr] = 0.0
        mujoco.mj_fwdActuation(m, d)
        bias = d.actuator_force[ids].copy()
        source[adr] = 1.0
        mujoco.mj_fwdActuation(m, d)
        gain = d.actuator_force[ids] - bias
        source[adr] = saved
        mujoco.mju_sparse2dense(self._moment, d.actuator_moment, d.moment_rownnz,
                                d.moment_rowadr, d.moment_colind)
        jac = self.task_jacobian(d.qpos[self.qadr])
        arm = jac.T @ self._moment[ids].T  # (6, n_muscles) m (or N*m/N)
        return arm * gain, arm @ bias

    def torque_map(self, angles_rad: np.ndarray, velocities_rad_s: np.ndarray,
                   d: mujoco.MjData | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Compute :meth:`muscle_map` at a leg state (6,), (6,) with the root at rest, upright."""
        d = d if d is not None else mujoco.MjData(self.model)
        d.qpos[:] = self.model.qpos0
        d.qvel[:] = 0.0
        self.set_joints(d, np.asarray(angles_rad, float), np.asarray(velocities_rad_s, float))
        return self.muscle_map(d)

    def lowest_foot_z(self, d: mujoco.MjData) -> float:
        """Return the lowest world z of the foot collision geoms, m (after kinematics)."""
        return min(_geom_z_extent(d, self.model, int(g))[0]
                   for side in self.foot_geoms for g in side)

    def foot_normal_forces(self, d: mujoco.MjData, out: np.ndarray | None = None
                           ) -> np.ndarray:
        """Return the (2,) normal ground force on the left and right foot geoms, N."""
        res = np.zeros(2) if out is None else out
        res[:] = 0.0
        if d.ncon == 0:
            return res
        side = self._foot_side[d.contact.geom].max(axis=1)  # (ncon,)
        f6 = np.zeros(6)
        for i in np.flatnonzero(side >= 0):
            mujoco.mj_contactForce(self.model, d, int(i), f6)
            res[side[i]] += f6[0]
        return res


__all__ = ['CONTRACT_TO_MODEL', 'MyoLegError', 'MyoLegModel', 'MyoLegOptions', 'NominalBody',
           'build_myoleg_spec', 'nominal_body', 'standing_height_m', 'strength_scale']
