"""EDMD accuracy on the thesis soft arm and the 2x2 grid (thesis §2.2).

Thesis protocol: 30 training + 6 validation trajectories of 20 s (Ts = 0.01 s, 2000 samples),
inputs constant per trajectory ("step"), uniform in [-1, 1]^10; EDMD with d = 1, degree 1 ->
N = 47. The eq. 2.14 error (L = 1 m, N_x = 18) is averaged over each validation trajectory
(open-loop prediction from the first d+1 samples). Every case also has 30 + 6
piecewise-random trajectories (inputs held 0.5 s).

What it measures, per arm torque scale (``--scales``; the same input sequences at every scale,
so the scales differ only in amplitude):

* ``arm_scale``: the default fit; per-validation-trajectory errors; the error split into the
  bending-plane (x, y) and axial (z) coordinates; and the *affine steady-state floor*: the
  least-squares affine map u -> y_final fitted to all 36 step trajectories (in-sample, so
  optimistic). Every d / degree-1 model with a constant feature has a steady state affine in
  u, so the RMS over those 36 trajectories of its final-time eq.-2.14 error cannot be below
  this floor (``model_final_rms_36`` is that figure for the fitted model).
* ``arm_variant`` (``--variants-at``): structured/free, alpha, C, solver, fitting data
  (piecewise, step + piecewise, 4x more step trajectories), and extra rows outside the target's
  model class (d = 2, 5; degree 2; RBFs).
* ``grid`` (``--grid-forces``): the 2x2 grid, 30 + 6 trajectories of 3 s, inputs held 0.3 s.

Simulated data are cached as .npz under ``--cache`` (default runs/edmd_accuracy). One JSON line
per case; thesis figures are quoted. The full default run (all scales, variants incl. degree 2,
grid forces) took ~40 min on the shared 2 cores, mostly simulation and the degree-2 fits; a
quick look: ``--scales 1 3 --variants-at --grid-forces`` (~3 min). Run under ``nice``.
Run: PYTHONPATH=python python benchmarks/edmd_arm_accuracy.py [--scales 1 3 40] [--grid-forces 10 100]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
import warnings

import numpy as np

import softkoop.rod as rod
from softkoop.edmd import EDMD
import _record

THESIS_ARM = {"err_max": 3.5e-3, "err_min": 6.78e-4, "target_err_max": 1e-3}
THESIS_GRID = {"mean_rmse_m": 1.26}
MACHINE = platform.processor() or platform.machine()


def schedules(rng, n, T, m, hold=None):
    """(n, T, m) inputs: one constant vector per trajectory (hold None) or blocks held `hold`."""
    if hold is None:
        return np.repeat(rng.uniform(-1, 1, (n, 1, m)), T, axis=1)
    blocks = rng.uniform(-1, 1, (n, T // hold + 1, m))
    return np.repeat(blocks, hold, axis=1)[:, :T]


def as_pairs(Y, U):
    """Simulation layout (T+1 outputs, T inputs) -> lists with U[i][k] at the instant of Y[i][k]."""
    return [y for y in Y], [np.concatenate([u, u[-1:]]) for u in U]


def cached(path, make):
    if os.path.exists(path):
        with np.load(path) as f:
            return {k: f[k] for k in f.files}
    t0 = time.perf_counter()
    data = make()
    os.makedirs(os.path.dirname(path), exist_ok=True)
    np.savez(path, **data)
    data["sim_s"] = time.perf_counter() - t0
    return data


def arm_data(scale, cache, threads):
    """Step and piecewise training/validation sets at one torque scale (same inputs at every scale)."""

    def make():
        rng = np.random.default_rng(0)
        T, m = 2000, 10
        U = {
            "str": schedules(rng, 30, T, m),
            "sva": schedules(rng, 6, T, m),
            "ptr": schedules(rng, 30, T, m, 50),
            "pva": schedules(rng, 6, T, m, 50),
        }
        arm = rod.soft_arm(torque_scale=scale)
        out = {}
        for k, u in U.items():
            out["Y_" + k] = np.asarray(
                rod.simulate_batch(arm, u, threads=threads, progress=False).y
            )
            out["U_" + k] = u
        return out

    f = cached(os.path.join(cache, f"arm_ts{scale:g}.npz"), make)
    D = {k: as_pairs(f["Y_" + k], f["U_" + k]) for k in ("str", "sva", "ptr", "pva")}
    D["mix"] = (D["str"][0] + D["ptr"][0], D["str"][1] + D["ptr"][1])
    if "sim_s" in f:
        D["sim_s"] = f["sim_s"]
    return D


def arm_more(scale, cache, threads):
    """60 further step trajectories (seed 1) for the "more data" variant (90 in all)."""

    def make():
        U = np.repeat(np.random.default_rng(1).uniform(-1, 1, (60, 1, 10)), 2000, axis=1)
        arm = rod.soft_arm(torque_scale=scale)
        return {
            "Y": np.asarray(rod.simulate_batch(arm, U, threads=threads, progress=False).y),
            "U": U,
        }

    f = cached(os.path.join(cache, f"arm_more_ts{scale:g}.npz"), make)
    return as_pairs(f["Y"], f["U"])


def fit(Ytr, Utr, **kw):
    est = EDMD(**{"delays": 1, **kw})
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        t0 = time.perf_counter()
        est.fit(Ytr, Utr)
        t_fit = time.perf_counter() - t0
    info = {
        "N": est.n_features_,
        "rank": est.fit_info_["rank"],
        "n_regressors": est.fit_info_["n_regressors"],
        "solver_used": est.fit_info_["solver_used"],
        "fit_s": round(t_fit, 3),
        "n_warnings": len(w),
    }
    return est, info


def errors(est, Y, U):
    e = est.score(Y, U, per_trajectory=True)
    return {
        "per_traj": [float(f"{x:.3g}") for x in e],
        "max": float(f"{e.max():.3g}"),
        "min": float(f"{e.min():.3g}"),
        "mean": float(f"{e.mean():.3g}"),
    }


def split_xyz(est, Y, U):
    """RMS error over the prediction of the bending-plane (x, y) and axial (z) coordinates."""
    d = est.delays
    E = np.concatenate([(p - y)[d + 1 :] for p, y in zip(est.predict(Y, U), Y)])  # (K, 18)
    mse = np.mean(E**2, axis=0).reshape(-1, 3)
    tot = mse.sum()
    return {
        "rms_xy_m": float(np.sqrt(mse[:, :2].sum() / E.shape[1])),
        "rms_z_m": float(np.sqrt(mse[:, 2].sum() / E.shape[1])),
        "z_share_of_mse": float(mse[:, 2].sum() / tot) if tot > 0 else 0.0,
    }


def steady_state_floor(D):
    Ys = D["str"][0] + D["sva"][0]
    Us = D["str"][1] + D["sva"][1]
    Yf = np.array([y[-1] for y in Ys])
    V = np.hstack([np.array([u[0] for u in Us]), np.ones((len(Us), 1))])
    coef, *_ = np.linalg.lstsq(V, Yf, rcond=None)
    per = np.sqrt(np.mean((Yf - V @ coef) ** 2, axis=1))
    return float(np.sqrt(np.mean(per**2)))


def final_rms_36(est, D):
    Ys = D["str"][0] + D["sva"][0]
    Us = D["str"][1] + D["sva"][1]
    preds = est.predict(Ys, Us)
    per = [np.sqrt(np.mean((p[-1] - y[-1]) ** 2)) for p, y in zip(preds, Ys)]
    return float(np.sqrt(np.mean(np.square(per))))


def scale_case(scale, D):
    est, info = fit(*D["str"])
    pest, pinfo = fit(*D["ptr"])
    tips = np.array([y[-1, -3:] for y in D["str"][0]])
    line = {
        "case": "arm_scale",
        "torque_scale": scale,
        **info,
        "final_tip_range_m": np.ptp(tips, axis=0).round(4).tolist(),
        "step_val": errors(est, *D["sva"]),
        "step_val_split": split_xyz(est, *D["sva"]),
        "affine_steady_state_floor_rms_36": steady_state_floor(D),
        "model_final_rms_36": final_rms_36(est, D),
        "piecewise_trained_on_piecewise_val": errors(pest, *D["pva"]),
        "piecewise_val_split": split_xyz(pest, *D["pva"]),
        "step_trained_on_piecewise_val": errors(est, *D["pva"]),
        "thesis": THESIS_ARM,
        "machine": MACHINE,
    }
    if "sim_s" in D:
        line["sim_s"] = D["sim_s"]
    print(json.dumps(line), flush=True)


VARIANTS = [  # (name, training set, EDMD keyword arguments, inside the target's model class (d = 1, degree 1))
    ("default: structured, alpha 0, C select, cholesky (-> qr)", "str", {}, True),
    ("free fit", "str", {"structured": False}, True),
    ("solver qr", "str", {"solver": "qr"}, True),
    ("C by least squares", "str", {"C": "lstsq"}, True),
    ("alpha 1e-6", "str", {"alpha": 1e-6}, True),
    ("alpha 1e-3", "str", {"alpha": 1e-3}, True),
    ("alpha 0.1", "str", {"alpha": 0.1}, True),
    ("alpha 10", "str", {"alpha": 10.0}, True),
    ("train piecewise (30, hold 0.5 s)", "ptr", {}, True),
    ("train step + piecewise (60)", "mix", {}, True),
    ("train 90 step trajectories", "more", {}, True),
    ("d 2", "str", {"delays": 2}, False),
    ("d 5", "str", {"delays": 5}, False),
    ("piecewise-trained d 5", "ptr", {"delays": 5}, False),
    ("degree 2, alpha 1e-6", "str", {"degree": 2, "alpha": 1e-6}, False),
    ("piecewise-trained degree 2, alpha 1e-6", "ptr", {"degree": 2, "alpha": 1e-6}, False),
    (
        "thin-plate RBF x100, alpha 1e-6",
        "str",
        {"rbf": "thin_plate", "n_rbf": 100, "alpha": 1e-6},
        False,
    ),
    (
        "gaussian RBF x100, alpha 1e-6",
        "str",
        {"rbf": "gaussian", "n_rbf": 100, "alpha": 1e-6},
        False,
    ),
]


def variant_cases(scale, D, more, skip, only=()):
    for name, tr, kw, in_class in VARIANTS:
        if any(s in name for s in skip) or (only and name not in only):
            continue
        Ytr, Utr = (D["str"][0] + more[0], D["str"][1] + more[1]) if tr == "more" else D[tr]
        est, info = fit(Ytr, Utr, **kw)
        print(
            json.dumps(
                {
                    "case": "arm_variant",
                    "torque_scale": scale,
                    "variant": name,
                    "issue_model_class": in_class,
                    **info,
                    "step_val": errors(est, *D["sva"]),
                    "piecewise_val": errors(est, *D["pva"]),
                    "model_final_rms_36": final_rms_36(est, D),
                    "affine_steady_state_floor_rms_36": steady_state_floor(D),
                }
            ),
            flush=True,
        )


def grid_case(force, cache, threads):
    """2x2 grid (12 rods, 216 outputs, 12 inputs, d = 1 -> N = 445). Thesis: EDMD mean RMSE 1.26 m."""

    def make():
        rng = np.random.default_rng(0)
        g = rod.grid(m=2, force_scale=force)
        out = {}
        for k, n in (("tr", 30), ("va", 6)):
            U = schedules(rng, n, 300, g.n_inputs, hold=30)
            out["Y_" + k] = np.asarray(rod.simulate_batch(g, U, threads=threads, progress=False).y)
            out["U_" + k] = U
        return out

    f = cached(os.path.join(cache, f"grid2_f{force:g}.npz"), make)
    tr, va = as_pairs(f["Y_tr"], f["U_tr"]), as_pairs(f["Y_va"], f["U_va"])
    disp = np.concatenate([y - y[0] for y in tr[0]])
    for kw in ({}, {"alpha": 1e-6}):
        est, info = fit(*tr, **kw)
        preds = est.predict(*va)
        rmse_pts = np.sqrt(np.mean([(p - y) ** 2 for p, y in zip(preds, va[0])], axis=(0, 1)))
        print(
            json.dumps(
                {
                    "case": "grid2x2",
                    "force_scale_N": force,
                    "alpha": kw.get("alpha", 0.0),
                    **info,
                    "max_displacement_m": float(np.abs(disp).max()),
                    "rms_displacement_m": float(np.sqrt(np.mean(disp**2))),
                    "val": errors(est, *va),
                    "mean_rmse_m": float(np.sqrt(np.mean(rmse_pts**2))),
                    "max_point_rmse_m": float(rmse_pts.max()),
                    "sim_s": f.get("sim_s"),
                    "thesis": THESIS_GRID,
                    "machine": MACHINE,
                }
            ),
            flush=True,
        )


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--scales",
        type=float,
        nargs="*",
        default=[0.3, 1, 3, 10, 30, 40, 80],
        help="arm torque scales [N m per element] (preset 40; calibrated 80)",
    )
    ap.add_argument("--variants-at", type=float, nargs="*", default=[3, 40, 80])
    ap.add_argument(
        "--skip-variants",
        nargs="*",
        default=[],
        help="skip variants whose name contains one of these strings",
    )
    ap.add_argument(
        "--only-variants",
        nargs="*",
        default=[],
        help="run only the variants with exactly these names",
    )
    ap.add_argument(
        "--grid-forces",
        type=float,
        nargs="*",
        default=[10, 100],
        help="2x2 grid force scales [N] (preset 10)",
    )
    ap.add_argument("--cache", default=os.path.join("runs", "edmd_accuracy"))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--record", action="store_true", help=_record.HELP)
    args = ap.parse_args()
    if args.record:
        _record.tee_json_lines(__file__)
    for s in args.scales:
        scale_case(s, arm_data(s, args.cache, args.threads))
    for s in args.variants_at:
        variant_cases(
            s,
            arm_data(s, args.cache, args.threads),
            arm_more(s, args.cache, args.threads),
            args.skip_variants,
            args.only_variants,
        )
    for f in args.grid_forces:
        grid_case(f, args.cache, args.threads)


if __name__ == "__main__":
    main()
