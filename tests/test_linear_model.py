"""LinearModel: C++ rollouts against numpy loops, lifting, save/load, scalers, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from softkoop.edmd import EDMD
from softkoop.linear_model import AffineScaler, DictionaryLift, LinearModel


def numpy_rollout(A, B, C, z0, U):
    z = z0.copy()
    out = [C @ z]
    for u in U:
        z = A @ z + B @ u
        out.append(C @ z)
    return np.array(out)


@pytest.fixture
def random_model():
    rng = np.random.default_rng(0)
    N, m, p = 9, 3, 4
    A = rng.normal(size=(N, N))
    A *= 0.95 / max(abs(np.linalg.eigvals(A)))
    return LinearModel(A, rng.normal(size=(N, m)), rng.normal(size=(p, N)))


@pytest.mark.parametrize("T", [0, 1, 8, 9, 300, 700])  # short path (<= 8), 256-step blocks
def test_simulate_matches_numpy(random_model, T):
    rng = np.random.default_rng(T)
    z0 = rng.normal(size=random_model.n_state)
    U = rng.uniform(-1, 1, (T, random_model.n_inputs))
    ref = numpy_rollout(random_model.A, random_model.B, random_model.C, z0, U)
    np.testing.assert_allclose(random_model.simulate(z0, U), ref, rtol=1e-12, atol=1e-12)


def test_selection_output_fast_path_matches():
    rng = np.random.default_rng(1)
    N, m, p = 7, 2, 3
    A = 0.3 * rng.normal(size=(N, N))
    B = rng.normal(size=(N, m))
    C = np.zeros((p, N))
    C[[0, 1, 2], [0, 4, 2]] = 1.0
    model = LinearModel(A, B, C)
    z0 = rng.normal(size=N)
    U = rng.normal(size=(50, m))
    np.testing.assert_allclose(model.simulate(z0, U), numpy_rollout(A, B, C, z0, U), rtol=1e-12)
    assert model._core_rollout().output_is_selection


def test_simulate_batch_matches_and_thread_invariant(random_model):
    rng = np.random.default_rng(2)
    Z0 = rng.normal(size=(5, random_model.n_state))
    U = rng.uniform(-1, 1, (5, 40, random_model.n_inputs))
    Y1 = random_model.simulate_batch(Z0, U)
    Y2 = random_model.simulate_batch(Z0, U, threads=2)
    assert Y1.shape == (5, 41, random_model.n_outputs)
    assert np.array_equal(Y1, Y2)
    for b in range(5):
        np.testing.assert_allclose(
            Y1[b],
            numpy_rollout(random_model.A, random_model.B, random_model.C, Z0[b], U[b]),
            rtol=1e-12,
        )


def test_bad_input_messages(random_model):
    with pytest.raises(ValueError, match="z0"):
        random_model.simulate(np.zeros(3), np.zeros((4, 3)))
    with pytest.raises(ValueError, match=r"U: expected shape \(T, 3\)"):
        random_model.simulate(np.zeros(9), np.zeros((4, 2)))
    bad = np.zeros((4, 3))
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match=r"U: contains NaN.*\(2, 1\)"):
        random_model.simulate(np.zeros(9), bad)  # fast path: checked in C++
    with pytest.raises(ValueError, match=r"U: contains NaN.*\(2, 1\)"):
        random_model.simulate(np.zeros(9), bad.tolist())  # converted path: checked in Python
    with pytest.raises(ValueError, match="Z0: contains NaN"):
        random_model.simulate_batch(np.full((1, 9), np.inf), np.zeros((1, 4, 3)))
    with pytest.raises(ValueError, match=r"U: expected shape \(2, T, 3\)"):
        random_model.simulate_batch(np.zeros((2, 9)), np.zeros((3, 4, 3)))
    with pytest.raises(ValueError, match="A: expected a square"):
        LinearModel(np.zeros((3, 4)), np.zeros((3, 1)), np.zeros((1, 3)))
    with pytest.raises(ValueError, match="no lift"):
        random_model.lift_history(np.zeros((1, 4)), np.zeros((0, 3)))


def test_step_is_one_rollout_step_and_checks_input(random_model):
    rng = np.random.default_rng(5)
    z = rng.normal(size=random_model.n_state)
    u = rng.uniform(-1, 1, random_model.n_inputs)
    zn = random_model.step(z, u)
    np.testing.assert_allclose(zn, random_model.A @ z + random_model.B @ u, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(
        random_model.C @ zn, random_model.simulate(z, u[None])[1], rtol=1e-13
    )
    np.testing.assert_array_equal(random_model.step(z.tolist(), u.tolist()), zn)  # converted path
    with pytest.raises(ValueError, match=r"z: expected shape \(9,\)"):
        random_model.step(np.zeros(8), u)
    with pytest.raises(ValueError, match=r"u: expected shape \(3,\)"):
        random_model.step(z, np.zeros((1, 3)))
    with pytest.raises(ValueError, match=r"u: expected shape \(3"):
        random_model.step(z, [0.0, 1.0])
    with pytest.raises(ValueError, match="z: contains NaN"):
        random_model.step(np.full(9, np.nan), u)
    with pytest.raises(ValueError, match="u: contains NaN"):
        random_model.step(z, [0.0, np.inf, 1.0])


def test_simulate_converts_other_dtypes_and_layouts(random_model):
    """Only C-contiguous float64 arrays take the lean path; the rest is converted, same result."""
    rng = np.random.default_rng(6)
    z0 = rng.normal(size=random_model.n_state)
    U = rng.uniform(-1, 1, (12, random_model.n_inputs))
    ref = random_model.simulate(z0, U)
    Uf = np.asfortranarray(U)
    assert not Uf.flags.c_contiguous
    np.testing.assert_array_equal(random_model.simulate(z0, Uf), ref)
    np.testing.assert_array_equal(
        random_model.simulate(z0, U.astype(np.float32).astype(np.float64)),
        random_model.simulate(z0, U.astype(np.float32)),
    )
    np.testing.assert_array_equal(random_model.simulate(list(z0), U.tolist()), ref)
    with pytest.raises(ValueError, match=r"z0: expected shape \(9,\)"):
        random_model.simulate(np.zeros((9, 1)), U)  # lean path, wrong ndim
    with pytest.raises(ValueError, match=r"U: expected shape \(T, 3\)"):
        random_model.simulate(z0, np.zeros(3))


def test_rollout_cache_follows_reassigned_matrices(random_model):
    z0 = np.ones(random_model.n_state)
    U = np.zeros((3, random_model.n_inputs))
    before = random_model.simulate(z0, U)
    random_model.A = random_model.A * 0.5
    after = random_model.simulate(z0, U)
    np.testing.assert_allclose(
        after, numpy_rollout(random_model.A, random_model.B, random_model.C, z0, U), rtol=1e-12
    )
    assert not np.allclose(before, after)


def test_matrices_are_read_only_copies():
    A = np.eye(2) * 0.5
    model = LinearModel(A, np.ones((2, 1)), np.eye(2))
    A[0, 0] = 9.0
    assert model.A[0, 0] == 0.5
    with pytest.raises(ValueError):
        model.A[0, 0] = 1.0


def test_scaler_fit_constant_and_roundtrip():
    x = np.column_stack([np.linspace(-3, 5, 11), np.full(11, 2.0)])
    s = AffineScaler.fit(x)
    np.testing.assert_array_equal(s.constant, [False, True])
    np.testing.assert_allclose(s.transform(x)[:, 0].min(), -1.0)
    np.testing.assert_allclose(s.transform(x)[:, 0].max(), 1.0)
    np.testing.assert_allclose(s.transform(x)[:, 1], 0.0)
    np.testing.assert_allclose(s.inverse_transform(s.transform(x)), x)
    np.testing.assert_allclose(s.transform_delta([4.0, 1.0]), [1.0, 1.0])
    assert AffineScaler.identity(3).size == 3


def _edmd_data(seed=3):
    rng = np.random.default_rng(seed)
    Ys, Us = [], []
    for _ in range(3):
        U = rng.uniform(-2, 3, (150, 2))
        Y = np.zeros((150, 3))
        x = rng.normal(size=3)
        for k in range(150):
            Y[k] = x * 0.1 + 1.0
            x = 0.8 * x + 0.2 * np.sin(x[::-1]) + np.array([U[k, 0], U[k, 1], U[k].sum()]) * 0.3
        Ys.append(Y)
        Us.append(U)
    return Ys, Us


def test_lift_history_matches_dictionary_and_trajectory():
    Ys, Us = _edmd_data()
    est = EDMD(delays=2, degree=2).fit(Ys, Us)
    model = est.model_
    Y, U = Ys[0], Us[0]
    k = 10
    z = model.lift_history(Y[k - 2 : k + 1], U[k - 2 : k])
    Z = model.lift_trajectory(Y, U)  # rows are k = d .. T-1
    np.testing.assert_allclose(z, Z[k - 2], rtol=1e-14)
    ys = est.y_scaler_.transform(Y)
    us = est.u_scaler_.transform(U)
    zeta = np.concatenate([ys[k], ys[k - 1], ys[k - 2], us[k - 1], us[k - 2]])
    np.testing.assert_allclose(z[: zeta.size], zeta, rtol=1e-14)
    # C z recovers y_k (scaled) and predict() starts at the physical y_k
    np.testing.assert_allclose(model.C @ z, ys[k], rtol=1e-14)
    out = model.predict(Y[k - 2 : k + 1], U[k - 2 : k], U[k : k + 5])
    np.testing.assert_allclose(out[0], Y[k], rtol=1e-12)


@pytest.mark.parametrize("rbf", [None, "gaussian"])
def test_save_load_roundtrip(tmp_path, rbf):
    Ys, Us = _edmd_data(4)
    est = EDMD(delays=1, degree=2, rbf=rbf, n_rbf=5, alpha=1e-8).fit(Ys, Us)
    path = tmp_path / "model.npz"
    est.model_.save(path)
    loaded = LinearModel.load(path)
    for name in ("A", "B", "C"):
        assert np.array_equal(getattr(loaded, name), getattr(est.model_, name))
    assert loaded.n_delays == 1
    assert isinstance(loaded.lifter, DictionaryLift)
    assert loaded.lifter.spec()["rbf"] == (rbf or "none")
    np.testing.assert_array_equal(loaded.y_scaler.centre, est.y_scaler_.centre)
    np.testing.assert_array_equal(loaded.u_scaler.half_range, est.u_scaler_.half_range)
    Y, U = Ys[1], Us[1]
    a = est.model_.predict(Y[:2], U[:1], U[1:40])
    b = loaded.predict(Y[:2], U[:1], U[1:40])
    assert np.array_equal(a, b)
    assert loaded.info["identifier"] == "EDMD" and loaded.info["degree"] == 2


def test_save_rejects_plain_callable_lift(tmp_path):
    model = LinearModel(np.eye(2), np.ones((2, 1)), np.eye(2), lift=lambda y, u: y[-1])
    np.testing.assert_allclose(model.lift_history(np.array([[1.0, 2.0]]), np.zeros((0, 1))), [1, 2])
    with pytest.raises(ValueError, match="cannot be stored"):
        model.save(tmp_path / "x.npz")
    LinearModel(np.eye(2), np.ones((2, 1)), np.eye(2)).save(tmp_path / "y.npz")
    assert LinearModel.load(tmp_path / "y.npz").lifter is None
    np.savez(tmp_path / "z.npz", A=np.eye(2))
    with pytest.raises(ValueError, match="not a softkoop LinearModel"):
        LinearModel.load(tmp_path / "z.npz")


def test_linear_model_with_dictionary_lift_pickles_and_predicts_the_same():
    """Models go to Dask workers and user pickles; the C++ members must not block that."""
    import pickle

    from softkoop.linear_model import DictionaryLift, LinearModel

    rng = np.random.default_rng(3)
    lift = DictionaryLift(2, 1, delays=1, degree=2)
    N = lift.n_features
    model = LinearModel(
        0.5 * np.eye(N), rng.standard_normal((N, 1)), np.eye(2, N), lift=lift, n_delays=1
    )
    y_hist, u_hist = rng.standard_normal((2, 2)), rng.standard_normal((1, 1))
    U = rng.standard_normal((5, 1))
    z0 = model.lift_history(y_hist, u_hist)
    before = model.simulate(z0, U)
    clone = pickle.loads(pickle.dumps(model))
    np.testing.assert_array_equal(clone.lift_history(y_hist, u_hist), z0)
    np.testing.assert_array_equal(clone.simulate(z0, U), before)


def test_unstable_rollout_overflow_warns():
    model = LinearModel(np.diag([1e3, 0.5]), np.ones((2, 1)), np.eye(2))
    with pytest.warns(
        RuntimeWarning, match="overflowed to inf/NaN within 400 steps .*unstable model"
    ):
        with np.errstate(all="ignore"):
            Y = model.simulate(np.ones(2), np.zeros((400, 1)))
    assert not np.isfinite(Y[-1]).all()
    with pytest.warns(RuntimeWarning, match="batch entry 1 overflowed"):
        model.simulate_batch(np.array([[0.0, 1.0], [1.0, 1.0]]), np.zeros((2, 400, 1)))
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a finite rollout of the same model stays silent
        assert np.isfinite(model.simulate(np.ones(2), np.zeros((50, 1)))).all()
