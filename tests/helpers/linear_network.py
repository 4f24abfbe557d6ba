"""Data of a known linear network: a few hidden states seen through many output channels, some
of them clamped (constant), as a rod network's positions."""

import numpy as np


def linear_network(seed=0, n=3, p=12, m=2, runs=4, T=80, clamped=(0, 5)):
    """Data of a known stable linear system x⁺ = A x + B u, y = rest + Φ x with ``clamped``
    output channels constant: (Ys, Us, A, B, Φ, rest)."""
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    A = Q @ np.diag(rng.uniform(0.5, 0.9, n)) @ Q.T
    B = rng.normal(size=(n, m))
    Phi = rng.normal(size=(p, n)) * 0.01
    Phi[list(clamped)] = 0.0
    rest = rng.normal(size=p)
    Ys, Us = [], []
    for _ in range(runs):
        U = rng.uniform(-1, 1, size=(T + 1, m))
        x = np.zeros(n)
        Y = np.empty((T + 1, p))
        for k in range(T + 1):
            Y[k] = rest + Phi @ x
            x = A @ x + B @ U[k]
        Ys.append(Y)
        Us.append(U)
    return Ys, Us, A, B, Phi, rest
