"""What the exoskeleton's joint encoders measure: clinical joint angles of the planar model.

The model's pelvis and trunk are one rigid segment (HAT) whose long axis is upright at zero
trunk pitch, and its hip joint angle is the thigh relative to that axis. Gait datasets (GT24's
OpenSim ``hip_flexion``, Schwartz 2008) and an exoskeleton's hip encoder on a pelvis cuff give
the thigh relative to the *pelvis*, which is tilted anteriorly in normal standing and walking.
The HAT therefore carries a pelvis frame tilted forward by the constant :data:`PELVIS_TILT_RAD`
(the Schwartz 2008 free-speed mean anterior pelvis tilt, 11.6 deg), and the sensed hip flexion
is the model hip angle plus that tilt. Knees and ankles are unchanged. The human policy sees
the model angles (its observation); everything exoskeleton-facing (the ECN's input,
``joint_states``, ``timeseries.csv``, the walk profiles) uses the sensed angles.
"""

from __future__ import annotations

import numpy as np

from exo_sim.core.sim.model_builder import LEG_JOINTS

#: anterior pelvis tilt of the HAT's pelvis frame, rad (Schwartz 2008 'Free' mean, 11.60 deg)
PELVIS_TILT_RAD = 0.2024
_HIP_COLUMNS = [i for i, name in enumerate(LEG_JOINTS) if name.startswith('hip_')]


def sensed_angles(model_angle_rad: np.ndarray) -> np.ndarray:
    """Sensed (clinical) joint angles from model joint angles.

    :param model_angle_rad: (..., 6) LEG_JOINTS order, flexion/dorsiflexion positive, rad.
    :returns: a new (..., 6) array: hips + :data:`PELVIS_TILT_RAD`, other joints unchanged.
    """
    out = np.array(model_angle_rad, dtype=float)
    out[..., _HIP_COLUMNS] += PELVIS_TILT_RAD
    return out
