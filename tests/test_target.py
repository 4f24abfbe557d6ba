"""Steady-state target calculator against osqp (equality-constrained QP in (z_s, u_s))."""

import numpy as np
import osqp
import pytest
import scipy.sparse as sp

from softkoop.linear_model import AffineScaler, LinearModel
from softkoop.target import TargetCalculator, invariant_coordinates


def _osqp_target(A, B, C, Bd, Cd, d, r, u_prev, eps, lo, hi, Q=None, pinned=None):
    """Reference solution: min ‖C z + C_d d − r‖²_Q + ε‖u − u_prev‖² on x = [z; u]."""
    N, m = B.shape
    p = C.shape[0]
    Q = np.eye(p) if Q is None else Q
    Cx = np.hstack([C, np.zeros((p, m))])
    Su = np.hstack([np.zeros((m, N)), np.eye(m)])
    P = 2 * (Cx.T @ Q @ Cx + eps * Su.T @ Su)
    q = 2 * (Cx.T @ Q @ (Cd @ d - r) - eps * Su.T @ u_prev)
    rows = [np.hstack([np.eye(N) - A, -B]), Su]
    l = [Bd @ d, lo]
    u = [Bd @ d, hi]
    if pinned is not None:
        idx, val = pinned
        S = np.zeros((idx.size, N + m))
        S[np.arange(idx.size), idx] = 1
        rows.append(S)
        l.append(val)
        u.append(val)
    prob = osqp.OSQP()
    prob.setup(
        sp.csc_matrix(P),
        q,
        sp.csc_matrix(np.vstack(rows)),
        np.concatenate(l),
        np.concatenate(u),
        eps_abs=1e-9,
        eps_rel=1e-9,
        max_iter=200000,
        polishing=True,
        verbose=False,
    )
    res = prob.solve(raise_error=False)
    assert res.info.status.startswith("solved"), res.info.status
    return res.x[:N], res.x[N:]


def _plant(N, m, p, seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(N, N))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    return A, rng.normal(size=(N, m)), rng.normal(size=(p, N)), rng


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_matches_osqp_with_active_bounds(seed):
    N, m, p = 7, 3, 4
    A, B, C, rng = _plant(N, m, p, seed)
    Bd, Cd = B.copy(), np.zeros((p, m))  # input bias
    model = LinearModel(A, B, C)
    tc = TargetCalculator(model, Bd, Cd, epsilon=1e-3, u_min=-0.5, u_max=0.5)
    d = rng.normal(scale=0.3, size=m)
    r = rng.normal(scale=2.0, size=p)  # p > m: generally not reachable
    u_prev = rng.uniform(-0.5, 0.5, m)
    tgt = tc(r, d, u_prev)
    z_ref, u_ref = _osqp_target(
        A, B, C, Bd, Cd, d, r, u_prev, 1e-3, -0.5 * np.ones(m), 0.5 * np.ones(m)
    )
    np.testing.assert_allclose(tgt.u, u_ref, atol=1e-6)
    np.testing.assert_allclose(tgt.z, z_ref, atol=1e-6)
    np.testing.assert_allclose(tgt.z, A @ tgt.z + B @ tgt.u + Bd @ d, atol=1e-10)
    assert tgt.status == "solved"
    assert not tgt.reachable and tgt.residual_m > 1e-3


def test_reachable_reference_is_met_exactly():
    N, m, p = 6, 2, 2
    A, B, C, rng = _plant(N, m, p, 5)
    ys = AffineScaler(np.array([0.1, -0.2]), np.array([0.5, 2.0]))
    us = AffineScaler(np.array([0.0, 0.3]), np.array([1.5, 0.5]))
    model = LinearModel(A, B, C, y_scaler=ys, u_scaler=us)
    Cd = np.eye(p)
    tc = TargetCalculator(model, np.zeros((N, p)), Cd, epsilon=1e-12, u_min=-10, u_max=10)
    u_true = np.array([0.4, 0.1])  # physical
    zs = np.linalg.solve(np.eye(N) - A, B @ us.transform(u_true))
    d = np.array([0.05, -0.02])
    r = ys.inverse_transform(C @ zs + Cd @ d)
    tgt = tc(r, d)
    assert tgt.reachable and tgt.residual_m < 1e-9
    np.testing.assert_allclose(tgt.u, u_true, atol=1e-8)
    np.testing.assert_allclose(tgt.y, r, atol=1e-10)


def test_invariant_coordinate_is_pinned():
    """A constant feature (A row e_iᵀ, B row 0) keeps the value of the estimate."""
    N, m, p = 5, 2, 3
    A, B, C, rng = _plant(N, m, p, 9)
    A[-1] = 0.0
    A[-1, -1] = 1.0
    B[-1] = 0.0
    A[:-1, -1] = rng.normal(size=N - 1)  # the affine term of the dynamics
    C[:, -1] = 0.0
    assert invariant_coordinates(A, B).tolist() == [N - 1]
    model = LinearModel(A, B, C)
    tc = TargetCalculator(model, epsilon=1e-4, u_min=-1, u_max=1)
    z_hat = np.zeros(N)
    z_hat[-1] = 1.0
    r = rng.normal(size=p)
    tgt = tc(r, None, None, z_hat)
    assert tgt.z[-1] == pytest.approx(1.0, abs=1e-12)
    z_ref, u_ref = _osqp_target(
        A,
        B,
        C,
        np.zeros((N, 0)),
        np.zeros((p, 0)),
        np.zeros(0),
        r,
        np.zeros(m),
        1e-4,
        -np.ones(m),
        np.ones(m),
        pinned=(np.array([N - 1]), np.array([1.0])),
    )
    np.testing.assert_allclose(tgt.u, u_ref, atol=1e-6)
    with pytest.raises(ValueError, match="z_hat: the model has invariant coordinates"):
        tc(r)


def test_bad_input():
    A, B, C, _ = _plant(4, 2, 3, 1)
    model = LinearModel(A, B, C)
    tc = TargetCalculator(model, u_min=-1, u_max=1)
    with pytest.raises(ValueError, match="reference: expected shape"):
        tc(np.zeros(2))
    with pytest.raises(ValueError, match="u_min/u_max"):
        TargetCalculator(model, u_min=1, u_max=-1)
    with pytest.raises(ValueError, match="Q: matrix must be positive semidefinite"):
        TargetCalculator(model, Q=-1.0)
    with pytest.raises(TypeError, match="missing .A"):
        TargetCalculator(object())


def test_target_at_a_given_input_is_the_model_steady_state():
    N, m, p = 6, 2, 3
    A, B, C, rng = _plant(N, m, p, 11)
    ys = AffineScaler(np.array([0.1, -0.2, 0.0]), np.array([0.5, 2.0, 1.0]))
    us = AffineScaler(np.array([0.0, 0.3]), np.array([1.5, 0.5]))
    model = LinearModel(A, B, C, y_scaler=ys, u_scaler=us)
    Cd = np.eye(p)
    tc = TargetCalculator(model, np.zeros((N, p)), Cd, u_min=-1, u_max=1)
    u, d, r = np.array([0.4, -0.7]), np.array([0.05, -0.02, 0.1]), np.zeros(p)
    tgt = tc.at_input(u, r, d)
    zs = np.linalg.solve(np.eye(N) - A, B @ us.transform(u))
    np.testing.assert_allclose(tgt.z, zs, atol=1e-10)
    np.testing.assert_allclose(tgt.u, u, atol=1e-12)
    np.testing.assert_allclose(tgt.y, ys.inverse_transform(C @ zs + Cd @ d), atol=1e-10)
    assert np.isclose(tgt.residual_m, np.abs(tgt.y - r).max())
    tc.input_override = u  # __call__ then returns the same target
    np.testing.assert_allclose(tc(r, d).z, tgt.z, atol=1e-14)
    # the message gives the offending entries and their bounds
    bad = r"input bounds; u\[\[0\]\] = \[1.5\] outside \[u_min, u_max\] = \[\(-1.0, 1.0\)\]"
    with pytest.raises(ValueError, match=bad):
        tc.at_input(np.array([1.5, 0.0]), r, d)
