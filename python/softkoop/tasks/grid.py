"""The grid job (thesis 4.4.3): grid shape control with references from per-rod forces.

``softkoop run configs/grid4.toml`` (``run.job = "grid"``): dataset → identification → one
steady-state Jacobian of the physics → per-shape force fit and physics corrections
(:func:`softkoop.references.shoot_grid`) → a final hold on the plant (the reference) → closed
loop per model and shape on the physics plant → steady RMSE as % of the cell edge.

The controller is DenseMPC (or LQR) on the identified model with output weights that measure the
error in metres (:func:`softkoop.output_weights.metric_output_weights`), so the MPC minimises the
RMSE the job reports; the integral action of :class:`softkoop.closed_loop.IntegralAction` is
available (``control.integral_gain``). Config: :data:`softkoop.tasks.config.GRID_SCHEMA`.
"""

from __future__ import annotations

import numpy as np

from softkoop.output_weights import metric_output_weights
from softkoop.references import shoot_grid, steady_state_gain
from softkoop.tasks.common import CountingController, RunContext, RunResult

__all__ = ["run_grid_job"]


def _time_below(t: np.ndarray, err: np.ndarray, tol: float):
    """First time [s] after which ``err`` stays ≤ ``tol`` to the end (None if never)."""
    outside = np.nonzero(err > tol)[0]
    if outside.size == 0:
        return 0.0
    k = int(outside[-1]) + 1
    return None if k >= t.shape[0] else float(t[k] - t[0])


def _controller(lm, cfg: dict, moving: np.ndarray):
    """The ``[control]`` controller on ``lm``: a DenseMPC (counting unsolved QPs) or an
    LQRTracker, tracking the channels where ``moving`` (p,) is non-zero."""
    from softkoop.control import DenseMPC, LQRTracker

    lc = cfg["control"]
    w = metric_output_weights(lm, moving) if lc["weighting"] == "metric" else moving.astype(float)
    if lc["kind"] == "lqr":
        return LQRTracker(
            lm,
            Q=lc["q"] * w,
            R=lc["r"],
            Q_state=lc["q_state"] or None,
            u_min=lc["u_min"],
            u_max=lc["u_max"],
        )
    return CountingController(
        DenseMPC(
            lm,
            horizon=lc["horizon"],
            Q=lc["q"] * w,
            R=lc["r"],
            R_delta=lc["r_delta"] or None,
            u_min=lc["u_min"],
            u_max=lc["u_max"],
        )
    )


def run_grid_job(ctx: RunContext) -> RunResult:
    """The grid job on a prepared run context; returns its RunResult.

    dataset → identification → one steady-state Jacobian → per-shape force fit and physics
    corrections → final hold on the plant (the reference) → closed loop per model and shape on
    the physics plant → metrics (steady RMSE as % of the cell edge and of the grid side, and the
    reference's residual to the ideal surface), figures, report.
    """
    from softkoop import closed_loop as cl
    from softkoop import shapes
    from softkoop.tasks import plots

    cfg, st, metrics, arrays = ctx.cfg, ctx.st, ctx.metrics, ctx.arrays
    model, train, val, steady = ctx.dataset_and_steady_state()
    n_in, n_out = int(model.n_inputs), int(model.n_outputs)
    rc = cfg["references"]
    lms = ctx.identify(train, val, 1.0)

    with st.timed("references"):
        bar = st.bar(
            2 * n_in + 1 + (rc["max_iterations"] + 1) * len(cfg["run"]["shapes"]),
            "references",
            "hold",
        )
        gain = steady_state_gain(steady, n_in, step=rc["gain_step"])
        bar.update(gain.n_evaluations)
        rest = gain.rest
        side = float(max(np.ptp(rest[:, 0]), np.ptp(rest[:, 2])))
        m_cells = (
            int(cfg["data"]["system"].get("grid_size", 1))
            if cfg["data"]["system"]["kind"] == "grid"
            else 1
        )
        edge = side / m_cells
        targets = {
            s: shapes.grid_target(s, rest, amplitude=rc["amplitude"]) for s in cfg["run"]["shapes"]
        }
        b = rc["input_bound"]
        refs = shoot_grid(
            steady,
            gain,
            targets,
            bounds=(-b, b),
            ridge=rc["ridge"],
            iterations=rc["max_iterations"],
            tolerance_m=rc["tolerance_m"],
            progress=lambda i, n: bar.update(len(targets)),
        )
        bar.close()
        # The reference is the steady state of the plant itself (its own damping) under the
        # fitted forces; the damped copy only sped the fit up.
        final = shapes.RodSteadyState(
            model, damping_constant=None, settle_s=rc["final_settle_s"], threads=ctx.threads
        )
        finals = final(np.stack([refs[s].u for s in refs]))
        for s, ref in zip(refs, finals):
            r = refs[s]
            r.info.update(
                search_vs_final_m=float(np.abs(ref - r.reference).max()),
                search_drift_m=steady.drift_m,
                reference_drift_m=final.drift_m,
            )
            r.reference = ref
            dist = np.linalg.norm(ref - r.target, axis=1)
            r.residual_rmse_m = float(np.sqrt(np.mean(dist**2)))
            r.max_residual_m = float(dist.max())
            r.reachable = r.residual_rmse_m <= r.tolerance_m
            r.info["residual_percent_of_edge"] = 100.0 * r.residual_rmse_m / edge
            arrays[f"reference_{s}"] = ref
            arrays[f"target_{s}"] = r.target
            arrays[f"u_star_{s}"] = r.u
    metrics["references"] = {k: {**v.summary(), **v.info} for k, v in refs.items()}
    metrics["references_gain"] = {
        "holds": gain.n_evaluations,
        "step": gain.step,
        "input_bound": b,
        "ridge": rc["ridge"],
    }

    dt = float(model.sample_dt)
    n_steps = int(round(cfg["closed_loop"]["duration_s"] / dt))
    window = min(n_steps + 1, max(1, int(round(cfg["closed_loop"]["final_window_s"] / dt))))
    lc = cfg["control"]
    moving = (np.ptp(train.y.reshape(-1, n_out), axis=0) > 1e-9).astype(float)  # clamped points: 0
    grid_fig = {}
    with st.timed("closed_loop"):
        for name, lm in lms.items():
            inner = _controller(lm, cfg, moving)
            for shape, res_ref in refs.items():
                ref = res_ref.reference.ravel()
                if hasattr(inner, "mpc"):
                    inner.mpc.reset()
                ctrl = (
                    cl.IntegralAction(
                        inner,
                        lc["integral_gain"],
                        weights=moving,
                        max_correction=lc["integral_max_correction_m"],
                    )
                    if lc["integral_gain"] > 0
                    else inner
                )
                bar = st.bar(n_steps, f"{name} {shape}", "step")
                unsolved0 = int(getattr(inner, "unsolved", 0))
                res = cl.run_closed_loop(
                    model.simulator(),
                    ctrl,
                    ref,
                    n_steps=n_steps,
                    n_delays=lm.n_delays,
                    u_init=np.zeros(n_in),
                    progress=lambda k, n, bar=bar: bar.update(1),
                )
                bar.close()
                err_t = np.sqrt(
                    np.mean(np.sum((res.points() - res_ref.reference[None]) ** 2, axis=2), axis=1)
                )
                pct = cl.grid_rmse_percent(res.y, ref, edge, window=window)
                metrics.setdefault(name, {}).setdefault("grid", {})[shape] = {
                    "rmse_percent_of_edge": pct,
                    "edge_length_m": edge,
                    "side_length_m": side,
                    "rmse_percent_of_side": cl.grid_rmse_percent(res.y, ref, side, window=window),
                    "rmse_m": float(np.sqrt(np.mean(err_t[-window:] ** 2))),
                    "initial_rmse_m": float(err_t[0]),
                    "worst_point_error_m": float(
                        np.linalg.norm(res.points()[-1] - res_ref.reference, axis=1).max()
                    ),
                    "time_to_1_percent_s": _time_below(res.t, err_t, 0.01 * edge),
                    "reference_residual_rmse_m": res_ref.residual_rmse_m,
                    "reference_residual_percent_of_edge": 100.0 * res_ref.residual_rmse_m / edge,
                    "final_max_abs_input": float(np.abs(res.u[-1]).max()),
                    "solve_median_s": float(np.median(res.solve_s)),
                    "qp_unsolved_steps": int(getattr(inner, "unsolved", 0)) - unsolved0,
                }
                arrays[f"{name}_{shape}_y"] = res.y
                arrays[f"{name}_{shape}_u"] = res.u
                arrays[f"{name}_{shape}_rmse"] = err_t
                if name == cfg["run"]["models"][0]:
                    grid_fig[shape] = {
                        "reference": res_ref.reference,
                        "final": res.points()[-1],
                        "t": res.t,
                        "rmse": err_t,
                        "rmse_percent": pct,
                    }
    primary = cfg["run"]["models"][0]
    metrics["grid"] = {
        "shapes": {
            s: {"rmse_percent": v["rmse_percent_of_edge"], **v}
            for s, v in metrics[primary]["grid"].items()
        },
        "model": primary,
    }
    with st.timed("figures"):
        ctx.save(plots.plot_grid_shapes(grid_fig), "grid_shapes")
    return ctx.finish(f"softkoop run: {cfg['run']['name']}")
