"""EDMD / OnlineEDMD against independent references (numpy lstsq, pykoop, closed forms)."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import softkoop
from softkoop import _core
from softkoop.edmd import EDMD, ConditioningWarning, OnlineEDMD, prediction_error

K = _core.koopman


def random_system(seed=0, n=4, p=3, m=2, n_traj=3, T=120, noise=0.0, nonlinear=0.3):
    """Stable nonlinear system x+ = A x + B u + c tanh(x); y = first p states."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    A *= 0.9 / max(abs(np.linalg.eigvals(A)))
    B = rng.normal(size=(n, m))
    Ys, Us = [], []
    if isinstance(T, list):
        n_traj = len(T)
    for i in range(n_traj):
        x = rng.normal(size=n) * 0.1
        U = rng.uniform(-1, 1, (T[i] if isinstance(T, list) else T, m))
        Y = np.empty((U.shape[0], p))
        for k in range(U.shape[0]):
            Y[k] = x[:p] + noise * rng.normal(size=p)
            x = A @ x + B @ U[k] + nonlinear * np.tanh(x)
        Ys.append(Y)
        Us.append(U)
    return Ys, Us


def regression_matrices(dic, Ys, Us):
    """V (K, N+m) and W (K, N) of eq. 2.13 built in numpy from the lifted trajectories."""
    d = dic.delays
    Vs, Ws = [], []
    for Y, U in zip(Ys, Us):
        Psi = dic.lift_trajectory(np.ascontiguousarray(Y), np.ascontiguousarray(U))  # k = d..T-1
        Vs.append(np.hstack([Psi[:-1], U[d:-1]]))
        Ws.append(Psi[1:])
    return np.vstack(Vs), np.vstack(Ws)


# ----------------------------------------------------------------------------- regression ----
@pytest.mark.parametrize("solver", ["cholesky", "qr"])
@pytest.mark.parametrize("delays,degree", [(0, 1), (2, 1), (1, 2)])
def test_free_fit_equals_numpy_lstsq(solver, delays, degree):
    # One trajectory longer than the 2048-sample chunk so chunk boundaries are crossed.
    Ys, Us = random_system(seed=1, T=[2500, 150, 90])
    est = EDMD(delays=delays, degree=degree, structured=False, solver=solver).fit(Ys, Us)
    Ysc = [est.y_scaler_.transform(y) for y in Ys]
    Usc = [est.u_scaler_.transform(u) for u in Us]
    V, W = regression_matrices(est.dictionary_, Ysc, Usc)
    ref = np.linalg.lstsq(V, W, rcond=None)[0].T  # (N, N+m)
    ours = np.hstack([est.A_, est.B_])
    rel = np.linalg.norm(ours - ref) / np.linalg.norm(ref)
    assert rel < 1e-10, rel
    assert est.fit_info_["n_pairs"] == V.shape[0]
    assert est.fit_info_["solver_used"] == solver


def test_tikhonov_matches_pykoop_edmd():
    pykoop = pytest.importorskip("pykoop")
    Ys, Us = random_system(seed=2, T=[200, 180])
    alpha = 0.3
    est = EDMD(delays=1, degree=2, structured=False, alpha=alpha).fit(Ys, Us)
    dic = est.dictionary_
    # pykoop regresses [x_k, u_k] -> x_{k+1} within episodes; feed it the lifted states.
    rows = []
    for i, (y, u) in enumerate(zip(Ys, Us)):
        Psi = dic.lift_trajectory(
            np.ascontiguousarray(est.y_scaler_.transform(y)),
            np.ascontiguousarray(est.u_scaler_.transform(u)),
        )
        uu = est.u_scaler_.transform(u)[1:]
        rows.append(np.hstack([np.full((Psi.shape[0], 1), i), Psi, uu]))
    X = np.vstack(rows)
    ref = pykoop.Edmd(alpha=alpha).fit(X, n_inputs=Us[0].shape[1], episode_feature=True)
    ours = np.hstack([est.A_, est.B_])
    rel = np.linalg.norm(ours - ref.coef_.T) / np.linalg.norm(ref.coef_)
    assert rel < 1e-9, rel


def test_thesis_eq_2_7_exact_koopman_matrix():
    # Thesis eq. 2.7 as the sampled map x1+ = a x1, x2+ = b x2 + (b - a^2) x1^2 (a, b in
    # [0, 1]): psi = [x1, x2, x1^2] is invariant and the exact Koopman matrix is
    # [[a, 0, 0], [0, b, b - a^2], [0, 0, a^2]] with eigenpairs (a, x1), (b, x2 + x1^2).
    a, b = 0.7, 0.4
    Kx = np.array([[a, 0, 0], [0, b, b - a * a], [0, 0, a * a]])
    rng = np.random.default_rng(3)
    Ys, Us = [], []
    for _ in range(5):
        x = rng.uniform(-1, 1, 2)
        Y = np.empty((30, 2))
        for k in range(30):
            Y[k] = x
            x = np.array([a * x[0], b * x[1] + (b - a * a) * x[0] ** 2])
        Ys.append(Y)
        Us.append(np.zeros((30, 0)))
    # Unscaled dictionary [x1, x2, x1^2, x1 x2, x2^2, 1] straight on the core fit: the rows of
    # x1, x2, x1^2 have zero residual, so least squares must return the exact matrix.
    dic = K.Dictionary(2, 0, 0, 2)
    assert dic.monomial_exponents(0) == [2, 0]
    idx, others = [0, 1, 2], [3, 4, 5]
    for solver in ("qr", "cholesky"):
        res = K.fit_edmd(dic, Ys, Us, 0.0, True, solver, "select", True, 1e-12)
        A = res["A"]
        np.testing.assert_allclose(A[np.ix_(idx, idx)], Kx, atol=1e-10)
        np.testing.assert_allclose(A[np.ix_(idx, others)], 0.0, atol=1e-10)
    # The scaled Python estimator predicts the map exactly too (same span with the constant).
    est = EDMD(delays=0, degree=2).fit(Ys, [u for u in Us])
    assert est.score(Ys, Us) < 1e-9


def test_structured_fit_keeps_shift_rows_exact():
    Ys, Us = random_system(seed=4, noise=1e-3)
    d = 2
    est = EDMD(delays=d).fit(Ys, Us)
    p, m = 3, 2
    N = est.n_features_
    assert N == p * (d + 1) + m * d + 1
    A, B = est.A_, est.B_
    for i in range(1, d + 1):  # y_{k+1-i} rows are exact copies of zeta_k block i-1
        blk = A[i * p : (i + 1) * p]
        expect = np.zeros((p, N))
        expect[:, (i - 1) * p : i * p] = np.eye(p)
        assert np.array_equal(blk, expect)
        assert np.array_equal(B[i * p : (i + 1) * p], np.zeros((p, m)))
    uo = p * (d + 1)
    assert np.array_equal(B[uo : uo + m], np.eye(m))
    assert np.array_equal(A[uo : uo + m], np.zeros((m, N)))
    assert np.array_equal(A[uo + m : uo + 2 * m, uo : uo + m], np.eye(m))
    assert np.array_equal(A[-1], np.eye(N)[-1]) and np.array_equal(B[-1], np.zeros(m))
    # free fit, alpha = 0: rows are independent least-squares problems, and a shift row's
    # zero-residual solution is the unit vector, so both fits coincide
    free = EDMD(delays=d, structured=False).fit(Ys, Us)
    np.testing.assert_allclose(free.A_[:p], A[:p], atol=1e-9)
    np.testing.assert_array_equal(free.A_[p:], A[p:])
    # with Tikhonov the free shift rows are shrunk, the structured ones stay exact
    ridge_s = EDMD(delays=d, alpha=1.0).fit(Ys, Us)
    ridge_f = EDMD(delays=d, alpha=1.0, structured=False).fit(Ys, Us)
    np.testing.assert_array_equal(ridge_s.A_[p : 2 * p], A[p : 2 * p])
    assert np.abs(ridge_f.A_[p : 2 * p] - A[p : 2 * p]).max() > 1e-6


def test_c_least_squares_is_selection():
    Ys, Us = random_system(seed=5)
    est = EDMD(delays=1, degree=2, C="lstsq").fit(Ys, Us)
    sel = np.zeros_like(est.C_)
    sel[:, :3] = np.eye(3)
    np.testing.assert_allclose(est.C_, sel, atol=1e-8)


def test_linear_system_recovered_exactly_and_scored():
    rng = np.random.default_rng(6)
    A = np.array([[0.9, 0.2], [-0.1, 0.8]])
    B = np.array([[0.5], [1.0]])
    Ys, Us = [], []
    for _ in range(3):
        U = rng.uniform(-2, 2, (80, 1))
        Y = np.zeros((80, 2))
        x = rng.normal(size=2)
        for k in range(80):
            Y[k] = x
            x = A @ x + B @ U[k]
        Ys.append(Y * 3.0 + 1.0)
        Us.append(U)
    est = EDMD(delays=0).fit(Ys, Us)
    assert est.score(Ys, Us) < 1e-10
    pred = est.predict(Ys[0], Us[0])
    np.testing.assert_allclose(pred, Ys[0], atol=1e-9)
    # simulate from a history equals predict
    out = est.simulate(Ys[1][:1], np.zeros((0, 1)), Us[1][:-1])
    np.testing.assert_allclose(out, Ys[1], atol=1e-9)


def pendulum(seed, n_traj=8, T=150, dt=0.05):
    rng = np.random.default_rng(seed)
    Ys, Us = [], []
    for _ in range(n_traj):
        th, om = rng.uniform(-2.0, 2.0), rng.uniform(-1, 1)
        U = np.repeat(rng.uniform(-1, 1, (T // 10 + 1, 1)), 10, axis=0)[:T]
        Y = np.empty((T, 1))
        for k in range(T):
            Y[k] = th
            for _ in range(5):  # RK-free semi-implicit Euler substeps
                om += dt / 5 * (-9.81 * np.sin(th) - 0.5 * om + 2.0 * U[k, 0])
                th += dt / 5 * om
        Ys.append(Y)
        Us.append(U)
    return Ys, Us


def test_pendulum_nonlinear_terms_help():
    Ytr, Utr = pendulum(0)
    Yva, Uva = pendulum(1, n_traj=3)
    # Multi-step validation error on unseen trajectories: nonlinear terms must beat linear
    # (measured: linear 0.084, cubic 0.038, 40 Gaussian RBFs 0.050).
    lin = EDMD(delays=1, degree=1).fit(Ytr, Utr).score(Yva, Uva)
    cub = EDMD(delays=1, degree=3).fit(Ytr, Utr).score(Yva, Uva)
    rbf = EDMD(delays=1, rbf="gaussian", n_rbf=40, alpha=1e-6).fit(Ytr, Utr).score(Yva, Uva)
    assert cub < 0.7 * lin, (lin, cub)
    assert rbf < 0.8 * lin, (lin, rbf)


def test_prediction_error_formula():
    a = np.zeros((4, 18))
    b = np.zeros((4, 18))
    b[2] = 0.01
    e = prediction_error(a, b)
    np.testing.assert_allclose(e, [0, 0, 0.01, 0])
    np.testing.assert_allclose(prediction_error(a, b, length=2.0)[2], 0.005)


# ----------------------------------------------------------------------------- dictionary ----
def test_monomials_unique_and_complete():
    dic = K.Dictionary(2, 1, 1, 3)  # n_zeta = 2*2 + 1 = 5
    n = dic.n_zeta
    assert n == 5
    assert dic.n_monomials == math.comb(n + 3, 3) - 1 - n
    exps = {tuple(dic.monomial_exponents(j)) for j in range(dic.n_monomials)}
    assert len(exps) == dic.n_monomials
    assert all(2 <= sum(e) <= 3 for e in exps)
    Z = np.random.default_rng(7).uniform(-1, 1, (6, n))
    Psi = dic.lift(Z)
    assert Psi.shape == (6, dic.n_features)
    np.testing.assert_array_equal(Psi[:, :n], Z)
    for j in range(dic.n_monomials):
        e = np.array(dic.monomial_exponents(j))
        np.testing.assert_allclose(Psi[:, n + j], np.prod(Z**e, axis=1), rtol=1e-14)
    np.testing.assert_array_equal(Psi[:, -1], 1.0)


@pytest.mark.parametrize("kind", ["thin_plate", "gaussian"])
def test_rbf_values_and_seeded_centres(kind):
    Ys, Us = random_system(seed=8)
    e1 = EDMD(delays=1, rbf=kind, n_rbf=7, rbf_shape=1.7, seed=3, alpha=1e-8).fit(Ys, Us)
    e2 = EDMD(delays=1, rbf=kind, n_rbf=7, rbf_shape=1.7, seed=3, alpha=1e-8).fit(Ys, Us)
    c = np.asarray(e1.dictionary_.rbf_centres)
    assert c.shape == (7, e1.dictionary_.n_zeta)
    np.testing.assert_array_equal(c, np.asarray(e2.dictionary_.rbf_centres))
    Z = np.random.default_rng(9).uniform(-1, 1, (5, c.shape[1]))
    Psi = e1.dictionary_.lift(Z)
    r2 = ((Z[:, None, :] - c[None]) ** 2).sum(-1)
    ref = np.exp(-(1.7**2) * r2) if kind == "gaussian" else r2 * np.log(np.sqrt(r2))
    np.testing.assert_allclose(Psi[:, c.shape[1] : -1], ref, rtol=1e-12)


def test_lift_history_bruder_ordering():
    dic = K.Dictionary(2, 1, 2, 1)
    yh = np.array([[1.0, 2], [3, 4], [5, 6]])  # oldest first: y_{k-2}, y_{k-1}, y_k
    uh = np.array([[7.0], [8]])  # u_{k-2}, u_{k-1}
    np.testing.assert_array_equal(dic.delay_state(yh, uh), [5, 6, 3, 4, 1, 2, 8, 7])


# --------------------------------------------------------------------------------- online ----
def test_rls_equals_batch():
    Ys, Us = random_system(seed=10, n_traj=4, T=100)
    dic = K.Dictionary(3, 2, 1, 2)
    on = K.OnlineEdmd(dic, True, 0.0, 1.0, 0)
    on.fit(Ys[:2], Us[:2])
    on.partial_fit(Ys[2:], Us[2:])
    ref = K.fit_edmd(dic, Ys, Us, 0.0, True, "cholesky", "select", False, 1e-14)
    for got, want in ((on.A, ref["A"]), (on.B, ref["B"])):
        assert np.linalg.norm(got - want) / np.linalg.norm(want) < 1e-9
    # from the Tikhonov prior: equals the batch ridge fit on all samples
    alpha = 1e-2
    pr = K.OnlineEdmd(dic, True, alpha, 1.0, 0)
    pr.reset_prior()
    pr.partial_fit(Ys, Us)
    ridge = K.fit_edmd(dic, Ys, Us, alpha, True, "cholesky", "select", False, 1e-14)
    assert np.linalg.norm(pr.A - ridge["A"]) / np.linalg.norm(ridge["A"]) < 1e-9
    assert pr.n_updates == sum(len(y) - 2 for y in Ys)


def test_rls_forgetting_equals_weighted_least_squares():
    Ys, Us = random_system(seed=11, n_traj=2, T=120)
    dic = K.Dictionary(3, 2, 0, 1)
    rho = 0.97
    on = K.OnlineEdmd(dic, True, 0.0, rho, 0)
    on.fit(Ys[:1], Us[:1])
    on.partial_fit(Ys[1:], Us[1:])
    V0, W0 = regression_matrices(dic, Ys[:1], Us[:1])
    V1, W1 = regression_matrices(dic, Ys[1:], Us[1:])
    n1 = V1.shape[0]
    wts = np.concatenate([np.full(V0.shape[0], rho**n1), rho ** np.arange(n1 - 1, -1, -1)])
    V, W = np.vstack([V0, V1]), np.vstack([W0, W1])[:, on.learned_rows]
    s = np.sqrt(wts)[:, None]
    theta = np.linalg.lstsq(V * s, W * s, rcond=None)[0].T
    assert np.linalg.norm(on.theta - theta) / np.linalg.norm(theta) < 1e-8


def test_sliding_window_equals_batch_on_window():
    Ys, Us = random_system(seed=12, n_traj=1, T=400)
    Y, U = Ys[0], Us[0]
    est = OnlineEDMD(delays=1, alpha=1e-3, window=150).fit(Y[:200], U[:200])
    est.partial_fit(Y[200:], U[200:])
    ysc, usc = est.y_scaler_.transform(Y[200:]), est.u_scaler_.transform(U[200:])
    # the last 150 pairs all come from the second segment (198 pairs long)
    tail_y, tail_u = ysc[-(150 + 2) :], usc[-(150 + 2) :]
    ref = K.fit_edmd(
        est.dictionary_,
        [np.ascontiguousarray(tail_y)],
        [np.ascontiguousarray(tail_u)],
        1e-3,
        True,
        "cholesky",
        "select",
        False,
        1e-14,
    )
    assert np.linalg.norm(est.A_ - ref["A"]) / np.linalg.norm(ref["A"]) < 1e-8
    assert isinstance(est.model_, softkoop.LinearModel)


def test_online_edmd_python_api_tracks_batch():
    Ys, Us = random_system(seed=13, n_traj=4)
    on = OnlineEDMD(delays=1).fit(Ys[:2], Us[:2]).partial_fit(Ys[2:], Us[2:])
    assert on.score(Ys, Us) < 10 * EDMD(delays=1).fit(Ys, Us).score(Ys, Us) + 1e-3
    with pytest.raises(ValueError, match="forgetting"):
        OnlineEDMD(forgetting=1.5)
    with pytest.raises(ValueError, match="alpha > 0"):
        OnlineEDMD(window=10)


# ------------------------------------------------------------------------------ bad input ----
def test_nan_names_trajectory_and_index():
    Ys, Us = random_system(seed=14)
    Ys[1] = Ys[1].copy()
    Ys[1][5, 0] = np.nan
    with pytest.raises(ValueError, match=r"Y\[1\].*\(5, 0\)"):
        EDMD().fit(Ys, Us)
    Ys[1][5, 0] = 0.0
    Us[2] = Us[2].copy()
    Us[2][7, 1] = np.inf
    with pytest.raises(ValueError, match=r"U\[2\].*\(7, 1\)"):
        EDMD().fit(Ys, Us)


def test_too_few_samples_says_how_many():
    Ys, Us = random_system(seed=15, n_traj=1, T=20)
    with pytest.raises(ValueError, match=r"at least \d+ pairs are needed"):
        EDMD(delays=1, degree=2).fit(Ys, Us)
    EDMD(delays=1, degree=2, alpha=1e-3).fit(Ys, Us)  # regularised: allowed


def test_mismatched_shapes():
    Ys, Us = random_system(seed=16)
    with pytest.raises(ValueError, match=r"U\[0\].*rows"):
        EDMD().fit(Ys, [Us[0][:-2]] + Us[1:])
    with pytest.raises(ValueError, match=r"Y\[1\].*columns"):
        EDMD().fit([Ys[0], Ys[1][:, :2]] + Ys[2:], Us)
    with pytest.raises(ValueError, match="same number of trajectories"):
        EDMD().fit(Ys, Us[:2])
    with pytest.raises(ValueError, match="samples"):
        EDMD(delays=3).fit([Ys[0][:4]], [Us[0][:4]])
    est = EDMD().fit(Ys, Us)
    with pytest.raises(ValueError, match="columns"):
        est.predict(Ys[0][:, :2], Us[0])
    with pytest.raises(ValueError, match="solver"):
        EDMD(solver="svd")
    with pytest.raises(RuntimeError, match="not fitted"):
        EDMD().predict(Ys, Us)


def test_constant_channel_warned_kept_and_zero_weighted():
    Ys, Us = random_system(seed=17)
    Ys = [np.column_stack([y, np.full(len(y), 0.25)]) for y in Ys]  # a static tracking point
    with pytest.warns(ConditioningWarning) as rec:
        est = EDMD(delays=1).fit(Ys, Us)
    msgs = " | ".join(str(r.message) for r in rec)
    assert "constant output channel(s) [3]" in msgs
    assert "identically zero" in msgs
    assert est.fit_info_["solver_used"] == "cholesky"
    assert est.fit_info_["rank"] == est.fit_info_["n_regressors"] - 2  # y_k and y_{k-1} copies
    pred = est.predict(Ys[0], Us[0])
    np.testing.assert_allclose(pred[:, 3], 0.25, atol=1e-12)
    ref = EDMD(delays=1).fit([y[:, :3] for y in Ys], Us)
    np.testing.assert_allclose(pred[:, :3], ref.predict(Ys[0][:, :3], Us[0]), atol=1e-8)
    with pytest.warns(ConditioningWarning, match="rank deficient"):
        qr = EDMD(delays=1, solver="qr").fit(Ys, Us)
    np.testing.assert_allclose(np.hstack([qr.A_, qr.B_]), np.hstack([est.A_, est.B_]), atol=1e-9)


def test_rank_deficiency_warned_on_qr():
    Ys, Us = random_system(seed=18)
    Ys = [np.column_stack([y, -2 * y[:, 0] + 1]) for y in Ys]  # duplicated (affine) channel
    with pytest.warns(ConditioningWarning, match="rank"):
        est = EDMD(delays=0, solver="qr").fit(Ys, Us)
    assert np.isfinite(est.A_).all()
    with pytest.warns(ConditioningWarning, match="QR path"):
        EDMD(delays=0).fit(Ys, Us)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        EDMD(delays=0, alpha=1e-6).fit(Ys, Us)  # regularised: well-posed, no warning


def test_get_set_params():
    est = EDMD(delays=2, degree=2, alpha=0.1)
    p = est.get_params()
    assert p["delays"] == 2 and p["degree"] == 2 and p["alpha"] == 0.1 and p["solver"] == "cholesky"
    est.set_params(delays=0)
    assert est.delays == 0
    with pytest.raises(ValueError, match="unknown parameter"):
        est.set_params(bogus=1)
    with pytest.raises(ValueError, match="delays"):
        est.set_params(delays=-1)
    assert softkoop.EDMD is EDMD and softkoop.OnlineEDMD is OnlineEDMD


def test_step_inputs_collinear_columns_take_qr_path():
    # Thesis preset: inputs constant per trajectory, so u_k == u_{k-1} in every pair and the
    # regressor has m exactly duplicated columns. The fit must say so and still predict.
    rng = np.random.default_rng(19)
    A = np.array([[0.9, 0.1], [-0.2, 0.7]])
    B = rng.normal(size=(2, 3))
    Ys, Us = [], []
    for _ in range(12):
        u = rng.uniform(-1, 1, 3)
        U = np.tile(u, (60, 1))
        Y = np.zeros((60, 2))
        x = np.zeros(2)
        for k in range(60):
            Y[k] = x
            x = A @ x + B @ u
        Ys.append(Y)
        Us.append(U)
    with pytest.warns(ConditioningWarning, match="QR path"):
        est = EDMD(delays=1).fit(Ys[:9], Us[:9])
    assert est.fit_info_["solver_used"] == "qr"
    # 3 duplicated input columns, and y_k = A y_{k-1} + B u_{k-1} exactly (2 more)
    assert est.fit_info_["rank"] == est.fit_info_["n_regressors"] - 5
    assert est.score(Ys[9:], Us[9:]) < 1e-9


def test_simulation_layout_inputs_one_shorter_give_the_same_fit():
    """(T+1) outputs from T inputs, as a simulation returns them, fit like aligned inputs."""
    rng = np.random.default_rng(7)
    A = np.array([[0.9, 0.1], [0.0, 0.8]])
    Bm = np.array([[0.0], [0.5]])
    Ys, Us = [], []
    for _ in range(3):
        U = rng.uniform(-1, 1, (40, 1))
        y = np.zeros((41, 2))
        for k in range(40):
            y[k + 1] = A @ y[k] + Bm @ U[k]
        Ys.append(y)
        Us.append(U)
    short = EDMD(delays=0, structured=False).fit(Ys, Us)
    padded = EDMD(delays=0, structured=False).fit(Ys, [np.vstack([u, u[-1:]]) for u in Us])
    np.testing.assert_array_equal(short.A_, padded.A_)
    np.testing.assert_array_equal(short.B_, padded.B_)
    with pytest.raises(ValueError, match=r"U\[0\]: expected 40 rows .* or 41 .* got 35"):
        EDMD(delays=0).fit(Ys, [u[:-5] for u in Us])


def _arm_set(scale, U, threads=2):
    import softkoop.rod as rod

    res = rod.simulate_batch(rod.soft_arm(torque_scale=scale), U, threads=threads, progress=False)
    Y = np.asarray(res.y)
    return [y for y in Y], [np.concatenate([u, u[-1:]]) for u in U]


def test_arm_error_is_the_quadratic_axial_foreshortening():
    """The diagnosis behind benchmarks/results/edmd.md §3 on a small arm data set: with d = 1,
    degree 1 the bending-plane (x, y) prediction is near exact and the error sits in the axial
    (z) coordinates, growing like amplitude^2 (a linear-dynamics / model-order limit would grow
    like amplitude). Same inputs at both torque scales."""
    rng = np.random.default_rng(11)
    blocks = rng.uniform(-1, 1, (10, 7, 10))
    U = np.repeat(blocks, 50, axis=1)[:, :300]  # piecewise, held 0.5 s, 3 s
    errs, z_share = [], []
    for scale in (0.5, 1.0):
        Ys, Us = _arm_set(scale, U)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConditioningWarning)  # the clamped base is constant
            est = EDMD(delays=1).fit(Ys[:8], Us[:8])
        preds = est.predict(Ys[8:], Us[8:])
        E = np.concatenate([(p - y)[2:] for p, y in zip(preds, Ys[8:])]).reshape(-1, 6, 3)
        z_share.append(np.sum(E[..., 2] ** 2) / np.sum(E**2))
        errs.append(est.score(Ys[8:], Us[8:]))
    assert min(z_share) > 0.95, z_share
    assert 3.3 < errs[1] / errs[0] < 4.7, errs  # quadratic: 4; linear: 2


def test_inputs_at_the_output_instants_ignore_their_unused_last_row():
    """T+1 inputs for T+1 outputs: the last row acts after the last output, so no pair uses it,
    and the input scaling must not see it either: the fit equals the T-input layout's."""
    rng = np.random.default_rng(8)
    Ys, Us = [], []
    for _ in range(3):
        U = rng.uniform(-1, 1, (40, 1))
        y = np.zeros((41, 2))
        y[0] = rng.uniform(-1, 1, 2)
        for k in range(40):
            y[k + 1] = np.array([[0.9, 0.1], [0.0, 0.8]]) @ y[k] + np.array([0.0, 0.5]) * U[k]
        Ys.append(y)
        Us.append(U)
    short = EDMD(delays=0).fit(Ys, Us)
    far = EDMD(delays=0).fit(Ys, [np.vstack([u, [[7.0]]]) for u in Us])  # outside the range
    np.testing.assert_array_equal(far.u_scaler_.half_range, short.u_scaler_.half_range)
    np.testing.assert_array_equal(far.A_, short.A_)
    np.testing.assert_array_equal(far.B_, short.B_)
    np.testing.assert_array_equal(far.predict(Ys, Us)[0], short.predict(Ys, Us)[0])
