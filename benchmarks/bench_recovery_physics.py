"""Why disturbance recovery is slow: the plant's own response and steady-state gain at the
suite's letter references (analysis with the plant: plant knowledge, never in a controller).

For each task (C, S, U) and seed it prints one JSON line with

* the open-loop response to an input step: the shot inputs u* held 4 s, then clip(u* + step,
  ±1) held 8 s; the step's displacement, its 63 % time, the time after which the shape stays
  within 5 mm (scaled with the step) of its final shape, and the drift over the last second
  (a shape that still moves did not settle: an unstable or whirling equilibrium);
* the plant's steady-state gain ∂q/∂u at u* by central differences (±``h``, 6 s holds) in the
  kinematic coordinates, against the model-only controller's model gain: relative error and
  the spread of the eigenvalues of the Newton map (GmᵀQGm + λ)⁻¹ GmᵀQGp (Q the metric weights),
  which bounds how fast any integrator through the model's gain can be;
* with ``--mismatch``, the planar statics of the mismatched plant fitted to the reference's
  tracking points with |u| ≤ 1: the floor any planar shape of that plant meets under
  ``mismatch`` (the nominal plant's fit, exact, is printed as the check); with
  ``--mismatch-steps``, that fit's inputs and u* (and any ``--loop-inputs``) held 8 s on the
  mismatched plant, then bounded least squares of the position error through that plant's own
  gain (Gauss-Newton steps, each held 8 s) from the best of them: the floor in the suite's
  figures (worst RMSE over the last 0.5 s, largest point distance);
* with ``--bias-floor``, how close the plant gets to the reference under ``input_bias`` (+b on
  every input) with controller inputs |u| ≤ 1, i.e. plant inputs in [−1 + b, 1 + b]: the bias
  cancelled where the bound allows (u* − b clipped), then plant inputs redistributed by bounded
  least squares of the position error through the plant's gain (``--bias-steps`` Gauss-Newton
  steps, each held 8 s on the plant); per-axis RMSE and largest point distance of the held
  shapes.

    PYTHONPATH=python python3 benchmarks/bench_recovery_physics.py --seeds 0 --tasks C S --record
"""

from __future__ import annotations

import argparse
import json
import sys
import warnings
from pathlib import Path

import numpy as np

import _record


def open_loop_step(model, u_star, step: float, dt: float, threads: int) -> dict:
    import softkoop.rod as rod

    n1, n2 = int(round(4 / dt)), int(round(8 / dt))
    u2 = np.clip(u_star + step, -1.0, 1.0)
    U = np.vstack([np.repeat(u_star[None], n1, 0), np.repeat(u2[None], n2, 0)])
    Y = np.asarray(rod.simulate_batch(model, U[None], threads=threads, progress=False).y)[0]
    P = Y.reshape(len(Y), -1, 3)[n1:, 1:]  # base excluded
    to_final = np.linalg.norm(P - P[-1][None], axis=2).max(axis=1)
    moved = np.linalg.norm(P - P[0][None], axis=2).max(axis=1)
    tol = 0.005 * step / 0.05
    late = np.flatnonzero(to_final > tol)
    return {
        "step": step,
        "step_size_m": float(moved[-1]),
        "t63_s": float(np.argmax(moved >= 0.632 * moved[-1]) * dt),
        "settle_tol_m": tol,
        "settled_after_s": float((late[-1] + 1) * dt) if late.size else 0.0,
        "last_1s_drift_m": float(np.linalg.norm(P[-1] - P[-1 - int(round(1 / dt))], axis=1).max()),
    }


def plant_gain(model, chains, u_star, h: float, dt: float, threads: int) -> np.ndarray:
    import softkoop.rod as rod

    m = u_star.size
    n1, n2 = int(round(4 / dt)), int(round(6 / dt))
    U = []
    for j in range(m):
        for s in (1.0, -1.0):
            u2 = u_star.copy()
            u2[j] += s * h
            U.append(np.vstack([np.repeat(u_star[None], n1, 0), np.repeat(u2[None], n2, 0)]))
    Y = np.asarray(rod.simulate_batch(model, np.array(U), threads=threads, progress=False).y)
    return np.stack(
        [
            (chains.encode(Y[2 * j, -1]) - chains.encode(Y[2 * j + 1, -1])) / (2 * h)
            for j in range(m)
        ],
        axis=1,
    )


def mismatch_floor(model, task: str, reference, seed: int) -> dict:
    """The mismatched plant's planar statics fitted to the reference's tracking points with
    |u| ≤ 1 (the nominal plant's fit is exact: the reference is its own statics); the
    mismatched fit's inputs under ``mismatch_planar_inputs``."""
    from softkoop import shapes
    from softkoop.tasks.planar_tip import planar_letter_bend
    from softkoop.tasks.robustness_scenarios import plant_model

    out = {}
    for name, plant in (("nominal", model), ("mismatch", plant_model("arm", mismatch=True))):
        st = shapes.ArmPlanarStatics(plant.config)
        s_nodes = np.linspace(0.0, st.length, st.n + 1)
        letter = shapes.letter_curve(task, s_nodes, length=st.length, base_fraction=0.2)
        bend = planar_letter_bend(letter[:, [0, 2]], 1.0)
        P = np.asarray(reference).reshape(-1, 3) @ bend.rotation()  # back into the bend's plane
        nodes = np.round(np.linspace(0, st.n, P.shape[0])).astype(int)  # tracking points
        target = np.zeros((st.n + 1, 2))
        target[nodes] = P[:, [0, 2]]
        weights = np.zeros(st.n + 1)
        weights[nodes[1:]] = 1.0  # the clamped base excluded
        fit = st.fit(target, weights=weights, bound=bend.bound, n_starts=30, seed=seed)
        err = np.linalg.norm(np.asarray(fit.nodes)[nodes[1:]] - target[nodes[1:]], axis=1)
        out[f"{name}_planar_fit_rmse_m"] = float(fit.residual_rmse_m)
        out[f"{name}_planar_fit_maxdist_m"] = float(err.max())
    out["mismatch_planar_inputs"] = bend.inputs(fit.values)
    return out


def mismatch_hold_floor(
    chains, u_start: dict, reference, dt: float, threads: int, h: float, steps: int
) -> dict:
    """The ``mismatch`` floor in the suite's figures: each of ``u_start`` ({name: (m,)
    inputs}) held 8 s on the mismatched plant (worst RMSE over the last 0.5 s, largest point
    distance), then, from the best of them, ``steps`` Gauss-Newton steps of bounded least
    squares (|u| ≤ 1) of the position error through the mismatched plant's own gain at the
    start (central differences ±``h``)."""
    from softkoop.tasks.robustness_scenarios import plant_model

    plant = plant_model("arm", mismatch=True)
    out, best = {}, None
    for name, u in u_start.items():
        held = hold_error(plant, np.clip(u, -1.0, 1.0), reference, dt, threads)
        out[f"{name}_worst_rmse_m"], out[f"{name}_maxdist_m"] = (
            held["worst_rmse_m"],
            held["maxdist_m"],
        )
        if best is None or held["worst_rmse_m"] < best[1]["worst_rmse_m"]:
            best = (np.clip(u, -1.0, 1.0), held, name)
    u, held, out["redistributed_from"] = best
    if steps:
        Gp = plant_gain(plant, chains, u, h, dt, threads)
        out.update(
            redistribute(plant, chains, u, held["y"], reference, Gp, -1.0, 1.0, steps, dt, threads)
        )
    return out


def redistribute(model, chains, u, y, reference, Gp, lo, hi, steps: int, dt: float, threads: int):
    """``steps`` Gauss-Newton steps from the plant input ``u`` (m,) whose held shape is ``y``
    (p,): bounded least squares (``lo`` ≤ u ≤ ``hi``) of the position error to ``reference``
    through the plant's gain ``Gp`` (∂q/∂u, (n_q, m)), each result held 8 s on ``model``."""
    from scipy.optimize import lsq_linear

    _, J = chains.decode(chains.encode(reference), jacobian=True)  # ∂y/∂q at the reference
    JG = J @ Gp  # position change per plant input
    out = {}
    for it in range(1, steps + 1):
        e = np.asarray(reference) - y
        sol = lsq_linear(JG, e, bounds=(lo - u, hi - u))
        u = np.clip(u + sol.x, lo, hi)
        held = hold_error(model, u, reference, dt, threads)
        out[f"redistributed{it}_worst_rmse_m"] = held["worst_rmse_m"]
        out[f"redistributed{it}_maxdist_m"] = held["maxdist_m"]
        y = held["y"]
    out["redistributed_inputs_on_bound"] = int(((u <= lo + 1e-9) | (u >= hi - 1e-9)).sum())
    out["redistributed_inputs"] = np.round(u, 4).tolist()
    return out


def hold_error(model, u_plant, reference, dt: float, threads: int) -> dict:
    """The plant's shape after holding the plant input ``u_plant`` 8 s from rest against
    ``reference`` (p,): worst per-axis RMSE over the last 0.5 s and largest point distance at
    the end (base excluded), and the final outputs."""
    import softkoop.rod as rod
    from softkoop import closed_loop as cl

    n = int(round(8 / dt))
    Y = np.asarray(
        rod.simulate_batch(
            model, np.repeat(u_plant[None, None], n, 1), threads=threads, progress=False
        ).y
    )[0]
    rmse = cl.tracking_rmse(Y, reference, window=int(round(0.5 / dt)))
    P, R = Y[-1].reshape(-1, 3)[1:], np.asarray(reference).reshape(-1, 3)[1:]
    return {
        "worst_rmse_m": cl.worst_rmse(rmse[1:]),
        "maxdist_m": float(np.linalg.norm(P - R, axis=1).max()),
        "y": Y[-1],
    }


def bias_floor(
    model, chains, u_star, reference, bias: float, Gp, dt: float, threads: int, steps: int = 2
):
    """The ``input_bias`` floor of a task (module docstring): plant inputs in
    [−1 + bias, 1 + bias] that meet ``reference`` as closely as the plant's gain ``Gp``
    (∂q/∂u at u*, (n_q, m)) finds them."""
    lo, hi = -1.0 + bias, 1.0 + bias
    out = {
        "bias": bias,
        "u_star_below": int((u_star < lo - 1e-12).sum()),
        "u_star_above": int((u_star > hi + 1e-12).sum()),
    }
    cancel = hold_error(model, np.clip(u_star, lo, hi), reference, dt, threads)
    out["cancel_worst_rmse_m"], out["cancel_maxdist_m"] = (
        cancel["worst_rmse_m"],
        cancel["maxdist_m"],
    )
    out.update(
        redistribute(
            model,
            chains,
            np.clip(u_star, lo, hi),
            cancel["y"],
            reference,
            Gp,
            lo,
            hi,
            steps,
            dt,
            threads,
        )
    )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--tasks", nargs="+", default=["C", "S", "U"], choices=["C", "S", "U"])
    ap.add_argument("--steps", type=float, nargs="+", default=[0.05, 0.01])
    ap.add_argument("--h", type=float, default=0.01, help="finite-difference input step")
    ap.add_argument("--mismatch", action="store_true", help="also the mismatched plant's floor")
    ap.add_argument(
        "--bias-floor",
        type=float,
        default=None,
        metavar="B",
        help="also the input_bias floor for a bias B on every input (the suite's: 0.05)",
    )
    ap.add_argument("--bias-steps", type=int, default=2, help="Gauss-Newton steps of the floor")
    ap.add_argument(
        "--mismatch-steps",
        type=int,
        default=0,
        help="with --mismatch: the fit's and u*'s inputs held on the mismatched plant, then "
        "this many Gauss-Newton steps through that plant's gain",
    )
    ap.add_argument(
        "--loop-inputs",
        type=Path,
        default=None,
        help="with --mismatch-steps: JSON {task: {name: inputs}} of further inputs to hold "
        "(e.g. a closed loop's final inputs)",
    )
    ap.add_argument("--skip-steps", action="store_true", help="skip the open-loop steps")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--record", action="store_true", help=_record.HELP)
    args = ap.parse_args(argv)
    if args.mismatch_steps < 0:
        ap.error(f"--mismatch-steps: expected a count >= 0, got {args.mismatch_steps}")
    if (args.mismatch_steps or args.loop_inputs is not None) and not args.mismatch:
        ap.error("--mismatch-steps and --loop-inputs work on the mismatched plant: add --mismatch")
    if args.record:
        _record.tee_json_lines(__file__)
    from softkoop.closed_loop import steady_gain
    from softkoop.model_only import model_only_controller
    from softkoop.tasks.robustness_models import IdentificationSettings, identification_data
    from softkoop.tasks.robustness_references import arm_references
    from softkoop.tasks.robustness_scenarios import plant_model

    warnings.simplefilter("ignore")  # the clamped base: constant channels of the fit
    model = plant_model("arm")
    dt = float(model.sample_dt)
    for seed in args.seeds:
        refs = arm_references(model, tuple(args.tasks), seed, args.threads)
        data = identification_data(model, seed, IdentificationSettings(), args.threads)
        for task in args.tasks:
            u_star, r = refs.shot_inputs[task], refs.reference[task]
            ctrl = model_only_controller(model, *data, reference=r)
            lm = ctrl.model.inner
            rec = {"analysis": "recovery_physics", "task": task, "seed": seed}
            if not args.skip_steps:
                rec["open_loop_steps"] = [
                    open_loop_step(model, u_star, s, dt, args.threads) for s in args.steps
                ]
            Gp = plant_gain(model, ctrl.chains, u_star, args.h, dt, args.threads)
            Gm = steady_gain(lm)
            hq, hu = lm.y_scaler.half_range, lm.u_scaler.half_range
            Gps, Gms = Gp / hq[:, None] * hu[None, :], Gm / hq[:, None] * hu[None, :]
            Q = ctrl.inner.target.Q
            H = Gms.T @ Q @ Gms
            lam = 1e-3 * np.trace(H) / H.shape[0]
            ev = np.linalg.eigvals(np.linalg.solve(H + lam * np.eye(H.shape[0]), Gms.T @ Q @ Gps))
            rec.update(
                gain_rel_error=float(np.linalg.norm(Gm - Gp) / np.linalg.norm(Gp)),
                newton_eig_real_min=float(ev.real.min()),
                newton_eig_real_max=float(ev.real.max()),
                plant_gain_sv_max=float(np.linalg.svd(Gps, compute_uv=False)[0]),
                model_gain_sv_max=float(np.linalg.svd(Gms, compute_uv=False)[0]),
                u_star_on_bound=int((np.abs(u_star) >= 1.0 - 1e-9).sum()),
            )
            if args.mismatch:
                floor = mismatch_floor(model, task, r, seed)
                planar = floor.pop("mismatch_planar_inputs")
                rec.update(floor)
                if args.mismatch_steps or args.loop_inputs:
                    starts = {"u_star": u_star, "planar_fit": planar}
                    if args.loop_inputs is not None:
                        loops = json.loads(args.loop_inputs.read_text()).get(task, {})
                        starts.update({k: np.asarray(v, dtype=float) for k, v in loops.items()})
                    rec["mismatch_hold"] = mismatch_hold_floor(
                        ctrl.chains, starts, r, dt, args.threads, args.h, args.mismatch_steps
                    )
            if args.bias_floor is not None:
                rec["bias_floor"] = bias_floor(
                    model,
                    ctrl.chains,
                    u_star,
                    r,
                    args.bias_floor,
                    Gp,
                    dt,
                    args.threads,
                    steps=args.bias_steps,
                )
            print(json.dumps(rec), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
