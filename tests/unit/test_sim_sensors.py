"""Sensed (clinical) joint angles: hip relative to the pelvis, not to the upright trunk."""

from __future__ import annotations

import numpy as np
import pytest

from exo_sim.core.sim.reference import load_schwartz_means
from exo_sim.core.walk.runner import SimRunner, WalkConfig
from exo_sim.core.sim.sensors import PELVIS_TILT_RAD, sensed_angles


def test_pelvis_tilt_is_the_schwartz_free_speed_mean():
    tilt_deg = load_schwartz_means(None)['Free']['pelvis_tilt']
    assert PELVIS_TILT_RAD == pytest.approx(np.deg2rad(tilt_deg.mean()), abs=1e-4)


def test_sensed_angles_add_the_tilt_to_hips_only():
    q = np.arange(12, dtype=float).reshape(2, 6) * 0.1
    s = sensed_angles(q)
    np.testing.assert_allclose(s[:, :2], q[:, :2] + PELVIS_TILT_RAD)
    np.testing.assert_array_equal(s[:, 2:], q[:, 2:])
    assert s is not q and q[0, 0] == 0.0


def test_runner_reports_sensed_angles_and_the_policy_sees_model_angles():
    runner = SimRunner(WalkConfig(), policy=None)
    q_model = runner.env.sim.joint_angles()
    q_sensed, _ = runner.joint_state()
    np.testing.assert_allclose(q_sensed, sensed_angles(q_model))
    rec = runner.step()
    np.testing.assert_allclose(rec.angle_rad, sensed_angles(runner.env.sim.joint_angles()))
    # observation 5-10 = model angles (what the policy was trained on)
    np.testing.assert_allclose(runner.obs[5:11], runner.env.sim.joint_angles(), atol=1e-6)
