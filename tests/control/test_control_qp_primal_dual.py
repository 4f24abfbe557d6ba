"""DenseQP's primal-dual active-set method against its dual active-set method and DAQP."""

import numpy as np
import pytest

from softkoop.control import DenseQP

pytest.importorskip("quadprog")
pytest.importorskip("daqp")

from helpers.qp_problems import daqp_solve, quadprog_solve, random_qp  # noqa: E402


def condensed_mpc_qp(rng, N=16, m=40, horizon=10, r=1e-4):
    """The condensed QP of a random stable LTI system (unit state weight, R = r I, |u| <= 1):
    H = ΓᵀΓ + r I and f = Γᵀ Φ z₀ = M₁ z₀, as softkoop.control.condense builds it."""
    A = rng.normal(size=(N, N))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    B = 0.1 * rng.normal(size=(N, m))
    Gam, Phi = np.zeros((N * horizon, m * horizon)), np.zeros((N * horizon, N))
    for i in range(horizon):
        Phi[i * N : (i + 1) * N] = np.linalg.matrix_power(A, i + 1)
        for j in range(i + 1):
            Gam[i * N : (i + 1) * N, j * m : (j + 1) * m] = np.linalg.matrix_power(A, i - j) @ B
    n = m * horizon
    return Gam.T @ Gam + r * np.eye(n), Gam.T @ Phi, np.eye(n), -np.ones(n), np.ones(n)


@pytest.mark.parametrize("n,nc", [(5, 3), (10, 25), (30, 60), (40, 15)])
def test_general_rows_same_solution_as_dual_and_daqp(n, nc):
    rng = np.random.default_rng(2000 * n + nc)
    for _ in range(5):
        H, f, G, lo, up = random_qp(rng, n, nc)
        pd = DenseQP(H, G, method="primal_dual")
        dual = DenseQP(H, G)
        s_pd, s_dual = pd.solve(f, lo, up), dual.solve(f, lo, up)
        assert s_pd.status == s_dual.status == "solved"
        np.testing.assert_allclose(s_pd.x, s_dual.x, atol=1e-9, rtol=0)
        np.testing.assert_allclose(s_pd.multipliers, s_dual.multipliers, atol=1e-7, rtol=0)
        np.testing.assert_allclose(s_pd.x, daqp_solve(H, f, G, lo, up), atol=1e-7, rtol=0)
        assert s_pd.kkt["primal"] <= 1e-9 and s_pd.kkt["stationarity"] <= 1e-9
        assert s_pd.kkt["complementarity"] <= 1e-9 and s_pd.kkt["dual"] == 0.0


def test_noisy_mpc_sequence_few_solves_where_the_dual_method_changes_many_rows():
    # Receding-horizon-like calls: noise on the initial state moves many inputs onto and off
    # their bounds between calls; each call is warm-started from the previous working set.
    rng = np.random.default_rng(1)
    H, M1, G, lo, up = condensed_mpc_qp(rng)
    pd, dual = DenseQP(H, G, method="primal_dual"), DenseQP(H, G)
    w_pd, w_dual, it_pd, it_dual, n_active, changed = [], [], [], [], [], []
    z = rng.normal(size=M1.shape[1])
    for _ in range(20):
        f = M1 @ (z + 0.3 * rng.normal(size=z.size))
        a, b = pd.solve(f, lo, up, warm_start=w_pd), dual.solve(f, lo, up, warm_start=w_dual)
        assert a.status == b.status == "solved"
        np.testing.assert_allclose(a.x, b.x, atol=1e-9, rtol=0)  # with or without fallback
        changed.append(len(set(a.active) ^ set(w_pd)))
        w_pd, w_dual = a.active, b.active
        it_pd.append(a.iterations)
        it_dual.append(b.iterations)
        n_active.append(len(a.active))
    assert min(n_active) > 20 and np.median(changed) > 10  # many rows move every call
    assert np.median(it_dual) > 3 * np.median(it_pd), (it_dual, it_pd)


def test_primal_system_on_mostly_active_boxes():
    # Most variables on their bounds: the free-variable (primal) system is the smaller one.
    rng = np.random.default_rng(8)
    H, M1, G, lo, up = condensed_mpc_qp(rng, N=6, m=6)
    f = M1 @ rng.normal(size=6) * 5.0
    sol = DenseQP(H, G, method="primal_dual").solve(f, lo, up)
    assert sol.status == "solved" and len(sol.active) > 30
    np.testing.assert_allclose(sol.x, DenseQP(H, G).solve(f, lo, up).x, atol=1e-9, rtol=0)
    np.testing.assert_allclose(sol.x, quadprog_solve(H, f, G, lo, up), atol=1e-7, rtol=0)
    # Scaled single-variable rows (2 x_i <= 2) are bounds too.
    G2 = 2.0 * np.eye(60)
    s2 = DenseQP(H, G2, method="primal_dual").solve(f, 2 * lo, 2 * up)
    np.testing.assert_allclose(s2.x, sol.x, atol=1e-9, rtol=0)
    np.testing.assert_allclose(s2.multipliers, sol.multipliers / 2.0, atol=1e-8, rtol=0)


def test_dependent_working_set_falls_back_to_the_dual_method():
    # Box rows repeated (as with the u box and the first Δu row): a warm start holding a row
    # and its duplicate is a singular working set, which the dual method resolves.
    n = 6
    H = np.eye(n) + 0.1 * np.ones((n, n))
    f = -10.0 * np.ones(n)
    G = np.vstack([np.eye(n), np.eye(n)])
    up = np.concatenate([np.ones(n), np.ones(n)])
    lo = np.full(up.shape, -np.inf)
    warm = [(i, 1) for i in range(2 * n)]
    sol = DenseQP(H, G, method="primal_dual").solve(f, lo, up, warm_start=warm)
    assert sol.status == "solved" and sol.fallback
    np.testing.assert_allclose(sol.x, quadprog_solve(H, f, G, lo, up), atol=1e-8)


def test_equality_rows_and_infeasible_bounds():
    rng = np.random.default_rng(21)
    H, f, G, lo, up = random_qp(rng, 12, 8)
    lo[:2] = up[:2] = G[:2] @ rng.normal(size=12) * 0.01  # two equality rows
    a = DenseQP(H, G, method="primal_dual").solve(f, lo, up)
    b = DenseQP(H, G).solve(f, lo, up)
    assert a.status == "solved"
    np.testing.assert_allclose(a.x, b.x, atol=1e-9)
    np.testing.assert_allclose(G[:2] @ a.x, lo[:2], atol=1e-9)
    lo[3], up[3] = 1.0, 0.0
    assert DenseQP(H, G, method="primal_dual").solve(f, lo, up).status == "infeasible"


def test_bad_method():
    with pytest.raises(ValueError, match="method"):
        DenseQP(np.eye(2), method="interior_point")
