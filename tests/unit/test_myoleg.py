"""MyoLeg human: model build, exo motors, body scaling, joint signs, the muscle torque map."""

import mujoco
import numpy as np
import pytest

pytest.importorskip('myo_sim')

from exo_sim.core.errors import ConfigError  # noqa: E402
from exo_sim.core.sim.model_builder import EXO_JOINTS, gravity_vector, LEG_JOINTS  # noqa: E402
from exo_sim.core.sim.myoleg import MyoLegModel, MyoLegOptions, nominal_body, \
    OUT_OF_PLANE_JOINTS, standing_height_m, strength_scale  # noqa: E402


@pytest.fixture(scope='module')
def median():
    return MyoLegModel(MyoLegOptions())


@pytest.fixture(scope='module')
def large():
    return MyoLegModel(MyoLegOptions(height_m=1.94, mass_kg=97.1, slope_deg=10.0))


@pytest.fixture(scope='module')
def small():
    return MyoLegModel(MyoLegOptions(height_m=1.55, mass_kg=53.6))


def test_80_muscles_and_four_exo_motors_of_50_nm(median):
    m = median.model
    assert median.n_muscles == 80
    assert len(set(median.muscle_names)) == 80
    assert sum(name.endswith('_l') for name in median.muscle_names) == 40
    targets = {'hip_flexion_l': 'hip_flexion_l', 'hip_flexion_r': 'hip_flexion_r',
               'knee_flexion_l': 'knee_angle_l', 'knee_flexion_r': 'knee_angle_r'}
    for joint, i in zip(EXO_JOINTS, median.exo_ids):
        assert m.actuator(int(i)).name == f'exo_{joint}'
        assert m.actuator_trntype[i] == mujoco.mjtTrn.mjTRN_JOINT
        assert m.joint(int(m.actuator_trnid[i, 0])).name == targets[joint]
        assert m.actuator_gear[i, 0] == 1.0
        assert m.actuator_ctrllimited[i]
        np.testing.assert_array_equal(m.actuator_ctrlrange[i], [-50.0, 50.0])
    # the motor applies its ctrl as joint torque
    d = mujoco.MjData(m)
    d.ctrl[median.exo_ids] = [10.0, -20.0, 30.0, 60.0]  # the last beyond the limit
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.actuator_force[median.exo_ids], [10.0, -20.0, 30.0, 50.0])


def test_mass_height_and_inertia_scale_with_the_body(median, large, small):
    nominal = nominal_body()
    assert 70.0 < nominal.mass_kg < 80.0 and 1.6 < nominal.height_m < 1.8
    for mm, (h, mass) in ((median, (1.745, 75.35)), (large, (1.94, 97.1)),
                          (small, (1.55, 53.6))):
        m = mm.model
        assert mujoco.mj_getTotalmass(m) == pytest.approx(mass, rel=1e-9)
        assert standing_height_m(m, mujoco.MjData(m)) == pytest.approx(h, rel=1e-9)
    k = 97.1 / 75.35
    s = 1.94 / 1.745
    femur_m, femur_l = median.model.body('femur_r'), large.model.body('femur_r')
    assert femur_l.mass[0] / femur_m.mass[0] == pytest.approx(k, rel=1e-9)
    np.testing.assert_allclose(femur_l.inertia / femur_m.inertia, k * s * s, rtol=1e-9)
    np.testing.assert_allclose(large.model.body('tibia_r').pos,
                               median.model.body('tibia_r').pos * s, rtol=1e-9)


def test_muscle_torque_map_scales_exactly_with_strength(median, large, small):
    rng = np.random.default_rng(0)
    for _ in range(3):
        q = np.array([0.3, -0.2, 0.8, 0.2, 0.1, -0.2]) + rng.normal(0, 0.05, 6)
        qd = rng.normal(0, 1.0, 6)
        big_l, b = median.torque_map(q, qd)
        for other in (large, small):
            ratio = other.strength / median.strength
            l2, b2 = other.torque_map(q, qd)
            np.testing.assert_allclose(l2, big_l * ratio, rtol=1e-7, atol=1e-9)
            np.testing.assert_allclose(b2, b * ratio, rtol=1e-7, atol=1e-9)
    assert large.strength == pytest.approx(strength_scale(1.94, 97.1))


def test_muscle_map_equals_mujoco_actuator_torque(median):
    m = median.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    q = np.array([0.4, -0.1, 1.0, 0.1, 0.15, -0.1])
    median.set_joints(d, q, rng.normal(0, 1.0, 6))
    big_l, b = median.muscle_map(d)
    a = rng.uniform(0, 1, median.n_muscles)
    d.act[median.act_adr] = a
    mujoco.mj_forward(m, d)
    jac = median.task_jacobian(q)
    muscle_qfrc = d.qfrc_actuator.copy()
    muscle_qfrc[median.dadr[:4]] -= d.actuator_force[median.exo_ids]  # exo ctrl is 0 anyway
    np.testing.assert_allclose(jac.T @ muscle_qfrc, big_l @ a + b, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(median.leg_torque(q, muscle_qfrc), jac.T @ muscle_qfrc,
                               rtol=1e-12, atol=1e-12)
    # standing on the ground: both feet carry about the body weight after settling
    mujoco.mj_resetData(m, d)
    mujoco.mj_kinematics(m, d)
    d.qpos[median.root_qadr[1]] -= median.lowest_foot_z(d)
    d.qpos[median.root_qadr[2]] = 0.0
    for _ in range(100):
        mujoco.mj_step(m, d)
    grf = median.foot_normal_forces(d)
    assert np.all(grf > 50.0) and grf.sum() < 3.0 * 9.81 * median.mass_kg


def test_exo_torque_flexes_knee_and_hip_with_positive_sensed_angles(median):
    """Flex the knee (and the hip) with the exo motor: sensed angles grow, the foot moves back."""
    m = median.model
    d = mujoco.MjData(m)
    saved = m.opt.gravity.copy()
    m.opt.gravity[:] = 0.0
    try:
        for col, exo_col in ((3, 3), (1, 1)):  # knee_flexion_r, hip_flexion_r
            mujoco.mj_resetData(m, d)
            d.qpos[median.root_qadr[1]] = 0.5  # lifted: no ground contact
            mujoco.mj_forward(m, d)
            heel0 = d.xpos[m.body('calcn_r').id].copy()
            knee0 = d.xpos[m.body('tibia_r').id].copy()
            for _ in range(100):
                d.ctrl[median.exo_ids] = 0.0
                d.ctrl[median.exo_ids[exo_col]] = 20.0
                mujoco.mj_step(m, d)
            q = median.joint_angles(d)
            assert q[col] > 0.05, LEG_JOINTS[col]
            if col == 3:
                # knee flexion: the foot goes backward (-x) and up relative to the start
                assert d.xpos[m.body('calcn_r').id][0] < heel0[0] - 0.02
            else:
                # hip flexion: the knee goes forward (+x)
                assert d.xpos[m.body('tibia_r').id][0] > knee0[0] + 0.02
    finally:
        m.opt.gravity[:] = saved


def test_slope_sagittal_option_and_bad_sizes(median, large):
    np.testing.assert_allclose(large.model.opt.gravity, gravity_vector(10.0))
    names = {median.model.joint(i).name for i in range(median.model.njnt)}
    assert {'root_x', 'root_z', 'root_pitch'} <= names
    assert not any(n.startswith(OUT_OF_PLANE_JOINTS) for n in names)
    assert median.model.nq == 3 + 2 * (3 + 7)  # root + hip, knee (+7 coupled), ankle per leg
    free = MyoLegModel(MyoLegOptions(sagittal=False, activation_dynamics=False))
    assert free.model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert free.act_adr is None and free.model.na == 0
    with pytest.raises(ConfigError, match='body mass'):
        MyoLegOptions(mass_kg=120.0)
    with pytest.raises(ConfigError, match='body height'):
        MyoLegOptions(height_m=1.2)
