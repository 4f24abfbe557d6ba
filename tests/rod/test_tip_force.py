"""The arm's optional ``tip_force`` entry: a constant lab-frame point force at the tip."""

import numpy as np
import pytest

import softkoop.rod as rod
from softkoop.rod.model import RodModel


def test_tip_force_bends_the_arm_towards_it():
    base = rod.soft_arm()
    loaded = RodModel("arm", {**base.config, "tip_force": [-2.0, 0.0, 0.0]})
    U = np.zeros((1, 200, base.n_inputs))
    y0 = np.asarray(rod.simulate_batch(base, U, threads=1, progress=False).y)[0, -1]
    y1 = np.asarray(rod.simulate_batch(loaded, U, threads=1, progress=False).y)[0, -1]
    np.testing.assert_allclose(y0[-3:], [0.0, 0.0, 1.0], atol=1e-12)  # unloaded: straight
    assert y1[-3] < 0 and abs(y1[-2]) < 1e-9  # pushed along −x, stays in the x–z plane
    # Cantilever statics for a small load: δ = F L³ / (3 E I), I = π r⁴ / 4.
    cfg = base.config
    EI = cfg["youngs_modulus"] * np.pi * cfg["radius"] ** 4 / 4.0
    delta = 2.0 * cfg["length"] ** 3 / (3.0 * EI)
    assert -y1[-3] == pytest.approx(delta, rel=0.15)  # after 2 s with the default damping


def test_tip_force_must_be_three_numbers():
    with pytest.raises(ValueError, match="tip_force"):
        RodModel("arm", {**rod.soft_arm().config, "tip_force": [1.0, 2.0]})
