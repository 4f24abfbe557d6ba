"""muscle_profile: the spline torque on the rest ("material") or current ("current") arclength."""

from __future__ import annotations

import numpy as np
import pytest

import softkoop.rod as rod


def _inputs(n_samples=150, hold=10, seed=0):
    rng = np.random.default_rng(seed)
    levels = rng.uniform(-1, 1, (n_samples // hold, 10))
    return np.repeat(levels, hold, axis=0)


def _noise_response(profile, noise):
    arm = rod.soft_arm(n_elements=10, torque_scale=20.0, muscle_profile=profile)
    U = _inputs()
    dU = noise * np.random.default_rng(1).standard_normal(U.shape)
    y0 = arm.simulate(U).y
    y1 = arm.simulate(U + dU).y
    return float(np.abs(y1 - y0).max())


def test_material_profile_is_smooth_in_the_inputs():
    """Rest-arclength evaluation: the response to an input perturbation scales with it."""
    small, large = _noise_response("material", 1e-9), _noise_response("material", 1e-7)
    assert small < 1e-7
    assert 30 < large / small < 300  # proportional to the perturbation (100x), not a jump


def test_current_profile_is_not():
    """Current-arclength evaluation whenever an input changes: a 1e-9 input change moves the
    arm by many orders of magnitude more (the stretch at the instant of the change enters)."""
    assert _noise_response("current", 1e-9) > 1e3 * _noise_response("material", 1e-9)


def test_profiles_agree_on_the_first_hold_and_differ_later():
    U = _inputs()
    ym = rod.soft_arm(n_elements=10, torque_scale=20.0, muscle_profile="material").simulate(U).y
    yc = rod.soft_arm(n_elements=10, torque_scale=20.0, muscle_profile="current").simulate(U).y
    # the first evaluation happens at rest, where the current lengths are the rest lengths
    # (to the rounding of lengths computed from positions)
    np.testing.assert_allclose(ym[:11], yc[:11], rtol=0, atol=1e-12)
    assert np.abs(ym - yc).max() > 1e-6


def test_default_and_bad_value():
    assert rod.soft_arm().config["muscle_profile"] == "material"
    with pytest.raises(ValueError, match="muscle_profile: expected 'material'.*'current'"):
        rod.soft_arm(muscle_profile="rest")
