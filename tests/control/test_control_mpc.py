"""Dense-form MPC: condensing against an explicit numpy construction, constrained steps against
OSQP and the sparse (CHOLMOD) form, physical/scaled conversions, receding horizon, bad input."""

import numpy as np
import pytest

import softkoop
from softkoop import SolverError
from softkoop.control import DenseMPC, SparseMPC
from softkoop.linear_model import AffineScaler, LinearModel

osqp = pytest.importorskip("osqp")
quadprog = pytest.importorskip("quadprog")
proxsuite = pytest.importorskip("proxsuite")
sp = pytest.importorskip("scipy.sparse")


def make_model(rng, N=10, m=3, p=4, scaled=False, radius=0.95, n_delays=0):
    A = rng.normal(size=(N, N))
    A *= radius / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.normal(size=(N, m))
    C = rng.normal(size=(p, N))
    kw = {}
    if scaled:
        kw = dict(
            y_scaler=AffineScaler(rng.normal(size=p), rng.uniform(0.2, 3.0, p)),
            u_scaler=AffineScaler(rng.normal(size=m), rng.uniform(0.2, 3.0, m)),
        )
    return LinearModel(A, B, C, n_delays=n_delays, **kw)


def quadprog_qp(H, f, G, lo, up):
    fu, fl = np.isfinite(up), np.isfinite(lo)
    return quadprog.solve_qp(
        H, -f, np.vstack([-G[fu], G[fl]]).T, np.concatenate([-up[fu], lo[fl]])
    )[0]


def proxsuite_qp(H, f, G, lo, up):
    qp = proxsuite.proxqp.dense.QP(H.shape[0], 0, G.shape[0])
    qp.settings.eps_abs = 1e-11
    qp.settings.eps_rel = 0.0
    qp.init(H, f, None, None, G, np.maximum(lo, -1e20), np.minimum(up, 1e20))
    qp.solve()
    return qp.results.x


def explicit_condensed(model, Nh, Q, QN, R, Rd):
    """Textbook stacked prediction y = Φ z0 + Γ U (Ā formed explicitly, test oracle only)."""
    A, B, C = model.A, model.B, model.C
    p, m = C.shape[0], B.shape[1]
    Phi = np.vstack([C @ np.linalg.matrix_power(A, i) for i in range(1, Nh + 1)])
    Gam = np.zeros((p * Nh, m * Nh))
    for i in range(1, Nh + 1):
        for j in range(i):
            Gam[(i - 1) * p : i * p, j * m : (j + 1) * m] = (
                C @ np.linalg.matrix_power(A, i - j - 1) @ B
            )
    Qb = np.kron(np.eye(Nh), Q)
    Qb[-p:, -p:] = QN
    D = np.eye(m * Nh) - np.eye(m * Nh, k=-m)
    H = 2 * (Gam.T @ Qb @ Gam + np.kron(np.eye(Nh), R) + D.T @ np.kron(np.eye(Nh), Rd) @ D)
    M1 = 2 * Gam.T @ Qb @ Phi
    M2 = -2 * Gam.T @ Qb
    M3 = np.zeros((m * Nh, m))
    M3[:m] = -2 * Rd
    return H, M1, M2, M3


def osqp_qp(H, f, G, lo, up):
    prob = osqp.OSQP()
    prob.setup(
        sp.csc_matrix(np.triu(H)),
        f,
        sp.csc_matrix(G),
        lo,
        up,
        eps_abs=1e-9,
        eps_rel=1e-9,
        max_iter=400000,
        polishing=True,
        verbose=False,
    )
    res = prob.solve(raise_error=False)
    assert res.info.status_val == 1, res.info.status
    return res.x


def test_condensed_matrices_match_explicit_construction():
    rng = np.random.default_rng(0)
    model = make_model(rng)
    Nh, p, m = 7, 4, 3
    Q = np.diag(rng.uniform(0.5, 2, p))
    QN = 3 * Q
    R = 0.1 * np.eye(m)
    Rd = np.diag(rng.uniform(0.01, 0.1, m))
    mpc = DenseMPC(model, horizon=Nh, Q=Q, Q_terminal=QN, R=R, R_delta=Rd)
    H, M1, M2, M3 = explicit_condensed(model, Nh, Q, QN, R, Rd)
    Hm, _ = mpc.qp_matrices(np.zeros(10), np.zeros(p))
    np.testing.assert_allclose(Hm, H, rtol=1e-12, atol=1e-12 * np.abs(H).max())
    z0, r, up = rng.normal(size=10), rng.normal(size=(Nh, p)), rng.normal(size=m)
    _, f = mpc.qp_matrices(z0, r, u_prev=up)
    f_ref = M1 @ z0 + M2 @ r.reshape(-1) + M3 @ up
    np.testing.assert_allclose(f, f_ref, rtol=1e-11, atol=1e-11 * np.abs(f_ref).max())


@pytest.mark.parametrize("scaled", [False, True])
def test_unconstrained_equals_minus_Hinv_f(scaled):
    rng = np.random.default_rng(1)
    model = make_model(rng, scaled=scaled)
    mpc = DenseMPC(model, horizon=12, Q=1.0, R=0.05)
    z0, r = rng.normal(size=10), rng.normal(size=4)
    U = mpc.solve(z0, r)
    H, f = mpc.qp_matrices()
    U_s = -np.linalg.solve(H, f)
    np.testing.assert_allclose(model.u_scaler.transform(U).reshape(-1), U_s, rtol=1e-10, atol=1e-10)
    assert mpc.last_solution.iterations == 0


def constrained_mpc(model, rng, Nh=10):
    N, m = model.n_state, model.n_inputs
    E = 0.2 * rng.normal(size=(2, N))  # small enough that the problems stay feasible
    F = rng.normal(size=(2, m))
    b = np.full(2, 3.0)
    centre = model.u_scaler.centre
    half = model.u_scaler.half_range
    kw = dict(
        horizon=Nh,
        Q=np.diag(rng.uniform(0.5, 2.0, model.n_outputs)),
        R=0.01,
        R_delta=0.02,
        u_min=centre - 0.6 * half,
        u_max=centre + 0.5 * half,
        du_max=0.3 * half,
        constraints=(E, F, b),
    )
    return kw


@pytest.mark.parametrize("scaled", [False, True])
def test_constrained_step_matches_osqp_and_sparse(scaled):
    rng = np.random.default_rng(2 + scaled)
    model = make_model(rng, scaled=scaled)
    kw = constrained_mpc(model, rng)
    dense, sparse = DenseMPC(model, **kw), SparseMPC(model, **kw)
    n_active = 0
    for _ in range(4):
        z0 = rng.normal(size=10)
        r = model.y_scaler.inverse_transform(3 * rng.normal(size=4))
        u_prev = model.u_scaler.inverse_transform(0.2 * rng.normal(size=3))
        sd = dense.solve_full(z0, r, u_prev=u_prev)
        assert sd.status == "solved"
        assert sd.kkt["stationarity"] <= 1e-9 and sd.kkt["primal"] <= 1e-9
        assert sd.kkt["complementarity"] <= 1e-9
        H, f = dense.qp_matrices()
        G, lo, up = dense.qp_constraints()
        n_active += int(np.sum((G @ sd.U_scaled >= up - 1e-8) | (G @ sd.U_scaled <= lo + 1e-8)))
        np.testing.assert_allclose(sd.U_scaled, osqp_qp(H, f, G, lo, up), atol=1e-7)
        np.testing.assert_allclose(sd.U_scaled, quadprog_qp(H, f, G, lo, up), atol=1e-7)
        np.testing.assert_allclose(sd.U_scaled, proxsuite_qp(H, f, G, lo, up), atol=1e-7)
        ss = sparse.solve_full(z0, r, u_prev=u_prev)
        assert ss.status == "solved" and ss.kkt["polished"]
        np.testing.assert_allclose(ss.U, sd.U, atol=1e-7 * max(1, np.abs(sd.U).max()))
        # Physical bounds hold in physical units.
        assert np.all(sd.U >= kw["u_min"] - 1e-9) and np.all(sd.U <= kw["u_max"] + 1e-9)
        dU = np.diff(np.vstack([u_prev, sd.U]), axis=0)
        assert np.all(np.abs(dU) <= kw["du_max"] + 1e-9)
    assert n_active > 5


def test_sparse_unconstrained_and_long_horizon():
    rng = np.random.default_rng(4)
    model = make_model(rng, N=20, m=2, p=3)
    for Nh in (5, 60):
        d = DenseMPC(model, horizon=Nh, Q=1.0, R=0.1, u_min=-0.5, u_max=0.5)
        s = SparseMPC(model, horizon=Nh, Q=1.0, R=0.1, u_min=-0.5, u_max=0.5)
        z0, r = 3 * rng.normal(size=20), rng.normal(size=3)
        np.testing.assert_allclose(s.solve(z0, r), d.solve(z0, r), atol=1e-7)
    d = DenseMPC(model, horizon=8, Q=1.0, R=0.1)
    s = SparseMPC(model, horizon=8, Q=1.0, R=0.1)
    np.testing.assert_allclose(s.solve(z0, r), d.solve(z0, r), atol=1e-9)


def test_receding_horizon_warm_equals_cold_and_cpp_loop():
    rng = np.random.default_rng(5)
    model = make_model(rng, scaled=True)
    kw = constrained_mpc(model, rng, Nh=8)
    warm, cold = DenseMPC(model, **kw), DenseMPC(model, **kw)
    z = rng.normal(size=10)
    r = model.y_scaler.inverse_transform(2 * rng.normal(size=4))
    u_prev = model.u_scaler.centre.copy()
    z0, u0 = z.copy(), u_prev.copy()
    it_warm = it_cold = 0
    applied = []
    for _ in range(30):
        sw = warm.solve_full(z, r, u_prev=u_prev)
        sc = cold.solve_full(z, r, u_prev=u_prev, warm_start=False)
        assert sw.solved and sc.solved
        np.testing.assert_allclose(sw.U, sc.U, atol=1e-9)
        it_warm += sw.iterations
        it_cold += sc.iterations
        u_prev = sw.U[0]
        applied.append(u_prev)
        z = model.A @ z + model.B @ model.u_scaler.transform(u_prev)
    assert it_warm < it_cold
    log = warm.run_receding_horizon(z0, np.tile(r, (30, 1)), 30, u_prev=u0)
    np.testing.assert_allclose(log["u"], np.array(applied), atol=1e-8)
    assert set(log["status"]) == {"solved"}
    assert np.all(np.asarray(log["solve_seconds"]) > 0)


def test_control_uses_lift_and_tracks_reference():
    rng = np.random.default_rng(6)
    N, m, p = 6, 2, 2
    # Delay-free model with z = [y; extra]: C = [I 0]; lift appends a fixed linear map.
    A = rng.normal(size=(N, N))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.normal(size=(N, m))
    C = np.hstack([np.eye(p), np.zeros((p, N - p))])
    T = rng.normal(size=(N - p, p))
    ys = AffineScaler(np.array([0.1, -0.2]), np.array([0.5, 2.0]))
    us = AffineScaler(np.array([1.0, 0.0]), np.array([2.0, 0.5]))
    model = LinearModel(
        A,
        B,
        C,
        y_scaler=ys,
        u_scaler=us,
        n_delays=1,
        lift=lambda y, u: np.concatenate([y[-1], T @ y[0]]),
    )
    mpc = DenseMPC(model, horizon=10, Q=1.0, R=1e-4, u_min=-3.0, u_max=5.0)
    y_hist = np.array([[0.1, -0.2], [0.15, -0.1]])
    u_hist = np.array([[1.0, 0.0]])
    reference = np.array([0.3, 0.4])
    u0 = mpc.control(y_hist, u_hist, reference)
    z0 = model.lift_history(y_hist, u_hist)
    np.testing.assert_allclose(u0, mpc.solve(z0, reference, u_prev=u_hist[-1])[0], atol=1e-12)
    assert u0.shape == (m,)


def test_infeasible_raises_or_falls_back():
    rng = np.random.default_rng(7)
    model = make_model(rng, N=6, m=2, p=2)
    # F u <= b with u_0 >= 1 and u_0 <= 0.5 (box): empty.
    F = np.array([[-1.0, 0.0]])
    mpc = DenseMPC(
        model,
        horizon=5,
        Q=1.0,
        R=0.1,
        u_min=-0.5,
        u_max=0.5,
        constraints=(np.zeros((1, 6)), F, np.array([-1.0])),
    )
    z0, r = rng.normal(size=6), np.zeros(2)
    sol = mpc.solve_full(z0, r)
    assert sol.status == "infeasible"
    with pytest.raises(SolverError, match="infeasible"):
        mpc.solve(z0, r)
    y_hist = model.C @ z0
    model.lift = lambda y, u: z0
    with pytest.raises(SolverError, match="fallback"):
        mpc.control(y_hist, None, r)
    u = mpc.control(y_hist, None, r, fallback="clip")
    assert np.all(np.abs(u) <= 0.5 + 1e-12)
    np.testing.assert_array_equal(mpc.control(y_hist, None, r, fallback="hold"), u)
    sparse = SparseMPC(
        model,
        horizon=5,
        Q=1.0,
        R=0.1,
        u_min=-0.5,
        u_max=0.5,
        constraints=(np.zeros((1, 6)), F, np.array([-1.0])),
        max_iter=60,
    )
    assert sparse.solve_full(z0, r).status != "solved"


def test_bad_input_messages():
    rng = np.random.default_rng(8)
    model = make_model(rng, N=5, m=2, p=3)
    with pytest.raises(ValueError, match="Q"):
        DenseMPC(model, Q=np.array([[1.0, 0.5, 0], [0, 1, 0], [0, 0, 1]]))
    with pytest.raises(ValueError, match="Q"):
        DenseMPC(model, Q=np.diag([1.0, -1.0, 1.0]))
    with pytest.raises(ValueError, match="R"):
        DenseMPC(model, R=0.0)
    with pytest.raises(ValueError, match="R"):
        DenseMPC(model, R=np.ones((3, 3)))
    with pytest.raises(ValueError, match="u_min"):
        DenseMPC(model, u_min=[1.0, 0.0], u_max=[0.0, 1.0])
    with pytest.raises(ValueError, match="u_max"):
        DenseMPC(model, u_min=0.0, u_max=[1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="du_max"):
        DenseMPC(model, du_max=-1.0)
    with pytest.raises(ValueError, match="constraints.E"):
        DenseMPC(model, constraints=(np.ones((1, 4)), np.ones((1, 2)), np.ones(1)))
    with pytest.raises(ValueError, match="horizon"):
        DenseMPC(model, horizon=0)
    with pytest.raises(TypeError, match="model"):
        DenseMPC(object())
    mpc = DenseMPC(model, horizon=4)
    with pytest.raises(ValueError, match="z0"):
        mpc.solve(np.full(5, np.nan), np.zeros(3))
    with pytest.raises(ValueError, match="z0"):
        mpc.solve(np.zeros(4), np.zeros(3))
    with pytest.raises(ValueError, match="reference"):
        mpc.solve(np.zeros(5), np.array([0.0, np.nan, 0.0]))
    with pytest.raises(ValueError, match="reference"):
        mpc.solve(np.zeros(5), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="fallback"):
        mpc.control(np.zeros(3), None, np.zeros(3), fallback="zero")
    with pytest.raises(ValueError, match="y_history"):
        mpc.control(np.zeros((2, 3)), None, np.zeros(3))


def test_top_level_names():
    assert softkoop.DenseMPC is DenseMPC and softkoop.SparseMPC is SparseMPC
    assert callable(softkoop.lqr) and softkoop.LQRTracker.__name__ == "LQRTracker"


def test_unstable_model_long_horizon_says_the_prediction_blows_up():
    model = LinearModel(np.array([[1.5, 0.1], [0.0, 0.5]]), np.array([[1.0], [1.0]]), np.eye(2))
    with pytest.raises(
        softkoop.NotPositiveDefiniteError,
        match=r"prediction over horizon 60 blows up: model.A grows like 1.5\^k.*shorter horizon or a stable model",
    ):
        DenseMPC(model, horizon=60, Q=1.0, R=1e-3)
    DenseMPC(model, horizon=10, Q=1.0, R=1e-3)  # a short horizon of the same model is fine
