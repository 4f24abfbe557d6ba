"""Kalman filter with disturbance states: gain vs scipy's DARE, bias convergence, bad input."""

import functools
import warnings

import numpy as np
import pytest
import scipy.linalg as sla

from helpers.kalman_pair import drive_pair, random_plant
from softkoop.estimation import (
    EstimatorDiverged,
    KalmanFilter,
    OffsetFreeWarning,
    augmented_detectable,
    noise_from_residuals,
)
from softkoop.linear_model import AffineScaler, LinearModel

_plant = functools.partial(random_plant, N=6)


def _model(A, B, C, **kw):
    return LinearModel(A, B, C, **kw)


def test_steady_gain_matches_scipy_dare():
    A, B, C = _plant()
    rng = np.random.default_rng(3)
    M = rng.normal(size=(6, 6))
    W = M @ M.T / 6 + 0.01 * np.eye(6)
    V = np.diag([0.1, 0.2, 0.3])
    with pytest.warns(OffsetFreeWarning):  # n_d = m = 2 < p = 3
        kf = KalmanFilter(_model(A, B, C), disturbance="input", W=W, V=V, W_d=1e-3)
    Aa, Ca, Wa = kf.A_a, kf.C_a, kf.W_a
    P_ref = sla.solve_discrete_are(Aa.T, Ca.T, Wa, V)
    L_ref = P_ref @ Ca.T @ np.linalg.inv(Ca @ P_ref @ Ca.T + V)
    assert np.linalg.norm(kf.P - P_ref) <= 1e-8 * np.linalg.norm(P_ref)
    assert np.linalg.norm(kf.gain - L_ref) <= 1e-8 * np.linalg.norm(L_ref)
    # The filter's error dynamics (I − L C) A are stable.
    assert np.max(np.abs(np.linalg.eigvals((np.eye(8) - kf.gain @ Ca) @ Aa))) < 1.0


@pytest.mark.parametrize("kind", ["input", "output"])
def test_constant_bias_is_estimated(kind):
    A, B, C = _plant(N=5, m=3, p=3, seed=1)
    rng = np.random.default_rng(7)
    bias = np.array([0.3, -0.2, 0.1])
    model = _model(A, B, C)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # n_d = p = 3: no offset warning
        kf = KalmanFilter(model, disturbance=kind, W=1e-6, V=1e-4, W_d=1e-3)
    z = np.zeros(5)
    kf.reset(np.zeros(5))
    u = np.zeros(3)
    for k in range(600):
        u_new = rng.uniform(-1, 1, 3)
        if kind == "input":
            z = A @ z + B @ (u + bias)
            y = C @ z
        else:
            z = A @ z + B @ u
            y = C @ z + bias
        y = y + 1e-2 * rng.normal(size=3)
        z_hat, d_hat = kf.update(y, u)
        u = u_new
    np.testing.assert_allclose(d_hat, bias, atol=0.03)
    assert np.linalg.norm(z_hat - z) < 0.1 * max(1.0, np.linalg.norm(z))


def test_time_varying_converges_to_steady_gain():
    A, B, C = _plant(N=4, m=1, p=2, seed=2)
    kf = KalmanFilter(
        _model(A, B, C), disturbance="output", W=1e-3, V=1e-2, W_d=1e-4, time_varying=True, P0=10.0
    )
    kf.reset(np.zeros(4))
    L_ss = KalmanFilter(_model(A, B, C), disturbance="output", W=1e-3, V=1e-2, W_d=1e-4).gain
    for _ in range(2000):
        kf.update(np.zeros(2), np.zeros(1))
    np.testing.assert_allclose(kf.gain, L_ss, rtol=1e-6, atol=1e-9)
    # Per-step matrices are accepted (a linearised model) and change the gain.
    kf.update(np.zeros(2), np.zeros(1), A=0.5 * A)
    assert not np.allclose(kf.gain, L_ss)


def test_new_measurement_noise_reaches_the_dare_gain_by_the_recursion(monkeypatch):
    """set_measurement_noise moves the steady-state gain by one Riccati step per update (no
    DARE on the control path) and ends at the DARE gain and estimates of the new V."""
    A, B, C = _plant(N=5, m=2, p=3, seed=4)
    rng = np.random.default_rng(5)
    V_new = np.diag([0.5, 0.05, 0.2])
    kw = dict(disturbance="output", W=1e-3, W_d=1e-4)
    kf = KalmanFilter(_model(A, B, C), V=1e-3, **kw)
    ref = KalmanFilter(_model(A, B, C), V=V_new, **kw)  # the steady-state filter of V_new
    P_dare = sla.solve_discrete_are(ref.A_a.T, ref.C_a.T, ref.W_a, V_new)
    L_old = kf.gain.copy()
    kf.set_measurement_noise(V_new)
    assert kf.converging and np.array_equal(kf.gain, L_old)  # nothing solved yet

    def no_dare():
        raise AssertionError("the DARE was solved on the control path")

    monkeypatch.setattr(kf, "_steady_gain", no_dare)
    kf.reset(np.zeros(5))
    ref.reset(np.zeros(5))

    def one_covariance_step_per_sample(k):
        assert kf.recursion_steps == k

    z, k = drive_pair(
        kf, ref, A, B, C, np.zeros(5), rng, 0.3, on_step=one_covariance_step_per_sample
    )
    assert k > 5  # a real recursion, not one step
    assert np.linalg.norm(kf.P - P_dare) <= 1e-7 * np.linalg.norm(P_dare)
    assert np.linalg.norm(kf.gain - ref.gain) <= 1e-7 * np.linalg.norm(ref.gain)
    # same gain: the estimates' difference decays with (I − L C) A
    drive_pair(kf, ref, A, B, C, z, rng, 0.3, n=300)
    scale = np.abs(ref.x).max()
    np.testing.assert_allclose(kf.z_hat, ref.z_hat, rtol=0, atol=1e-7 * scale)
    np.testing.assert_allclose(kf.d_hat, ref.d_hat, rtol=0, atol=1e-7 * scale)
    assert kf.recursion_steps == k  # stopped when settled
    monkeypatch.undo()
    kf.set_measurement_noise(1e-3, resolve="dare")  # at once, back to the first gain
    assert not kf.converging
    np.testing.assert_allclose(kf.gain, L_old, rtol=1e-10, atol=1e-14)
    with pytest.raises(ValueError, match="resolve"):
        kf.set_measurement_noise(1e-3, resolve="later")
    with pytest.raises(ValueError, match="V"):
        kf.set_measurement_noise(-1.0)


def test_scaling_round_trip():
    """Measurements and inputs are physical; the estimate is in scaled coordinates."""
    A, B, C = _plant(N=3, m=3, p=3, seed=4)
    ys = AffineScaler(np.array([1.0, -2.0, 0.5]), np.array([2.0, 0.5, 4.0]))
    us = AffineScaler(np.array([0.1, 0.0, -0.3]), np.array([1.5, 2.0, 0.7]))
    model = _model(A, B, C, y_scaler=ys, u_scaler=us)
    kf = KalmanFilter(model, disturbance="output", W=1e-8, V=1e-2, W_d=1e-2)
    kf.reset(np.zeros(3))
    offset = np.array([0.2, -0.1, 0.05])  # physical output bias
    u_phys = us.inverse_transform(np.zeros(3))
    for _ in range(800):
        _, d = kf.update(ys.inverse_transform(np.zeros(3)) + offset, u_phys)
    np.testing.assert_allclose(d, offset / ys.half_range, atol=1e-6)


def test_noise_from_residuals_recovers_covariances():
    rng = np.random.default_rng(5)
    A, B, C = _plant(N=3, m=1, p=3, seed=5)
    C = np.eye(3)
    sw, sv = 0.05, 0.02
    Ys, Us = [], []
    for _ in range(20):
        z, Y, U = np.zeros(3), [], []
        for _ in range(300):
            u = rng.uniform(-1, 1, 1)
            Y.append(C @ z + sv * rng.normal(size=3))
            U.append(u)
            z = A @ z + B @ u + sw * rng.normal(size=3)
        Ys.append(np.array(Y))
        Us.append(np.array(U))

    class _Lifted(LinearModel):  # the identity lift: z = y (scaled = physical here)
        def lift_trajectory(self, Y, U):
            return self.y_scaler.transform(Y)

    # Noise-free lift: residuals of z = y mix process and measurement noise; just check the
    # estimate is the covariance of the residuals and V ~ floor (y − C z = 0 exactly).
    model = _Lifted(A, B, C)
    W, V = noise_from_residuals(model, Ys, Us)
    E = np.concatenate([y[1:] - y[:-1] @ A.T - u[:-1] @ B.T for y, u in zip(Ys, Us)])
    np.testing.assert_allclose(W, np.cov(E, rowvar=False) + 1e-9 * np.eye(3), rtol=1e-10)
    assert np.all(np.diag(W) > sw**2) and np.all(np.diag(W) < 4 * (sw**2 + sv**2))
    np.testing.assert_allclose(V, 1e-9 * np.eye(3), atol=1e-15)


def test_detectability_and_offset_warnings():
    A, B, C = _plant(N=4, m=1, p=2, seed=6)
    model = _model(A, B, C)
    with pytest.warns(OffsetFreeWarning, match="n_d = 1 < p = 2"):
        KalmanFilter(model, disturbance="input")
    # Input and output bias together: n_d = 3 > p = 2 is never detectable.
    Bd = np.hstack([B, np.zeros((4, 2))])
    Cd = np.hstack([np.zeros((2, 1)), np.eye(2)])
    ok, why = augmented_detectable(A, C, Bd, Cd)
    assert not ok and "n_d" in why
    with pytest.raises(ValueError, match="not detectable"):
        KalmanFilter(model, disturbance=(Bd, Cd))
    # A disturbance that looks like a steady state: B_d in the range of (I − A) with C_d = −C B_d'.
    v = np.linalg.solve(np.eye(4) - A, np.ones(4))
    ok, why = augmented_detectable(A, C, np.ones((4, 1)), -(C @ v)[:, None])
    assert not ok and "rank" in why
    # An unobservable unstable mode.
    A2 = np.diag([1.1, 0.5])
    ok, why = augmented_detectable(A2, np.array([[0.0, 1.0]]), np.zeros((2, 0)), np.zeros((1, 0)))
    assert not ok and "detectable" in why


def test_bad_input():
    A, B, C = _plant(N=4, m=2, p=2, seed=8)
    model = _model(A, B, C)
    with pytest.raises(ValueError, match="V: matrix must be positive definite"):
        KalmanFilter(model, disturbance="output", V=np.diag([1.0, 0.0]))
    with pytest.raises(ValueError, match="W: matrix must be positive semidefinite"):
        KalmanFilter(model, disturbance="output", W=-np.eye(4))
    with pytest.raises(ValueError, match="W_d"):
        KalmanFilter(model, disturbance="output", W_d=np.array([[1.0, 2.0], [2.0, 1.0]]))
    with pytest.raises(ValueError, match="disturbance: expected"):
        KalmanFilter(model, disturbance="both")
    with pytest.raises(TypeError, match="missing .A"):
        KalmanFilter(object())
    kf = KalmanFilter(model, disturbance="output")
    with pytest.raises(RuntimeError, match="reset"):
        kf.update(np.zeros(2), np.zeros(2))
    kf.reset(np.zeros(4))
    with pytest.raises(ValueError, match="y: expected shape"):
        kf.update(np.zeros(3), np.zeros(2))
    with pytest.raises(ValueError, match="u: contains NaN"):
        kf.update(np.zeros(2), np.array([np.nan, 0.0]))
    with pytest.raises(ValueError, match="time_varying=True"):
        kf.update(np.zeros(2), np.zeros(2), A=A)


def test_divergence_names_the_step():
    A, B, C = _plant(N=3, m=1, p=1, seed=9)
    kf = KalmanFilter(_model(A, B, C), disturbance="output")
    kf.reset(np.zeros(3))
    kf.update(np.zeros(1), np.zeros(1))
    kf.x[0] = np.inf  # corrupted state (e.g. an overflowing linearisation)
    with pytest.raises(EstimatorDiverged, match="at step 1"):
        kf.update(np.zeros(1), np.zeros(1))


@pytest.mark.parametrize("a_slow", [0.99, 0.9])
def test_a_wrong_split_is_shed_no_faster_than_the_slow_mode_and_the_lift_restores_it(a_slow):
    """Output disturbance on every output: a split between ẑ and d̂ that is wrong along a
    slow mode of the model (same output) is shed at about that mode's rate whatever W_d; the
    lift of the measured history restarts the estimate at the right split at once."""
    A, B, C = np.diag([a_slow, 0.5]), np.eye(2), np.eye(2)
    lm = LinearModel(A, B, C, lift=lambda yh, uh: np.asarray(yh[-1], float), n_delays=0)
    z = np.array([0.5, -0.3])
    u = (np.eye(2) - A) @ z  # holds z on the plant (= the model)
    delta = np.array([0.2, 0.0])
    for w_d in (1e-4, 1.0):
        kf = KalmanFilter(lm, disturbance="output", W=1e-4, V=1e-6, W_d=w_d)
        modulus = np.abs(kf.error_eigenvalues())
        assert np.all(np.diff(modulus) <= 0)  # largest first
        assert a_slow - 1e-9 <= modulus[0] < 1.0
        kf.reset(z + delta, -delta)
        for _ in range(100):
            _, d_hat = kf.update(C @ z, u)
        # at least the slow mode's decay is left: a_slow^100 of the split's error
        assert np.linalg.norm(d_hat) >= 0.5 * a_slow**100 * np.linalg.norm(delta)
        kf.reset_from_history(z[None], np.zeros((0, 2)))
        z_hat, d_hat = kf.update(C @ z, u)
        np.testing.assert_allclose(z_hat, z, atol=1e-9)
        np.testing.assert_allclose(d_hat, 0.0, atol=1e-9)
