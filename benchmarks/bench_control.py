"""Robustness suite of the model-only controller on the physics plant (the soft arm).

The controller sees only the reference (tracking-point positions shot on the physics: reference
generation), the measured outputs (noisy in the ``noise`` scenario) and its own inputs. Its model
is an EDMD model of task-agnostic open-loop data (random piecewise-constant inputs); the
controller is :class:`softkoop.offset_free.OffsetFreeMPC` (Kalman filter with disturbance
states, steady-state target, dense MPC on the deviations). It never calls the simulator nor reads
its state.

Tasks: the arm's tip set point, letters C, S, U. Scenarios (all ``--duration`` s, the step at
``--step-s``):

* ``nominal``;
* ``input_bias``: +0.05 on every input from the step on;
* ``tip_load``: a 2 N point force in −x at the tip from the step on (an EndpointForces forcing
  added to the running plant's rod system);
* ``noise``: Gaussian σ = 1 mm on every output, every sample;
* ``mismatch``: plant Young's modulus +20 % and damping ×1.5 against the plant that made the data.

One JSON line per run (task, scenario, seed, worst_rmse_m, time_to_1cm_s, recovery_s,
ctrl_ms_median, ctrl_ms_max, qp_failures, controller, commit, machine) is appended to
``--out``; ``--page`` writes the median/worst table over seeds. ``--quick``: seeds 0–1, the tip.

    PYTHONPATH=python python3 benchmarks/bench_control.py --quick
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
TASKS = ("tip", "C", "S", "U")
SCENARIOS = ("nominal", "input_bias", "tip_load", "noise", "mismatch")
TIP_TARGET = np.array([0.1, 0.2, 0.3])


# ---------------------------------------------------------------------------------- setup
def plant_model(mismatch: bool = False):
    import softkoop.rod as rod

    base = rod.soft_arm(torque_scale=80.0)
    if not mismatch:
        return base
    cfg = base.config
    return base.with_overrides(
        youngs_modulus=1.2 * float(cfg["youngs_modulus"]),
        damping_constant=1.5 * float(cfg["damping_constant"]),
    )


def identification_data(
    model, seed: int, n_traj: int, n_steps: int, amplitude: float, hold_s: float, threads: int
):
    """Task-agnostic open-loop data: random piecewise-constant inputs from rest."""
    import softkoop.rod as rod
    from softkoop.data.schedules import piecewise_constant

    rng = np.random.default_rng(1000 + seed)
    hold = max(1, int(round(hold_s / model.sample_dt)))
    U = np.stack(
        [
            piecewise_constant(n_steps, model.n_inputs, rng, hold_steps=hold, amplitude=amplitude)
            for _ in range(n_traj)
        ]
    )
    Y = np.asarray(rod.simulate_batch(model, U, threads=threads, progress=False).y)
    return list(Y), [np.vstack([u, u[-1:]]) for u in U]


def references(model, tasks, seed: int, threads: int) -> dict:
    """Reachable references by the arm's planar statics and a hold on the physics plant."""
    from softkoop import shapes

    statics = shapes.ArmPlanarStatics(model.config)
    n_el, L, ncp = statics.n, statics.length, statics.n_control_points
    s_nodes = np.linspace(0.0, L, n_el + 1)
    final = shapes.RodSteadyState(model, damping_constant=2.5, settle_s=4.0, threads=threads)
    out = {}
    shot_inputs.clear()
    for task in tasks:
        if task == "tip":
            phi = float(np.arctan2(TIP_TARGET[1], TIP_TARGET[0]))
            cs, sn = np.cos(phi), np.sin(phi)
            dense = np.zeros((n_el + 1, 2))
            dense[-1] = [np.hypot(TIP_TARGET[0], TIP_TARGET[1]), TIP_TARGET[2]]
            w = np.zeros(n_el + 1)
            w[-1] = 1.0
            fit = statics.fit(
                dense,
                weights=w,
                bound=1.0 / max(abs(cs), abs(sn)),
                n_starts=60,
                seed=seed,
                prefer_small=True,
            )
        else:
            phi, cs, sn = 0.0, 1.0, 0.0
            dense = shapes.letter_curve(task, s_nodes, length=L, base_fraction=0.2)[:, [0, 2]]
            fit = statics.fit(dense, bound=1.0, n_starts=60, seed=seed)
        rot = np.array([[cs, -sn, 0.0], [sn, cs, 0.0], [0.0, 0.0, 1.0]])
        planar = np.concatenate([np.zeros(ncp), fit.values])
        ref = final(planar[None])[0] @ rot.T
        if task == "tip":
            ref[-1] = TIP_TARGET  # reachable by construction: the set point is tracked as given
        out[task] = ref.reshape(-1)
        shot_inputs[task] = np.concatenate([-sn * fit.values, cs * fit.values])
    return out


# The shot inputs u* of each task (reference generation's by-product). Only the
# "local_data" option uses them, to build plant-knowledge data; the model-only controllers never do.
shot_inputs: dict = {}


def local_data(
    model,
    u_star,
    seed: int,
    threads: int,
    *,
    n_traj: int = 32,
    duration_s: float = 2.0,
    amplitude: float = 0.05,
    hold_s: float = 0.2,
    end_scale=(0.8, 1.1),
):
    """Plant-knowledge data around a task (as the main job's task-local banks): ramps from rest
    to c·u* (c uniform in ``end_scale``) with ±``amplitude`` input steps held ``hold_s``."""
    import softkoop.rod as rod

    rng = np.random.default_rng(9000 + seed)
    dt = float(model.sample_dt)
    n = int(round(duration_s / dt))
    hold = max(1, int(round(hold_s / dt)))
    U = np.empty((n_traj, n, model.n_inputs))
    for i in range(n_traj):
        ramp = np.minimum(1.0, np.arange(1, n + 1) / max(1, int(rng.uniform(0.3, 1.5) / dt)))
        levels = rng.uniform(-amplitude, amplitude, (int(np.ceil(n / hold)), model.n_inputs))
        U[i] = np.clip(
            rng.uniform(*end_scale) * ramp[:, None] * u_star[None]
            + np.repeat(levels, hold, axis=0)[:n],
            -1.0,
            1.0,
        )
    Y = np.asarray(rod.simulate_batch(model, U, threads=threads, progress=False).y)
    return list(Y), [np.vstack([u, u[-1:]]) for u in U]


# ---------------------------------------------------------------------------------- loop
def switch_to_loaded(sim, plant, force) -> None:
    """Apply a constant tip force from now on: a system built with the force (the arm's
    ``tip_force`` config entry) takes over the running system's kinematic state and time."""
    from softkoop.rod.model import RodModel

    loaded = RodModel(plant.kind, {**plant.config, "tip_force": [float(f) for f in force]}).system()
    old = sim._system  # the simulator's running system (benchmark-only access)
    for view in ("position", "velocity", "omega", "director"):
        getattr(loaded, view)(0)[...] = getattr(old, view)(0)
    loaded.time = old.time
    sim._system = loaded


def run_loop(
    plant,
    controller,
    reference,
    rest,
    *,
    n_steps: int,
    ramp_steps: int,
    step_k: int,
    scenario: str,
    rng,
    noise_sigma: float = 1e-3,
    bias: float = 0.05,
    tip_force: float = 2.0,
):
    """Closed loop: the controller gets (noisy) outputs and a reference ramped from rest."""
    sim = plant.simulator()
    sim.reset()
    p = reference.shape[0]
    Y = np.empty((n_steps + 1, p))
    Y[0] = sim.y
    for k in range(n_steps):
        if scenario == "tip_load" and k == step_k:
            switch_to_loaded(sim, plant, np.array([-tip_force, 0.0, 0.0]))
        y_meas = Y[k] + (noise_sigma * rng.normal(size=p) if scenario == "noise" else 0.0)
        s = min(1.0, (k + 1) / ramp_steps) if ramp_steps else 1.0
        r = rest + s * (reference - rest)
        u = controller.control(y_meas, r)
        u_applied = u + bias if (scenario == "input_bias" and k >= step_k) else u
        Y[k + 1] = sim.step_sample(u_applied)
    return Y


def metrics(task, Y, reference, dt, step_k, final_window, scenario):
    from softkoop import closed_loop as cl

    t = dt * np.arange(Y.shape[0])
    P = Y.reshape(Y.shape[0], -1, 3)
    R = reference.reshape(-1, 3)
    rmse = cl.tracking_rmse(Y, reference, window=final_window)
    out = {"worst_rmse_m": cl.worst_rmse(rmse[1:])}  # the clamped base point cannot move
    if task == "tip":
        dist = cl.point_distance(Y, TIP_TARGET)
        out["time_to_1cm_s"] = cl.time_to_within(t, dist, 0.01)
        out["tip_final_m"] = float(dist[-1])
        tol = 0.01
    else:
        dist = np.linalg.norm(P[:, 1:] - R[None, 1:], axis=2).max(axis=1)
        out["time_to_1cm_s"] = None
        tol = 0.005
    if scenario in ("input_bias", "tip_load"):
        rec = cl.time_to_within(t[step_k:], dist[step_k:], tol)
        out["recovery_s"] = rec
    else:
        out["recovery_s"] = None
    return out


def make_controller(fit, data, *, option: str, w_d: float = 1e-4):
    """The controller of ``option``: "model_only" (OffsetFreeMPC, output disturbance),
    "input_bias_model" (input disturbance), "online_rls" (model_only with the model adapted
    online by RLS every 25 samples), "local_data" (the model_only controller on an EDMD model
    of plant-knowledge data around the task's shot inputs: not model-only, for comparison)."""
    import warnings

    from softkoop.adaptation import OnlineAdaptation
    from softkoop.offset_free import OffsetFreeMPC

    lm = fit.model_
    p = lm.n_outputs
    q = np.ones(p)
    q[:3] = 0.0  # the clamped base point cannot move
    disturbance = "input" if option == "input_bias_model" else "output"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # input bias: n_d = m < p, reported by the filter
        ctrl = OffsetFreeMPC(
            lm,
            horizon=25,
            Q=q,
            R=1e-2,
            R_delta=0.3,
            u_min=-1.0,
            u_max=1.0,
            disturbance=disturbance,
            estimator=dict(residuals=data, W_d=w_d),
        )
    if option == "online_rls":
        return OnlineAdaptation(ctrl, fit, every=25)
    return ctrl


def adapt_figures(ctrl) -> dict:
    """Median RLS and rebuild times [ms] of an adapting controller ({} otherwise)."""
    t = getattr(ctrl, "adapt_timings", None)
    if not t or not t["rls"]:
        return {}
    return {
        "adapt_updates": len(t["rls"]),
        "rls_ms_median": float(np.median(t["rls"]) * 1e3),
        "rebuild_ms_median": float(np.median(t["rebuild"]) * 1e3),
    }


def machine() -> str:
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = float("nan")
    return f"{platform.machine()} {os.cpu_count()} cores, load {load:.1f}"


# ---------------------------------------------------------------------------------- page
def write_page(lines: list[dict], path: Path) -> None:
    groups: dict = {}
    for r in lines:
        groups.setdefault((r["controller"], r["task"], r["scenario"]), []).append(r)

    def fmt(v, scale=1.0, unit=""):
        return "—" if v is None else f"{v * scale:.3g}{unit}"

    rows = [
        "| controller | task | scenario | seeds | worst RMSE median / worst [mm] | tip to 1 cm median / worst [s] "
        "| recovery median / worst [s] | ctrl median / p99 / max [ms] | QP failures |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for (ctrl, task, scen), rs in sorted(groups.items()):
        w = [r["worst_rmse_m"] for r in rs if r["worst_rmse_m"] is not None]
        tt = [r["time_to_1cm_s"] for r in rs]
        rec = [r["recovery_s"] for r in rs]

        def med_worst(vals, scale, unit):
            if all(v is None for v in vals):
                return "never"
            if any(v is None for v in vals):
                return f"{fmt(np.median([v for v in vals if v is not None]), scale)} / never{unit}"
            return f"{fmt(float(np.median(vals)), scale)} / {fmt(max(vals), scale)}{unit}"

        wr = med_worst(w, 1e3, "") if w else "failed (see error)"
        tr = med_worst(tt, 1.0, "") if task == "tip" else "—"
        rr = med_worst(rec, 1.0, "") if scen in ("input_bias", "tip_load") else "—"
        p99 = [r["ctrl_ms_p99"] for r in rs if r.get("ctrl_ms_p99") is not None]
        cm = (
            f"{np.median([r['ctrl_ms_median'] for r in rs]):.3g} / "
            f"{(f'{max(p99):.3g}' if p99 else '—')} / {max(r['ctrl_ms_max'] for r in rs):.3g}"
        )
        qf = sum(r["qp_failures"] for r in rs)
        rows.append(f"| {ctrl} | {task} | {scen} | {len(rs)} | {wr} | {tr} | {rr} | {cm} | {qf} |")
    head = (
        path.read_text().split("<!-- table -->")[0]
        if path.exists()
        else "# Control robustness suite\n\n"
    )
    path.write_text(head + "<!-- table -->\n" + "\n".join(rows) + "\n")


# ---------------------------------------------------------------------------------- main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="seeds 0-1, the tip only")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--tasks", nargs="+", default=list(TASKS), choices=TASKS)
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=SCENARIOS)
    ap.add_argument(
        "--controllers",
        nargs="+",
        default=["model_only"],
        choices=["model_only", "input_bias_model", "online_rls", "local_data", "local_data_input"],
    )
    ap.add_argument("--duration", type=float, default=4.0, help="run length [s] (>= 4 s)")
    ap.add_argument("--step-s", type=float, default=2.0, help="time of the scenario's step [s]")
    ap.add_argument("--n-train", type=int, default=48)
    ap.add_argument(
        "--w-d", type=float, default=1e-4, help="disturbance random-walk variance (scaled²)"
    )
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=HERE / "results" / "control.jsonl")
    ap.add_argument("--page", type=Path, default=HERE / "results" / "control.md")
    args = ap.parse_args(argv)
    if args.quick:
        args.seeds, args.tasks = [0, 1], ["tip"]
    from _record import commit as git_commit  # benchmarks/ is the script's directory
    from softkoop import EDMD, OnlineEDMD

    commit, mach = git_commit(), machine()
    new_lines = []
    for seed in args.seeds:
        model = plant_model()
        t0 = time.perf_counter()
        Ys, Us = identification_data(model, seed, args.n_train, 300, 0.5, 0.5, args.threads)
        fits = {"batch": EDMD(delays=2, degree=1).fit(Ys, Us)}
        if "online_rls" in args.controllers:
            fits["online"] = OnlineEDMD(delays=2, degree=1, forgetting=0.995, alpha=1e-6)
        refs = references(model, args.tasks, seed, args.threads)
        print(
            f"seed {seed}: data + EDMD + references {time.perf_counter() - t0:.1f} s",
            file=sys.stderr,
        )
        dt = float(model.sample_dt)
        n_steps = int(round(args.duration / dt))
        step_k = int(round(args.step_s / dt))
        window = int(round(0.5 / dt))
        rest = np.asarray(model.simulator().y, dtype=float)
        for ctrl_name in args.controllers:
            for task in args.tasks:
                for scen in args.scenarios:
                    plant = plant_model(mismatch=(scen == "mismatch"))
                    data = (Ys, Us)
                    if ctrl_name == "online_rls":  # a fresh RLS state per run
                        fit = fits["online"].fit(Ys, Us)
                    elif ctrl_name.startswith(
                        "local_data"
                    ):  # NOT model-only: data made with the task's u*
                        if task not in fits:
                            local = local_data(model, shot_inputs[task], seed, args.threads)
                            fits[task] = (EDMD(delays=2, degree=1).fit(*local), local)
                        fit, data = fits[task]
                    else:
                        fit = fits["batch"]
                    ctrl = make_controller(
                        fit,
                        data,
                        option=ctrl_name.replace("local_data_input", "input_bias_model"),
                        w_d=args.w_d,
                    )
                    rng = np.random.default_rng(seed * 7919 + 17)
                    ramp = int(round((0.3 if task == "tip" else 1.5) / dt))
                    rec = {
                        "task": task,
                        "scenario": scen,
                        "seed": seed,
                        "controller": ctrl_name,
                        "w_d": args.w_d,
                    }
                    tic = time.perf_counter()
                    try:
                        Y = run_loop(
                            plant,
                            ctrl,
                            refs[task],
                            rest,
                            n_steps=n_steps,
                            ramp_steps=ramp,
                            step_k=step_k,
                            scenario=scen,
                            rng=rng,
                        )
                        rec.update(metrics(task, Y, refs[task], dt, step_k, window, scen))
                    except (
                        Exception
                    ) as exc:  # divergence of plant or estimator: recorded, not hidden
                        rec.update(
                            {
                                "worst_rmse_m": None,
                                "time_to_1cm_s": None,
                                "recovery_s": None,
                                "error": f"{type(exc).__name__}: {exc}"[:300],
                            }
                        )
                    tot = np.asarray(ctrl.timings["total"]) * 1e3
                    rec.update(
                        {
                            "ctrl_ms_median": float(np.median(tot)) if tot.size else None,
                            "ctrl_ms_max": float(tot.max()) if tot.size else None,
                            "ctrl_ms_p99": float(np.percentile(tot, 99)) if tot.size else None,
                            "ctrl_ms_first": float(tot[0]) if tot.size else None,
                            "estimator_ms_median": float(
                                np.median(ctrl.timings["estimator"]) * 1e3
                            ),
                            "target_ms_median": float(np.median(ctrl.timings["target"]) * 1e3),
                            "qp_ms_median": float(np.median(ctrl.timings["qp"]) * 1e3),
                            "qp_failures": int(ctrl.qp_failures),
                            "wall_s": time.perf_counter() - tic,
                            **adapt_figures(ctrl),
                            "commit": commit,
                            "machine": mach,
                        }
                    )
                    print(json.dumps(rec), flush=True)
                    new_lines.append(rec)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "a") as fh:
        for r in new_lines:
            fh.write(json.dumps(r) + "\n")
    all_lines = [json.loads(s) for s in args.out.read_text().splitlines() if s.strip()]
    # The page summarises the newest run of each (controller, task, scenario, seed).
    latest = {}
    for r in all_lines:
        latest[(r["controller"], r["task"], r["scenario"], r["seed"])] = r
    write_page(list(latest.values()), args.page)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
