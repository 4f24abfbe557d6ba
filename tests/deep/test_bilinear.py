"""DeepKoopman with bilinear latent dynamics z+ = K z + B u + sum_i u_i H_i z: the C++ loss and
gradients against central differences and an independent PyTorch implementation, the rollouts
against numpy, the model protocol (DeepKoopmanModel), persistence and bad input."""

import pickle

import numpy as np
import pytest

from helpers import deep as _helpers  # noqa: E402  (shared builders)
from softkoop.deep import DeepKoopman, DeepKoopmanModel
from softkoop.model_protocol import check_model

duffing = _helpers.duffing
central_difference = _helpers.central_difference


def random_H(model, seed, scale=0.3):
    """Non-zero H (training starts at H = 0, where its gradient is tested but the term is not).
    A state-inclusive network's zero-initialised residual layer is drawn too: with it at zero
    the metric loss |L_dec − L_data| sits exactly on its kink, where central differences
    disagree with the one-sided convention sign(0) = 0."""
    rng = np.random.default_rng(seed)
    w = model.get_weights()
    for k in w:
        if k == "H" or (model.state_inclusive and not w[k].any()):
            w[k] = scale * rng.standard_normal(w[k].shape)
    model.set_weights(w)
    return w


def two_input_data(seed, n_traj=3, T=10):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n_traj, T + 1, 3)), rng.uniform(-1, 1, (n_traj, T, 2))


@pytest.mark.parametrize(
    "state_inclusive,n_delays,S,activation",
    [(False, 0, 3, "tanh"), (False, 1, 2, "elu"), (True, 1, 3, "tanh"), (True, 0, 1, "elu")],
)
def test_gradients_match_central_differences(state_inclusive, n_delays, S, activation):
    Y, U = two_input_data(0)
    model = DeepKoopman(
        [5, 4],
        [4, 5],
        n_steps=S,
        n_delays=n_delays,
        activation=activation,
        weight_decay=1e-3,
        state_inclusive=state_inclusive,
        dynamics="bilinear",
        seed=2,
    ).build(3, 2)
    random_H(model, 1)
    _, grads = model.loss_and_grad(Y, U)
    assert "H" in grads and np.abs(grads["H"]).max() > 0
    for name, g in grads.items():
        for idx in np.ndindex(g.shape):
            fd = central_difference(model, Y, U, name, idx)
            assert abs(fd - g[idx]) <= 1e-6 * max(abs(fd), 1e-3), (name, idx, fd, g[idx])


def test_loss_and_gradients_match_torch():
    torch = pytest.importorskip("torch")
    windows = _helpers.windows
    Y, U = two_input_data(1, n_traj=4, T=12)
    model = DeepKoopman(
        [7, 5], [5, 6, 7], n_steps=3, activation="elu", dynamics="bilinear", threads=2, seed=3
    ).build(3, 2)
    random_H(model, 4)
    losses, grads = model.loss_and_grad(Y, U)
    P, mlp, _ = _helpers.torch_mlps(torch, model.get_weights(), torch.nn.functional.elu)
    N, m = 5, 2
    Xn, Un = windows(Y, U, 3)
    X = [torch.tensor(x) for x in Xn]
    Uu = [torch.tensor(u) for u in Un]
    mse = torch.nn.functional.mse_loss
    H = P["H"].reshape(N, m, N)  # [H_1 … H_m] column blocks: H[:, i, :] = H_i
    z = mlp("encoder", X[0])
    D0 = mlp("decoder", z)
    D1 = mlp("decoder", mlp("encoder", X[1]))
    L2 = 0
    for j in range(1, 4):
        u = Uu[j - 1]
        z = z @ P["K"].T + u @ P["B"].T + torch.einsum("bi,rik,bk->br", u, H, z)
        L2 = L2 + mse(mlp("decoder", z), X[j])
    L = mse(D0, X[0]) + 3.0 * L2 + 0.4 * torch.abs(mse(D1, D0) - mse(X[1], X[0]))
    L.backward()
    assert abs(losses["loss"] - L.item()) <= 1e-10 * max(1.0, abs(L.item()))
    for k, t in P.items():
        np.testing.assert_allclose(grads[k], t.grad.numpy(), rtol=1e-8, atol=1e-12, err_msg=k)


def test_zero_H_is_the_linear_network_and_rollouts_match_numpy():
    Y, U = duffing(2, 30, seed=3)
    lin = DeepKoopman([6, 4], [4, 6], seed=5).build(2, 1)
    bil = DeepKoopman([6, 4], [4, 6], seed=5, dynamics="bilinear").build(2, 1)
    wl, wb = lin.get_weights(), bil.get_weights()
    assert set(wb) - set(wl) == {"H"} and not wb["H"].any()
    np.testing.assert_array_equal(lin.simulate(Y[:, 0], U), bil.simulate(Y[:, 0], U))
    w = random_H(bil, 6)
    z = bil.encode(Y[:, 0])
    Zc = bil._net.rollout_latent(z, U)
    H = w["H"].reshape(4, 1, 4)[:, 0]
    for t in range(U.shape[1]):
        z = z @ w["K"].T + U[:, t] @ w["B"].T + U[:, t, :1] * (z @ H.T)
        np.testing.assert_allclose(Zc[:, t + 1], z, rtol=1e-12, atol=1e-12)


def trained(dynamics="bilinear", **kw):
    Y, U = duffing(12, 60, seed=1)
    args = dict(n_steps=5, activation="tanh", dynamics=dynamics, seed=0, lr=3e-3)
    args.update(kw)
    net = DeepKoopman([16, 8], [8, 16], **args)
    net.fit(Y[:10], U[:10], epochs=30, batch_size=64)
    return net, Y, U


def test_bilinear_training_beats_linear_on_duffing():
    # Forced Duffing: x'' = -0.3 x' + x - x³ + u. Same network, seed and epochs; the bilinear
    # term can only help the rollouts of held-out trajectories.
    errs = {}
    for dyn in ("linear", "bilinear"):
        net, Y, U = trained(dyn)
        pred = net.simulate(Y[10:, 0], U[10:])
        errs[dyn] = float(np.sqrt(((pred - Y[10:]) ** 2).mean()))
    assert errs["bilinear"] < errs["linear"], errs


@pytest.mark.parametrize("state_inclusive", [False, True])
def test_protocol_model_matches_the_network(state_inclusive):
    kw = dict(n_delays=1, state_inclusive=True) if state_inclusive else {}
    net, Y, U = trained(**kw)
    model = check_model(net.to_model())
    assert isinstance(model, DeepKoopmanModel) and model.bilinear
    d = model.n_delays
    y, u = Y[10], U[10]
    z0 = model.lift(y[: d + 1], u[:d])
    us = model.u_scaler.transform(u)
    ys = model.simulate(z0, us[d:])
    pred = net.simulate(y[: d + 1] if d else y[0], u[d:], u_past=u[:d] if d else None)
    np.testing.assert_allclose(model.y_scaler.inverse_transform(ys), pred, rtol=1e-9, atol=1e-12)
    zs = model.simulate_states(z0[None], us[None, d:])[0]
    np.testing.assert_allclose(model.step(zs[3], us[d + 3]), zs[4], rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(model.output(zs[5]), ys[5], rtol=1e-12, atol=1e-13)
    batch = model.simulate_batch(
        np.stack([z0, zs[2]]), np.stack([us[d : d + 20], us[d + 2 : d + 22]])
    )
    np.testing.assert_allclose(batch[0], ys[:21], rtol=1e-12, atol=1e-13)
    np.testing.assert_allclose(batch[1, 0], ys[2], rtol=1e-12, atol=1e-13)
    # Output Jacobian and the linearisation against central differences.
    h = 1e-6
    z = zs[7]
    J = model.output_jacobian(z)
    fd = np.stack(
        [(model.output(z + h * e) - model.output(z - h * e)) / (2 * h) for e in np.eye(z.size)],
        axis=1,
    )
    np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-7)
    lin = model.linearize(zs[:6], us[d : d + 5])
    fA = np.stack(
        [
            (model.step(z + h * e, us[d + 2]) - model.step(z - h * e, us[d + 2])) / (2 * h)
            for e in np.eye(z.size)
            for z in [zs[2]]
        ],
        axis=1,
    )
    np.testing.assert_allclose(lin.A[2], fA, rtol=1e-6, atol=1e-8)
    fB = np.stack(
        [
            (model.step(zs[2], us[d + 2] + h * e) - model.step(zs[2], us[d + 2] - h * e)) / (2 * h)
            for e in np.eye(model.n_inputs)
        ],
        axis=1,
    )
    np.testing.assert_allclose(lin.B[2], fB, rtol=1e-6, atol=1e-8)
    for k in range(5):  # exact on the trajectory itself
        np.testing.assert_allclose(
            lin.A[k] @ zs[k] + lin.B[k] @ us[d + k] + lin.c[k], zs[k + 1], rtol=1e-10, atol=1e-12
        )
        np.testing.assert_allclose(lin.C[k] @ zs[k] + lin.y0[k], ys[k], rtol=1e-10, atol=1e-12)
    with pytest.raises(ValueError, match="z_traj"):
        model.linearize(zs[:5], us[d : d + 5])
    # Pickling keeps the model.
    back = pickle.loads(pickle.dumps(model))
    np.testing.assert_array_equal(back.simulate(z0, us[d:]), ys)


def test_save_load_and_pickle_keep_the_bilinear_network(tmp_path):
    net, Y, U = trained()
    pred = net.simulate(Y[10:, 0], U[10:])
    net.save(tmp_path / "bil.npz")
    back = DeepKoopman.load(tmp_path / "bil.npz")
    assert back.bilinear and back.get_weights()["H"].any()
    np.testing.assert_array_equal(back.simulate(Y[10:, 0], U[10:]), pred)
    again = pickle.loads(pickle.dumps(net))
    assert again.bilinear and again.epochs_done == net.epochs_done
    np.testing.assert_array_equal(again.simulate(Y[10:, 0], U[10:]), pred)
    # A linear model may not resume from a bilinear checkpoint.
    with pytest.raises(ValueError, match="dynamics"):
        DeepKoopman([16, 8], [8, 16], n_steps=5, activation="tanh").fit(
            Y[:10], U[:10], epochs=31, resume=tmp_path / "bil.npz"
        )


def test_bad_input_names_the_argument():
    with pytest.raises(ValueError, match="dynamics"):
        DeepKoopman([4], [4], dynamics="quadratic")
    Y = np.random.default_rng(0).standard_normal((2, 6, 2))
    with pytest.raises(ValueError, match="bilinear"):
        DeepKoopman([4], [4], dynamics="bilinear").fit(Y, np.zeros((2, 5, 0)), epochs=1)
    net, _, _ = trained()
    with pytest.raises(ValueError, match="to_model"):
        net.to_linear_model("lstsq")
    assert net.to_linear_model("state").n_state > 0  # the refitted map is still offered
    with pytest.raises(ValueError, match="widen"):
        net.widen(2, *duffing(2, 20, seed=0))
    model = net.to_model()
    with pytest.raises(ValueError, match="z"):
        model.step(np.zeros(model.n_state + 1), np.zeros(1))
    with pytest.raises(ValueError, match="u"):
        model.step(np.zeros(model.n_state), np.array([np.nan]))


def test_frozen_linear_block_keeps_the_zeta_rows_of_H_at_zero():
    # EDMD warm start with the linear block frozen: the ζ rows of z⁺ stay EDMD (plus K_ζφ),
    # so the bilinear term may only act on the φ rows.
    net, Y, U = trained(n_delays=1, state_inclusive=True, warm_start="edmd")
    H = net.get_weights()["H"]
    P = net._input_width()
    assert not H[:P].any() and H[P:].any()
