"""softkoop.tasks.planar_tip: the tip set point as a planar bend of the arm's statics."""

import numpy as np
import pytest

from softkoop.tasks.planar_tip import planar_letter_bend, planar_tip_bend


def test_tip_bend_geometry_and_inputs():
    tip = np.array([0.1, 0.2, 0.3])
    bend = planar_tip_bend(20, tip, 1.0)
    phi = np.arctan2(0.2, 0.1)
    assert abs(bend.azimuth_rad - phi) < 1e-15
    assert np.allclose(bend.dense[-1], [np.hypot(0.1, 0.2), 0.3]) and not bend.dense[:-1].any()
    assert bend.weights[-1] == 1.0 and bend.weights.sum() == 1.0
    # the larger input component meets the bound exactly
    y = np.full(5, bend.bound)
    assert abs(np.abs(bend.inputs(y)).max() - 1.0) < 1e-12
    # the rotation takes the planar tip (lateral along x) onto the set point
    planar_tip = np.array([bend.dense[-1, 0], 0.0, bend.dense[-1, 1]])
    assert np.allclose(bend.rotation() @ planar_tip, tip)


def test_letter_bend_uses_the_binormal_muscle_only():
    bend = planar_letter_bend(np.zeros((21, 2)), 0.8)
    u = bend.inputs(np.arange(5.0))
    assert np.array_equal(u[:5], np.zeros(5)) and np.array_equal(u[5:], np.arange(5.0))
    assert bend.bound == 0.8 and np.array_equal(bend.rotation(), np.eye(3))


def test_bad_tip_raises():
    with pytest.raises(ValueError, match="tip"):
        planar_tip_bend(20, [0.1, np.nan, 0.3], 1.0)
    with pytest.raises(ValueError, match="input_bound"):
        planar_tip_bend(20, [0.1, 0.2, 0.3], 0.0)
