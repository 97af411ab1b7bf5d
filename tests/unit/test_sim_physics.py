"""exo_sim simulator: PD / biological moment identity, actuation delay line, reference data."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from exo_sim.core.sim.delay import DelayLine, effective_delay_s
from exo_sim.core.errors import ConfigError
from exo_sim.core.sim.model_builder import EXO_JOINTS, LEG_JOINTS
from exo_sim.core.sim.reference import ReferenceLibrary, stride_length_m
from exo_sim.core.sim.simulator import HumanSim, SimConfig


def test_delay_line_applies_commands_after_the_delay():
    line = DelayLine(0.03, 0.002, 2)
    assert line.delay_s == pytest.approx(0.03)
    for k in range(5):
        line.push(0.01 * k, np.array([k + 1.0, -(k + 1.0)]))
    assert np.array_equal(line.value_at(0.0), [0, 0])
    assert np.array_equal(line.value_at(0.028), [0, 0])
    assert np.array_equal(line.value_at(0.030), [1, -1])
    assert np.array_equal(line.value_at(0.055), [3, -3])
    assert effective_delay_s(0.025, 0.002) == pytest.approx(0.026)  # rounded up to 2 ms steps
    assert effective_delay_s(0.0, 0.002) == 0.0
    with pytest.raises(ConfigError):
        effective_delay_s(-0.01, 0.002)


def test_bio_plus_exo_equals_pd_torque():
    """total = PD(target) exactly (unsaturated); bio = total - exo; exo as commanded."""
    sim = HumanSim(SimConfig(actuation_delay_s=0.0))
    gait = ReferenceLibrary().gait(1.2, sim.body.leg_length_m)
    q, qd = gait.joint_targets(0.1)
    sim.reset_to(q, qd, speed_mps=1.2)
    target = q + 0.02
    exo = np.array([10.0, -20.0, 5.0, 30.0])
    # one physics step by hand with the same controls the simulator sets
    pd = sim.pd_torque(target)
    info = sim.step(target, exo)
    np.testing.assert_allclose(info.exo_nm, exo)
    idx = [LEG_JOINTS.index(j) for j in EXO_JOINTS]
    np.testing.assert_allclose(info.total_nm[idx] - info.bio_nm[idx], exo, atol=1e-9)
    # the first physics step's actuator force equals the PD law at the starting state
    sim2 = HumanSim(SimConfig(actuation_delay_s=0.0))
    sim2.reset_to(q, qd, speed_mps=1.2)
    ctrl = target.copy()
    ctrl[idx] -= exo / sim2.kp[idx]
    d = sim2.data
    d.ctrl[[sim2.model.actuator('bio_' + j).id for j in LEG_JOINTS]] = ctrl
    d.ctrl[[sim2.model.actuator('exo_' + j).id for j in EXO_JOINTS]] = exo
    mujoco.mj_forward(sim2.model, d)
    bio = np.array([d.actuator_force[sim2.model.actuator('bio_' + j).id] for j in LEG_JOINTS])
    total = bio.copy()
    total[idx] += exo
    np.testing.assert_allclose(total, pd, rtol=1e-9, atol=1e-6)


def test_exo_torque_is_applied_after_the_delay():
    sim = HumanSim(SimConfig(actuation_delay_s=0.03))
    q = np.zeros(6)
    sim.reset_to(q, q)
    applied = [sim.step(q, np.full(4, 7.0)).exo_nm for _ in range(5)]
    assert np.all(applied[0] == 0) and np.all(applied[2] == 0)
    np.testing.assert_allclose(applied[3], 7.0)
    big = [sim.step(q, np.full(4, 500.0)).exo_nm for _ in range(4)]
    np.testing.assert_allclose(big[-1], 50.0)  # ideal motor limit
    # 25 ms acts as 26 ms: in the third control step 2 of 5 physics steps carry the command
    sim = HumanSim(SimConfig(actuation_delay_s=0.025))
    sim.reset_to(q, q)
    applied = [sim.step(q, np.full(4, 10.0)).exo_nm for _ in range(4)]
    np.testing.assert_allclose(applied[1], 0.0)
    np.testing.assert_allclose(applied[2], 4.0)
    np.testing.assert_allclose(applied[3], 10.0)


def test_exo_torque_does_not_change_motion():
    """Paper formulation: the PD torque is the total joint torque, exo only changes the split."""
    runs = []
    for exo in (np.zeros(4), np.array([20.0, -10.0, 15.0, -25.0])):
        sim = HumanSim(SimConfig())
        gait = ReferenceLibrary().gait(1.2, sim.body.leg_length_m)
        q, qd = gait.joint_targets(0.0)
        sim.reset_to(q, qd, speed_mps=1.2)
        bios = []
        for k in range(20):
            info = sim.step(gait.joint_targets(k * 0.01 / gait.stride_period_s)[0], exo)
            bios.append(info.bio_nm)
        runs.append((sim.joint_angles(), np.array(bios)))
    np.testing.assert_allclose(runs[0][0], runs[1][0], atol=1e-9)
    assert np.abs(runs[0][1] - runs[1][1]).max() > 5.0  # bio moments differ by the exo part


def test_reference_signs_units_and_cadence():
    lib = ReferenceLibrary()
    gait = lib.gait(1.2, 0.925)
    prof = gait.profiles()
    # knee flexion-positive: peak swing flexion ~60 deg, near-extended at heel strike
    assert 0.9 < prof['knee_angle_rad'].max() < 1.2
    assert prof['knee_angle_rad'][0] < 0.3
    # hip: flexion at heel strike, extension in late stance
    assert prof['hip_angle_rad'][0] > 0.2 and prof['hip_angle_rad'].min() < -0.1
    # moments flexion-positive N*m/kg: hip extensor moment (negative) in early stance
    assert prof['hip_moment_nm_kg'][:8].min() < -0.2
    assert np.abs(prof['hip_moment_nm_kg']).max() < 2.0
    assert gait.stride_period_s == pytest.approx(stride_length_m(1.2, 0.925) / 1.2)
    assert lib.gait(2.0, 0.925).stride_period_s < gait.stride_period_s < lib.gait(
        0.65, 0.925).stride_period_s
    # velocities are the derivative of the angles
    q0, qd0 = gait.joint_targets(0.3)
    q1, _ = gait.joint_targets(0.3 + 1e-5)
    np.testing.assert_allclose((q1 - q0) / (1e-5 * gait.stride_period_s), qd0, rtol=1e-3,
                               atol=1e-3)
    # left leg runs half a cycle behind the right
    m = gait.moment_targets(0.3)
    assert m[1] == pytest.approx(np.interp(0.3, prof['phase'], prof['hip_moment_nm_kg']),
                                 abs=0.02)
    assert m[0] == pytest.approx(gait.moment_targets(0.8)[1])
    ql, _ = gait.joint_targets(0.3)
    qr, _ = gait.joint_targets(0.8)
    assert ql[1] == pytest.approx(qr[0])
