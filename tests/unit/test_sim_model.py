"""exo_sim model: anthropometry, MJCF builder (mass, joint names, axes and signs), slope."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from exo_sim.core.sim.anthropometry import make_anthropometry, MAX_HEIGHT_M, MAX_MASS_KG, \
    MIN_HEIGHT_M, MIN_MASS_KG
from exo_sim.core.errors import ConfigError
from exo_sim.core.sim.model_builder import build_model, EXO_JOINTS, gravity_vector, LEG_JOINTS, \
    ModelOptions


def tiny_model(**options):
    body = make_anthropometry(1.0, 20.0, strict=False)
    return body, build_model(body, ModelOptions(**options))


@pytest.mark.parametrize('height, mass', [(MIN_HEIGHT_M, MIN_MASS_KG), (1.745, 75.35),
                                          (MAX_HEIGHT_M, MAX_MASS_KG)])
def test_segment_masses_sum_to_body_mass(height, mass):
    body = make_anthropometry(height, mass)
    model = build_model(body)
    assert float(np.sum(model.body_mass)) == pytest.approx(mass, rel=1e-6)
    assert body.leg_length_m == pytest.approx(0.53 * height, rel=0.01)  # Winter: hip ~0.53 H


def test_body_size_outside_range_is_rejected():
    with pytest.raises(ConfigError, match='height'):
        make_anthropometry(1.2, 70.0)
    with pytest.raises(ConfigError, match='mass'):
        make_anthropometry(1.7, 120.0)


def test_joint_and_actuator_names_are_explicit():
    _, model = tiny_model()
    names = {model.joint(i).name for i in range(model.njnt)}
    assert set(LEG_JOINTS) | {'root_x', 'root_z', 'root_pitch'} == names
    for j in EXO_JOINTS:
        act = model.actuator('exo_' + j)
        assert tuple(act.ctrlrange) == (-50.0, 50.0)
    for j in LEG_JOINTS:
        assert model.actuator_trnid[model.actuator('bio_' + j).id][0] == model.joint(j).id


def _push(model, joint, torque_nm, steps=50):
    """Zero gravity, root fixed by huge armature-free constraint: apply torque, return data."""
    model.opt.gravity[:] = 0.0
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    before = {b: data.body(b).xpos.copy() for b in ('thigh_r', 'shank_r', 'foot_r')}
    toe0 = data.site('toe_r').xpos.copy()
    heel0 = data.site('heel_r').xpos.copy()
    dof = model.joint(joint).dofadr[0]
    for _ in range(steps):
        data.qfrc_applied[:] = 0.0
        data.qfrc_applied[dof] = torque_nm
        mujoco.mj_step(model, data)
    return data, before, toe0, heel0


def test_positive_hip_torque_flexes_hip_and_swings_thigh_forward():
    _, model = tiny_model()
    data, before, _, _ = _push(model, 'hip_flexion_r', 5.0)
    assert data.joint('hip_flexion_r').qpos[0] > 0.01
    knee_rel = data.body('shank_r').xpos - data.body('thigh_r').xpos
    assert knee_rel[0] > 0.0  # knee in front of the hip: flexion


def test_positive_knee_torque_flexes_knee_and_moves_foot_back():
    _, model = tiny_model()
    data, _, _, _ = _push(model, 'knee_flexion_r', 2.0, steps=100)
    assert data.joint('knee_flexion_r').qpos[0] > 0.01
    ankle_rel = data.body('foot_r').xpos - data.body('shank_r').xpos
    assert ankle_rel[0] < 0.0  # ankle behind the knee: knee flexion


def test_positive_ankle_torque_lifts_the_toes():
    _, model = tiny_model()
    data, _, toe0, heel0 = _push(model, 'ankle_dorsi_r', 2.0, steps=100)
    assert data.joint('ankle_dorsi_r').qpos[0] > 0.01
    toe, heel = data.site('toe_r').xpos, data.site('heel_r').xpos
    assert (toe[2] - heel[2]) > (toe0[2] - heel0[2]) + 1e-3


@pytest.mark.parametrize('slope', [-10.0, -5.0, 0.0, 5.0, 10.0])
def test_slope_rotates_gravity(slope):
    _, model = tiny_model(slope_deg=slope)
    g = np.array(model.opt.gravity)
    assert np.linalg.norm(g) == pytest.approx(9.81)
    assert g[0] == pytest.approx(-9.81 * math.sin(math.radians(slope)))  # uphill pulls back
    assert gravity_vector(slope) == pytest.approx(tuple(g))


def test_only_feet_collide_with_ground():
    _, model = tiny_model()
    colliding = [model.geom(i).name for i in range(model.ngeom)
                 if model.geom_contype[i] or model.geom_conaffinity[i]]
    assert sorted(colliding) == ['foot_l', 'foot_r', 'ground']
