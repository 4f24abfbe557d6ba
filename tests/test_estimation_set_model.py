"""KalmanFilter.set_model_matrices: a new model's gain by the Riccati recursion (no DARE)."""

import numpy as np
import pytest

from helpers.kalman_pair import drive_pair
from helpers.kalman_pair import random_plant as _plant
from softkoop.estimation import KalmanFilter
from softkoop.linear_model import LinearModel
from softkoop.offset_free import OffsetFreeMPC


def test_new_model_reaches_its_dare_gain_by_the_recursion(monkeypatch):
    A, B, C = _plant(seed=4)
    A2 = 0.9 * A + 0.05 * np.eye(5)  # another transient, same C
    B2 = 1.3 * B
    kw = dict(disturbance="output", W=1e-3, V=1e-2, W_d=1e-4)
    kf = KalmanFilter(LinearModel(A, B, C), **kw)
    ref = KalmanFilter(LinearModel(A2, B2, C), **kw)  # the new model's steady-state filter
    L_old = kf.gain.copy()
    monkeypatch.setattr(kf, "_steady_gain", lambda: pytest.fail("a DARE on the control path"))
    kf.reset(np.zeros(5))
    ref.reset(np.zeros(5))
    kf.set_model_matrices(LinearModel(A2, B2, C))
    assert kf.converging and np.array_equal(kf.gain, L_old)
    rng = np.random.default_rng(5)
    z, k = drive_pair(kf, ref, A2, B2, C, np.zeros(5), rng, 0.1)
    assert k > 5
    assert np.linalg.norm(kf.gain - ref.gain) <= 1e-7 * np.linalg.norm(ref.gain)
    # same model and gain: the estimates' difference decays
    drive_pair(kf, ref, A2, B2, C, z, rng, 0.1, n=300)
    np.testing.assert_allclose(kf.z_hat, ref.z_hat, atol=1e-7 * np.abs(ref.x).max())


def test_set_model_matrices_bad_input():
    A, B, C = _plant(seed=1)
    kf = KalmanFilter(LinearModel(A, B, C), disturbance="output")
    with pytest.raises(ValueError, match="model: its C"):
        kf.set_model_matrices(LinearModel(A, B, 2.0 * C))
    with pytest.raises(ValueError, match="model: expected N, m, p"):
        kf.set_model_matrices(LinearModel(A, B[:, :1], C))


def test_offset_free_set_model_keeps_the_filter_with_the_recursion():
    A, B, C = _plant(seed=2)
    mpc = OffsetFreeMPC(LinearModel(A, B, C), horizon=4, disturbance="output")
    kf = mpc.estimator
    mpc.set_model(LinearModel(0.9 * A, B, C), filter_gain="recursion")
    assert mpc.estimator is kf and kf.converging
    np.testing.assert_array_equal(mpc.target.model.A, 0.9 * A)
    mpc.set_model(LinearModel(A, B, C))  # the DARE path builds a new filter
    assert mpc.estimator is not kf and not mpc.estimator.converging
    with pytest.raises(ValueError, match="filter_gain"):
        mpc.set_model(LinearModel(A, B, C), filter_gain="later")
