"""Bilinear EDMD and BilinearModel: exact recovery, linearisation, solvers, bad input, persistence."""

from __future__ import annotations

import io
import pickle
import warnings

import numpy as np
import pytest

from softkoop.bilinear import BilinearEDMD, BilinearModel
from softkoop.edmd import ConditioningWarning
from softkoop.model_protocol import KoopmanModel, check_model


def _bilinear_data(n_traj=6, T=120, seed=0):
    """Trajectories of a stable bilinear system y+ = A y + B u + Σ u_j H_j y (physical units)."""
    rng = np.random.default_rng(0)  # one system; ``seed`` draws the trajectories
    p, m = 3, 2
    A = rng.normal(size=(p, p))
    A *= 0.8 / max(abs(np.linalg.eigvals(A)))
    B = rng.normal(size=(p, m))
    H = 0.1 * rng.normal(size=(m, p, p))
    rng = np.random.default_rng([1, seed])
    Ys, Us = [], []
    for _ in range(n_traj):
        U = rng.uniform(-1, 1, (T, m)) * [2.0, 0.5] + [0.3, -0.1]
        y = [rng.normal(size=p)]
        for u in U[:-1]:
            y.append(A @ y[-1] + B @ u + np.einsum("j,jab,b->a", u, H, y[-1]))
        Ys.append(np.array(y) * [1.0, 10.0, 0.1] + [0.0, 1.0, -2.0])  # scaled channels
        Us.append(U)
    return Ys, Us


def _rollout_error(est, Ys, Us):
    worst = 0.0
    for y, u in zip(Ys, Us):
        pred = est.predict(y, u)
        worst = max(worst, float(np.abs(pred - y).max() / np.abs(y).max()))
    return worst


@pytest.mark.parametrize("solver", ["cholesky", "qr"])
def test_recovers_a_bilinear_system_exactly(solver):
    Ys, Us = _bilinear_data()
    est = BilinearEDMD(delays=0, solver=solver).fit(Ys, Us)
    assert est.fit_info_["solver_used"] == solver
    Yt, Ut = _bilinear_data(n_traj=2, seed=1)
    assert _rollout_error(est, Yt, Ut) < 1e-9
    # a linear EDMD cannot: the check above could fail
    from softkoop.edmd import EDMD

    assert _rollout_error(EDMD(delays=0).fit(Ys, Us), Yt, Ut) > 1e-3


def test_structured_rows_are_exact_with_delays():
    Ys, Us = _bilinear_data()
    est = BilinearEDMD(delays=2).fit(Ys, Us)
    mdl = est.model_
    p, m, N = 3, 2, mdl.n_state
    # delay shifts, u_k, the constant: exact rows, no bilinear terms
    np.testing.assert_array_equal(mdl.A[p : 2 * p, :p], np.eye(p))
    np.testing.assert_array_equal(mdl.B[3 * p : 3 * p + m], np.eye(m))
    assert mdl.A[N - 1, N - 1] == 1.0 and not mdl.A[N - 1, : N - 1].any()
    assert not mdl.H[:, p:].any()
    assert not mdl.H[:, :, N - 1].any()  # u ⊗ 1 duplicates B: excluded
    Yt, Ut = _bilinear_data(n_traj=2, seed=1)
    assert _rollout_error(est, Yt, Ut) < 1e-8


def test_linearize_is_the_jacobian_and_exact_on_the_trajectory():
    Ys, Us = _bilinear_data()
    mdl = BilinearEDMD(delays=1).fit(Ys, Us).model_
    assert isinstance(mdl, KoopmanModel)
    check_model(mdl)
    rng = np.random.default_rng(3)
    T = 6
    U = rng.uniform(-1, 1, (T, mdl.n_inputs))
    Z = [mdl.lift(Ys[0][:2], Us[0][:1])]
    for u in U:
        Z.append(mdl.step(Z[-1], u))
    Z = np.array(Z)
    lin = mdl.linearize(Z, U)
    h = 1e-6
    for k in range(T):
        np.testing.assert_allclose(
            lin.A[k] @ Z[k] + lin.B[k] @ U[k] + lin.c[k], Z[k + 1], rtol=1e-12, atol=1e-12
        )
        fdA = np.column_stack(
            [
                (mdl.step(Z[k] + h * e, U[k]) - mdl.step(Z[k] - h * e, U[k])) / (2 * h)
                for e in np.eye(mdl.n_state)
            ]
        )
        fdB = np.column_stack(
            [
                (mdl.step(Z[k], U[k] + h * e) - mdl.step(Z[k], U[k] - h * e)) / (2 * h)
                for e in np.eye(mdl.n_inputs)
            ]
        )
        np.testing.assert_allclose(lin.A[k], fdA, atol=1e-7)
        np.testing.assert_allclose(lin.B[k], fdB, atol=1e-7)
    Y = mdl.simulate(Z[0], U)
    np.testing.assert_allclose(np.einsum("tpn,tn->tp", lin.C, Z) + lin.y0, Y, atol=1e-12)
    # batch rollouts agree with single ones
    Yb = mdl.simulate_batch(np.stack([Z[0], Z[1]]), np.stack([U, U]))
    np.testing.assert_allclose(Yb[0], Y, rtol=1e-13, atol=1e-13)


def test_bad_input():
    Ys, Us = _bilinear_data(n_traj=1, T=20)
    with pytest.warns(ConditioningWarning, match="under-determined.*QR"):
        est = BilinearEDMD(delays=1).fit(Ys, Us)
    assert est.fit_info_["solver_used"] == "qr"
    Ys, Us = _bilinear_data(n_traj=2)
    Ys[1] = Ys[1].copy()
    Ys[1][5, 1] = np.nan
    with pytest.raises(ValueError, match=r"Y\[1\].*NaN"):
        BilinearEDMD().fit(Ys, Us)
    Us[0] = Us[0].copy()
    Us[0][3, 0] = np.inf
    with pytest.raises(ValueError, match=r"U\[0\].*NaN or inf"):
        BilinearEDMD().fit(Ys[:1], Us[:1])
    mdl = BilinearEDMD(delays=0).fit(*_bilinear_data()).model_
    with pytest.raises(ValueError, match="z_traj: expected 4 rows"):
        mdl.linearize(np.zeros((5, mdl.n_state)), np.zeros((3, mdl.n_inputs)))
    with pytest.raises(ValueError, match="H: expected shape"):
        BilinearModel(np.eye(2), np.ones((2, 1)), np.zeros((2, 2, 2)), np.eye(2))
    with pytest.raises(ValueError, match="solver"):
        BilinearEDMD(solver="lu")


@pytest.mark.filterwarnings("ignore::softkoop.edmd.ConditioningWarning")  # degree 2: rank deficient
def test_save_load_and_pickle_round_trip(tmp_path):
    est = BilinearEDMD(delays=1, degree=2).fit(*_bilinear_data())
    mdl = est.model_
    Yt, Ut = _bilinear_data(n_traj=1, seed=2)
    ref = mdl.predict(Yt[0][:2], Ut[0][:1], Ut[0][1:40])
    mdl.save(tmp_path / "b.npz")
    for other in (
        BilinearModel.load(tmp_path / "b.npz"),
        pickle.loads(pickle.dumps(mdl)),
        BilinearModel.load(io.BytesIO(mdl.to_bytes())),
    ):
        np.testing.assert_array_equal(other.predict(Yt[0][:2], Ut[0][:1], Ut[0][1:40]), ref)
    with pytest.raises(ValueError, match="not a softkoop BilinearModel"):
        from softkoop.linear_model import LinearModel

        LinearModel(np.eye(2), np.ones((2, 1)), np.eye(2)).save(tmp_path / "l.npz")
        BilinearModel.load(tmp_path / "l.npz")


def test_tikhonov_shrinks_the_coefficients():
    Ys, Us = _bilinear_data()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a = BilinearEDMD(delays=0).fit(Ys, Us).model_
        b = BilinearEDMD(delays=0, alpha=10.0).fit(Ys, Us).model_
    assert np.linalg.norm(b.H) < np.linalg.norm(a.H)


def test_cpp_rollout_matches_numpy_and_detects_divergence():
    import softkoop

    rng = np.random.default_rng(7)
    N, m, p = 9, 3, 4
    A = 0.5 * rng.normal(size=(N, N)) / np.sqrt(N)
    B, H, C = rng.normal(size=(N, m)), 0.1 * rng.normal(size=(m, N, N)), rng.normal(size=(p, N))
    mdl = BilinearModel(A, B, H, C)
    z0, U = rng.normal(size=N), rng.uniform(-1, 1, (50, m))
    z, ref = z0.copy(), [C @ z0]
    for u in U:
        z = A @ z + B @ u + sum(u[j] * H[j] @ z for j in range(m))
        ref.append(C @ z)
    np.testing.assert_allclose(mdl.simulate(z0, U), np.array(ref), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(mdl.simulate_states(z0[None], U[None])[0, -1], z, rtol=1e-12)
    Yb = mdl.simulate_batch(np.stack([z0, -z0]), np.stack([U, U]), threads=2)
    np.testing.assert_array_equal(Yb[0], mdl.simulate(z0, U))
    big = BilinearModel(3.0 * np.eye(N), B, H, C)
    with pytest.raises(softkoop.SimulationDiverged, match="bilinear rollout diverged"):
        big.simulate(z0, np.zeros((1000, m)))
