"""The robustness suite's figures of one run: tracking, time to the tip's 1 cm, recovery after
the scenario's step, and the controller's time per step.

* ``worst_rmse_m``: worst per-axis tracking-point RMSE over the final window (the clamped base
  excluded), :func:`softkoop.closed_loop.worst_rmse`;
* ``time_to_1cm_s`` (the tip): the first time after which the tip stays within 1 cm;
* ``recovery_s`` (the step scenarios): the time after the step from which the error stays within
  the tolerance (the tip: 1 cm of the set point; arm shapes: 5 mm max point distance; grid:
  1 % of the cell edge, RMSE over the points), None for never;
* ``rmse_percent_of_edge`` (grid): RMSE over the points and the final window, % of the edge;
* ``ctrl_ms_*``: the controller's own wall-clock time per step (its ``timings["total"]``);
  ``ctrl_cpu_ms_*``: the CPU time of the calling thread per controller call, which leaves out
  the time the thread waited for a core (on a loaded machine the wall-clock tail is mostly
  that wait).
"""

from __future__ import annotations

import numpy as np

from softkoop.tasks.robustness_scenarios import step_scenarios

__all__ = ["controller_cpu_figures", "controller_figures", "error_trace", "run_figures"]


def run_figures(
    task, Y, reference, dt, step_k, final_window, scenario, *, tip_target=None, edge_m=None
) -> dict:
    """Figures of a run's outputs ``Y`` (T + 1, p) against ``reference`` (p,): ``tip_target``
    (3,) for the tip task, ``edge_m`` for grid tasks (tolerance 1 % of it)."""
    from softkoop import closed_loop as cl

    t = dt * np.arange(Y.shape[0])
    rmse = cl.tracking_rmse(Y, reference, window=final_window)
    dist, tol = error_trace(task, Y, reference, tip_target=tip_target, edge_m=edge_m)
    if edge_m is not None:  # grid: every point (the clamped ones have no error)
        out = {"worst_rmse_m": cl.worst_rmse(rmse), "time_to_1cm_s": None}
        out["rmse_percent_of_edge"] = cl.grid_rmse_percent(
            Y, reference, edge_m, window=final_window
        )
    else:  # the arm: the clamped base point cannot move
        out = {"worst_rmse_m": cl.worst_rmse(rmse[1:]), "time_to_1cm_s": None}
        if task == "tip":
            out["time_to_1cm_s"] = cl.time_to_within(t, dist, 0.01)
            out["tip_final_m"] = float(dist[-1])
    out["recovery_s"] = (
        cl.time_to_within(t[step_k:], dist[step_k:], tol) if scenario in step_scenarios else None
    )
    return out


def error_trace(task, Y, reference, *, tip_target=None, edge_m=None):
    """The error a run's recovery is measured on, per sample, and its tolerance [m]:
    the tip's distance to ``tip_target`` (1 cm); a grid's RMSE over the points (1 % of
    ``edge_m``); an arm shape's largest point distance, base excluded (5 mm)."""
    from softkoop import closed_loop as cl

    P = np.asarray(Y).reshape(len(Y), -1, 3)
    R = np.asarray(reference).reshape(-1, 3)
    if edge_m is not None:
        return np.sqrt(np.mean(np.sum((P - R[None]) ** 2, axis=2), axis=1)), 0.01 * edge_m
    if task == "tip":
        return cl.point_distance(P, tip_target), 0.01
    return np.linalg.norm(P[:, 1:] - R[None, 1:], axis=2).max(axis=1), 0.005


def controller_figures(ctrl) -> dict:
    """The controller's time per step [ms] (median, max, p99, first; estimator, target and QP
    medians), its QP failures, and its last steady-state target: ``target_reachable`` (False:
    the target calculator returned the least-squares closest target, the reference being out of
    the model's reach within the input bounds) and ``target_residual`` (its largest weighted
    output error, in the controller's model outputs: m, or rad and m for kinematic
    coordinates); both None for a controller without a target."""
    tot = np.asarray(ctrl.timings["total"]) * 1e3

    def med(key):
        v = ctrl.timings[key]
        return float(np.median(v) * 1e3) if len(v) else None

    return {
        "ctrl_ms_median": float(np.median(tot)) if tot.size else None,
        "ctrl_ms_max": float(tot.max()) if tot.size else None,
        "ctrl_ms_p99": float(np.percentile(tot, 99)) if tot.size else None,
        "ctrl_ms_first": float(tot[0]) if tot.size else None,
        "estimator_ms_median": med("estimator"),
        "target_ms_median": med("target"),
        "qp_ms_median": med("qp"),
        "qp_failures": int(ctrl.qp_failures),
        **_target_figures(getattr(ctrl, "last_target", None)),
    }


def _target_figures(target) -> dict:
    if target is None:
        return {"target_reachable": None, "target_residual": None}
    return {
        "target_reachable": bool(target.reachable),
        "target_residual": float(target.residual_m),
    }


def controller_cpu_figures(step_cpu_ns) -> dict:
    """The controller's CPU time per call [ms] (median, p99, max) from ``step_cpu_ns`` (the
    per-call thread CPU times [ns] that :func:`~softkoop.tasks.robustness_scenarios.run_loop`
    records), and the call at which the maximum occurred."""
    cpu = np.asarray(step_cpu_ns, dtype=float) * 1e-6
    if not cpu.size:
        return {
            "ctrl_cpu_ms_median": None,
            "ctrl_cpu_ms_p99": None,
            "ctrl_cpu_ms_max": None,
            "ctrl_cpu_max_step": None,
        }
    return {
        "ctrl_cpu_ms_median": float(np.median(cpu)),
        "ctrl_cpu_ms_p99": float(np.percentile(cpu, 99)),
        "ctrl_cpu_ms_max": float(cpu.max()),
        "ctrl_cpu_max_step": int(np.argmax(cpu)),
    }
