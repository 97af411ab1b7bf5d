"""Musculoskeletal variant: compiles, muscles pull the anatomical way, affine map == MuJoCo."""

import math

import mujoco
import numpy as np
import pytest

from exo_sim.core.sim.anthropometry import make_anthropometry, MAX_HEIGHT_M, MAX_MASS_KG, \
    MEDIAN_HEIGHT_M, MEDIAN_MASS_KG, MIN_HEIGHT_M, MIN_MASS_KG
from exo_sim.core.sim.model_builder import EXO_JOINTS, LEG_JOINTS
from exo_sim.core.sim.muscles import build_muscle_mjcf, MUSCLE_NAMES, MuscleModel, \
    MuscleModelError, MuscleOptions, strength_scale
from exo_sim.core.sim.reference import ReferenceLibrary

# Anatomy written out independently of the module's table: +1 = flexion (ankle: dorsiflexion)
# torque at that joint kind when the muscle pulls, -1 = extension / plantarflexion.
EXPECTED_ACTION = {
    'iliopsoas': {'hip': +1}, 'gluteus_maximus': {'hip': -1},
    'hamstrings': {'hip': -1, 'knee': +1}, 'rectus_femoris': {'hip': +1, 'knee': -1},
    'vasti': {'knee': -1}, 'biceps_femoris_sh': {'knee': +1},
    'gastrocnemius': {'knee': +1, 'ankle': -1}, 'soleus': {'ankle': -1},
    'tibialis_anterior': {'ankle': +1},
}


@pytest.fixture(scope='module')
def median():
    return MuscleModel(make_anthropometry(MEDIAN_HEIGHT_M, MEDIAN_MASS_KG))


@pytest.mark.parametrize('height, mass', [(MIN_HEIGHT_M, MIN_MASS_KG),
                                          (MAX_HEIGHT_M, MAX_MASS_KG)])
def test_compiles_for_smallest_and_largest_body(height, mass):
    mm = MuscleModel(make_anthropometry(height, mass))
    m = mm.model
    names = [m.actuator(i).name for i in range(m.nu)]
    assert names == list(MUSCLE_NAMES) + ['exo_' + j for j in EXO_JOINTS]
    assert not any(n.startswith('bio_') for n in names)
    assert len(MUSCLE_NAMES) == 18 and m.ntendon == 18 and m.na == 18
    for j in EXO_JOINTS:  # the exo motors stay ideal +/-50 N*m torque motors
        i = m.actuator('exo_' + j).id
        assert tuple(m.actuator_ctrlrange[i]) == (-50.0, 50.0)
        assert m.actuator_gainprm[i, 0] == 1.0 and m.actuator_biastype[i] == 0
    # The standing model falls under gravity without activation but does not blow up.
    d = mujoco.MjData(m)
    for _ in range(50):
        mujoco.mj_step(m, d)
    assert np.isfinite(d.qpos).all()


def test_muscles_pull_the_way_their_name_says(median):
    q = np.array([0.3, 0.3, 0.4, 0.4, 0.0, 0.0])  # mid-range posture, at rest
    big_l, _ = median.torque_map(q, np.zeros(6))
    for k, name in enumerate(MUSCLE_NAMES):
        group, side = name.rsplit('_', 1)
        expected = np.zeros(6)
        for kind, sign in EXPECTED_ACTION[group].items():
            joint = {'hip': 'hip_flexion', 'knee': 'knee_flexion',
                     'ankle': 'ankle_dorsi'}[kind] + '_' + side
            expected[LEG_JOINTS.index(joint)] = sign
        assert np.array_equal(np.sign(np.round(big_l[:, k], 9)), expected), name
        assert np.all(np.abs(big_l[expected != 0, k]) > 5.0), name  # N*m per activation


def test_positive_activation_gives_the_torque_in_mujoco(median):
    """Iliopsoas alone -> hip flexion torque in qfrc_actuator; soleus -> plantarflexion."""
    m, d = median.model, mujoco.MjData(median.model)
    for name, joint, sign in (('iliopsoas_l', 'hip_flexion_l', +1),
                              ('soleus_r', 'ankle_dorsi_r', -1),
                              ('vasti_r', 'knee_flexion_r', -1),
                              ('tibialis_anterior_l', 'ankle_dorsi_l', +1)):
        mujoco.mj_resetData(m, d)
        a = np.zeros(18)
        a[MUSCLE_NAMES.index(name)] = 0.8
        median.set_activation(d, a)
        mujoco.mj_forward(m, d)
        tau = d.qfrc_actuator[median.dadr]
        assert sign * tau[LEG_JOINTS.index(joint)] > 10.0, name


def test_muscle_shortens_when_the_joint_moves_its_way(median):
    """Consistency of geometry: iliopsoas length falls as the hip flexes."""
    m, d = median.model, mujoco.MjData(median.model)
    i = m.actuator('iliopsoas_r').id
    lengths = []
    for hip in (-0.3, 0.0, 0.6):
        d.qpos[:] = median.full_state(np.array([0, hip, 0, 0, 0, 0.0]), np.zeros(6))[0]
        mujoco.mj_fwdPosition(m, d)
        lengths.append(float(d.actuator_length[i]))
    assert lengths[0] > lengths[1] > lengths[2]


@pytest.mark.parametrize('dynamics', [True, False])
def test_affine_map_equals_mujoco_force(dynamics):
    mm = MuscleModel(make_anthropometry(1.62, 60.0), muscle_options=MuscleOptions(
        activation_dynamics=dynamics))
    m = mm.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(3)
    lo = np.radians([-40, -40, -5, -5, -50, -50])
    hi = np.radians([120, 120, 140, 140, 35, 35])
    dense = np.zeros((m.nu, m.nv))
    for _ in range(20):
        qpos = np.zeros(m.nq)
        qvel = rng.normal(0.0, 0.3, m.nv)
        qpos[mm.qadr] = rng.uniform(lo, hi)
        qvel[mm.dadr] = rng.normal(0.0, 4.0, 6)
        big_l, b = mm.affine_map(qpos, qvel)
        a = rng.uniform(0.0, 1.0, 18)
        d.qpos[:], d.qvel[:] = qpos, qvel
        mm.set_activation(d, a)
        d.ctrl[mm.exo_ids] = 0.0
        mujoco.mj_forward(m, d)
        mujoco.mju_sparse2dense(dense, d.actuator_moment, d.moment_rownnz, d.moment_rowadr,
                                d.moment_colind)
        from_force = (d.actuator_force[mm.muscle_ids] @ dense[mm.muscle_ids])[mm.dadr]
        tau = big_l @ a + b
        scale = np.abs(tau).max()
        assert np.abs(tau - from_force).max() <= 1e-9 * scale
        assert np.abs(tau - d.qfrc_actuator[mm.dadr]).max() <= 1e-9 * scale


def test_passive_term_is_the_zero_activation_force(median):
    # Hip flexed 110 deg with the knee straight stretches the hamstrings: passive extension.
    q = np.array([math.radians(110), 0.0, 0.0, 0.0, 0.0, 0.0])
    big_l, b = median.torque_map(q, np.zeros(6))
    assert b[0] < -1.0
    d = mujoco.MjData(median.model)
    d.qpos[:] = median.full_state(q, np.zeros(6))[0]
    median.set_activation(d, np.zeros(18))
    mujoco.mj_forward(median.model, d)
    assert np.allclose(d.qfrc_actuator[median.dadr], b, rtol=1e-12, atol=1e-12)


def test_torque_map_scales_with_strength():
    small = MuscleModel(make_anthropometry(MIN_HEIGHT_M, MIN_MASS_KG))
    large = MuscleModel(make_anthropometry(MAX_HEIGHT_M, MAX_MASS_KG))
    q, qd = np.array([0.2, -0.1, 0.5, 0.1, 0.1, -0.2]), np.array([1.0, -2, 3, 0.5, -1, 2])
    ls, bs = small.torque_map(q, qd)
    ll, bl = large.torque_map(q, qd)
    ratio = (strength_scale(MAX_MASS_KG, MAX_HEIGHT_M)
             / strength_scale(MIN_MASS_KG, MIN_HEIGHT_M))
    assert np.allclose(ll, ls * ratio, rtol=1e-9, atol=1e-9)
    assert np.allclose(bl, bs * ratio, rtol=1e-9, atol=1e-9)


def test_fmax_scale_scales_the_torque_map_and_the_strength(median):
    strong = MuscleModel(median.body, muscle_options=MuscleOptions(fmax_scale=1.5))
    q, qd = np.array([0.3, -0.2, 0.6, 0.2, 0.05, -0.1]), np.array([-1.0, 2, -3, 0.5, 1, -2])
    l1, b1 = median.torque_map(q, qd)
    l2, b2 = strong.torque_map(q, qd)
    assert np.allclose(l2, 1.5 * l1, rtol=1e-9, atol=1e-9)
    assert np.allclose(b2, 1.5 * b1, rtol=1e-9, atol=1e-9)
    assert strong.strength_scale == pytest.approx(1.5 * median.strength_scale, rel=1e-12)
    for bad in (0.0, -1.0, float('nan')):
        with pytest.raises(MuscleModelError, match='fmax_scale'):
            MuscleOptions(fmax_scale=bad)


def test_muscles_can_produce_the_reference_walking_moments(median):
    gait = ReferenceLibrary().gait(1.2, median.body.leg_length_m)
    prof = gait.profiles(21)
    for i, phase in enumerate(prof['phase'][:-1]):
        q, qd = gait.joint_targets(phase)
        lo, hi = median.torque_bounds(*median.torque_map(q, qd))
        for k, kind in enumerate(('hip', 'knee', 'ankle')):
            des = prof[f'{kind}_moment_nm_kg'][i] * median.body.mass_kg
            j = 2 * k + 1  # right leg (the profiles are the right leg's)
            assert lo[j] - 1e-9 <= des <= hi[j] + 1e-9, (phase, kind, lo[j], des, hi[j])


def test_bad_state_is_refused(median):
    with pytest.raises(MuscleModelError, match='qpos'):
        median.affine_map(np.zeros(3), np.zeros(9))
    with pytest.raises(MuscleModelError, match='finite'):
        median.torque_map(np.full(6, np.nan), np.zeros(6))
    with pytest.raises(MuscleModelError, match='vmax'):
        MuscleOptions(vmax=0.0)


def test_mjcf_keeps_the_body_and_replaces_the_pds():
    xml = build_muscle_mjcf(make_anthropometry(MEDIAN_HEIGHT_M, MEDIAN_MASS_KG))
    assert 'bio_' not in xml and xml.count('<fixed name=') == 18
    assert xml.count('gaintype="muscle"') == 18 and 'exo_hip_flexion_l' in xml
