"""DARE / LQR against scipy.linalg.solve_discrete_are; stabilisability; LQR tracking."""

import numpy as np
import pytest
import scipy.linalg as sla

from softkoop import SolverError
from softkoop.control import LQRTracker, is_stabilizable, lqr
from softkoop.linear_model import AffineScaler, LinearModel


@pytest.mark.parametrize("N,m,radius", [(4, 1, 0.9), (12, 3, 1.3), (30, 5, 1.05), (60, 8, 0.99)])
def test_dare_matches_scipy(N, m, radius):
    rng = np.random.default_rng(N)
    A = rng.normal(size=(N, N))
    A *= radius / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.normal(size=(N, m))
    M = rng.normal(size=(N, N))
    Q = M @ M.T / N + 0.1 * np.eye(N)
    R = np.diag(rng.uniform(0.1, 2.0, m))
    P_ref = sla.solve_discrete_are(A, B, Q, R)
    K, P, info = lqr(A, B, Q, R, return_info=True)
    assert np.linalg.norm(P - P_ref) <= 1e-9 * np.linalg.norm(P_ref)
    K_ref = np.linalg.solve(R + B.T @ P_ref @ B, B.T @ P_ref @ A)
    assert np.linalg.norm(K - K_ref) <= 1e-9 * np.linalg.norm(K_ref)
    assert info["residual"] < 1e-10
    assert info["closed_loop_radius"] < 1.0
    np.testing.assert_allclose(P, P.T, atol=0)


def test_semidefinite_state_weight():
    rng = np.random.default_rng(1)
    N, m, p = 10, 2, 3
    A = rng.normal(size=(N, N))
    A *= 0.97 / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.normal(size=(N, m))
    C = rng.normal(size=(p, N))
    Q = C.T @ C
    P_ref = sla.solve_discrete_are(A, B, Q, np.eye(m))
    _, P = lqr(A, B, Q, np.eye(m))
    assert np.linalg.norm(P - P_ref) <= 1e-9 * np.linalg.norm(P_ref)


def test_not_stabilizable():
    A = np.diag([1.2, 0.5, 0.3])
    B = np.array([[0.0], [1.0], [1.0]])  # the unstable mode is not actuated
    assert not is_stabilizable(A, B)
    with pytest.raises(ValueError, match="stabilis"):
        lqr(A, B, np.eye(3), np.eye(1))
    # Repeated unit eigenvalue with one uncontrollable direction (an eigenvector test misses it).
    assert not is_stabilizable(np.eye(2), np.ones((2, 1)))
    with pytest.raises(ValueError, match="stabilis"):
        lqr(np.eye(2), np.ones((2, 1)), np.eye(2), 1.0)
    # Uncontrollable but stable modes are fine.
    A2 = np.diag([0.9, 1.2])
    B2 = np.array([[0.0], [1.0]])
    assert is_stabilizable(A2, B2)
    K, P = lqr(A2, B2, np.eye(2), np.eye(1))
    P_ref = sla.solve_discrete_are(A2, B2, np.eye(2), np.eye(1))
    assert np.linalg.norm(P - P_ref) <= 1e-9 * np.linalg.norm(P_ref)
    # Without the check, the doubling diverges and reports it instead of returning garbage.
    with pytest.raises((SolverError, ValueError)):
        lqr(A, B, np.eye(3), np.eye(1), check_stabilizable=False)


def test_bad_input():
    A, B = np.eye(3) * 0.5, np.ones((3, 1))
    with pytest.raises(ValueError, match="Q"):
        lqr(A, B, np.array([[1.0, 2, 0], [0, 1, 0], [0, 0, 1]]), 1.0)
    with pytest.raises(ValueError, match="Q"):
        lqr(A, B, -np.eye(3), 1.0)
    with pytest.raises(ValueError, match="R"):
        lqr(A, B, np.eye(3), 0.0)
    with pytest.raises(ValueError, match="B"):
        lqr(A, np.ones((2, 1)), np.eye(3), 1.0)
    with pytest.raises(ValueError, match="A"):
        lqr(np.ones((3, 2)), B, np.eye(3), 1.0)
    with pytest.raises(ValueError, match="A"):
        lqr(np.full((3, 3), np.nan), B, np.eye(3), 1.0)


@pytest.mark.parametrize("scaled", [False, True])
def test_tracker_reaches_reachable_reference(scaled):
    rng = np.random.default_rng(2)
    N, m, p = 8, 3, 3
    A = rng.normal(size=(N, N))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.normal(size=(N, m))
    C = rng.normal(size=(p, N))
    kw = {}
    if scaled:
        kw = dict(
            y_scaler=AffineScaler(rng.normal(size=p), rng.uniform(0.5, 2, p)),
            u_scaler=AffineScaler(rng.normal(size=m), rng.uniform(0.5, 2, m)),
        )
    model = LinearModel(A, B, C, **kw)
    tracker = LQRTracker(model, Q=10.0, R=0.1)
    r = model.y_scaler.inverse_transform(rng.normal(size=p))
    zs, us = tracker.target(r)
    # (z*, u*) is an exact steady state with output r (p = m: reachable).
    np.testing.assert_allclose(A @ zs + B @ us, zs, atol=1e-8)
    np.testing.assert_allclose(model.y_scaler.inverse_transform(C @ zs), r, atol=1e-8)
    z = rng.normal(size=N)
    for _ in range(300):
        u = tracker.feedback(z, r)
        z = A @ z + B @ model.u_scaler.transform(u)
    np.testing.assert_allclose(model.y_scaler.inverse_transform(C @ z), r, atol=1e-8)


def test_unweighted_unstable_mode_gets_the_stabilising_gain():
    """Q gives the unstable mode no weight: (A, Q^1/2) is not detectable, yet (A, B) is
    stabilisable, so the stabilising DARE solution exists (scipy finds it)."""
    A, B, Q, R = np.diag([2.0, 0.5]), np.eye(2), np.diag([0.0, 1.0]), np.eye(2)
    K, P, info = lqr(A, B, Q, R, return_info=True)
    P_ref = sla.solve_discrete_are(A, B, Q, R)
    K_ref = np.linalg.solve(R + B.T @ P_ref @ B, B.T @ P_ref @ A)
    np.testing.assert_allclose(P, P_ref, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(K, K_ref, rtol=1e-10, atol=1e-12)
    assert abs(K[0, 0] - 1.5) < 1e-10
    rho = np.max(np.abs(np.linalg.eigvals(A - B @ K)))
    assert abs(rho - 0.5) < 1e-9 and abs(info["closed_loop_radius"] - rho) < 1e-12


def test_undetectable_mixed_system_matches_scipy():
    rng = np.random.default_rng(5)
    T = np.linalg.qr(rng.normal(size=(4, 4)))[0]
    A = T @ np.diag([1.7, -1.3, 0.4, 0.2]) @ T.T
    B = rng.normal(size=(4, 2))
    C = np.array([[0, 0, 1.0, 0]]) @ T.T  # sees only a stable mode
    Q, R = C.T @ C, np.eye(2)
    K, P = lqr(A, B, Q, R)
    P_ref = sla.solve_discrete_are(A, B, Q, R)
    assert np.linalg.norm(P - P_ref) <= 1e-8 * np.linalg.norm(P_ref)
    assert np.max(np.abs(np.linalg.eigvals(A - B @ K))) < 1.0


def test_unweighted_mode_on_the_unit_circle_has_no_stabilising_solution():
    A, B, Q = np.diag([1.0, 0.5]), np.eye(2), np.diag([0.0, 1.0])
    with pytest.raises(ValueError, match="unit circle.*no stabilising LQR gain"):
        lqr(A, B, Q, np.eye(2))


def test_stabilisability_is_scale_aware():
    assert is_stabilizable(1e10 * np.eye(3), np.eye(3))
    assert is_stabilizable(2.0 * np.eye(3), 1e-8 * np.eye(3))
    assert not is_stabilizable(1e10 * np.diag([1.0, 1.0, 2.0]), np.array([[1.0], [0.0], [0.0]]))
    K, P = lqr(1e3 * np.eye(2), np.eye(2), np.eye(2), np.eye(2))
    P_ref = sla.solve_discrete_are(1e3 * np.eye(2), np.eye(2), np.eye(2), np.eye(2))
    np.testing.assert_allclose(P, P_ref, rtol=1e-9)
