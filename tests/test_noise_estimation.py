"""softkoop.noise_estimation: the white-noise σ of measurements from their second differences."""

import numpy as np
import pytest

from softkoop.noise_estimation import DifferenceNoiseEstimator


def test_recovers_the_noise_of_a_smooth_signal():
    rng = np.random.default_rng(0)
    t = np.arange(600) * 0.01
    sigma = np.array([1e-3, 3e-3, 0.0])
    clean = np.stack([0.3 * np.sin(2 * t), 0.1 * t**2, np.cos(t)], axis=1)
    y = clean + sigma * rng.standard_normal(clean.shape)
    est = DifferenceNoiseEstimator(3, window=500)
    for k, yk in enumerate(y):
        est.update(yk)
        assert est.count == max(0, k - 1)  # one second difference per sample from the third
        if k < 501:  # 500 second differences need 502 samples
            assert est.sigma is None
    s = est.sigma
    # 500 samples: the median's relative standard error is ~ 1.25/sqrt(500) ≈ 6 %
    np.testing.assert_allclose(s[:2], sigma[:2], rtol=0.2)
    # no noise: only the motion's second difference (acceleration · dt²) is left
    assert s[2] < 1e-4
    est.reset()
    assert est.sigma is None and est.count == 0


def test_third_differences_suppress_the_motion():
    """A fast smooth motion biases the second-difference estimate up; the third difference
    keeps σ̂ near the true noise."""
    rng = np.random.default_rng(2)
    t = np.arange(400) * 0.01
    clean = 0.05 * np.sin(12.0 * t)[:, None] * np.ones((1, 2))
    y = clean + 1e-4 * rng.standard_normal(clean.shape)
    second, third = DifferenceNoiseEstimator(2, 300), DifferenceNoiseEstimator(2, 300, order=3)
    for yk in y:
        second.update(yk)
        third.update(yk)
    assert third.count == 397 and second.count == 398
    # motion Δ² ≈ 0.05·(12·0.01)² = 7e-4 ≫ σ; Δ³ ≈ 8.6e-5, of the order of the noise's √20 σ
    assert second.sigma.min() > 2e-4  # more than twice the noise
    np.testing.assert_allclose(third.sigma, 1e-4, rtol=0.5)
    with pytest.raises(ValueError, match="order"):
        DifferenceNoiseEstimator(2, order=1)


def test_bad_arguments():
    with pytest.raises(ValueError, match="window"):
        DifferenceNoiseEstimator(3, window=2)
    with pytest.raises(ValueError, match="y"):
        DifferenceNoiseEstimator(3).update(np.zeros(4))
