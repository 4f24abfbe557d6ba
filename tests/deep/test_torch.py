"""DeepKoopman against the same network and losses written in PyTorch (float64).

Torch is a test extra: the module is skipped without it. The reference below is an
independent autograd implementation of eq. 3.6–3.9 (docs/theory/koopman.md §5.1) with nn.MSELoss
semantics; it shares only the weights with the C++ core.
"""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from softkoop.deep import DeepKoopman  # noqa: E402

from helpers import deep as _helpers  # noqa: E402  (shared builders)

torch_mlps, windows = _helpers.torch_mlps, _helpers.windows

ACT = {
    "tanh": torch.tanh,
    "elu": torch.nn.functional.elu,
    "relu": torch.relu,
    "identity": lambda x: x,
}


def torch_loss(w, Y, U, cfg):
    """Returns (loss, parts, params dict of leaf tensors)."""
    S = cfg["n_steps"]
    f = ACT[cfg["activation"]]
    P, mlp, _ = torch_mlps(torch, w, f)

    Xn, Un = windows(Y, U, S)
    X = [torch.tensor(x) for x in Xn]
    Uu = [torch.tensor(u) for u in Un]
    mse = torch.nn.functional.mse_loss
    z = mlp("encoder", X[0])
    D0 = mlp("decoder", z)
    D1 = mlp("decoder", mlp("encoder", X[1]))
    L1 = mse(D0, X[0])
    L2 = 0
    for j in range(1, S + 1):
        z = z @ P["K"].T + Uu[j - 1] @ P["B"].T
        L2 = L2 + mse(mlp("decoder", z), X[j])
    L3 = torch.abs(mse(D1, D0) - mse(X[1], X[0]))
    R = (
        0.5
        * cfg["weight_decay"]
        * sum((v**2).sum() for k, v in P.items() if not k.endswith(".bias"))
    )
    L = L1 + cfg["lambda1"] * L2 + cfg["lambda2"] * L3 + R
    return L, {"reconstruction": L1, "prediction": L2, "metric": L3, "regularization": R}, P


def data(seed, n_traj=3, T=12, p=4, m=2):
    rng = np.random.default_rng(seed)
    return rng.standard_normal((n_traj, T + 1, p)), rng.uniform(-1, 1, (n_traj, T, m))


@pytest.mark.parametrize(
    "activation,S,wd", [("elu", 1, 0.0), ("tanh", 3, 1e-2), ("relu", 2, 1e-3), ("identity", 1, 0.0)]
)
def test_loss_and_gradients_match_torch(activation, S, wd):
    Y, U = data(1)
    model = DeepKoopman(
        [7, 5],
        [5, 6, 7],
        lambda1=3.0,
        lambda2=0.4,
        weight_decay=wd,
        n_steps=S,
        activation=activation,
        seed=3,
    ).build(4, 2)
    w = model.get_weights()
    losses, grads = model.loss_and_grad(Y, U)
    L, parts, P = torch_loss(w, Y, U, model.config)
    L.backward()
    assert abs(losses["loss"] - L.item()) <= 1e-10 * max(1.0, abs(L.item()))
    for k, v in parts.items():
        v = float(v.detach()) if isinstance(v, torch.Tensor) else float(v)
        assert abs(losses[k] - v) <= 1e-10 * max(1.0, abs(v)), k
    for k, t in P.items():
        np.testing.assert_allclose(grads[k], t.grad.numpy(), rtol=1e-8, atol=1e-12, err_msg=k)


def test_multithreaded_gradient_matches_torch():
    Y, U = data(2, n_traj=4, T=20)
    model = DeepKoopman([9, 6], [6, 9], n_steps=2, activation="tanh", threads=2, seed=5).build(4, 2)
    losses, grads = model.loss_and_grad(Y, U)
    L, _, P = torch_loss(model.get_weights(), Y, U, model.config)
    L.backward()
    assert abs(losses["loss"] - L.item()) <= 1e-10 * max(1.0, abs(L.item()))
    for k, t in P.items():
        np.testing.assert_allclose(grads[k], t.grad.numpy(), rtol=1e-8, atol=1e-12, err_msg=k)


def test_adam_steps_match_torch_optim_adam():
    Y, U = data(3, n_traj=2, T=8)
    n_windows = 2 * 8
    model = DeepKoopman(
        [6, 4], [4, 6], n_steps=1, activation="elu", lr=1e-2, betas=(0.8, 0.99), eps=1e-7, seed=11
    )
    model.build(4, 2)
    w0 = model.get_weights()
    # One minibatch holding every window: shuffling does not change the full-batch gradient,
    # so after each epoch the parameters must equal torch.optim.Adam's steps on the same loss.
    # The core's fit is called directly so that the (identity) scalers are kept.
    net = model._net
    net.fit(model._windows(Y, U), 3, n_windows, 0, 1e-2, 0.8, 0.99, 1e-7)
    _, _, P = torch_loss(w0, Y, U, model.config)
    opt = torch.optim.Adam(list(P.values()), lr=1e-2, betas=(0.8, 0.99), eps=1e-7)
    for _ in range(3):
        opt.zero_grad()
        L, _, _ = torch_loss(P, Y, U, model.config)
        L.backward()
        opt.step()
    w = model.get_weights()
    for k, t in P.items():
        np.testing.assert_allclose(w[k], t.detach().numpy(), rtol=1e-10, atol=1e-13, err_msg=k)
    m, v, step = net.get_adam()
    assert step == 3
