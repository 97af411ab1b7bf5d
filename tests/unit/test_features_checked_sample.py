"""features.checked_sample: joint_values + values_in_range in one call."""

import numpy as np
import pytest

from exo_controller.core import features as F


def test_checked_sample_agrees_with_joint_values_and_values_in_range():
    rng = np.random.default_rng(9)
    specials = [np.nan, np.inf, -np.inf, -0.0, 2.6, -1.2, 2.9, -0.5, 40.0, -40.0,
                np.nextafter(2.6, 3.0), np.nextafter(-40.0, -41.0)]
    for k in range(3000):
        angle = rng.uniform(-1.5, 3.2, size=4)
        velocity = rng.uniform(-45.0, 45.0, size=4)
        for arr in (angle, velocity):
            if rng.random() < 0.3:
                arr[rng.integers(4)] = specials[rng.integers(len(specials))]
        forms = (angle, velocity) if k % 3 else (angle.astype('>f8'), list(velocity))
        found = F.checked_sample(*forms)
        a, v = F.joint_values(forms[0]), F.joint_values(forms[1])
        if F.values_in_range(a, v):
            assert found is not None
            assert np.array_equal(np.array(found[0]).view(np.uint64),
                                  np.array(a).view(np.uint64))
            assert found[1] == v and all(type(x) is float for x in found[0] + found[1])
        else:
            assert found is None


def test_checked_sample_refuses_other_shapes():
    with pytest.raises(ValueError, match='expected 4 joint values'):
        F.checked_sample(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match='expected 4 joint values'):
        F.checked_sample(np.zeros(4), np.zeros((4, 1)))
