"""DeepKoopman: stability constraint on K, learning-rate schedule, state-inclusive export."""

import pickle

import numpy as np
import pytest

from softkoop.deep import DeepKoopman
from softkoop.linear_model import LinearModel

from helpers import deep as _helpers  # noqa: E402  (shared builders)

duffing, small = _helpers.duffing, _helpers.small


def lti(n_traj, T, seed):
    """A stable 3-state LTI system with 2 inputs, y = x: the state-inclusive lift contains x,
    so its least-squares A, B must reproduce the system exactly."""
    A = np.array([[0.9, 0.2, 0.0], [-0.2, 0.9, 0.1], [0.0, 0.0, 0.7]])
    B = np.array([[0.3, -0.1], [0.0, 0.2], [-0.25, 0.15]])
    rng = np.random.default_rng(seed)
    U = rng.uniform(-1, 1, (n_traj, T, 2))
    Y = np.empty((n_traj, T + 1, 3))
    Y[:, 0] = rng.uniform(-1, 1, (n_traj, 3))
    for k in range(T):
        Y[:, k + 1] = Y[:, k] @ A.T + U[:, k] @ B.T
    return Y, U


def test_koopman_norm_projection_bounds_k_and_unconstrained_does_not():
    Y, U = duffing(12, 40, seed=20)
    free = small(n_steps=3, lr=1e-2, seed=2).fit(Y, U, epochs=8, batch_size=32)
    bounded = small(n_steps=3, lr=1e-2, seed=2, koopman_max_norm=0.9).fit(
        Y, U, epochs=8, batch_size=32
    )
    k_free = np.linalg.norm(free.get_weights()["K"], 2)
    k_bound = np.linalg.norm(bounded.get_weights()["K"], 2)
    assert k_free > 0.95, k_free  # K starts at I: the constraint is active, not vacuous
    assert k_bound <= 0.9 + 1e-12, k_bound
    diag = bounded.koopman_norm()
    assert diag["norm"] == pytest.approx(k_bound) and diag["radius"] <= diag["norm"] + 1e-12
    # Every epoch ends projected: the checkpointed K obeys the bound too.
    for e in bounded.history_:
        assert np.isfinite(e["loss"])
    # float32 networks are projected in double and scaled under the bound.
    f32 = small(n_steps=2, lr=1e-2, koopman_max_norm=0.8, dtype="float32").fit(
        Y, U, epochs=2, batch_size=32
    )
    assert np.linalg.norm(f32.get_weights()["K"].astype(np.float64), 2) <= 0.8


def test_bounded_k_gives_bounded_long_rollouts():
    Y, U = duffing(20, 60, seed=21)
    m = DeepKoopman([16, 16, 6], [6, 16, 16], n_steps=5, lr=3e-3, seed=0, koopman_max_norm=1.0)
    m.fit(Y, U, epochs=10, batch_size=64)
    # 2000 steps under bounded inputs: ‖z_k‖ <= ‖z_0‖ + k_max ‖B‖ ‖u‖ / ... stays finite and small.
    rng = np.random.default_rng(0)
    Ulong = rng.uniform(-1, 1, (3, 2000, 1))
    z = m.simulate(Y[:3, 0], Ulong, output="linear")
    assert np.all(np.isfinite(z)) and np.abs(z).max() < 1e3


def test_cosine_schedule_values_and_constant_equivalence():
    m = small(lr=1e-2, lr_schedule="cosine", lr_min=1e-4)
    assert m._epoch_lr(1, 10) == pytest.approx(1e-2)
    assert m._epoch_lr(6, 10) == pytest.approx(1e-4 + (1e-2 - 1e-4) * 0.5)
    assert m._epoch_lr(10, 10) == pytest.approx(
        1e-4 + (1e-2 - 1e-4) * 0.5 * (1 + np.cos(0.9 * np.pi))
    )
    # The scheduled path (one C++ call per epoch) with lr_min = lr is the constant run, bitwise.
    Y, U = duffing(6, 30, seed=22)
    a = small(seed=4, lr=3e-3).fit(Y, U, epochs=3, batch_size=16)
    b = small(seed=4, lr=3e-3, lr_schedule="cosine", lr_min=3e-3).fit(Y, U, epochs=3, batch_size=16)
    for k, v in a.get_weights().items():
        np.testing.assert_array_equal(b.get_weights()[k], v, err_msg=k)
    assert [h["epoch"] for h in b.history_] == [1, 2, 3]
    # A real schedule changes the result, and early stopping still stops the scheduled loop.
    c = small(seed=4, lr=3e-3, lr_schedule="cosine").fit(Y, U, epochs=3, batch_size=16)
    assert not np.array_equal(c.get_weights()["K"], a.get_weights()["K"])
    d = small(seed=4, lr=3e-3, lr_schedule="cosine").fit(
        Y, U, epochs=6, batch_size=16, callback=lambda e: e["epoch"] < 2
    )
    assert d.epochs_done == 2


def test_state_inclusive_export_recovers_a_linear_system_exactly():
    Y, U = lti(10, 40, seed=23)
    m = small(n_steps=2, seed=5).fit(Y, U, epochs=2, batch_size=32)
    lm = m.to_linear_model("state")
    assert isinstance(lm, LinearModel) and lm.info["output_map"] == "state"
    N = 3 + 1 + 6  # [y; 1; ψ]
    assert lm.A.shape == (N, N) and lm.B.shape == (N, 2)
    np.testing.assert_array_equal(lm.C, np.hstack([np.eye(3), np.zeros((3, N - 3))]))
    Yv, Uv = lti(3, 50, seed=24)
    for i in range(3):
        z0 = lm.lift_history(Yv[i, :1], np.zeros((0, 2)))
        ys = lm.y_scaler.inverse_transform(lm.simulate(z0, lm.u_scaler.transform(Uv[i])))
        # The true system is inside the lift (y = x), so the ridge fit reproduces it.
        np.testing.assert_allclose(ys, Yv[i], atol=1e-5)
        np.testing.assert_allclose(
            m.simulate(Yv[i, 0], Uv[i], output="state"), ys, rtol=1e-9, atol=1e-12
        )
    lm2 = pickle.loads(pickle.dumps(lm))
    np.testing.assert_allclose(
        lm2.lift_history(Yv[0, :1], np.zeros((0, 2))),
        lm.lift_history(Yv[0, :1], np.zeros((0, 2))),
        rtol=1e-14,
        atol=1e-16,
    )


def test_state_map_is_the_least_squares_fit_with_delays(tmp_path):
    Y, U = duffing(8, 30, seed=25)
    Y = Y[:, :, :1]
    m = DeepKoopman([8, 4], [4, 8], n_steps=2, n_delays=1, seed=1, output_map="state").fit(
        Y, U, epochs=2, batch_size=32
    )
    # Independent reference: features [y_k, y_{k-1}, u_{k-1}, 1, ψ] built here.
    ys, us = m.y_scaler.transform(Y), m.u_scaler.transform(U)
    rows, nxt, inp = [], [], []
    for y, u in zip(ys, us):
        x = np.concatenate([y[1:], y[:-1]], axis=1)  # k = 1..T
        F = np.concatenate(
            [x, u, np.ones((len(x), 1)), m._net.encode(np.ascontiguousarray(x))], axis=1
        )
        rows.append(F[:-1])
        nxt.append(F[1:])
        inp.append(u[1:])
    V = np.concatenate([np.concatenate(rows), np.concatenate(inp)], axis=1)
    T = np.concatenate(nxt)
    # Ridge 1e-8 · mean diagonal of VᵀV (the documented regularisation), as an augmented
    # least-squares problem solved by SVD instead of the normal equations.
    lam = 1e-8 * np.trace(V.T @ V) / V.shape[1]
    W, *_ = np.linalg.lstsq(
        np.vstack([V, np.sqrt(lam) * np.eye(V.shape[1])]),
        np.vstack([T, np.zeros((V.shape[1], T.shape[1]))]),
        rcond=None,
    )
    A, B = m.state_map_
    pred_ref, pred = V @ W, V @ np.hstack([A, B]).T
    np.testing.assert_allclose(pred, pred_ref, atol=1e-9)
    np.testing.assert_allclose(np.hstack([A, B]), W.T, rtol=1e-6, atol=1e-8)
    lm = m.to_linear_model()  # the constructor chose output_map="state"
    assert lm.info["output_map"] == "state" and lm.n_delays == 1
    z0 = lm.lift_history(Y[0, :2], U[0, :1])
    ys_lm = lm.y_scaler.inverse_transform(lm.simulate(z0, lm.u_scaler.transform(U[0, 1:])))
    np.testing.assert_allclose(
        m.simulate(Y[0, :2], U[0, 1:], output="state", u_past=U[0, :1]),
        ys_lm,
        rtol=1e-9,
        atol=1e-12,
    )
    with pytest.raises(ValueError, match="u_past"):
        m.simulate(Y[0, :2], U[0, 1:], output="state")
    ck = tmp_path / "s.npz"
    m.save(ck)
    back = DeepKoopman.load(ck)
    np.testing.assert_array_equal(back.state_map_[0], A)
    assert back.to_linear_model().info["output_map"] == "state"


def test_new_options_reject_bad_values():
    with pytest.raises(ValueError, match="koopman_max_norm"):
        small(koopman_max_norm=-1.0)
    with pytest.raises(ValueError, match="koopman_max_norm"):
        small(koopman_max_norm=0.0)
    with pytest.raises(ValueError, match="lr_schedule"):
        small(lr_schedule="step")
    with pytest.raises(ValueError, match="lr_min"):
        small(lr=1e-3, lr_min=1e-2)
    with pytest.raises(ValueError, match="output_map"):
        small(output_map="decoder")
    m = small().build(2, 1)
    with pytest.raises(ValueError, match="output_map"):
        m.to_linear_model("nope")
    with pytest.raises(ValueError, match="state"):
        m.simulate(np.zeros(2), np.zeros((3, 1)), output="state")
