"""Random QPs and the reference solvers (quadprog, DAQP) shared by the QP tests."""

import numpy as np


def random_qp(rng, n, nc, p_lower_inf=0.2, p_upper_inf=0.2):
    """Strictly convex QP with a strictly feasible point x0 (so it is feasible)."""
    M = rng.normal(size=(n, n))
    H = M @ M.T + 0.5 * np.eye(n)
    G = rng.normal(size=(nc, n))
    f = rng.normal(size=n) * 10.0  # pushes the unconstrained optimum out of the polytope
    x0 = rng.normal(size=n)
    g0 = G @ x0
    lo = g0 - rng.uniform(0.05, 1.0, nc)
    up = g0 + rng.uniform(0.05, 1.0, nc)
    lo[rng.random(nc) < p_lower_inf] = -np.inf
    up[rng.random(nc) < p_upper_inf] = np.inf
    return H, f, G, lo, up


def quadprog_solve(H, f, G, lo, up):
    """min ½xᵀHx + fᵀx s.t. lo <= G x <= up by quadprog (infinite bounds dropped)."""
    import quadprog

    fu, fl = np.isfinite(up), np.isfinite(lo)
    Cq = np.vstack([-G[fu], G[fl]]).T
    bq = np.concatenate([-up[fu], lo[fl]])
    return quadprog.solve_qp(H, -f, Cq, bq)[0]


def daqp_solve(H, f, G, lo, up):
    """The same QP by DAQP (infinite bounds replaced by ±1e30)."""
    import daqp

    big = 1e30
    x, _, flag, _ = daqp.solve(
        H, f, G, np.minimum(up, big), np.maximum(lo, -big), np.zeros(G.shape[0], dtype=np.int32)
    )
    assert flag == 1
    return x
