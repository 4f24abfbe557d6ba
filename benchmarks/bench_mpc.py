"""Receding-horizon MPC benchmark: our dense active-set QP vs quadprog, DAQP, proxsuite, OSQP.

Cases:
  arm   m = 10, N_h = 25, N = 47, p = 18, box + Δu, 300 warm-started steps
  grid  m = 40, N_h = 25, N = 816, p = 48, box + Δu, 200 steps (competitors on the first
        --grid-competitor-steps steps of the identical sequence; they are much slower there)
plus condensing (build) time, dense vs sparse form over the horizon, and LQR (N = 816) vs scipy.

Every solver gets the identical QP sequence (H, G fixed; f, lower, upper per step) recorded from
our closed loop on a synthetic stable model. Times are medians over the steps of one run,
measured in this process; "ratio" = ours / reference (< 1: ours faster). One JSON line per
case on stdout. Run:  PYTHONPATH=python python benchmarks/bench_mpc.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from softkoop.control import DenseMPC, DenseQP, SparseMPC, lqr
from softkoop.linear_model import LinearModel
import _record

BIG = 1e20  # finite stand-in for ±inf where a solver does not take inf


def machine() -> str:
    proc = platform.processor() or platform.machine()
    model = ""
    try:
        with open("/proc/cpuinfo") as fh:
            model = next((l.split(":", 1)[1].strip() for l in fh if l.startswith("model name")), "")
    except OSError:
        pass
    return f"{proc} {model} ({os.cpu_count()} cores visible, shared)"


def emit(**kw):
    print(json.dumps(kw), flush=True)


def synthetic_model(N, m, p, seed, radius=0.97):
    """Stable random lifted model with C = [I 0] (the EDMD state-inclusive layout)."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(N, N))
    A *= radius / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.normal(size=(N, m)) / np.sqrt(m)
    C = np.hstack([np.eye(p), np.zeros((p, N - p))])
    return LinearModel(A, B, C)


def edmd_like_model(p, m, seed):
    """Delay-EDMD layout of the thesis arm (d = 1, degree 1): z = [y_k, y_{k-1}, u_{k-1}, 1],
    N = 2p + m + 1 (p = 18, m = 10 → N = 47). Only the p rows predicting y_{k+1} are "learned"
    (random, stable); the shift rows and the constant row are exact, so A is sparse."""
    rng = np.random.default_rng(seed)
    N = 2 * p + m + 1
    A = np.zeros((N, N))
    B = np.zeros((N, m))
    Qo, _ = np.linalg.qr(rng.normal(size=(p, p)))
    A[:p, :p] = 0.85 * Qo
    A[:p, p : 2 * p] = 0.1 * rng.normal(size=(p, p)) / np.sqrt(p)
    A[:p, 2 * p : 2 * p + m] = 0.1 * rng.normal(size=(p, m)) / np.sqrt(m)
    A[:p, -1] = 0.01 * rng.normal(size=p)
    A[p : 2 * p, :p] = np.eye(p)
    A[-1, -1] = 1.0
    B[:p] = rng.normal(size=(p, m)) / np.sqrt(m)
    B[2 * p : 2 * p + m] = np.eye(m)
    C = np.hstack([np.eye(p), np.zeros((p, N - p))])
    return LinearModel(A, B, C)


def references(model, steps, seed, every=60, amplitude=1.3):
    """Piecewise-constant references = steady outputs of random constant inputs, some of them
    outside the input box (so that saturation and Δu limits become active)."""
    rng = np.random.default_rng(seed)
    N = model.n_state
    free = np.abs(np.linalg.eigvals(model.A)) < 1 - 1e-9
    # Steady state of z = A z + B u (+ constant state held at 1 for the EDMD layout).
    M = np.eye(N) - model.A
    out = np.empty((steps, model.n_outputs))
    for k0 in range(0, steps, every):
        u = rng.uniform(-amplitude, amplitude, model.n_inputs)
        if free.all():
            z = np.linalg.solve(M, model.B @ u)
        else:
            z = np.linalg.lstsq(M[:-1, :-1], model.B[:-1] @ u + model.A[:-1, -1], rcond=None)[0]
            z = np.append(z, 1.0)
        out[k0 : k0 + every] = model.C @ z
    return out


def initial_state(model):
    z0 = np.zeros(model.n_state)
    if np.any(np.abs(np.linalg.eigvals(model.A)) >= 1 - 1e-9):
        z0[-1] = 1.0  # constant dictionary term
    return z0


def med_ms(t):
    return 1e3 * float(np.median(t))


# ----------------------------------------------------------------------------- competitors
def run_quadprog(H, G, F, L, U, steps, factorized=False):
    import quadprog

    rowsU = [np.isfinite(U[:, k]) for k in range(steps)]
    times, X = [], []
    Hq = np.linalg.inv(np.linalg.cholesky(H).T) if factorized else H  # R⁻¹ with H = RᵀR
    for k in range(steps):
        fu, fl = rowsU[k], np.isfinite(L[:, k])
        Cq = np.vstack([-G[fu], G[fl]]).T
        bq = np.concatenate([-U[fu, k], L[fl, k]])
        t0 = time.perf_counter()
        x = quadprog.solve_qp(Hq, -F[:, k], Cq, bq, 0, factorized)[0]
        times.append(time.perf_counter() - t0)
        X.append(x)
    return np.array(times), np.array(X).T


def run_daqp(H, G, F, L, U, steps, warm=True):
    import daqp

    nc = G.shape[0]
    times, X = [], []
    sense = np.zeros(nc, dtype=np.int32)
    lo_all, up_all = np.maximum(L, -1e30), np.minimum(U, 1e30)
    for k in range(steps):
        t0 = time.perf_counter()
        x, _, flag, info = daqp.solve(H, F[:, k], G, up_all[:, k], lo_all[:, k], sense.copy())
        times.append(time.perf_counter() - t0)
        if flag != 1:
            raise RuntimeError(f"daqp exitflag {flag} at step {k}")
        X.append(x)
        if warm:
            # DAQP's warm start: mark the previous active rows (sense = 1), shifted one stage is
            # not possible through this API, so the unshifted set is passed.
            sense = np.where(np.abs(info["lam"]) > 0, 1, 0).astype(np.int32)
    return np.array(times), np.array(X).T


def run_proxsuite(H, G, F, L, U, steps, eps=1e-9):
    import proxsuite

    n, nc = G.shape[1], G.shape[0]
    qp = proxsuite.proxqp.dense.QP(n, 0, nc)
    qp.settings.eps_abs = eps
    qp.settings.eps_rel = 0.0
    qp.settings.verbose = False
    qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
    lo_all, up_all = np.maximum(L, -BIG), np.minimum(U, BIG)
    times, X = [], []
    t0 = time.perf_counter()
    qp.init(H, F[:, 0], None, None, G, lo_all[:, 0], up_all[:, 0])
    setup = time.perf_counter() - t0
    for k in range(steps):
        t0 = time.perf_counter()
        if k > 0:
            qp.update(g=F[:, k], l=lo_all[:, k], u=up_all[:, k])
        qp.solve()
        times.append(time.perf_counter() - t0)
        X.append(qp.results.x.copy())
    return np.array(times), np.array(X).T, setup


def run_osqp(H, G, F, L, U, steps, eps=1e-9):
    import osqp

    prob = osqp.OSQP()
    lo_all, up_all = np.maximum(L, -BIG), np.minimum(U, BIG)
    t0 = time.perf_counter()
    prob.setup(
        sp.csc_matrix(np.triu(H)),
        F[:, 0],
        sp.csc_matrix(G),
        lo_all[:, 0],
        up_all[:, 0],
        eps_abs=eps,
        eps_rel=eps,
        max_iter=200000,
        polishing=True,
        verbose=False,
        warm_starting=True,
    )
    setup = time.perf_counter() - t0
    times, X = [], []
    for k in range(steps):
        t0 = time.perf_counter()
        prob.update(q=F[:, k], l=lo_all[:, k], u=up_all[:, k])
        res = prob.solve(raise_error=False)
        times.append(time.perf_counter() - t0)
        X.append(res.x.copy())
    return np.array(times), np.array(X).T, setup


# ----------------------------------------------------------------------------- our runs
def closed_loop_case(name, model, steps, comp_steps, kw, seed, osqp_eps):
    N, m = model.n_state, model.n_inputs
    refs = references(model, steps, seed)
    z0 = initial_state(model)
    u0 = np.zeros(m)
    t0 = time.perf_counter()
    mpc = DenseMPC(model, **kw)
    build = time.perf_counter() - t0
    log = mpc.run_receding_horizon(z0, refs, steps, u_prev=u0)
    assert set(log["status"]) == {"solved"}, set(log["status"])
    F, L, U = (np.asarray(log[k]) for k in ("f", "lower", "upper"))
    Xours = np.asarray(log["solutions"])
    H, _ = mpc.qp_matrices()
    G, _, _ = mpc.qp_constraints()
    n_act = [
        int(np.sum((G @ Xours[:, k] >= U[:, k] - 1e-9) | (G @ Xours[:, k] <= L[:, k] + 1e-9)))
        for k in range(steps)
    ]
    emit(
        case=f"{name}/build",
        n_vars=H.shape[0],
        n_constraints=G.shape[0],
        N=N,
        m=m,
        horizon=kw["horizon"],
        build_ms=1e3 * build,
        ratio=None,
        median_active=float(np.median(n_act)),
        max_active=int(np.max(n_act)),
    )

    # Python API: DenseMPC.solve_full per step (f/bounds build + QP + unit conversion).
    mpc_py = DenseMPC(model, **kw)
    z, up = z0.copy(), u0.copy()
    t_py = []
    dev_py = 0.0
    for k in range(steps):
        t1 = time.perf_counter()
        sol = mpc_py.solve_full(z, refs[k], u_prev=up)
        t_py.append(time.perf_counter() - t1)
        dev_py = max(dev_py, float(np.max(np.abs(sol.U_scaled - Xours[:, k]))))
        up = sol.U[0]
        z = model.A @ z + model.B @ up
    # Python API of the QP alone on the recorded sequence (warm start shifted by one stage).
    qp = DenseQP(H, G)
    rps = mpc.rows_per_stage
    t_qp, ws = [], None
    for k in range(steps):
        t1 = time.perf_counter()
        s = qp.solve(F[:, k], L[:, k], U[:, k], warm_start=ws)
        t_qp.append(time.perf_counter() - t1)
        ws = [(r - rps, sd) for r, sd in s.active if r >= rps]
    ours = {
        "ours_cpp_qp": np.asarray(log["solve_seconds"]),
        "ours_cpp_step": np.asarray(log["step_seconds"]),
        "ours_py_qp": np.array(t_qp),
        "ours_py_mpc": np.array(t_py),
    }
    for key, t in ours.items():
        emit(
            case=f"{name}/{key}",
            steps=steps,
            median_ms=med_ms(t),
            p90_ms=1e3 * float(np.quantile(t, 0.9)),
            max_ms=1e3 * float(np.max(t)),
            max_abs_dx=dev_py if key == "ours_py_mpc" else 0.0,
            median_iterations=float(np.median(log["iterations"])),
            ratio=1.0,
        )
    ours_ref = {k: med_ms(v[:comp_steps]) for k, v in ours.items()}

    results = {}
    cs = comp_steps
    runs = {
        "quadprog": lambda: run_quadprog(H, G, F, L, U, cs),
        "quadprog_factorized": lambda: run_quadprog(H, G, F, L, U, cs, factorized=True),
        "daqp_cold": lambda: run_daqp(H, G, F, L, U, cs, warm=False),
        "daqp_warm": lambda: run_daqp(H, G, F, L, U, cs, warm=True),
        "proxsuite": lambda: run_proxsuite(H, G, F, L, U, cs),
        "osqp": lambda: run_osqp(H, G, F, L, U, cs, eps=osqp_eps),
    }
    for solver, fn in runs.items():
        try:
            out = fn()
        except Exception as exc:  # a competitor failing is reported, not hidden
            emit(case=f"{name}/{solver}", error=repr(exc), ratio=None)
            continue
        t, X = out[0], out[1]
        dev = np.max(np.abs(X - Xours[:, :cs]), axis=0)
        dx = float(np.max(dev))
        results[solver] = med_ms(t)
        emit(
            case=f"{name}/{solver}",
            steps=cs,
            median_ms=med_ms(t),
            p90_ms=1e3 * float(np.quantile(t, 0.9)),
            setup_ms=1e3 * out[2] if len(out) > 2 else 0.0,
            max_abs_dx=dx,
            median_abs_dx=float(np.median(dev)),
            steps_dx_gt_1em6=int(np.sum(dev > 1e-6)),
            ours_py_qp_ms=ours_ref["ours_py_qp"],
            ratio=ours_ref["ours_py_qp"] / med_ms(t),
        )
    if results:
        best = min(results, key=results.get)
        emit(
            case=f"{name}/summary",
            fastest_competitor=best,
            fastest_ms=results[best],
            ours_cpp_qp_ms=ours_ref["ours_cpp_qp"],
            ours_py_qp_ms=ours_ref["ours_py_qp"],
            ours_py_mpc_ms=ours_ref["ours_py_mpc"],
            comparison_steps=cs,
            ratio=ours_ref["ours_py_qp"] / results[best],
            ratio_cpp=ours_ref["ours_cpp_qp"] / results[best],
            ratio_py_mpc=ours_ref["ours_py_mpc"] / results[best],
        )
    return mpc


def dense_vs_sparse(quick):
    """Build + one solve of the two forms over the horizon, on the sparse EDMD arm layout
    (N = 47, m = 10) and on a dense random model (N = 100, m = 5)."""
    cases = [
        (
            "arm47",
            edmd_like_model(18, 10, seed=3),
            [10, 25, 50] if quick else [10, 25, 50, 100, 150],
        ),
        ("dense100", synthetic_model(100, 5, 10, seed=3), [10, 25] if quick else [10, 25, 50]),
    ]
    for tag, model, horizons in cases:
        dense_vs_sparse_model(tag, model, horizons)


def dense_vs_sparse_model(tag, model, horizons):
    m = model.n_inputs
    for Nh in horizons:
        kw = dict(horizon=Nh, Q=1.0, R=1e-2, u_min=-1.0, u_max=1.0, du_max=0.3)
        z0 = initial_state(model)
        z0[: model.n_outputs] = 0.3
        r = references(model, 1, 5 + Nh)[0]
        t0 = time.perf_counter()
        d = DenseMPC(model, **kw)
        tb_d = time.perf_counter() - t0
        t0 = time.perf_counter()
        s = SparseMPC(model, **kw)
        tb_s = time.perf_counter() - t0
        reps = 3
        td, ts = [], []
        for _ in range(reps):
            t0 = time.perf_counter()
            Ud = d.solve_full(z0, r, u_prev=np.zeros(m), warm_start=False).U  # cold: one-shot use
            td.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            Us = s.solve(z0, r, u_prev=np.zeros(m))
            ts.append(time.perf_counter() - t0)
        emit(
            case=f"forms/{tag}_h{Nh}",
            sparse_kkt_size=s.kkt_size,
            horizon=Nh,
            dense_build_ms=1e3 * tb_d,
            sparse_build_ms=1e3 * tb_s,
            dense_solve_ms=med_ms(td),
            sparse_solve_ms=med_ms(ts),
            max_abs_dU=float(np.max(np.abs(Ud - Us))),
            dense_total_one_solve_ms=1e3 * tb_d + med_ms(td),
            sparse_total_one_solve_ms=1e3 * tb_s + med_ms(ts),
            ratio=(1e3 * tb_d + med_ms(td)) / (1e3 * tb_s + med_ms(ts)),
        )


def lqr_case(N, m, reps):
    rng = np.random.default_rng(7)
    A = rng.normal(size=(N, N))
    A *= 0.98 / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.normal(size=(N, m)) / np.sqrt(N)
    Q, R = np.eye(N), np.eye(m)
    t_ours, t_nock, t_sc = [], [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        K, P, info = lqr(A, B, Q, R, return_info=True)
        t_ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        lqr(A, B, Q, R, check_stabilizable=False)
        t_nock.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        P_ref = sla.solve_discrete_are(A, B, Q, R)
        t_sc.append(time.perf_counter() - t0)
    rel = float(np.linalg.norm(P - P_ref) / np.linalg.norm(P_ref))
    emit(
        case=f"lqr/N{N}_m{m}",
        ours_s=float(np.median(t_ours)),
        ours_no_pbh_check_s=float(np.median(t_nock)),
        scipy_s=float(np.median(t_sc)),
        rel_diff_P=rel,
        doubling_steps=info["iterations"],
        dare_residual=info["residual"],
        ratio=float(np.median(t_ours)) / float(np.median(t_sc)),
    )


def main():
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--quick", action="store_true", help="fewer steps (smoke run)")
    ap.add_argument("--skip-grid", action="store_true")
    ap.add_argument("--skip-lqr", action="store_true")
    ap.add_argument("--grid-competitor-steps", type=int, default=30)
    ap.add_argument(
        "--lqr-n",
        type=int,
        default=300,
        help="LQR size (816 = grid, scipy needs ~5 min there on 2 shared cores)",
    )
    ap.add_argument("--record", action="store_true", help=_record.HELP)
    args = ap.parse_args()
    if args.record:
        _record.tee_json_lines(__file__)
    emit(case="machine", machine=machine(), numpy=np.__version__, ratio=None)

    arm = edmd_like_model(18, 10, seed=1)
    arm_steps = 60 if args.quick else 300
    kw_arm = dict(horizon=25, Q=1.0, R=1e-3, u_min=-1.0, u_max=1.0, du_max=0.15)
    closed_loop_case("arm", arm, arm_steps, arm_steps, kw_arm, seed=2, osqp_eps=1e-9)

    dense_vs_sparse(args.quick)

    if not args.skip_grid:
        grid = synthetic_model(816, 40, 48, seed=11)
        grid_steps = 40 if args.quick else 200
        kw_grid = dict(horizon=25, Q=1.0, R=1e-3, u_min=-1.0, u_max=1.0, du_max=0.15)
        cs = min(args.grid_competitor_steps, grid_steps)
        closed_loop_case("grid", grid, grid_steps, cs, kw_grid, seed=12, osqp_eps=1e-9)
    if not args.skip_lqr:
        lqr_case(args.lqr_n, 40, reps=1)


if __name__ == "__main__":
    main()
