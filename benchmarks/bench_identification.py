"""Identification accuracy of the model forms on the soft arm's data sets.

Datasets (simulated in memory with softkoop.data, cached as .npz under --cache):
  thesis_edmd  configs/data_edmd.toml with torque_scale 2.6 (30 + 6 step trajectories, 20 s)
  thesis_deep  configs/data_deep_accuracy.toml (800 + 200 piecewise trajectories, 300 steps);
               --quick uses its first --deep-train training and --deep-test held-out ones
  job          the main job's open-loop set (configs/arm_csu.toml's [data] section)
  closed_loop  the robustness suite's arm (torque 80): trained on its task-agnostic open-loop data
               (seed 0), tested on closed-loop runs of the model-only controller
               (softkoop.model_only) tracking random reachable references with ±0.02
               exploration (softkoop.closed_loop_identification, one round)

Models: EDMD (d = 1, 2; degree 1, 2; thin-plate RBFs), bilinear EDMD, kinematic linear and
kinematic bilinear (softkoop.kinematic_model, exact forward-kinematics read-out), the deep
model with linear and bilinear latent dynamics (_deep_forms.py, --deep-epochs), plus one
"physics_floor" line per dataset: the plant against itself under 1e-9 input noise.

Figures per (dataset, model), on the held-out trajectories (physical units, m):
  eq214_mean_max / _min  thesis eq. 2.14 averaged over each trajectory's open-loop prediction
                         from its first d + 1 samples; worst / best trajectory
  rmse_H (H = 10, 25, 100, 300)  RMSE of the worst tracking point over H-sample open-loop
                         rollouts started at every 25th sample, averaged over the windows,
                         worst trajectory; null when the trajectories are shorter than H
  rmse_overall           RMSE over all outputs and samples of the full rollouts (pooled)
  fit_s                  wall time of the fit; step_us: wall time per step of one full rollout
The physics floor's rollouts all start at t = 0 (the noisy run against the clean one), so its
windowed figures include the error accumulated before the window.

One JSON line per (dataset, model) on stdout and appended to --out (default
benchmarks/results/identification.jsonl) with the commit and the machine.
Run: PYTHONPATH=python python benchmarks/bench_identification.py [--quick] [--datasets ...]
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

from _record import commit  # benchmarks/ is the script's directory
from bench_mpc import machine

ROOT = Path(__file__).resolve().parents[1]
HORIZONS = (10, 25, 100, 300)
WINDOW_STRIDE = 25
FLOOR_NOISE = 1e-9
ROUNDS_SEED = 1  # closed-loop training rounds; the held-out closed-loop runs use seed 0
SETTLED_MOTION = 0.1  # m over the last 0.1 s: a held-out closed-loop run that settled
HORIZON_TOL = 0.01  # m: the horizon at which the windowed error passes 1 cm
QUICK_SKIP = (
    "edmd_d1_deg2",
    "kinematic_linear_d1_deg2",
    "deep_linear",
    "deep_bilinear",
    "deep_kinematic",
    "deep_bilinear_kinematic",
)  # N = 1128: minutes per fit on the larger sets; deep training: minutes per epoch budget


# ---------------------------------------------------------------------------------- data
def dataset_config(name: str) -> dict:
    from softkoop.config import load_toml
    from softkoop.data.config import resolve_dataset_config

    if name == "thesis_edmd":
        raw = load_toml(ROOT / "configs/data_edmd.toml")
        raw.setdefault("system", {}).setdefault("overrides", {})["torque_scale"] = 2.6
    elif name == "thesis_deep":
        raw = load_toml(ROOT / "configs/data_deep_accuracy.toml")
    elif name == "job":
        raw = load_toml(ROOT / "configs/arm_csu.toml")["data"]
    else:
        raise ValueError(f"dataset: unknown {name!r}")
    return resolve_dataset_config(raw)


def simulate(cfg: dict, indices, threads: int, noise: float = 0.0):
    from softkoop.data.generate import _n_steps
    from softkoop.data.schedules import Schedule
    from softkoop.data.systems import build_model, simulate_batch

    model = build_model(cfg["system"])
    n_steps = _n_steps(cfg["dataset"], model.sample_dt)
    U = Schedule.from_config(cfg["schedule"]).sample_batch(
        n_steps, model.n_inputs, model.sample_dt, cfg["dataset"]["seed"], indices
    )
    if noise:
        U = U + noise * np.random.default_rng(12345).standard_normal(U.shape)
    Y = simulate_batch(model, cfg["system"]["kind"], U, threads=threads)["y"]
    return model, Y, U


def closed_loop_dataset(args, n_runs: int = 8, run_steps: int = 300):
    """The ``closed_loop`` set: the suite's open-loop training data, closed-loop test runs."""
    from softkoop.closed_loop_identification import closed_loop_identification
    from softkoop.kinematic_model import KinematicEDMD
    from softkoop.model_only import model_only_controller
    from softkoop.rod import simulate_batch
    from softkoop.tasks.robustness_models import IdentificationSettings, identification_data
    from softkoop.tasks.robustness_scenarios import plant_model

    rod_model = plant_model("arm")

    def make():
        t0 = time.perf_counter()
        Ytr, Utr = identification_data(rod_model, 0, IdentificationSettings(), args.threads)
        ident = closed_loop_identification(
            rod_model,
            lambda fit, d: model_only_controller(rod_model, *d),
            lambda Y, U: KinematicEDMD(rod_model, delays=2).fit(Y, U),
            (Ytr, Utr),
            seed=0,
            rounds=1,
            runs_per_round=n_runs,
            run_steps=run_steps,
            threads=args.threads,
        )
        n0 = ident.open_loop
        Ute = np.array([u[:-1] for u in ident.U[n0:]])
        noisy = Ute + FLOOR_NOISE * np.random.default_rng(12345).standard_normal(Ute.shape)
        return {
            "Ytr": np.array(Ytr),
            "Utr": np.array([u[:-1] for u in Utr]),
            "Yte": np.array(ident.Y[n0:]),
            "Ute": Ute,
            "Yfloor": np.asarray(
                simulate_batch(rod_model, noisy, threads=args.threads, progress=False).y
            ),
            "sim_s": np.array(time.perf_counter() - t0),
        }

    data = _cached(Path(args.cache) / f"closed_loop_{n_runs}_{run_steps}.npz", make)

    def make_rounds():
        # Training rounds: their own seed, so their references and exploration noise are
        # disjoint from the held-out runs' (seed 0, round 1).
        t0 = time.perf_counter()
        ident = closed_loop_identification(
            rod_model,
            lambda fit, d: model_only_controller(rod_model, *d),
            lambda Y, U: KinematicEDMD(rod_model, delays=2).fit(Y, U),
            (list(data["Ytr"]), [np.vstack([u, u[-1:]]) for u in data["Utr"]]),
            seed=ROUNDS_SEED,
            rounds=args.rounds,
            runs_per_round=args.runs_per_round,
            run_steps=run_steps,
            threads=args.threads,
        )
        n0 = ident.open_loop
        return {
            "Yrounds": np.array(ident.Y[n0:]),
            "Urounds": np.array([u[:-1] for u in ident.U[n0:]]),
            "rounds_s": np.array(time.perf_counter() - t0),
        }

    if args.rounds:
        name = f"closed_loop_rounds_s{ROUNDS_SEED}_{args.rounds}x{args.runs_per_round}_{run_steps}"
        data.update(_cached(Path(args.cache) / f"{name}.npz", make_rounds))
    data["model"] = rod_model
    return data


def settled_runs(Y, window: int = 10, tol: float = SETTLED_MOTION):
    """Per run: True when its largest tracking-point motion over the last ``window`` samples is
    at most ``tol`` metres (a run that settles), False for a run still whirling."""
    P = np.asarray(Y).reshape(len(Y), np.shape(Y)[1], -1, 3)
    motion = np.linalg.norm(P[:, -1] - P[:, -1 - window], axis=2).max(axis=1)
    return motion <= tol, motion


def _cached(path: Path, make) -> dict:
    """The arrays saved at ``path``, or ``make()``'s, saved there first."""
    if path.exists():
        with np.load(path) as f:
            return {k: f[k] for k in f.files}
    data = make()
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **data)
    return data


def load_dataset(name: str, args):
    if name == "closed_loop":
        return closed_loop_dataset(args)
    cfg = dataset_config(name)
    if args.muscle_profile:
        cfg["system"]["overrides"]["muscle_profile"] = args.muscle_profile
    ds = cfg["dataset"]
    n_train, n_val = ds["n_train"], ds["n_validation"]
    if name == "thesis_deep" and args.quick:
        train, test = range(args.deep_train), range(n_train, n_train + args.deep_test)
    else:
        train, test = range(n_train), range(n_train, n_train + n_val)
    if args.floor_only:  # the floor needs the held-out trajectories only
        train = range(0)
    from softkoop.data.systems import build_model

    rod_model = build_model(cfg["system"])
    profile = rod_model.config.get("muscle_profile", "current")
    cache = Path(args.cache) / f"{name}_{len(train)}_{len(test)}_{profile}.npz"

    def make():
        t0 = time.perf_counter()
        model, Y, U = simulate(cfg, list(train) + list(test), args.threads)
        _, Yn, _ = simulate(cfg, list(test), args.threads, noise=FLOOR_NOISE)
        return {
            "Ytr": Y[: len(train)],
            "Utr": U[: len(train)],
            "Yte": Y[len(train) :],
            "Ute": U[len(train) :],
            "Yfloor": Yn,
            "sim_s": np.array(time.perf_counter() - t0),
        }

    data = _cached(cache, make)
    data["model"] = rod_model
    data["config"] = cfg
    return data


# ---------------------------------------------------------------------------------- metrics
def _window_rmse(pred, true, n_points):
    """Worst tracking point's RMSE over one window: pred/true (H, 3 n_points)."""
    err = (pred - true).reshape(pred.shape[0], n_points, 3)
    return float(np.sqrt((err**2).sum(axis=2).mean(axis=0)).max())


def metrics_of_rollouts(full_pred, Yte, windows, d):
    """full_pred: per trajectory (T+1-d, p) rollout from sample d (row 0 = y_d);
    windows: {H: per trajectory list of (pred (H, p), true (H, p))}."""
    from softkoop.edmd import prediction_error

    n_points = Yte[0].shape[1] // 3
    eq = [prediction_error(p[1:], y[d + 1 :]).mean() for p, y in zip(full_pred, Yte)]
    sq = np.concatenate([((p[1:] - y[d + 1 :]) ** 2).ravel() for p, y in zip(full_pred, Yte)])
    out = {
        "eq214_mean_max": float(np.max(eq)),
        "eq214_mean_min": float(np.min(eq)),
        "rmse_overall": float(np.sqrt(sq.mean())),
    }
    for H in HORIZONS:
        per_traj = [np.mean([_window_rmse(p, t, n_points) for p, t in w]) for w in windows[H] if w]
        out[f"rmse_{H}"] = float(np.max(per_traj)) if per_traj else None
    return out


def evaluate(model, Yte, Ute):
    """Open-loop rollouts of a protocol model on held-out physical trajectories."""
    d = model.n_delays
    full, windows = [], {H: [] for H in HORIZONS}
    step_us = None
    for y, u in zip(Yte, Ute):
        z0 = model.lift(y[: d + 1], u[:d])
        us = model.u_scaler.transform(u)
        t0 = time.perf_counter()
        ys = model.simulate(z0, us[d:])
        dt = time.perf_counter() - t0
        step_us = (
            dt / us[d:].shape[0] * 1e6
            if step_us is None
            else min(step_us, dt / us[d:].shape[0] * 1e6)
        )
        full.append(model.y_scaler.inverse_transform(ys))
        T = u.shape[0]
        for H in HORIZONS:
            starts = list(range(d, T - H + 1, WINDOW_STRIDE))
            if not starts:
                windows[H].append([])
                continue
            Z0 = np.array([model.lift(y[s - d : s + 1], u[s - d : s]) for s in starts])
            Ub = np.array([us[s : s + H] for s in starts])
            Yb = model.y_scaler.inverse_transform(model.simulate_batch(Z0, Ub))
            windows[H].append([(Yb[i, 1:], y[s + 1 : s + H + 1]) for i, s in enumerate(starts)])
    out = metrics_of_rollouts(full, Yte, windows, d)
    out["step_us"] = step_us
    out["horizon_1cm"] = horizon_passing(windows[100], n_points=Yte[0].shape[1] // 3)
    return out


def horizon_passing(windows, n_points, tol: float = HORIZON_TOL):
    """The first horizon H (samples) at which the worst trajectory's windowed error passes
    ``tol``: per window the worst tracking point's RMSE over its first H samples, averaged over
    the windows (the rmse_H figure on the windows long enough for the longest H). None when the
    error stays within ``tol`` over the whole window length (or no window fits)."""
    curves = []
    for w in windows:
        if not w:
            continue
        per = []
        for pred, true in w:
            sq = (((pred - true).reshape(pred.shape[0], n_points, 3)) ** 2).sum(axis=2)
            prefix = np.cumsum(sq, axis=0) / np.arange(1, sq.shape[0] + 1)[:, None]
            per.append(np.sqrt(prefix).max(axis=1))
        curves.append(np.mean(per, axis=0))
    if not curves:
        return None
    over = np.flatnonzero(np.max(curves, axis=0) > tol)
    return int(over[0] + 1) if over.size else None


def physics_floor(Yte, Yfloor):
    windows = {}
    for H in HORIZONS:
        windows[H] = []
        for yn, y in zip(Yfloor, Yte):
            T = y.shape[0] - 1
            windows[H].append(
                [
                    (yn[s + 1 : s + H + 1], y[s + 1 : s + H + 1])
                    for s in range(0, T - H + 1, WINDOW_STRIDE)
                ]
            )
    return metrics_of_rollouts(list(Yfloor), list(Yte), windows, 0)


# ---------------------------------------------------------------------------------- models
def estimators(rod_model, deep_epochs: int = 20, threads: int = 2):
    from _deep_forms import deep_forms
    from softkoop.bilinear import BilinearEDMD
    from softkoop.edmd import EDMD
    from softkoop.kinematic_model import KinematicEDMD

    return {
        "edmd_d1": lambda: EDMD(delays=1),
        "edmd_d2": lambda: EDMD(delays=2),
        "edmd_d1_deg2": lambda: EDMD(delays=1, degree=2, alpha=1e-6),  # not in --quick
        "edmd_d1_rbf": lambda: EDMD(delays=1, rbf="thin_plate", n_rbf=40),
        "edmd_bilinear_d1": lambda: BilinearEDMD(delays=1, alpha=1e-6),
        "kinematic_linear_d1": lambda: KinematicEDMD(rod_model, "linear", delays=1),
        "kinematic_linear_d2": lambda: KinematicEDMD(rod_model, "linear", delays=2),
        "kinematic_linear_d1_rbf": lambda: KinematicEDMD(
            rod_model, "linear", delays=1, rbf="thin_plate", n_rbf=40
        ),
        "kinematic_linear_d1_deg2": lambda: KinematicEDMD(
            rod_model, "linear", delays=1, degree=2, alpha=1e-6
        ),  # not in --quick
        "kinematic_bilinear_d1": lambda: KinematicEDMD(rod_model, "bilinear", delays=1, alpha=1e-6),
        # closed_loop only: trained on the open-loop data plus the closed-loop training rounds
        "edmd_d2_rounds": lambda: EDMD(delays=2),
        "kinematic_linear_d2_rounds": lambda: KinematicEDMD(rod_model, "linear", delays=2),
        **deep_forms(rod_model, deep_epochs, threads),  # not in --quick
    }


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--quick", action="store_true", help="thesis_deep subsampled (--deep-train/--deep-test)"
    )
    ap.add_argument("--datasets", nargs="+", default=["thesis_edmd", "thesis_deep", "job"])
    ap.add_argument("--models", nargs="+", default=None, help="subset of the model names")
    ap.add_argument("--deep-train", type=int, default=200)
    ap.add_argument("--deep-test", type=int, default=50)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--deep-epochs", type=int, default=20, help="training epochs of the deep forms")
    ap.add_argument(
        "--muscle-profile",
        choices=["material", "current"],
        default=None,
        help="override the arm's muscle_profile (default: the preset's)",
    )
    ap.add_argument("--floor-only", action="store_true", help="only the physics_floor lines")
    ap.add_argument(
        "--rounds", type=int, default=2, help="closed_loop: closed-loop training rounds (0: none)"
    )
    ap.add_argument("--runs-per-round", type=int, default=8, help="closed_loop: runs per round")
    ap.add_argument("--cache", default=str(ROOT / "runs/bench_identification"))
    ap.add_argument("--out", default=str(ROOT / "benchmarks/results/identification.jsonl"))
    args = ap.parse_args(argv)
    meta = {"commit": commit(), "machine": machine(), "quick": bool(args.quick)}
    out = open(args.out, "a") if args.out else None

    def emit(rec):
        line = json.dumps({**rec, **meta})
        print(line, flush=True)
        if out:
            out.write(line + "\n")
            out.flush()

    for name in args.datasets:
        data = load_dataset(name, args)
        sizes = {
            "n_train": int(len(data["Ytr"])),
            "n_test": int(len(data["Yte"])),
            "n_samples": int(data["Yte"].shape[1]),
            "muscle_profile": data["model"].config.get("muscle_profile", "current"),
        }
        # closed_loop: the held-out runs that settle and those still whirling, reported apart
        subsets = {"all": np.arange(len(data["Yte"]))}
        if name == "closed_loop":
            settled, motion = settled_runs(data["Yte"])
            subsets["settled"] = np.flatnonzero(settled)
            subsets["whirling"] = np.flatnonzero(~settled)
            sizes["final_motion_m"] = [round(float(x), 4) for x in motion]
        emit(
            {
                "dataset": name,
                "model": "physics_floor",
                **physics_floor(data["Yte"], data["Yfloor"]),
                "fit_s": None,
                "step_us": None,
                "input_noise": FLOOR_NOISE,
                **sizes,
            }
        )
        for mname, make in estimators(data["model"], args.deep_epochs, args.threads).items():
            if args.floor_only or (args.models and mname not in args.models):
                continue
            if args.quick and mname in QUICK_SKIP and not args.models:
                continue
            Ytr, Utr = list(data["Ytr"]), list(data["Utr"])
            if mname.endswith("_rounds"):
                if "Yrounds" not in data:
                    continue  # no closed-loop training rounds on this data set
                Ytr += list(data["Yrounds"])
                Utr += list(data["Urounds"])
                rounds_info = {
                    "train_rounds": args.rounds,
                    "runs_per_round": args.runs_per_round,
                    "rounds_seed": ROUNDS_SEED,
                }
            else:
                rounds_info = {}
            est = make()
            with warnings.catch_warnings(record=True) as caught:
                warnings.simplefilter("always")
                t0 = time.perf_counter()
                try:
                    est.fit(Ytr, Utr)
                except (
                    Exception
                ) as exc:  # a form that cannot be fitted here is reported, not hidden
                    emit(
                        {
                            "dataset": name,
                            "model": mname,
                            "error": f"{type(exc).__name__}: {exc}",
                            **sizes,
                        }
                    )
                    continue
                fit_s = time.perf_counter() - t0
            for subset, idx in subsets.items():
                if not idx.size:
                    continue
                try:
                    rec = evaluate(est.model_, list(data["Yte"][idx]), list(data["Ute"][idx]))
                except Exception as exc:
                    rec = {"error": f"{type(exc).__name__}: {exc}"}
                emit(
                    {
                        "dataset": name,
                        "model": mname,
                        **rec,
                        "fit_s": fit_s,
                        "n_state": int(est.model_.n_state),
                        **({"deep": est.info_} if hasattr(est, "info_") else {}),
                        "warnings": sorted({str(w.message)[:120] for w in caught}),
                        **sizes,
                        "n_train": len(Ytr),
                        **rounds_info,
                        **(
                            {"test_subset": subset, "n_test": int(idx.size)}
                            if len(subsets) > 1
                            else {}
                        ),
                    }
                )
    if out:
        out.close()


if __name__ == "__main__":
    main()
