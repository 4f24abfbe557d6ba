"""EDMD fit time vs numpy.linalg.lstsq and pykoop.Edmd on the same regression.

Cases (synthetic data with the thesis' shapes; the arm preset is in bench_edmd_arm.py):
  thesis_size : 30 trajectories x 2000 samples, p = 18, m = 10, d = 1, degree 1 -> N = 47
  grid_size   : 6 trajectories x 500 samples, p = 720, m = 8, d = 1, degree 1 -> N = 1449

Each method solves the same free-fit least-squares problem (every row of [A B] learned) on the
same scaled data; the references get the regression matrices prebuilt (their lifting is not
timed), ours is timed end to end (scaling, lifting, Gram accumulation, solve). The structured
fit (our default, fewer rows learned) is reported as an extra line. One JSON line per case:
  {"case", "method", "t_ours_s", "t_ref_s", "ratio" (= t_ref / t_ours), "rel_diff", ...}
Median of repeats. Run: PYTHONPATH=python python benchmarks/bench_edmd.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np

from softkoop.edmd import EDMD
import _record


def synthetic(n_traj, T, p, m, seed, hold=20, n_state=None):
    """Stable nonlinear latent system, outputs = mixed states + small independent noise, and
    piecewise-constant random inputs (so that the regression is well posed)."""
    rng = np.random.default_rng(seed)
    n = n_state or p
    A = rng.normal(size=(n, n))
    A *= 0.97 / max(abs(np.linalg.eigvals(A)))
    B = rng.normal(size=(n, m)) * 0.3
    Cm = rng.normal(size=(p, n)) / np.sqrt(n)
    Ys, Us = [], []
    for _ in range(n_traj):
        U = np.repeat(rng.uniform(-1, 1, (T // hold + 1, m)), hold, axis=0)[:T]
        X = np.empty((T, n))
        x = np.zeros(n)
        for k in range(T):
            X[k] = x
            x = A @ x + B @ U[k] + 0.05 * np.tanh(x)
        Ys.append(X @ Cm.T + 1e-2 * rng.normal(size=(T, p)))
        Us.append(U)
    return Ys, Us


def regression(est, Ys, Us):
    dic, d = est.dictionary_, est.delays
    V, W, eps = [], [], []
    for i, (y, u) in enumerate(zip(Ys, Us)):
        ys = np.ascontiguousarray(est.y_scaler_.transform(y))
        us = np.ascontiguousarray(est.u_scaler_.transform(u))
        Psi = dic.lift_trajectory(ys, us)
        V.append(np.hstack([Psi[:-1], us[d:-1]]))
        W.append(Psi[1:])
        eps.append(np.full(Psi.shape[0], i))
    return np.vstack(V), np.vstack(W), Psi, eps


def median_time(fn, repeats):
    ts = []
    out = None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t)
    return float(np.median(ts)), out


def run_case(name, Ys, Us, repeats, ref_repeats):
    free = EDMD(delays=1, degree=1, structured=False)
    t_ours, _ = median_time(lambda: free.fit(Ys, Us), repeats)
    K_ours = np.hstack([free.A_, free.B_])
    struct = EDMD(delays=1, degree=1)
    t_struct, _ = median_time(lambda: struct.fit(Ys, Us), repeats)
    V, W, _, _ = regression(free, Ys, Us)
    base = {
        "case": name,
        "n_pairs": int(V.shape[0]),
        "N": int(free.n_features_),
        "n_regressors": int(V.shape[1]),
        "solver_used": free.fit_info_["solver_used"],
        "machine": f"{platform.processor() or platform.machine()}, 2 cores shared",
        "loadavg_1min": os.getloadavg()[0],
    }
    t_np, X = median_time(lambda: np.linalg.lstsq(V, W, rcond=None)[0], ref_repeats)
    rel = float(np.linalg.norm(K_ours - X.T) / np.linalg.norm(X))
    print(
        json.dumps(
            {
                **base,
                "method": "numpy.linalg.lstsq (free fit)",
                "t_ours_s": t_ours,
                "t_ref_s": t_np,
                "ratio": t_np / t_ours,
                "rel_diff": rel,
            }
        ),
        flush=True,
    )
    try:
        import pykoop
    except ImportError:
        pykoop = None
    if pykoop is not None:
        # pykoop regresses [x_k, u_k] -> x_{k+1} per episode; x = the lifted state.
        rows = []
        for i, (y, u) in enumerate(zip(Ys, Us)):
            ys = np.ascontiguousarray(free.y_scaler_.transform(y))
            us = np.ascontiguousarray(free.u_scaler_.transform(u))
            Psi = free.dictionary_.lift_trajectory(ys, us)
            rows.append(np.hstack([np.full((Psi.shape[0], 1), i), Psi, us[1:]]))
        Xp = np.vstack(rows)
        m = Us[0].shape[1]
        t_pk, reg = median_time(
            lambda: pykoop.Edmd().fit(Xp, n_inputs=m, episode_feature=True), ref_repeats
        )
        relp = float(np.linalg.norm(K_ours - reg.coef_.T) / np.linalg.norm(reg.coef_))
        print(
            json.dumps(
                {
                    **base,
                    "method": "pykoop.Edmd (free fit, regression only)",
                    "t_ours_s": t_ours,
                    "t_ref_s": t_pk,
                    "ratio": t_pk / t_ours,
                    "rel_diff": relp,
                }
            ),
            flush=True,
        )
    print(
        json.dumps(
            {
                **base,
                "method": "ours structured (default) vs numpy free",
                "t_ours_s": t_struct,
                "t_ref_s": t_np,
                "ratio": t_np / t_struct,
                "rel_diff_learned_rows": float(
                    np.linalg.norm(struct.A_[:18] - free.A_[:18]) / np.linalg.norm(free.A_[:18])
                ),
            }
        ),
        flush=True,
    )


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer repeats")
    ap.add_argument("--record", action="store_true", help=_record.HELP)
    args = ap.parse_args()
    if args.record:
        _record.tee_json_lines(__file__)
    r, rr = (3, 1) if args.quick else (5, 3)
    Ys, Us = synthetic(30, 2000, 18, 10, seed=0, n_state=30)
    run_case("thesis_size", Ys, Us, r, rr)
    Ys, Us = synthetic(6, 500, 720, 8, seed=1, n_state=60)
    run_case("grid_size", Ys, Us, max(1, r - 2), 1)


if __name__ == "__main__":
    main()
