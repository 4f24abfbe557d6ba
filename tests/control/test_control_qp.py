"""Dense dual active-set QP (softkoop.control.DenseQP) against OSQP, quadprog, proxsuite, DAQP."""

import numpy as np
import pytest

from softkoop.control import DenseQP, solve_qp

osqp = pytest.importorskip("osqp")
quadprog = pytest.importorskip("quadprog")
proxsuite = pytest.importorskip("proxsuite")
daqp = pytest.importorskip("daqp")
sp = pytest.importorskip("scipy.sparse")

from helpers.qp_problems import daqp_solve, quadprog_solve, random_qp  # noqa: E402


def osqp_solve(H, f, G, lo, up):
    prob = osqp.OSQP()
    prob.setup(
        sp.csc_matrix(np.triu(H)),
        f,
        sp.csc_matrix(G),
        lo,
        up,
        eps_abs=1e-9,
        eps_rel=1e-9,
        max_iter=200000,
        polishing=True,
        verbose=False,
    )
    res = prob.solve(raise_error=False)
    assert res.info.status_val == 1, res.info.status
    return res.x


def proxsuite_solve(H, f, G, lo, up):
    qp = proxsuite.proxqp.dense.QP(H.shape[0], 0, G.shape[0])
    qp.settings.eps_abs = 1e-11
    qp.settings.eps_rel = 0.0
    qp.settings.verbose = False
    big = 1e20
    qp.init(H, f, None, None, G, np.maximum(lo, -big), np.minimum(up, big))
    qp.solve()
    return qp.results.x


REFERENCES = {
    "osqp": osqp_solve,
    "quadprog": quadprog_solve,
    "proxsuite": proxsuite_solve,
    "daqp": daqp_solve,
}


@pytest.mark.parametrize("n,nc", [(5, 3), (10, 25), (30, 60), (40, 15)])
@pytest.mark.parametrize("ref", sorted(REFERENCES))
def test_random_qps_match_references(n, nc, ref):
    rng = np.random.default_rng(1000 * n + nc)
    active_counts = []
    for _ in range(5):
        H, f, G, lo, up = random_qp(rng, n, nc)
        sol = DenseQP(H, G).solve(f, lo, up)
        assert sol.status == "solved"
        assert sol.kkt["stationarity"] <= 1e-9
        assert sol.kkt["primal"] <= 1e-9
        assert sol.kkt["complementarity"] <= 1e-9
        assert sol.kkt["dual"] == 0.0
        x_ref = REFERENCES[ref](H, f, G, lo, up)
        np.testing.assert_allclose(sol.x, x_ref, atol=1e-7, rtol=0)
        active_counts.append(len(sol.active))
    assert max(active_counts) > 0  # the test exercises constraints, not only the fast path


def test_multiplier_signs_and_stationarity_in_numpy():
    rng = np.random.default_rng(7)
    H, f, G, lo, up = random_qp(rng, 15, 30)
    sol = solve_qp(H, f, G, lo, up)
    gx = G @ sol.x
    lam = sol.multipliers
    np.testing.assert_allclose(H @ sol.x + f + G.T @ lam, 0.0, atol=1e-9)
    assert np.all(np.abs(gx[lam > 0] - up[lam > 0]) < 1e-9)
    assert np.all(np.abs(gx[lam < 0] - lo[lam < 0]) < 1e-9)
    assert np.all((gx <= up + 1e-9) & (gx >= lo - 1e-9))


def test_unconstrained_fast_path():
    rng = np.random.default_rng(3)
    H, f, G, _, _ = random_qp(rng, 12, 8)
    qp = DenseQP(H, G)
    x_u = -np.linalg.solve(H, f)
    np.testing.assert_allclose(qp.unconstrained(f), x_u, rtol=1e-12, atol=1e-12)
    gx = G @ x_u
    sol = qp.solve(f, gx - 1.0, gx + 1.0)
    assert sol.iterations == 0 and sol.active == []
    np.testing.assert_allclose(sol.x, x_u, rtol=1e-12, atol=1e-12)


def test_warm_start_same_solution_fewer_iterations():
    rng = np.random.default_rng(11)
    H, f, G, lo, up = random_qp(rng, 30, 60)
    qp = DenseQP(H, G)
    cold = qp.solve(f, lo, up)
    warm = qp.solve(f, lo, up, warm_start=cold.active)
    np.testing.assert_allclose(warm.x, cold.x, atol=1e-10)
    assert len(cold.active) > 2
    assert warm.iterations < cold.iterations
    # A wrong warm start (opposite sides, unrelated rows) still converges to the same minimiser.
    bad = [(r, -s) for r, s in cold.active] + [(0, 1), (1, -1)]
    np.testing.assert_allclose(qp.solve(f, lo, up, warm_start=bad).x, cold.x, atol=1e-9)


def test_duplicate_and_dependent_rows():
    # Box rows repeated (as with u box and the first Δu row) and a row that is a combination.
    n = 6
    H = np.eye(n) + 0.1 * np.ones((n, n))
    f = -10.0 * np.ones(n)
    G = np.vstack([np.eye(n), np.eye(n), np.ones((1, n)), np.eye(n)[:2].sum(0, keepdims=True)])
    up = np.concatenate([np.ones(n), 0.8 * np.ones(n), [3.0], [1.5]])
    lo = np.full(up.shape, -np.inf)
    sol = DenseQP(H, G).solve(f, lo, up)
    assert sol.status == "solved"
    np.testing.assert_allclose(sol.x, quadprog_solve(H, f, G, lo, up), atol=1e-8)
    np.testing.assert_allclose(sol.x, osqp_solve(H, f, G, lo, up), atol=1e-7)
    assert sol.kkt["primal"] <= 1e-9 and sol.kkt["stationarity"] <= 1e-9


def test_infeasible_detected():
    n = 4
    H = np.eye(n)
    f = np.zeros(n)
    # x0 + x1 >= 2, x0 <= 0.5, x1 <= 0.5: empty.
    G = np.array([[1.0, 1.0, 0, 0], [1.0, 0, 0, 0], [0, 1.0, 0, 0]])
    sol = solve_qp(H, f, G, np.array([2.0, -np.inf, -np.inf]), np.array([np.inf, 0.5, 0.5]))
    assert sol.status == "infeasible"
    # lower > upper in one row.
    sol = solve_qp(H, f, G[:1], np.array([1.0]), np.array([0.0]))
    assert sol.status == "infeasible"
    # Random infeasible instances: a row and its negation with disjoint bounds plus random rows.
    rng = np.random.default_rng(9)
    for _ in range(10):
        Hr, fr, Gr, lo, up = random_qp(rng, 8, 10)
        g = rng.normal(size=8)
        G2 = np.vstack([Gr, g, -g])
        lo2 = np.concatenate([lo, [1.0, 0.5]])  # g x >= 1 and -g x >= 0.5  (g x <= -0.5)
        up2 = np.concatenate([up, [np.inf, np.inf]])
        assert solve_qp(Hr, fr, G2, lo2, up2).status == "infeasible"


def test_iteration_limit_status():
    rng = np.random.default_rng(13)
    H, f, G, lo, up = random_qp(rng, 30, 60)
    sol = DenseQP(H, G, max_iter=1).solve(f, lo, up)
    assert sol.status == "iteration_limit"


def test_bad_input():
    H = np.eye(3)
    with pytest.raises(ValueError, match="H"):
        DenseQP(np.array([[1.0, 2.0], [0.0, 1.0]]))
    with pytest.raises(ValueError, match="H"):
        DenseQP(np.diag([1.0, -1.0, 1.0]))
    with pytest.raises(ValueError, match="G"):
        DenseQP(H, np.ones((2, 4)))
    qp = DenseQP(H, np.ones((2, 3)))
    with pytest.raises(ValueError, match="f"):
        qp.solve(np.array([1.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="lower"):
        qp.solve(np.zeros(3), lower=np.zeros(3))
    with pytest.raises(ValueError, match="upper"):
        qp.solve(np.zeros(3), upper=np.array([np.nan, 1.0]))
    with pytest.raises(TypeError, match="f"):
        qp.solve(np.array(["a", "b", "c"]))


@pytest.mark.parametrize("definite", [True, False])
def test_spd_check_decides_as_the_eigenvalues_do(definite):
    # The Cholesky fast path must give the eigenvalue test's decision on both sides of its
    # threshold, for positive definite and semidefinite checks alike.
    from softkoop.control import _check_spd

    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.normal(size=(6, 6)))
    for smallest in (1e-3, 1e-9, 1e-13, 0.0, -1e-12, -1e-8, -1e-3):
        ev = np.array([smallest, 0.5, 1.0, 2.0, 3.0, 4.0])
        a = (q * ev) @ q.T
        a = 0.5 * (a + a.T)
        exact = np.linalg.eigvalsh(a)[0]
        scale = max(1.0, float(np.max(np.abs(np.linalg.eigvalsh(a)))))
        ok = exact > 1e-12 * scale if definite else exact >= -1e-10 * scale
        if ok:
            _check_spd(a, "H", definite=definite)
        else:
            with pytest.raises(ValueError, match="H: matrix must be positive"):
                _check_spd(a, "H", definite=definite)
