"""Reference-tracking controller of the MyoLeg walk: feed-forward, trunk sign, SIMBICON stance."""

import numpy as np

from exo_sim.core.sim.myoleg_control import ReferenceTrackingController, TrackingGains
from exo_sim.core.sim.reference import ReferenceLibrary

MASS = 75.0


def _controller(**gains):
    gait = ReferenceLibrary().gait(1.2, 0.925)
    return ReferenceTrackingController(gait, MASS, TrackingGains(**gains)), gait


def test_on_the_reference_the_torque_is_the_reference_moment():
    ctrl, gait = _controller()
    t = 0.3
    phase = ctrl.phase(t)
    q, qd = gait.joint_targets(phase)
    bias = ctrl.torque_bias(t, 0.0, 0.0, gait.speed_mps, np.zeros(2))  # no foot loaded
    tau = ctrl.desired_torque(bias, q, qd)
    prof = gait.profiles(201)
    # right knee moment at this phase (linear interpolation of 200 points), N*m
    ref = np.interp(phase % 1.0, prof['phase'], prof['knee_moment_nm_kg']) * MASS
    assert abs(tau[3] - ref) < 0.02 * MASS


def test_forward_lean_gives_hip_extension_on_the_loaded_leg():
    ctrl, gait = _controller()
    t = 0.3
    q, qd = gait.joint_targets(ctrl.phase(t))
    upright = ctrl.desired_torque(ctrl.torque_bias(t, 0.0, 0.0, 1.2, np.array([0.0, 600.0])),
                                  q, qd)
    lean = ctrl.desired_torque(ctrl.torque_bias(t, 0.1, 0.0, 1.2, np.array([0.0, 600.0])),
                               q, qd)
    # right leg loaded (stance at phase 0.27): more extension (negative) at its hip
    assert lean[1] < upright[1] - 0.5 * ctrl.gains.kp_trunk_nm_rad_kg * MASS * 0.1
    # the left (swing) hip keeps its thigh angle in the world: the target grows by the lean
    assert lean[0] > upright[0]


def test_simbicon_stance_hip_balances_trunk_minus_swing_hip():
    ctrl, gait = _controller(simbicon_stance=True)
    t = 0.3
    q, qd = gait.joint_targets(ctrl.phase(t))
    bias = ctrl.torque_bias(t, 0.05, 0.2, 1.2, np.array([0.0, 600.0]))
    tau = ctrl.desired_torque(bias, q + 0.05, qd)
    trunk = -(ctrl.gains.kp_trunk_nm_rad_kg * 0.05 + ctrl.gains.kd_trunk_nms_rad_kg * 0.2) * MASS
    assert tau[1] == np.float64(trunk - tau[0])


def test_an_early_touchdown_moves_the_phase_to_the_heel_strike():
    ctrl, gait = _controller(phase_reset_window=0.2)
    period = gait.stride_period_s
    ctrl.torque_bias(0.0, 0.0, 0.0, 1.2, np.array([0.0, 600.0]))      # right stance
    t = 0.9 * period                                                  # right own phase 0.9
    ctrl.torque_bias(t - 0.01, 0.0, 0.0, 1.2, np.array([600.0, 0.0]))  # right in swing
    ctrl.torque_bias(t, 0.0, 0.0, 1.2, np.array([600.0, 600.0]))      # right touches down
    assert ctrl.phase(t) % 1.0 == np.float64(0.0) or abs(ctrl.phase(t) - 1.0) < 1e-9
    ctrl.reset()
    assert ctrl.phase(t) == t / period
