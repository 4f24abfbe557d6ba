"""EDMD accuracy on the thesis soft arm (thesis §2.2; issue 7 "Accuracy").

Thesis preset: 30 training + 6 validation trajectories of 20 s (Ts = 0.01 s, 2000 samples),
inputs constant per trajectory, uniform in [-1, 1]^10; EDMD with d = 1, degree 1 -> N = 47.
The eq. 2.14 error (L = 1 m, N_x = 18) is averaged over each validation trajectory (open-loop
prediction from the first d+1 samples). Also: piecewise-random inputs (held 0.5 s), and the
2x2 grid (`--grid`). One JSON line per case; the thesis figures are quoted in each line.
Run: PYTHONPATH=python python benchmarks/edmd_arm_accuracy.py [--grid] [--threads 2]
"""
from __future__ import annotations

import argparse
import json
import platform
import time
import warnings

import numpy as np

import softkoop.rod as rod
from softkoop.edmd import EDMD


def schedules(rng, n, T, m, hold=None):
    if hold is None:  # step inputs: one constant vector per trajectory
        return np.repeat(rng.uniform(-1, 1, (n, 1, m)), T, axis=1)
    blocks = rng.uniform(-1, 1, (n, T // hold + 1, m))
    return np.repeat(blocks, hold, axis=1)[:, :T]


def simulate(model, U, threads):
    res = rod.simulate_batch(model, U, threads=threads, progress=False)
    Y = np.asarray(res.y)  # (B, T+1, p)
    # Y[i][k] and U[i][k] at the same instant; the input after the last sample is unused.
    Uext = np.concatenate([U, U[:, -1:]], axis=1)
    return [Y[i] for i in range(len(Y))], [Uext[i] for i in range(len(Y))]


def evaluate(name, Ytr, Utr, Yva, Uva, thesis, **kw):
    kw.setdefault("degree", 1)
    est = EDMD(delays=1, **kw)
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        t0 = time.perf_counter()
        est.fit(Ytr, Utr)
        t_fit = time.perf_counter() - t0
    errs = est.score(Yva, Uva, per_trajectory=True)
    preds = est.predict(Yva, Uva)
    rmse_pts = np.sqrt(np.mean([(p - y) ** 2 for p, y in zip(preds, Yva)], axis=(0, 1)))
    line = {"case": name, "N": est.n_features_, "n_pairs": est.fit_info_["n_pairs"],
            "solver_used": est.fit_info_["solver_used"], "rank": est.fit_info_["rank"],
            "n_regressors": est.fit_info_["n_regressors"], "fit_s": t_fit,
            "err_mean_per_val_traj": errs.tolist(), "err_max": float(errs.max()),
            "err_min": float(errs.min()), "mean_rmse_m": float(np.sqrt(np.mean(rmse_pts ** 2))),
            "max_point_rmse_m": float(rmse_pts.max()), "warnings": [str(x.message)[:120] for x in w],
            "thesis": thesis, "machine": platform.processor() or platform.machine()}
    print(json.dumps(line), flush=True)
    return est


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=None)
    ap.add_argument("--grid", action="store_true", help="also the 2x2 grid case")
    ap.add_argument("--only-grid", action="store_true", help="skip the arm cases")
    ap.add_argument("--torque-scale", type=float, default=None,
                    help="override soft_arm(torque_scale=...) (preset: 30 N m per element)")
    ap.add_argument("--degree2", action="store_true", help="also fit degree-2 monomials")
    ap.add_argument("--no-piecewise", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    if args.only_grid:
        return grid_case(rng, args.threads)
    arm = rod.soft_arm() if args.torque_scale is None else rod.soft_arm(torque_scale=args.torque_scale)
    tag = "" if args.torque_scale is None else f"_torque{args.torque_scale:g}"
    m, T = arm.n_inputs, 2000
    t0 = time.perf_counter()
    Ytr, Utr = simulate(arm, schedules(rng, 30, T, m), args.threads)
    Yva, Uva = simulate(arm, schedules(rng, 6, T, m), args.threads)
    tips = np.array([y[-1, -3:] for y in Ytr])
    print(json.dumps({"case": "arm_data" + tag, "sim_s": time.perf_counter() - t0,
                      "n_outputs": int(Ytr[0].shape[1]), "torque_scale": arm.config["torque_scale"],
                      "final_tip_range_m": np.ptp(tips, axis=0).tolist()}), flush=True)
    thesis = {"err_max": 3.5e-3, "err_min": 6.78e-4, "target_err_max": 1e-3}
    evaluate("arm_step_inputs" + tag, Ytr, Utr, Yva, Uva, thesis)
    evaluate("arm_step_inputs_ridge1e-6" + tag, Ytr, Utr, Yva, Uva, thesis, alpha=1e-6)
    if args.degree2:
        evaluate("arm_step_inputs_degree2" + tag, Ytr, Utr, Yva, Uva, thesis, alpha=1e-6, degree=2)
    if args.no_piecewise:
        return
    Ptr, PUtr = simulate(arm, schedules(rng, 30, T, m, hold=50), args.threads)
    Pva, PUva = simulate(arm, schedules(rng, 6, T, m, hold=50), args.threads)
    evaluate("arm_piecewise_inputs" + tag, Ptr, PUtr, Pva, PUva, {"note": "not in the thesis"})
    est = EDMD(delays=1).fit(Ytr, Utr)
    cross = est.score(Pva, PUva, per_trajectory=True)
    print(json.dumps({"case": "arm_step_model_on_piecewise_validation" + tag,
                      "err_mean_per_val_traj": cross.tolist(), "err_max": float(cross.max())}),
          flush=True)
    if args.grid:
        grid_case(rng, args.threads)


def grid_case(rng, threads):
    """2x2 grid (216 outputs, 12 inputs, N = 445): 30 + 6 trajectories of 3 s, inputs held
    0.3 s. Thesis: EDMD mean RMSE 1.26 m (failed)."""
    grid = rod.grid(m=2)
    mg = grid.n_inputs
    t0 = time.perf_counter()
    Gtr, GUtr = simulate(grid, schedules(rng, 30, 300, mg, hold=30), threads)
    Gva, GUva = simulate(grid, schedules(rng, 6, 300, mg, hold=30), threads)
    print(json.dumps({"case": "grid_data", "sim_s": time.perf_counter() - t0,
                      "n_outputs": int(Gtr[0].shape[1])}), flush=True)
    evaluate("grid2x2_piecewise", Gtr, GUtr, Gva, GUva, {"mean_rmse_m": 1.26})
    evaluate("grid2x2_piecewise_ridge1e-6", Gtr, GUtr, Gva, GUva, {"mean_rmse_m": 1.26},
             alpha=1e-6)


if __name__ == "__main__":
    main()
