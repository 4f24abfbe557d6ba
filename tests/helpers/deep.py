"""Data, model builders and the PyTorch reference MLP shared by the deep Koopman tests."""

import numpy as np

from softkoop.deep import DeepKoopman


def duffing(n_traj, T, seed, dt=0.05):
    """Forced Duffing oscillator x'' + 0.3 x' - x + x³ = u (RK4), outputs (x, x'), one input."""
    rng = np.random.default_rng(seed)
    Y = np.empty((n_traj, T + 1, 2))
    U = np.repeat(rng.uniform(-1, 1, (n_traj, T // 10 + 1, 1)), 10, axis=1)[:, :T]
    f = lambda s, u: np.stack([s[:, 1], -0.3 * s[:, 1] + s[:, 0] - s[:, 0] ** 3 + u], axis=1)
    s = rng.uniform(-1.5, 1.5, (n_traj, 2))
    Y[:, 0] = s
    for k in range(T):
        u = U[:, k, 0]
        k1 = f(s, u)
        k2 = f(s + dt / 2 * k1, u)
        k3 = f(s + dt / 2 * k2, u)
        k4 = f(s + dt * k3, u)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        Y[:, k + 1] = s
    return Y, U


def small(**kw):
    args = dict(encoder=[8, 6], decoder=[6, 8], n_steps=2, activation="tanh", seed=1)
    args.update(kw)
    return DeepKoopman(args.pop("encoder"), args.pop("decoder"), **args)


def torch_mlps(torch, weights, activation):
    """The encoder/decoder MLPs of a weight dict (softkoop's "encoder.i.weight" names) as torch
    autograd functions: returns (P, mlp) with P the float64 leaf tensors (tensors already in
    ``weights`` are kept as they are) and ``mlp(prefix, x)`` applying every layer of that prefix,
    ``activation`` between layers, none after the last; ``counts`` has the number of layers per
    prefix (0: no such MLP)."""
    P = {
        k: v
        if isinstance(v, torch.Tensor)
        else torch.tensor(v, dtype=torch.float64, requires_grad=True)
        for k, v in weights.items()
    }
    counts = {
        pre: sum(1 for k in P if k.startswith(pre + ".") and k.endswith(".weight"))
        for pre in ("encoder", "decoder")
    }

    def mlp(prefix, x):
        n = counts[prefix]
        for i in range(n):
            x = x @ P[f"{prefix}.{i}.weight"].T + P[f"{prefix}.{i}.bias"]
            if i < n - 1:
                x = activation(x)
        return x

    return P, mlp, counts


def windows(Y, U, S):
    """Every training window (X_0..X_S, U_0..U_{S-1}) of trajectories Y, U, as stacked arrays."""
    X = [[] for _ in range(S + 1)]
    Us = [[] for _ in range(S)]
    for y, u in zip(Y, U):
        for k in range(len(u) - S + 1):
            for j in range(S + 1):
                X[j].append(y[k + j])
            for j in range(S):
                Us[j].append(u[k + j])
    return [np.array(x) for x in X], [np.array(u) for u in Us]


def central_difference(model, Y, U, name, idx, h=1e-5):
    """(L(w + h e) − L(w − h e)) / 2h for entry idx of weight block `name` (the loss of all windows)."""
    w = model.get_weights()
    plus = {k: v.copy() for k, v in w.items()}
    minus = {k: v.copy() for k, v in w.items()}
    plus[name][idx] += h
    minus[name][idx] -= h
    model.set_weights(plus)
    lp = model.loss_and_grad(Y, U)[0]["loss"]
    model.set_weights(minus)
    lm = model.loss_and_grad(Y, U)[0]["loss"]
    model.set_weights(w)
    return (lp - lm) / (2 * h)
