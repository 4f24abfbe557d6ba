"""State-inclusive DeepKoopman (z = [ζ; φ(ζ)], Koopman bias, ŷ = z[:p] + r(φ)) and its EDMD
warm start: losses and gradients against an independent PyTorch implementation and central
differences, the warm start against softkoop.EDMD, the exact linear export, best-epoch
selection by validation rollout RMSE, persistence and bad input."""

import pickle

import numpy as np
import pytest

from softkoop.deep import DeepKoopman
from softkoop.edmd import EDMD

from helpers import deep as _helpers  # noqa: E402  (shared builders)

duffing = _helpers.duffing


def zeta_windows(Y, U, d, S):
    """Windows of ζ_k = [y_k..y_{k-d}, u_{k-1}..u_{k-d}] (k = d..T) written out independently
    of softkoop: X[j] (n, p(d+1) + m d), Us[j] (n, m), Yt[j] = y_{k+j} (n, p)."""
    X = [[] for _ in range(S + 1)]
    Us = [[] for _ in range(S)]
    for y, u in zip(Y, U):
        T = u.shape[0]
        zeta = {
            k: np.concatenate([y[k - i] for i in range(d + 1)] + [u[k - 1 - i] for i in range(d)])
            for k in range(d, T + 1)
        }
        for k in range(d, T - S + 1):
            for j in range(S + 1):
                X[j].append(zeta[k + j])
            for j in range(S):
                Us[j].append(u[k + j])
    return [np.array(x) for x in X], [np.array(u) for u in Us]


def torch_loss(torch, w, Y, U, cfg, p, d, activation):
    S = cfg["n_steps"]
    f = {"tanh": torch.tanh, "elu": torch.nn.functional.elu, "relu": torch.relu}[activation]
    P, mlp, counts = _helpers.torch_mlps(torch, w, f)
    n_dec = counts["decoder"]

    Xn, Un = zeta_windows(Y, U, d, S)
    X = [torch.tensor(x) for x in Xn]
    Uu = [torch.tensor(u) for u in Un]
    width = X[0].shape[1]
    lift = lambda x: torch.cat([x, mlp("encoder", x)], dim=1)
    dec = lambda z: z[:, :p] + (mlp("decoder", z[:, width:]) if n_dec else 0)
    mse = torch.nn.functional.mse_loss
    z = lift(X[0])
    D0, D1 = dec(z), dec(lift(X[1]))
    L1 = mse(D0, X[0][:, :p])
    L2 = 0
    for j in range(1, S + 1):
        z = z @ P["K"].T + Uu[j - 1] @ P["B"].T + P["koopman.bias"]
        L2 = L2 + mse(dec(z), X[j][:, :p])
    L3 = torch.abs(mse(D1, D0) - mse(X[1][:, :p], X[0][:, :p]))
    R = (
        0.5
        * cfg["weight_decay"]
        * sum((v**2).sum() for k, v in P.items() if not k.endswith(".bias"))
    )
    return L1 + cfg["lambda1"] * L2 + cfg["lambda2"] * L3 + R, P


def perturbed(model, seed):
    """Random non-zero weights everywhere (the initial zero residual layer and K = I would hide
    terms of the gradient)."""
    rng = np.random.default_rng(seed)
    w = model.get_weights()
    model.set_weights({k: v + 0.3 * rng.standard_normal(v.shape) for k, v in w.items()})
    return model


def data(seed, n_traj=3, T=10, p=3, m=2):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n_traj, T + 1, p)), rng.uniform(-1, 1, (n_traj, T, m))


@pytest.mark.parametrize(
    "activation,S,d,wd,decoder",
    [
        ("elu", 1, 0, 0.0, [5, 6]),
        ("tanh", 3, 1, 1e-2, [5, 6]),
        ("relu", 2, 2, 1e-3, [5]),
        ("tanh", 2, 1, 0.0, None),
    ],
)
def test_loss_and_gradients_match_torch(activation, S, d, wd, decoder):
    torch = pytest.importorskip("torch")
    Y, U = data(2)
    model = DeepKoopman(
        [6, 5],
        decoder,
        n_steps=S,
        n_delays=d,
        weight_decay=wd,
        activation=activation,
        seed=4,
        state_inclusive=True,
    ).build(3, 2)
    perturbed(model, 5)
    losses, grads = model.loss_and_grad(Y, U)
    L, P = torch_loss(torch, model.get_weights(), Y, U, model.config, 3, d, activation)
    L.backward()
    assert abs(losses["loss"] - L.item()) <= 1e-10 * max(1.0, abs(L.item()))
    assert set(grads) == set(P)
    for k, g in grads.items():
        ref = P[k].grad.numpy()
        assert np.abs(g - ref).max() <= 1e-8 * max(1.0, np.abs(ref).max()), k


@pytest.mark.parametrize("decoder", [[4, 5], None])
def test_gradients_match_central_differences(decoder):
    Y, U = data(3, n_traj=2, T=8)
    model = perturbed(
        DeepKoopman(
            [5, 4],
            decoder,
            n_steps=2,
            n_delays=1,
            weight_decay=1e-2,
            activation="tanh",
            seed=2,
            state_inclusive=True,
        ).build(3, 2),
        7,
    )
    net = model._net
    win = model._windows(Y, U)
    theta = net.get_parameters()
    _, g = net.loss_and_grad(win)
    h = 1e-6
    fd = np.empty_like(theta)
    for i in range(theta.size):
        t = theta.copy()
        t[i] += h
        net.set_parameters(t)
        lp = net.loss_and_grad(win, with_grad=False)[0]["loss"]
        t[i] -= 2 * h
        net.set_parameters(t)
        lm = net.loss_and_grad(win, with_grad=False)[0]["loss"]
        fd[i] = (lp - lm) / (2 * h)
    net.set_parameters(theta)
    assert np.linalg.norm(g - fd) <= 1e-6 * np.linalg.norm(fd)


def test_initial_network_decodes_the_selection_exactly():
    Y, U = data(4)
    model = DeepKoopman([6, 5], [5, 6], n_delays=1, seed=0, state_inclusive=True).build(3, 2)
    zeta = np.random.default_rng(0).standard_normal((7, 3 * 2 + 2))
    z = model.encode(zeta)
    assert z.shape == (7, 8 + 5) and np.array_equal(z[:, :8], zeta)
    assert np.array_equal(model.decode(z), zeta[:, :3])  # residual's last layer starts at zero
    assert model.loss_and_grad(Y, U)[0]["reconstruction"] == 0.0


@pytest.mark.parametrize("d,dtype", [(1, "float64"), (2, "float64"), (0, "float32")])
def test_warm_start_reproduces_edmd_rollouts(d, dtype):
    Y, U = duffing(12, 60, 0)
    Yte, Ute = duffing(3, 60, 1)
    model = DeepKoopman(
        [8, 6],
        [6, 8],
        n_steps=3,
        n_delays=d,
        dtype=dtype,
        seed=0,
        state_inclusive=True,
        warm_start="edmd",
    ).fit(Y, U, epochs=0)
    U_pad = [np.vstack([u, u[-1:]]) for u in U]  # EDMD pairs Y[k] with U[k]
    edmd = EDMD(delays=d, degree=1).fit(list(Y), U_pad).model_
    lm = model.to_linear_model()
    # Only summation order differs (C++ GEMM vs the LinearModel's [ζ; 1] product); EDMD's
    # coefficients reach ~250 (d = 1) and ~800 (d = 2: piecewise-constant u makes the regression
    # rank deficient), which amplifies the rounding over 60 steps.
    tol = {0: 1e-9, 1: 1e-9, 2: 1e-7}[d] if dtype == "float64" else 2e-5
    for y, u in zip(Yte, Ute):
        z0 = edmd.lift_history(y[: d + 1], u[:d])
        ref = edmd.y_scaler.inverse_transform(edmd.simulate(z0, edmd.u_scaler.transform(u[d:])))
        h0 = y[: d + 1] if d else y[0]
        past = u[:d] if d else None
        scale = np.abs(ref).max()
        for out in ("decoder", "linear"):
            pred = model.simulate(h0, u[d:], output=out, u_past=past)
            assert np.abs(pred - ref).max() <= tol * scale, out
        zl = lm.lift_history(y[: d + 1], u[:d])
        via_lm = lm.y_scaler.inverse_transform(lm.simulate(zl, lm.u_scaler.transform(u[d:])))
        assert np.abs(via_lm - ref).max() <= tol * scale
    assert pickle.loads(pickle.dumps(lm)).lift_history(Yte[0, : d + 1], Ute[0, :d]).shape == (
        lm.A.shape[0],
    )


def test_export_equals_network_rollout_after_training():
    Y, U = duffing(8, 40, 2)
    model = DeepKoopman(
        [8, 6],
        [6, 8],
        n_steps=3,
        n_delays=1,
        seed=0,
        lr=3e-3,
        state_inclusive=True,
        warm_start="edmd",
    ).fit(Y, U, epochs=3)
    lm = model.to_linear_model()
    y, u = Y[0], U[0]
    lin = model.simulate(y[:2], u[1:], output="linear", u_past=u[:1])
    dec = model.simulate(y[:2], u[1:], output="decoder", u_past=u[:1])
    via_lm = lm.y_scaler.inverse_transform(
        lm.simulate(lm.lift_history(y[:2], u[:1]), lm.u_scaler.transform(u[1:]))
    )
    assert np.abs(via_lm - lin).max() <= 1e-10 * np.abs(lin).max()
    assert np.abs(dec - lin).max() > 0  # the trained residual contributes
    # predict = first step of simulate, from ζ rows
    zeta = np.concatenate([y[1], y[0], u[0]])[None]
    assert np.allclose(model.predict(zeta, u[1:2]), dec[1:2], rtol=0, atol=1e-12)


def test_rollout_monitor_keeps_the_best_epoch():
    Y, U = duffing(16, 60, 3)
    Yv, Uv = duffing(4, 60, 4)
    kw = dict(n_steps=5, n_delays=1, seed=0, state_inclusive=True, warm_start="edmd")
    # A step size far too large: every epoch is worse than the warm start, which is kept. The
    # loss grows ~10⁶-fold, which the growth check would stop; here it is the point, so it is off.
    bad = DeepKoopman([16, 8], [8, 16], lr=0.3, divergence_factor=None, **kw).fit(
        Y, U, epochs=3, validation=(Yv, Uv), monitor="rollout"
    )
    r0 = bad.initial_validation_["val_rollout_rmse"]
    assert bad.best_ == {"epoch": 0, "val_rollout_rmse": r0}
    assert all(h["val_rollout_rmse"] > r0 for h in bad.history_)
    assert bad._validation_rollouts(list(Yv), list(Uv))["val_rollout_rmse"] == pytest.approx(
        r0, rel=1e-12
    )
    # A modest one improves on the (linear, hence poor on Duffing) EDMD start.
    good = DeepKoopman([16, 8], [8, 16], lr=1e-4, **kw).fit(
        Y, U, epochs=12, validation=(Yv, Uv), monitor="rollout"
    )
    assert good.best_["epoch"] > 0
    assert good.best_["val_rollout_rmse"] < 0.95 * good.initial_validation_["val_rollout_rmse"]
    best = min(h["val_rollout_rmse"] for h in good.history_)
    assert good._validation_rollouts(list(Yv), list(Uv))["val_rollout_rmse"] == pytest.approx(
        best, rel=1e-12
    )


def test_save_load_and_default_config_unchanged(tmp_path):
    Y, U = duffing(4, 30, 5)
    model = DeepKoopman(
        [6, 4], None, n_steps=2, n_delays=1, seed=0, state_inclusive=True, warm_start="edmd"
    ).fit(Y, U, epochs=1)
    path = tmp_path / "si.npz"
    model.save(path)
    back = DeepKoopman.load(path)
    a = model.simulate(Y[0, :2], U[0, 1:], u_past=U[0, :1])
    assert np.array_equal(back.simulate(Y[0, :2], U[0, 1:], u_past=U[0, :1]), a)
    assert "state_inclusive" not in DeepKoopman().config  # thesis networks: config as before


def test_bad_input():
    with pytest.raises(ValueError, match="warm_start"):
        DeepKoopman(warm_start="edmd")
    with pytest.raises(ValueError, match="warm_start"):
        DeepKoopman(state_inclusive=True, warm_start="dmd")
    with pytest.raises(TypeError, match="state_inclusive"):
        DeepKoopman(state_inclusive="yes")
    with pytest.raises(ValueError, match="decoder"):
        DeepKoopman([8, 6], None)
    with pytest.raises(ValueError, match="decoder"):
        DeepKoopman([8, 6], [5, 8], state_inclusive=True)
    Y, U = duffing(2, 20, 0)
    m = DeepKoopman([6, 4], [4, 6], n_delays=1, state_inclusive=True)
    with pytest.raises(ValueError, match="validation"):
        m.fit(Y, U, epochs=1, monitor="rollout")
    with pytest.raises(ValueError, match="monitor"):
        m.fit(Y, U, epochs=1, monitor="val")
    with pytest.raises(ValueError, match="rollout_linear"):
        DeepKoopman([6, 4], [4, 6]).fit(Y, U, epochs=1, validation=(Y, U), monitor="rollout_linear")
    m.fit(Y, U, epochs=1)
    with pytest.raises(ValueError, match="u_past"):
        m.simulate(Y[0, :2], U[0, 1:])
    with pytest.raises(ValueError, match="output='state'"):
        m.simulate(Y[0, :2], U[0, 1:], output="state", u_past=U[0, :1])
    with pytest.raises(ValueError, match="columns"):
        m.encode(np.zeros((2, 4)))
    from softkoop import _core

    with pytest.raises(ValueError, match="n_decoded"):
        _core.deep.Network64(3, 1, [4], [4], "elu", 3.0, 0.4, 0.0, 1, 0, 1, True, 5)
    with pytest.raises(ValueError, match="n_decoded"):
        _core.deep.Network64(3, 1, [4], [4], "elu", 3.0, 0.4, 0.0, 1, 0, 1, False, 2)


@pytest.mark.parametrize("train_linear", [False, True])
def test_fixed_rows_stay_exact_during_training(train_linear):
    Y, U = duffing(6, 40, 6)
    model = DeepKoopman(
        [8, 6],
        [6, 8],
        n_steps=3,
        n_delays=2,
        seed=0,
        lr=1e-3,
        weight_decay=1e-3,
        state_inclusive=True,
        warm_start="edmd",
        train_linear_block=train_linear,
    )
    model.fit(Y, U, epochs=0)
    w0 = model.get_weights()
    model.fit(Y, U, epochs=2, batch_size=32)  # a fresh fit: the same warm start, then Adam
    w1 = model.get_weights()
    # ζ = [y_k (0:2), y_{k-1} (2:4), y_{k-2} (4:6), u_{k-1} (6), u_{k-2} (7)]; rows 2..7 of ζ⁺:
    p, P = 2, 8
    shift = np.zeros((P - p, w0["K"].shape[1]))
    shift[0:2, 0:2] = shift[2:4, 2:4] = np.eye(2)  # y_k, y_{k-1} move one block down
    shift[5, 6] = 1.0  # u_{k-1} moves to the u_{k-2} slot; the u_{k-1} slot of ζ⁺ is u_k (B)
    assert np.array_equal(w1["K"][p:P], shift)
    assert np.array_equal(w1["B"][p:P], np.array([[0.0], [0.0], [0.0], [0.0], [1.0], [0.0]]))
    assert not w1["koopman.bias"][p:P].any()
    frozen = np.array_equal(w1["K"][:P, :P], w0["K"][:P, :P]) and np.array_equal(
        w1["B"][:P], w0["B"][:P]
    )
    assert frozen != train_linear
    assert not np.array_equal(w1["K"][:p, P:], w0["K"][:p, P:])  # the couplings K_yφ are trained
