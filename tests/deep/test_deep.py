"""DeepKoopman: gradients, training loop, checkpoints, export and bad input (C++ core)."""

import _thread
import pickle
import threading

import numpy as np
import pytest

from softkoop.deep import DeepKoopman, TrainingDiverged
from softkoop.linear_model import LinearModel


from helpers import deep as _helpers  # noqa: E402  (shared builders)

duffing, small = _helpers.duffing, _helpers.small
central_difference = _helpers.central_difference


@pytest.mark.parametrize(
    "activation,S,lambdas,wd",
    [
        ("tanh", 1, (3.0, 0.4), 0.0),
        ("elu", 3, (3.0, 0.4), 1e-2),
        ("identity", 2, (0.0, 0.0), 0.0),
        ("elu", 1, (0.0, 1.0), 0.0),
        ("tanh", 2, (1.0, 0.0), 1e-3),
        ("relu", 1, (3.0, 0.4), 0.0),
    ],
)
def test_gradients_match_central_differences(activation, S, lambdas, wd):
    # Every entry of every block (layers, K, B) for each activation; the lambda choices isolate
    # L1 alone, L1 + L3 and L1 + L2. ReLU kinks are avoided by the random data (prob. 0).
    Y, U = duffing(3, 10, seed=0)
    model = small(
        activation=activation,
        n_steps=S,
        lambda1=lambdas[0],
        lambda2=lambdas[1],
        weight_decay=wd,
        encoder=[5, 4],
        decoder=[4, 5],
    ).build(2, 1)
    _, grads = model.loss_and_grad(Y, U)
    for name, g in grads.items():
        for idx in np.ndindex(g.shape):
            fd = central_difference(model, Y, U, name, idx)
            assert abs(fd - g[idx]) <= 1e-6 * max(abs(fd), 1e-3), (name, idx, fd, g[idx])


def test_float32_network_agrees_with_float64():
    Y, U = duffing(3, 20, seed=1)
    m64 = small().build(2, 1)
    m32 = small(dtype="float32").build(2, 1)
    m32.set_weights(m64.get_weights())
    l64, g64 = m64.loss_and_grad(Y, U)
    l32, g32 = m32.loss_and_grad(Y, U)
    assert abs(l32["loss"] - l64["loss"]) <= 1e-5 * abs(l64["loss"])
    for k in g64:
        np.testing.assert_allclose(
            g32[k], g64[k], rtol=2e-3, atol=2e-5 * np.abs(g64[k]).max(), err_msg=k
        )


def test_threads_give_same_loss_and_gradient():
    Y, U = duffing(4, 30, seed=2)
    a = small(threads=1).build(2, 1)
    b = small(threads=2).build(2, 1)
    assert b._net.threads == 2
    la, ga = a.loss_and_grad(Y, U)
    lb, gb = b.loss_and_grad(Y, U)
    assert abs(la["loss"] - lb["loss"]) <= 1e-13 * la["loss"]
    for k in ga:
        np.testing.assert_allclose(ga[k], gb[k], rtol=1e-11, atol=1e-14)


def test_training_learns_forced_duffing_better_than_dmd():
    Y, U = duffing(40, 60, seed=3)
    Yv, Uv = duffing(10, 60, seed=4)
    # Rollouts over the trained horizon S = 10 (the double-well Duffing separates trajectories
    # quickly; longer horizons need longer training than a CI test affords).
    model = DeepKoopman([32, 32, 12], [12, 32, 32], n_steps=10, activation="elu", lr=3e-3, seed=0)
    model.fit(Y, U, epochs=60, batch_size=64, validation=(Yv, Uv))
    h = model.history_
    assert len(h) == 60 and h[-1]["val_loss"] < 0.05 * h[0]["val_loss"]
    pred = model.simulate(Yv[:, 0], Uv)
    rmse_deep = np.sqrt(np.mean((pred[:, :11] - Yv[:, :11]) ** 2))
    # Linear DMD with control on the same (unscaled) data, least squares y+ = A y + B u + c.
    X = np.concatenate(
        [Y[:, :-1].reshape(-1, 2), U.reshape(-1, 1), np.ones((Y.shape[0] * 60, 1))], axis=1
    )
    G, *_ = np.linalg.lstsq(X, Y[:, 1:].reshape(-1, 2), rcond=None)
    y = Yv[:, 0]
    dmd = [y]
    for k in range(10):
        y = np.concatenate([y, Uv[:, k], np.ones((len(y), 1))], axis=1) @ G
        dmd.append(y)
    rmse_dmd = np.sqrt(np.mean((np.stack(dmd, axis=1) - Yv[:, :11]) ** 2))
    assert rmse_deep < 0.5 * rmse_dmd, (rmse_deep, rmse_dmd)
    # The linear output map sees the same rollout through C_; its error is reported, not hidden.
    lin = model.simulate(Yv[:, 0], Uv, output="linear")
    assert np.all(np.isfinite(lin))


def test_checkpoint_resume_reproduces_an_uninterrupted_run(tmp_path):
    Y, U = duffing(6, 30, seed=5)
    full = small(seed=3).fit(Y, U, epochs=4, batch_size=16)
    ck = tmp_path / "ck.npz"
    part = small(seed=3).fit(Y, U, epochs=2, batch_size=16, checkpoint=ck)
    assert part.epochs_done == 2
    resumed = small(seed=3).fit(Y, U, epochs=4, batch_size=16, resume=ck)
    assert resumed.epochs_done == 4 and len(resumed.history_) == 4
    for k, v in full.get_weights().items():
        np.testing.assert_array_equal(resumed.get_weights()[k], v, err_msg=k)
    ma, va, sa = full._net.get_adam()
    mb, vb, sb = resumed._net.get_adam()
    assert sa == sb == 4 * int(np.ceil(6 * 29 / 16))  # 29 windows per trajectory with S = 2
    np.testing.assert_array_equal(ma, mb)
    np.testing.assert_array_equal(va, vb)


def test_checkpoint_every_k_epochs_and_load(tmp_path):
    Y, U = duffing(4, 20, seed=6)
    ck = tmp_path / "m.npz"
    seen = []

    def cb(entry):
        seen.append((entry["epoch"], DeepKoopman.load(ck).epochs_done if ck.exists() else 0))

    small().fit(Y, U, epochs=5, batch_size=32, checkpoint=ck, checkpoint_every=2, callback=cb)
    assert seen == [(1, 0), (2, 2), (3, 2), (4, 4), (5, 4)]
    loaded = DeepKoopman.load(ck)
    assert loaded.epochs_done == 5
    fresh = small().fit(Y, U, epochs=5, batch_size=32)
    for k, v in fresh.get_weights().items():
        np.testing.assert_array_equal(loaded.get_weights()[k], v, err_msg=k)
    np.testing.assert_array_equal(loaded.C_, fresh.C_)
    # Same weights; the rollout's matrix-vector products may take an alignment-dependent
    # vector/scalar split in Eigen, hence rounding-level (not bitwise) agreement here.
    np.testing.assert_allclose(
        loaded.simulate(Y[0, 0], U[0]), fresh.simulate(Y[0, 0], U[0]), rtol=1e-13, atol=1e-15
    )


def test_to_linear_model_is_consistent_and_picklable():
    Y, U = duffing(10, 40, seed=7)
    model = small().fit(Y, U, epochs=3, batch_size=32)
    lm = model.to_linear_model()
    assert isinstance(lm, LinearModel) and lm.n_delays == 0
    assert lm.A.shape == (6, 6) and lm.B.shape == (6, 1) and lm.C.shape == (2, 6)
    z0 = lm.lift_history(Y[0, :1], np.zeros((0, 1)))
    np.testing.assert_allclose(z0, model.encode(Y[0, 0]), rtol=1e-14)
    ys = lm.simulate(z0, lm.u_scaler.transform(U[0]))
    np.testing.assert_allclose(
        lm.y_scaler.inverse_transform(ys),
        model.simulate(Y[0, 0], U[0], output="linear"),
        rtol=1e-10,
        atol=1e-12,
    )
    lm2 = pickle.loads(pickle.dumps(lm))
    np.testing.assert_array_equal(lm2.lifter.theta, lm.lifter.theta)
    # Same weights; a one-column product takes Eigen's matrix-vector path, whose vector/scalar
    # split depends on buffer alignment, hence rounding-level (not bitwise) agreement.
    np.testing.assert_allclose(
        lm2.lift_history(Y[0, :1], np.zeros((0, 1))), z0, rtol=1e-14, atol=1e-16
    )


def test_weights_round_trip_and_shape_errors():
    m = small().build(2, 1)
    w = m.get_weights()
    assert w["encoder.0.weight"].shape == (8, 2) and w["decoder.1.bias"].shape == (2,)
    w2 = {k: v + 0.5 for k, v in w.items()}
    m.set_weights(w2)
    for k, v in m.get_weights().items():
        np.testing.assert_array_equal(v, w2[k])
    bad = dict(w2)
    bad["K"] = np.zeros((5, 5))
    with pytest.raises(ValueError, match="K"):
        m.set_weights(bad)
    del bad["K"]
    with pytest.raises(ValueError, match="missing 'K'"):
        m.set_weights(bad)


def test_bad_input_raises_value_error():
    Y, U = duffing(2, 10, seed=8)
    with pytest.raises(ValueError, match="decoder"):
        DeepKoopman([8, 6], [5, 8])
    with pytest.raises(ValueError, match="encoder"):
        DeepKoopman([], [5, 8])
    m = small()
    with pytest.raises(ValueError, match="no trajectories"):
        m.fit(np.zeros((0, 11, 2)), np.zeros((0, 10, 1)), epochs=1)
    with pytest.raises(ValueError, match="Y"):
        m.fit([], [], epochs=1)
    Yn = Y.copy()
    Yn[1, 3, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        m.fit(Yn, U, epochs=1)
    with pytest.raises(ValueError, match="channels"):
        m.fit([Y[0], Y[1][:, :1]], [U[0], U[1]], epochs=1)
    with pytest.raises(ValueError, match=r"U\[0\]: expected 10 rows .* or 11 .* got 5"):
        m.fit(Y, U[:, :5], epochs=1)
    with pytest.raises(ValueError, match="steps"):
        small(n_steps=20).fit(Y, U, epochs=1)
    m.fit(Y, U, epochs=1)
    with pytest.raises(ValueError, match="output channels"):
        m.fit(Y, U, epochs=1, validation=(Y[:, :, :1], U))
    with pytest.raises(ValueError, match="y0"):
        m.simulate(np.zeros(3), U[0])
    with pytest.raises(ValueError, match="activation"):
        DeepKoopman(activation="sigmoid")
    with pytest.raises(ValueError, match="float64"):
        DeepKoopman(dtype="float16")


def test_non_finite_loss_stops_with_epoch_and_batch_and_keeps_checkpoint(tmp_path):
    Y, U = duffing(6, 30, seed=9)
    ck = tmp_path / "good.npz"
    m = small(activation="identity", lr=1e-3).fit(Y, U, epochs=2, batch_size=16, checkpoint=ck)
    good = m.get_weights()
    m.config["lr"] = 1e150  # weights ~1e150 after one step: the products overflow
    with pytest.raises(TrainingDiverged, match="epoch 3, batch") as info:
        m.fit(Y, U, epochs=6, batch_size=16, resume=ck, checkpoint=ck)
    assert info.value.epoch == 3 and info.value.batch >= 1
    for k, v in m.get_weights().items():  # restored to the last good epoch
        np.testing.assert_array_equal(v, good[k], err_msg=k)
    assert m.epochs_done == 2
    kept = DeepKoopman.load(ck)
    assert kept.epochs_done == 2
    for k, v in kept.get_weights().items():
        np.testing.assert_array_equal(v, good[k], err_msg=k)


def test_ctrl_c_stops_cleanly_at_last_complete_epoch():
    Y, U = duffing(60, 100, seed=10)
    m = DeepKoopman([64, 64, 16], [16, 64, 64], n_steps=3)
    ticker = {"n": 0}

    def cb(entry):
        ticker["n"] += 1
        if ticker["n"] == 1:  # raise SIGINT in the main thread while the C++ loop runs
            threading.Timer(0.05, _thread.interrupt_main).start()

    with pytest.raises(KeyboardInterrupt):
        m.fit(Y, U, epochs=1000, batch_size=128, callback=cb)
    assert 1 <= m.epochs_done < 1000
    assert len(m.history_) == m.epochs_done
    assert all(np.all(np.isfinite(v)) for v in m.get_weights().values())


def test_callback_and_patience_stop_early():
    Y, U = duffing(4, 20, seed=11)
    m = small().fit(Y, U, epochs=50, batch_size=32, callback=lambda e: e["epoch"] < 3)
    assert m.epochs_done == 3
    Yv, Uv = duffing(2, 20, seed=12)
    m = small(lr=0.3).fit(Y, U, epochs=200, batch_size=32, validation=(Yv, Uv), patience=3)
    best = min(h["val_loss"] for h in m.history_)
    assert m.epochs_done < 200
    v = m._net.evaluate(m._windows(Yv, Uv, name="Y_val"))
    assert abs((v["loss"] - v["regularization"]) - best) <= 1e-12 * best


def test_progress_bar_and_predict():
    Y, U = duffing(3, 20, seed=13)
    m = small().fit(Y, U, epochs=2, batch_size=32, progress=True)
    one = m.predict(Y[0, :-1], U[0])
    roll = m.simulate(Y[0, :-1], U[0][:, None, :])[:, 1]
    np.testing.assert_allclose(one, roll, rtol=1e-14)


def test_delays_recover_velocity_from_positions_and_export_a_delay_lift():
    # Output x only: x_k alone does not determine x_{k+1}; [x_k, x_{k-1}] does (nearly).
    Y, U = duffing(40, 60, seed=14)
    Yv, Uv = duffing(10, 60, seed=15)
    Y, Yv = Y[:, :, :1], Yv[:, :, :1]
    errs = {}
    for d in (0, 1):
        m = DeepKoopman([24, 24, 8], [8, 24, 24], n_steps=5, n_delays=d, lr=3e-3, seed=0)
        m.fit(Y, U, epochs=30, batch_size=64)
        h0 = Yv[:, : d + 1] if d else Yv[:, 0]
        pred = m.simulate(h0, Uv[:, d : d + 10])
        errs[d] = np.sqrt(np.mean((pred - Yv[:, d : d + 11]) ** 2))
    assert errs[1] < 0.5 * errs[0], errs
    lm = m.to_linear_model()
    assert lm.n_delays == 1
    z0 = lm.lift_history(Yv[0, :2], Uv[0, :1])
    np.testing.assert_allclose(z0, m.encode(np.concatenate([Yv[0, 1], Yv[0, 0]])), rtol=1e-14)
    ys = lm.y_scaler.inverse_transform(lm.simulate(z0, lm.u_scaler.transform(Uv[0, 1:11])))
    np.testing.assert_allclose(
        ys, m.simulate(Yv[0, :2], Uv[0, 1:11], output="linear"), rtol=1e-10, atol=1e-12
    )
    with pytest.raises(ValueError, match="history rows"):
        m.simulate(Yv[0, :3], Uv[0, :5])
