"""Two Kalman filters driven by the same samples of a random stable plant: a filter whose gain
is reached by the Riccati recursion against a reference filter at its steady state."""

from __future__ import annotations

import numpy as np


def random_plant(N=5, m=2, p=3, seed=0, radius=0.95):
    """A random (A, B, C) with A's spectral radius ``radius``."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(N, N))
    A *= radius / np.max(np.abs(np.linalg.eigvals(A)))
    return A, rng.normal(size=(N, m)), rng.normal(size=(p, N))


def drive_pair(kf, ref, A, B, C, z, rng, noise, *, n=None, on_step=None):
    """Update ``kf`` and ``ref`` with the same samples of x⁺ = A x + B u, y = C x + noise·w
    (u uniform in [−1, 1], w standard normal) from the state ``z``: ``n`` samples, or (n None)
    until ``kf``'s recursion has settled (at most 5000). ``on_step(k)`` after the k-th
    sample. Returns the plant's state and the samples driven."""
    k = 0
    while kf.converging if n is None else k < n:
        u = rng.uniform(-1, 1, B.shape[1])
        y = C @ z + noise * rng.normal(size=C.shape[0])
        kf.update(y, u)
        ref.update(y, u)
        z = A @ z + B @ u
        k += 1
        if on_step is not None:
            on_step(k)
        assert n is not None or k < 5000, "the recursion did not settle"
    return z, k
