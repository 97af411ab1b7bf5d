"""KinematicsHistory writing its window into a caller's buffer (the network's input)."""

import numpy as np
import pytest

from exo_controller.core import features as F
from exo_controller.core.history import KinematicsHistory

MS = 1_000_000


def test_window_is_kept_in_the_given_buffer_and_matches_build_features():
    out = F.feature_buffer(0.025)
    hist = KinematicsHistory(window=out)
    plain = KinematicsHistory()
    rng = np.random.default_rng(8)
    t = 0
    for _ in range(400):
        # on-grid steps (the common case) mixed with interpolated, repeated and long gaps
        t += int(rng.choice([10 * MS, 10 * MS, 10 * MS, 4 * MS, 0, 23 * MS, 90 * MS]))
        a, v = rng.normal(size=4), rng.normal(size=4)
        assert hist.push(t, a, v) == plain.push(t, a, v)
        assert (hist.ready, hist.newest_grid_stamp_ns, hist.last_stamp_ns) == \
            (plain.ready, plain.newest_grid_stamp_ns, plain.last_stamp_ns)
        assert out[-1] == 0.025  # the delay entry is not the history's
        if hist.ready:
            angle, velocity = hist.arrays()
            np.testing.assert_array_equal(out.view(np.uint64), F.build_features(
                angle, velocity, 0.025).view(np.uint64))
    assert hist.resets == plain.resets > 0 and hist.dropped_out_of_order > 0


def test_on_grid_step_needs_the_gap_to_bridge_it():
    hist = KinematicsHistory(max_gap_s=0.005)  # a 10 ms step is a gap here
    for k in range(6):
        hist.push(k * 10 * MS, np.ones(4), np.ones(4))
    assert not hist.ready and hist.resets == 5


@pytest.mark.parametrize('window', [np.zeros(31), np.zeros(33, dtype=np.float32),
                                    np.zeros((33, 2))[:, 0], np.zeros((2, 33))])
def test_unusable_window_buffers_are_refused(window):
    with pytest.raises(ValueError, match='window must be'):
        KinematicsHistory(window=window)
