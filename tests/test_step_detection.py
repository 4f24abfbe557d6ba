"""Step detection in a Kalman filter's innovations and the covariance reset of its disturbance
states: a step is detected and the estimate converges faster than the steady-state filter's;
zero-mean noise raises no alarm; bad input raises."""

import numpy as np
import pytest

from helpers.kalman_pair import random_plant
from softkoop.estimation import KalmanFilter
from softkoop.linear_model import LinearModel
from softkoop.step_detection import InnovationStepDetector


def _run(kf, A, B, C, bias, *, n=400, step_k=200, noise=1e-2, seed=3, kind="output"):
    """Drive ``kf`` on x⁺ = A x + B (u + b), y = C x (+ b) + noise: a bias ``bias`` from
    ``step_k`` on (on the input or the output). Returns the disturbance estimates (n, n_d)."""
    rng = np.random.default_rng(seed)
    z = np.zeros(A.shape[0])
    kf.reset(np.zeros(A.shape[0]))
    u = np.zeros(B.shape[1])
    d_hat = []
    for k in range(n):
        b = bias if k >= step_k else 0.0 * bias
        z = A @ z + B @ (u + (b if kind == "input" else 0.0))
        y = C @ z + (b if kind == "output" else 0.0) + noise * rng.normal(size=C.shape[0])
        d_hat.append(kf.update(y, u)[1])
        u = rng.uniform(-1, 1, B.shape[1])
    return np.array(d_hat)


def _settle(d_hat, bias, step_k, tol):
    """Samples after ``step_k`` until the estimate stays within ``tol`` of ``bias``."""
    err = np.abs(d_hat - bias).max(axis=1)
    bad = np.flatnonzero(err[step_k:] > tol)
    return 0 if bad.size == 0 else int(bad[-1]) + 1


@pytest.mark.parametrize("kind", ["output", "input"])
def test_a_step_is_detected_and_the_estimate_converges_faster(kind):
    A, B, C = random_plant(N=5, m=3, p=3, seed=1)
    model = LinearModel(A, B, C)
    bias = np.array([0.3, -0.2, 0.1])
    kw = dict(disturbance=kind, W=1e-6, V=1e-4, W_d=1e-8)
    slow = KalmanFilter(model, **kw)
    fast = KalmanFilter(model, **kw, step_detection=dict(window=3, baseline=50, hold=50))
    d_slow = _run(slow, A, B, C, bias, kind=kind)
    d_fast = _run(fast, A, B, C, bias, kind=kind)
    det = fast.step_detector.detections
    assert det and 200 <= det[0] <= 205, det  # fires within a few samples of the step
    t_fast, t_slow = _settle(d_fast, bias, 200, 0.03), _settle(d_slow, bias, 200, 0.03)
    assert t_fast <= 40, t_fast
    assert t_slow > 3 * t_fast, (t_slow, t_fast)
    np.testing.assert_allclose(d_fast[-1], bias, atol=0.03)
    # the gain returns to the steady-state filter's by the Riccati recursion
    for _ in range(2000):
        if not fast.converging:
            break
        fast.update(np.zeros(3), np.zeros(3))
    assert not fast.converging
    np.testing.assert_allclose(fast.gain, slow.gain, rtol=1e-5, atol=1e-9)


def test_the_time_varying_filter_resets_its_covariance_too():
    A, B, C = random_plant(N=5, m=3, p=3, seed=1)
    model = LinearModel(A, B, C)
    bias = np.array([0.3, -0.2, 0.1])
    kf = KalmanFilter(
        model,
        disturbance="output",
        W=1e-6,
        V=1e-4,
        W_d=1e-6,
        time_varying=True,
        step_detection=dict(window=3, baseline=50),
    )
    d = _run(kf, A, B, C, bias)
    assert kf.step_detector.detections[:1] and 200 <= kf.step_detector.detections[0] <= 205
    assert _settle(d, bias, 200, 0.03) <= 40


def test_no_alarm_on_zero_mean_noise():
    rng = np.random.default_rng(0)
    det = InnovationStepDetector(6, window=5, baseline=100)
    # white noise of very different sizes per channel, and a slowly drifting scale
    scale = np.array([1e-4, 1e-2, 1.0, 3.0, 0.5, 1e-3])
    fired = [
        det.update(scale * (1 + 0.5 * np.sin(k / 300)) * rng.normal(size=6)) for k in range(20000)
    ]
    assert not any(fired)
    assert det.last_statistic < 2.0
    # and in a filter on a plant without any step: no reset at all
    A, B, C = random_plant(N=5, m=3, p=3, seed=1)
    kf = KalmanFilter(
        LinearModel(A, B, C),
        disturbance="output",
        W=1e-6,
        V=1e-4,
        W_d=1e-6,
        step_detection=True,
    )
    _run(kf, A, B, C, np.zeros(3), n=3000, noise=1e-2)
    assert kf.step_detector.detections == []
    assert not kf.converging


def test_detector_statistic_and_hold():
    det = InnovationStepDetector(2, window=2, baseline=10, threshold=4.0, hold=5)
    rng = np.random.default_rng(1)
    for _ in range(12):
        assert not det.update(0.1 * rng.normal(size=2))
    assert det.update(np.array([5.0, 5.0]))  # the window's mean: far above the usual RMS
    assert det.detections == [12]
    for _ in range(5):  # held off, however large
        assert not det.update(np.array([5.0, 5.0]))
    det.reset()
    assert det.detections == [] and det.last_statistic == 0.0


def test_bad_input():
    with pytest.raises(ValueError, match="threshold"):
        InnovationStepDetector(3, threshold=1.0)
    with pytest.raises(ValueError, match="window"):
        InnovationStepDetector(3, window=0)
    with pytest.raises(ValueError, match="baseline"):
        InnovationStepDetector(3, baseline=1)
    with pytest.raises(ValueError, match="hold"):
        InnovationStepDetector(3, hold=-1)
    with pytest.raises(TypeError, match="hold"):
        InnovationStepDetector(3, hold=1.5)
    assert InnovationStepDetector(3, hold=0).hold == 0
    with pytest.raises(ValueError, match="channels"):
        InnovationStepDetector(3, channels=np.zeros(3, dtype=bool))
    with pytest.raises(ValueError, match="channels"):
        InnovationStepDetector(3, channels=[1.0, 0.0, 1.0])
    det = InnovationStepDetector(3)
    with pytest.raises(ValueError, match="innovation"):
        det.update(np.zeros(2))
    with pytest.raises(ValueError, match="innovation"):
        det.update(np.array([0.0, np.nan, 0.0]))
    A, B, C = random_plant(N=4, m=2, p=2, seed=0)
    model = LinearModel(A, B, C)
    with pytest.raises(ValueError, match="step_detection"):
        KalmanFilter(model, disturbance=None, step_detection=True)
    with pytest.raises(TypeError, match="step_detection"):
        KalmanFilter(model, disturbance="output", step_detection="yes")
    with pytest.raises(ValueError, match="inflation"):
        KalmanFilter(model, disturbance="output", step_detection=dict(inflation=-1.0))
    with pytest.raises(
        TypeError, match=r"step_detection: unknown option\(s\) \['windw'\]; allowed: window"
    ):
        KalmanFilter(model, disturbance="output", step_detection=dict(windw=3))
    kf = KalmanFilter(model, disturbance="output")
    kf.reset(np.zeros(4))
    with pytest.raises(ValueError, match="variance"):
        kf.reset_disturbance_covariance([1.0, -1.0])
    with pytest.raises(ValueError, match="variance"):
        kf.reset_disturbance_covariance([1.0])
