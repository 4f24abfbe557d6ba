"""The arm job: simulate → dataset → EDMD (+ deep) → tip and C/S/U MPC on the physics plant.

``softkoop run [CONFIG] --out DIR`` with ``run.job = "arm"`` (the default). The stages, each
built on a public function of the library, are

1. dataset: :func:`softkoop.data.generate` from the ``[data]`` table (random inputs on the batch
   rod simulator), split by trajectory into training and validation sets;
2. identification: :class:`softkoop.EDMD` (``[edmd]``) and :class:`softkoop.DeepKoopman`
   (``[deep]``), each exported as a :class:`~softkoop.linear_model.LinearModel`, validated by
   open-loop rollouts (eq. 2.14);
3. references by shooting (:mod:`softkoop.references`, :mod:`softkoop.shapes`) on the physics model: C, S, inverted U and
   the tip set point (``references.planar``: muscle inputs from the arm's closed-form planar
   statics, the reference a hold of them on the plant; otherwise a model warm start refined by
   Gauss–Newton on a strongly damped copy);
4. options that use plant knowledge, reported beside the headline: optionally (``[local]``) a
   task-local EDMD per task, identified on data around its reference
   inputs, with closed-loop re-identification rounds for the tasks listed (a model bank);
5. closed loop (:mod:`softkoop.closed_loop`): every model drives the physics plant through
   :class:`softkoop.DenseMPC` (inputs held one sample, 0.01 s), on a reference ramp or, for the
   tasks in ``closed_loop.feedforward_tasks``, along the recorded response of the shot inputs
   (:class:`softkoop.closed_loop.FeedforwardTracker`, plain-MPC figures reported beside);
6. the headline (``[suite]``, :mod:`softkoop.tasks.suite_stage`): the robustness suite of the
   model-only controller (offset-free MPC on a model of the task-agnostic dataset, or, for a
   path ``suite.controller``, on a local model of its own closed-loop rounds along a path to
   each task's reference, which run in worker processes during stages 4 and 5; no shot
   inputs, no data around them) per task × scenario × seed, then the validation of its model;
7. metrics.json, figures (PNG + PDF) and report.md in the run directory
   (:mod:`softkoop.tasks.report`).

Config: :data:`softkoop.tasks.config.ARM_SCHEMA`; docs/shape_control.md walks through the stages.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from softkoop.references import model_steady, shoot_on_physics
from softkoop.tasks.closed_loop_validation import closed_loop_validation_stage
from softkoop.tasks.common import CountingController, RunContext, RunResult, Stages, time_models
from softkoop.tasks.config import ARM_TASKS
from softkoop.tasks.planar_tip import planar_letter_bend, planar_tip_bend
from softkoop.tasks.suite_stage import run_suite_stage, start_path_builds

__all__ = ["run_arm_job"]


def _make_mpc(lm, cfg: dict, weights: np.ndarray, *, r: float | None = None, bounds=None):
    """DenseMPC on ``lm`` with diagonal output weights ``q·weights`` (p,) on scaled outputs,
    input weight ``r`` (default ``mpc.r``) and input bounds ``bounds`` = (u_min, u_max)
    (default ``mpc.u_min`` / ``mpc.u_max``)."""
    from softkoop.control import DenseMPC

    c = cfg["mpc"]
    q = c["q"] * np.asarray(weights, dtype=np.float64)
    lo, hi = (c["u_min"], c["u_max"]) if bounds is None else bounds
    kw = dict(
        horizon=c["horizon"],
        Q=q,
        R=c["r"] if r is None else r,
        Q_terminal=c["q_terminal"] * q,
        u_min=lo,
        u_max=hi,
        du_max=c["du_max"],
        R_delta=c["r_delta"] or None,
    )
    kw.update(c["options"])
    return CountingController(DenseMPC(lm, **kw))


def _shoot_bar(st: Stages, total: int, desc: str):
    bar = st.bar(total, desc, "sim")

    def tick(n, r):
        bar.n = min(n, bar.total)
        bar.set_postfix(residual=f"{r:.3g}")
        bar.refresh()

    return bar, tick


def _tracking_geometry(steady, n_inputs: int, n_points: int):
    """Rest positions of the tracking points and their arclengths along the straight rod."""
    rest = steady(np.zeros((1, n_inputs)))[0]
    seg = np.linalg.norm(np.diff(rest, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    return rest, s


def _shoot_reference(ctx, steady, target, weights, lm, rest, name: str):
    """Warm start on the model, refine on the physics, then settle the reference for long
    (:func:`softkoop.references.shoot_on_physics` with the ``[references]`` table)."""
    rc = ctx.cfg["references"]
    n_in = steady.n_inputs
    b = (
        rc["input_bound"]
        if rc["input_bound"] is not None
        else ctx.cfg["data"]["schedule"]["amplitude"]
    )
    warm = model_steady(lm, rest, steady.n_samples) if rc["warm_start"] and lm is not None else None
    bar, tick = _shoot_bar(ctx.st, rc["max_iterations"] * (n_in + 1) + 1, f"shooting {name}")
    try:
        res = shoot_on_physics(
            steady,
            target,
            weights,
            bounds=(-b, b),
            tolerance_m=rc["tolerance_m"],
            max_iterations=rc["max_iterations"],
            final_settle_s=rc["final_settle_s"],
            threads=ctx.threads,
            warm_steady=warm,
            warm_iterations=rc["model_iterations"],
            good_enough_m=rc["good_enough_m"],
            progress=tick,
        )
    finally:
        bar.close()
    res.info["input_bound"] = b
    return res


def _shoot_planar_reference(ctx, steady, task: str, target, weights, *, plant=None):
    """Arm references as planar bends: the closed-form statics finds the muscle values, the
    physics plant gives the reference (a hold of those inputs), the residual is the plant's.

    Letters are fitted at *every* node to the drawn curve (so the shape looks like the letter
    between the tracking points too), with the binormal muscle only (bends in the x–z plane).
    The tip set point is reached by a bend in the vertical plane through it: the binormal
    values Y bend towards +x, and (−sin φ·Y, cos φ·Y) on (normal, binormal) bend towards the
    azimuth φ. That 3-D equilibrium is unstable on the plant (an out-of-plane perturbation
    whirls it away within ~2 s: the muscle couples are follower loads), so holding it does not
    settle; the reference is the held planar equilibrium rotated by φ about z, which is exact
    by the arm's round cross-section (B11 = B22).

    ``plant`` is the model the closed loop runs on (default ``steady.model``, which may be a
    copy with another damping): the 'fastest' tip selection holds its candidates on it, since
    how fast a hold arrives depends on the damping while the equilibria do not.
    """
    from softkoop import shapes

    model = steady.model
    cfg = model.config
    if cfg.get("muscle_directions") != ["normal", "binormal"] or model.kind != "arm":
        raise ValueError(
            "references.planar: needs the soft arm with muscle_directions = ['normal', 'binormal']"
        )
    rc = ctx.cfg["references"]
    b = rc["input_bound"] if rc["input_bound"] is not None else 1.0
    ncp = int(cfg["n_control_points"])
    statics = shapes.ArmPlanarStatics(cfg)
    n_el = statics.n
    L = statics.length
    s_nodes = np.linspace(0.0, L, n_el + 1)
    if task == "tip" and rc["tip_selection"] == "holdable":
        held = _holdable_tip_reference(ctx, model if plant is None else plant, target, weights, b)
        if held is not None:
            return held
    if task == "tip":
        tip = np.asarray(target[-1], dtype=np.float64)
        bend = planar_tip_bend(n_el, tip, b)
        fit, t_ol = None, None
        if rc["tip_selection"] == "fastest":
            fit, t_ol = _fastest_tip_solution(
                ctx, model if plant is None else plant, statics, bend, tip
            )
        if fit is None:
            fit = statics.fit(
                bend.dense,
                weights=bend.weights,
                bound=bend.bound,
                n_starts=rc["planar_starts"],
                seed=ctx.cfg["run"]["seed"],
                prefer_small=True,
            )
    else:
        bend = planar_letter_bend(
            shapes.letter_curve(task, s_nodes, length=L, base_fraction=rc["letters_base_fraction"])[
                :, [0, 2]
            ],
            b,
        )
        fit = statics.fit(
            bend.dense, bound=bend.bound, n_starts=rc["planar_starts"], seed=ctx.cfg["run"]["seed"]
        )
    phi, dense = bend.azimuth_rad, bend.dense
    u = bend.inputs(fit.values)
    u_planar = np.concatenate([np.zeros(ncp), fit.values])
    rot = bend.rotation()
    final = shapes.RodSteadyState(
        model, damping_constant=None, settle_s=rc["final_settle_s"], threads=ctx.threads
    )
    dense_model = shapes.RodSteadyState(
        model.with_overrides(n_tracking=n_el + 1),
        damping_constant=rc["damping_constant"],
        settle_s=rc["final_settle_s"],
        threads=ctx.threads,
    )
    ref = final(u_planar[None])[0] @ rot.T
    nodes = dense_model(u_planar[None])[0]
    planar_err = float(np.abs(nodes[:, [0, 2]] - fit.nodes).max())
    info = {
        "method": "planar",
        "azimuth_rad": phi,
        **(t_ol if task == "tip" and t_ol else {}),
        "planar_statics_vs_physics_m": planar_err,
        "planar_residual_rmse_m": fit.residual_rmse_m,
        "reference_drift_m": final.drift_m,
        "input_bound": b,
        "max_abs_u": float(np.abs(u).max()),
    }
    if task != "tip":
        d_nodes = np.linalg.norm(nodes[1:, [0, 2]] - dense[1:], axis=1)
        info["letter_rmse_nodes_m"] = float(np.sqrt(np.mean(d_nodes**2)))
        info["letter_max_nodes_m"] = float(d_nodes.max())
    return _reference_result(rc, u, ref, target, weights, n_evaluations=3, info=info)


def _reference_result(rc, u, reference, target, weights, *, n_evaluations, info):
    """The ShootingResult of inputs ``u`` whose held shape puts the tracking points at
    ``reference`` (n_points, 3) [m]: the weighted RMSE and the largest weighted-point distance
    to ``target`` (n_points, 3) [m] with ``weights`` (n_points,), reachable within the
    ``references`` table ``rc``'s tolerance_m."""
    from softkoop import shapes

    target = np.asarray(target, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    dist = np.linalg.norm(reference - target, axis=1)
    rmse = float(np.sqrt(np.sum(w * dist**2) / np.sum(w)))
    return shapes.ShootingResult(
        u=u,
        reference=reference,
        target=target,
        weights=w,
        residual_rmse_m=rmse,
        max_residual_m=float(dist[w > 0].max()),
        reachable=rmse <= rc["tolerance_m"],
        tolerance_m=rc["tolerance_m"],
        n_evaluations=n_evaluations,
        info=info,
    )


def _holdable_tip_reference(ctx, plant, target, weights, b):
    """The tip reference of ``references.tip_selection = "holdable"``: the most holdable exact
    planar equilibrium with the tip at the set point
    (:func:`softkoop.tasks.stable_tip.stable_tip_reference` on ``plant``, multi-start seeded by
    ``run.seed``: the suite's rule), as a ShootingResult whose reference is that equilibrium's
    tracking points (n_points, 3) as they are. None when no candidate's equilibrium reaches the
    set point (the caller falls back to the smallest-input solution, and the metrics say so).
    ``b`` is the input bound."""
    from softkoop.tasks.stable_tip import stable_tip_reference

    rc = ctx.cfg["references"]
    target = np.asarray(target, dtype=np.float64)
    held = stable_tip_reference(
        plant, target[-1], seeds=(int(ctx.cfg["run"]["seed"]),), input_bound=b, threads=ctx.threads
    )
    if held.reference is None:
        import warnings

        warnings.warn(
            "references.tip_selection 'holdable': no exact equilibrium reaches the tip set "
            "point; the smallest-input planar solution is used instead (metrics: "
            "references.tip.method 'planar')",
            UserWarning,
            stacklevel=2,
        )
        return None
    return _reference_result(
        rc,
        held.inputs,
        held.reference.reshape(-1, 3),
        target,
        weights,
        n_evaluations=held.n_candidates,
        info={
            "method": "holdable",
            "stable": held.stable,
            "n_candidates": held.n_candidates,
            "n_stable": held.n_stable,
            "out_of_plane_growth_per_s": held.growth_per_s,
            "hold_tip_error_m": held.tip_error_m,
            "hold_drift_m": held.drift_m,
            "input_bound": b,
            "max_abs_u": float(np.abs(held.inputs).max()),
        },
    )


def _fastest_tip_solution(ctx, model, statics, bend, tip):
    """Of the exact planar tip solutions (smallest max |u| first, ``tip_candidates`` of them),
    the one whose constant 3-D hold from rest on the plant brings the tip within 1 cm soonest
    and keeps it there to the end of the tip run, or, if none does (the equilibrium is unstable,
    a hold can pass by it), the one that enters soonest, then the one that passes closest: the open-loop feedforward the controller has to correct least.
    Returns (PlanarFit or None if there is no exact solution, dict of what the holds did)."""
    import softkoop.rod as rod
    from softkoop import closed_loop as cl
    from softkoop import shapes

    rc = ctx.cfg["references"]
    dense, w_dense = bend.dense, bend.weights
    sols = statics.exact_solutions(
        dense,
        weights=w_dense,
        bound=bend.bound,
        n_starts=rc["planar_starts"],
        seed=ctx.cfg["run"]["seed"],
    )[: rc["tip_candidates"]]
    if len(sols) == 0:
        return None, None
    U = np.stack([bend.inputs(y) for y in sols])
    n = int(round(ctx.cfg["closed_loop"]["tip_duration_s"] / float(model.sample_dt)))
    Y = np.asarray(
        rod.simulate_batch(
            model, np.repeat(U[:, None], n, axis=1), threads=ctx.threads, progress=False
        ).y
    )
    t = np.arange(n + 1) * float(model.sample_dt)
    keys = []
    for y in Y:
        d = cl.point_distance(y, tip)
        stay = cl.time_to_within(t, d, 0.01)
        inside = np.nonzero(d <= 0.01)[0]
        keys.append(
            (
                np.inf if stay is None else stay,
                float(t[inside[0]]) if inside.size else np.inf,
                float(d.min()),
            )
        )
    # ties (times are whole samples): the smaller max |u| (sorted), i.e. the most headroom
    k = min(
        range(len(keys)),
        key=lambda i: (keys[i][0], keys[i][1], i if np.isfinite(keys[i][1]) else keys[i][2]),
    )
    y = sols[k]
    fit = shapes.PlanarFit(
        values=y,
        nodes=statics.nodes(y),
        residual_rmse_m=float(
            np.sqrt(np.sum(w_dense[:, None] * (statics.nodes(y) - dense) ** 2) / w_dense.sum())
        ),
        n_starts=rc["planar_starts"],
    )
    return fit, {
        "open_loop_time_to_1cm_s": keys[k][0] if np.isfinite(keys[k][0]) else None,
        "open_loop_first_within_1cm_s": keys[k][1] if np.isfinite(keys[k][1]) else None,
        "open_loop_closest_m": keys[k][2],
        "n_exact_solutions_held": len(sols),
    }


def _task_feedforward(cfg: dict, model, task: str, u_star) -> tuple[np.ndarray, np.ndarray]:
    """A task's feedforward over its run and the plant's recorded response to it from rest,
    (U_ff (T, m), Y_ff (T+1, p)): the tip holds the shot inputs ``u_star`` from the first
    sample (the hold the 'fastest' tip selection timed), a letter ramps to them over
    ``closed_loop.reference_ramp_s`` (the reference ramp of the other tasks)."""
    import softkoop.rod as rod

    clc = cfg["closed_loop"]
    dt = float(model.sample_dt)
    n = int(round(clc["tip_duration_s" if task == "tip" else "shape_duration_s"] / dt))
    n_ramp = 0 if task == "tip" else int(round(clc["reference_ramp_s"] / dt))
    s = np.minimum(1.0, np.arange(1, n + 1) / n_ramp) if n_ramp else np.ones(n)
    U = s[:, None] * np.asarray(u_star, dtype=np.float64)[None]
    if hasattr(model, "simulate_batch"):  # a custom model (softkoop.data "custom" protocol)
        out = model.simulate_batch(U[None], threads=1)
        Y = np.asarray(out["y"] if isinstance(out, dict) else out.y)[0]
    else:
        Y = np.asarray(rod.simulate_batch(model, U[None], threads=1, progress=False).y)[0]
    return U, Y


def _time_to_1cm(y: np.ndarray, target, dt: float):
    """Time [s] after which the tip of ``y`` (T+1, p) stays within 1 cm of ``target``, or None."""
    from softkoop import closed_loop as cl

    return cl.time_to_within(dt * np.arange(y.shape[0]), cl.point_distance(y, target), 0.01)


def _task_weights(cfg: dict, task: str, n_out: int) -> np.ndarray:
    """Output weights of a task: every point but the clamped base; the tip only if so configured."""
    w = np.ones(n_out)
    w[:3] = 0.0  # the clamped base point cannot move
    if task == "tip" and cfg["closed_loop"]["tip_weighting"] == "tip":
        w = np.zeros(n_out)
        w[-3:] = 1.0
    return w


def _closed_loop_task(
    cfg: dict,
    model,
    lm,
    task: str,
    ref: np.ndarray,
    rest: np.ndarray,
    *,
    noise: np.ndarray | None = None,
    feedforward=None,
    progress=None,
):
    """One closed-loop run of ``task`` on a fresh physics plant: DenseMPC on ``lm`` (+ integral
    action), the reference ramped from rest. ``noise`` (n_steps, m), if given, is added to the
    controller's inputs (clipped to the input bounds): exploration for re-identification.

    A task in ``closed_loop.feedforward_tasks`` instead tracks ``feedforward`` = (U_ff, Y_ff)
    (:func:`_task_feedforward`) through :class:`softkoop.closed_loop.FeedforwardTracker`."""
    from softkoop import closed_loop as cl

    dt = float(model.sample_dt)
    n_in, n_out = int(model.n_inputs), int(model.n_outputs)
    w = _task_weights(cfg, task, n_out)
    n_steps = int(
        round(cfg["closed_loop"]["tip_duration_s" if task == "tip" else "shape_duration_s"] / dt)
    )
    clc = cfg["closed_loop"]
    tracks_ff = task in clc["feedforward_tasks"]
    bounds = None
    if tracks_ff and clc["feedforward_authority"] is not None and feedforward is not None:
        a, U_ff = clc["feedforward_authority"], np.asarray(feedforward[0])
        bounds = (
            np.clip(
                np.minimum(U_ff.min(axis=0), 0.0) - a, cfg["mpc"]["u_min"], cfg["mpc"]["u_max"]
            ),
            np.clip(
                np.maximum(U_ff.max(axis=0), 0.0) + a, cfg["mpc"]["u_min"], cfg["mpc"]["u_max"]
            ),
        )
    ctrl = _make_mpc(
        lm, cfg, w, r=cfg["mpc"]["feedforward_r"] if tracks_ff else None, bounds=bounds
    )
    gain = clc["integral_gain"]
    if tracks_ff:
        if feedforward is None:
            raise ValueError(
                f"closed_loop.feedforward_tasks: task {task!r} needs its feedforward (U_ff, Y_ff)"
            )
        U_ff, Y_ff = feedforward
        if U_ff.shape[0] < n_steps:
            raise ValueError(
                f"feedforward: {U_ff.shape[0]} samples, the {task!r} run needs {n_steps}"
            )
        U_ff, Y_ff = U_ff[:n_steps], Y_ff[: n_steps + 1]
        nh = int(cfg["mpc"]["horizon"])
        outer = cl.FeedforwardTracker(
            ctrl,
            U_ff,
            Y_ff,
            ref,
            horizon=nh,
            bias=cl.model_prediction_bias(lm, Y_ff, U_ff, nh),
            open_loop_steps=int(round(clc["feedforward_open_loop_s"] / dt)),
            integral_gain=gain,
            weights=w,
            max_correction=clc["integral_max_correction_m"],
        )
        n_ramp = 0
    else:
        proj = cl.steady_gain_projection(lm, w) if clc["integral_projection"] else None
        outer = (
            cl.IntegralAction(
                ctrl,
                gain,
                weights=w,
                max_correction=clc["integral_max_correction_m"],
                projection=proj,
            )
            if gain > 0
            else ctrl
        )
        n_ramp = int(round(clc["tip_ramp_s" if task == "tip" else "reference_ramp_s"] / dt))
    if noise is not None:
        outer = _Exploring(outer, noise, cfg["mpc"]["u_min"], cfg["mpc"]["u_max"])
    schedule = cl.ramp_reference(rest.ravel(), ref, n_steps, n_ramp) if n_ramp else ref
    res = cl.run_closed_loop(
        model.simulator(),
        outer,
        schedule,
        n_steps=n_steps,
        n_delays=lm.n_delays,
        u_init=np.zeros(n_in),
        progress=progress,
    )
    return res, ctrl


class _Exploring:
    """A controller plus a fixed exploration-noise sequence (inputs clipped to the bounds)."""

    def __init__(self, controller, noise: np.ndarray, u_min: float, u_max: float):
        self.controller, self.noise, self.lo, self.hi, self.k = controller, noise, u_min, u_max, 0
        self.n_inputs = noise.shape[1]

    def control(self, y_history, u_history, reference):
        u = np.asarray(self.controller.control(y_history, u_history, reference), dtype=np.float64)
        u = np.clip(u + self.noise[min(self.k, len(self.noise) - 1)], self.lo, self.hi)
        self.k += 1
        return u


def _piecewise_noise(rng, n: int, n_steps: int, m: int, amplitude: float, hold: int) -> np.ndarray:
    """(n, n_steps, m) random levels in [-amplitude, amplitude] held ``hold`` samples."""
    levels = rng.uniform(-amplitude, amplitude, (n, n_steps // hold + 1, m))
    return np.repeat(levels, hold, axis=1)[:, :n_steps]


def _identify_task_local(ctx, model, train, task: str, ref: dict, rest: np.ndarray):
    """EDMD identified on data around one task (a linear model is only good near where it was
    identified, docs/shape_control.md "Task-local identification"): open-loop ramps from rest to c·u* (c in ``end_scale``, the ramp of
    the task's reference) plus piecewise perturbations on every input, then ``iterations`` rounds
    of closed-loop runs of the task with exploration noise, refitting after each round.
    Returns (LinearModel, info)."""
    import softkoop.rod as rod
    from softkoop.edmd import EDMD

    cfg = ctx.cfg
    lc = cfg["local"]
    dt = float(model.sample_dt)
    m = int(model.n_inputs)
    seed = cfg["run"]["seed"] * 1000 + ARM_TASKS.index(task) + 1
    rng = np.random.default_rng(seed)
    n_steps = max(2, int(round(lc["duration_s"] / dt)))
    hold = max(1, int(round(lc["hold_s"] / dt)))
    n_ramp = max(
        1,
        int(round(cfg["closed_loop"]["tip_ramp_s" if task == "tip" else "reference_ramp_s"] / dt)),
    )
    lo, hi = float(lc["end_scale"][0]), float(lc["end_scale"][-1])
    u_star = np.asarray(ref["result"].u, dtype=np.float64)
    ramp = np.minimum(1.0, np.arange(1, n_steps + 1) / n_ramp)[:, None] * u_star[None]
    n = lc["n_trajectories"]
    U = ramp[None] * rng.uniform(lo, hi, (n, 1, 1)) + _piecewise_noise(
        rng, n, n_steps, m, lc["amplitude"], hold
    )
    U = np.clip(U, cfg["mpc"]["u_min"], cfg["mpc"]["u_max"])
    if hasattr(model, "simulate_batch"):  # a custom model (softkoop.data "custom" protocol)
        out = model.simulate_batch(U, threads=ctx.threads)
        Y = np.asarray(out["y"] if isinstance(out, dict) else out.y)
    else:
        Y = np.asarray(rod.simulate_batch(model, U, threads=ctx.threads, progress=False).y)
    Ys, Us = list(Y), list(U)
    if lc["include_global"]:
        Ys += list(train.y)
        Us += list(train.u)

    def fit():
        # EDMD pairs Y[k] with the input at the same instant: pad U with its last row (unused)
        return EDMD(**cfg["edmd"]).fit(Ys, [np.vstack([u, u[-1:]]) for u in Us]).model_

    lm = fit()
    ref_y = ref["reference"].ravel()
    n_cl = int(
        round(cfg["closed_loop"]["tip_duration_s" if task == "tip" else "shape_duration_s"] / dt)
    )
    rounds = lc["iterations"] if task in lc["iterate_tasks"] else 0
    bar = ctx.st.bar(rounds * lc["runs_per_iteration"], f"local id {task}", "run")
    for _ in range(rounds):
        noise = _piecewise_noise(
            rng, lc["runs_per_iteration"], n_cl, m, lc["noise"], max(1, hold // 2)
        )
        for k in range(lc["runs_per_iteration"]):
            res, _ = _closed_loop_task(
                cfg,
                model,
                lm,
                task,
                ref_y,
                rest,
                noise=noise[k],
                feedforward=ref.get("feedforward"),
            )
            Ys.append(res.y)
            Us.append(res.u)
            bar.update(1)
        lm = fit()
    bar.close()
    return lm, {
        "n_trajectories": len(Ys),
        "n_samples": int(sum(len(u) for u in Us)),
        "closed_loop_rounds": rounds,
        "data": (Ys, Us),
    }


def _identify_task_local_deep(
    ctx, task: str, data, *, model=None, ref: dict | None = None, rest: np.ndarray | None = None
) -> tuple:
    """A deep Koopman model of one task, trained on the task-local data set of the EDMD bank
    (``data`` = its (Ys, Us), closed-loop rounds included). For the tasks in
    ``local.deep_iterate_tasks`` (given the plant ``model``, the task's ``ref`` and the ``rest``
    outputs) ``local.deep_iterations`` further rounds follow in which the deep model itself
    drives the task on the plant with exploration noise; the runs join the data and training
    continues from the current weights for ``deep_round_epochs`` (a checkpoint resumed, so the
    scalers stay those of the first fit): the EDMD-driven rounds sample the states the EDMD
    controller visits, which are not the ones the deep controller visits. The encoder sees as
    many delays as the EDMD lift, and
    the state-inclusive export (``output_map = "state"``) puts that lift inside the deep one, so
    the MPC gets an exact output selection C. Returns (LinearModel, info)."""
    from softkoop.deep import DeepKoopman

    cfg = ctx.cfg
    d = cfg["deep"]
    options = {**d["options"], "n_delays": int(cfg["edmd"].get("delays", 1)), "output_map": "state"}
    seed = cfg["run"]["seed"] * 1000 + ARM_TASKS.index(task) + 101
    Ys, Us = list(data[0]), list(data[1])
    lc = cfg["local"]
    rounds = lc["deep_iterations"] if task in lc["deep_iterate_tasks"] and model is not None else 0
    net = DeepKoopman(d["encoder"], d["decoder"], threads=ctx.threads, seed=seed, **options)
    if not rounds:
        net.fit(Ys, Us, lc["deep_epochs"], d["batch_size"], progress=False)
        lm = net.to_linear_model()
    else:
        import tempfile

        dt = float(model.sample_dt)
        m = int(model.n_inputs)
        rng = np.random.default_rng(seed + 100)
        n_cl = int(
            round(
                cfg["closed_loop"]["tip_duration_s" if task == "tip" else "shape_duration_s"] / dt
            )
        )
        hold = max(1, int(round(lc["hold_s"] / dt)) // 2)
        ref_y = ref["reference"].ravel()
        with tempfile.TemporaryDirectory() as tmp:
            ckpt = Path(tmp) / "deep.npz"
            net.fit(
                Ys,
                Us,
                lc["deep_epochs"],
                d["batch_size"],
                progress=False,
                checkpoint=ckpt,
                checkpoint_every=10**6,
            )
            lm = net.to_linear_model()
            for _ in range(rounds):
                noise = _piecewise_noise(
                    rng, lc["deep_runs_per_iteration"], n_cl, m, lc["noise"], hold
                )
                for k in range(lc["deep_runs_per_iteration"]):
                    res, _ = _closed_loop_task(
                        cfg,
                        model,
                        lm,
                        task,
                        ref_y,
                        rest,
                        noise=noise[k],
                        feedforward=ref.get("feedforward"),
                    )
                    Ys.append(res.y)
                    Us.append(res.u)
                net.fit(
                    Ys,
                    Us,
                    net.epochs_done + lc["deep_round_epochs"],
                    d["batch_size"],
                    progress=False,
                    checkpoint=ckpt,
                    checkpoint_every=10**6,
                    resume=True,
                )
                lm = net.to_linear_model()
    last = net.history_[-1] if net.history_ else {}
    return lm, {
        "n_trajectories": len(Ys),
        "n_samples": int(sum(len(u) for u in Us)),
        "epochs": net.epochs_done,
        "final_loss": last.get("loss"),
        "closed_loop_rounds": rounds,
        "koopman": net.koopman_norm(),
    }


def run_arm_job(ctx: RunContext) -> RunResult:
    """The arm job on a prepared run context; returns its RunResult.

    dataset → identification → references by shooting (tip, C, S, U) → (a path headline's
    rounds start in worker processes) → optionally task-local models → closed loop per model
    and task on the physics plant → the robustness suite of the model-only controller (the
    headline, ``[suite]``) and its model's validation → timing → figures, report.
    Each stage after identification is one function below, reading the run context and what
    the stages before it returned.
    """
    cfg, st, metrics = ctx.cfg, ctx.st, ctx.metrics
    model, train, val, steady = ctx.dataset_and_steady_state()
    rest, arclen = _tracking_geometry(steady, int(model.n_inputs), int(model.n_outputs) // 3)
    lms = ctx.identify(train, val, float(arclen[-1]))
    with st.timed("references"):
        refs = _shoot_task_references(ctx, model, steady, lms, rest, arclen)
    # a path headline's identification rounds run in worker processes while the plant-knowledge
    # options below run here; the suite collects them (the timing stage runs after it)
    started = start_path_builds(ctx, model, train, lms, refs)
    try:
        bank = _identify_task_banks(ctx, model, train, lms, refs, rest)
        with st.timed("closed_loop"):
            cl_res = _closed_loop_stage(ctx, model, lms, bank, refs, rest)
        _closed_loop_without_feedforward(ctx, model, lms, bank, refs, rest)
        run_suite_stage(ctx, model, train, lms, refs, rest)  # the headline: model-only control
    finally:
        if started is not None:
            started.pending.cancel()
    closed_loop_validation_stage(ctx, model, val, lms, float(arclen[-1]))
    primary = cfg["run"]["models"][0]
    for key in ("tip", "shape_control"):
        if key in metrics.get(primary, {}):
            metrics[key] = metrics[primary][key]
    with st.timed("timing"):
        first = next(iter(lms))
        metrics["timing"] = time_models(
            model, lms[first], cfg["timing"]["steps"], cfg["timing"]["repeats"]
        )
        metrics["timing"]["model"] = first
    with st.timed("figures"):
        _arm_figures(ctx, lms, refs, cl_res, float(arclen[-1]))
    return ctx.finish(f"softkoop run: {cfg['run']['name']}")


def _shoot_task_references(
    ctx: RunContext, model, steady, lms: dict, rest: np.ndarray, arclen: np.ndarray
) -> dict:
    """References by shooting for every task: ``{task: {"result": ShootingResult, "reference":
    (n_points, 3) tracked reference [, "feedforward": (U_ff, Y_ff)]}}``; fills arrays and metrics."""
    from softkoop import shapes

    cfg, arrays = ctx.cfg, ctx.arrays
    rc = cfg["references"]
    n_pts = int(model.n_outputs) // 3
    rod_length = float(arclen[-1])
    refs: dict[str, dict] = {}
    warm_lm = lms.get("edmd", next(iter(lms.values())))
    for task in cfg["run"]["tasks"]:
        if task == "tip":
            w = np.zeros(n_pts)
            w[-1] = 1.0
            target = np.zeros((n_pts, 3))
            target[-1] = rc["tip_target"]
        else:
            target = shapes.letter_curve(
                task, arclen, length=rod_length, base_fraction=rc["letters_base_fraction"]
            )
            w = np.where(arclen > 1e-12, 1.0, 0.0)  # the clamped base is not fitted
        if rc["planar"]:
            res = _shoot_planar_reference(ctx, steady, task, target, w, plant=model)
        else:
            res = _shoot_reference(ctx, steady, target, w, warm_lm, rest, task)
        ref = res.reference.copy()
        if task == "tip" and res.reachable and res.info.get("method") != "holdable":
            # reachable: the set point is tracked as given (a holdable reference is an exact
            # equilibrium already, its tip within the check's tolerance of the set point)
            ref[-1] = rc["tip_target"]
        # unreachable: track the closest steady state found; metrics report both distances
        refs[task] = {"result": res, "reference": ref}
        arrays[f"reference_{task}"] = ref
        arrays[f"u_star_{task}"] = res.u
        if task in cfg["closed_loop"]["feedforward_tasks"]:
            refs[task]["feedforward"] = _task_feedforward(cfg, model, task, res.u)
            if task == "tip":
                res.info["feedforward_time_to_1cm_s"] = _time_to_1cm(
                    refs[task]["feedforward"][1], rc["tip_target"], float(model.sample_dt)
                )
    ctx.metrics["references"] = {
        k: {
            **v["result"].summary(),
            **{i: v["result"].info[i] for i in v["result"].info if i.endswith(("_m", "_s"))},
            **{i: v["result"].info[i] for i in ("method", "stable") if i in v["result"].info},
        }
        for k, v in refs.items()
    }
    return refs


def _identify_task_banks(
    ctx: RunContext, model, train, lms: dict, refs: dict, rest: np.ndarray
) -> dict:
    """``[local]``: per model a bank ``{task: (LinearModel, info)}`` identified around each task's
    reference (EDMD, and deep on the EDMD bank's data if ``local.deep``); empty if disabled."""
    cfg, st, metrics = ctx.cfg, ctx.st, ctx.metrics
    tasks = cfg["run"]["tasks"]
    bank: dict[str, dict[str, Any]] = {}
    if cfg["local"]["enabled"] and "edmd" in lms:
        with st.timed("local_identification"):
            bank["edmd"] = {
                task: _identify_task_local(ctx, model, train, task, refs[task], rest)
                for task in tasks
            }
        metrics.setdefault("edmd", {})["local_identification"] = {
            t: {k: info[k] for k in ("n_trajectories", "n_samples", "closed_loop_rounds")}
            for t, (_, info) in bank["edmd"].items()
        }
        if cfg["local"]["deep"] and "deep" in lms:
            with st.timed("local_identification_deep"):
                bar = st.bar(len(tasks), "local deep", "model")
                bank["deep"] = {}
                for task in tasks:
                    bank["deep"][task] = _identify_task_local_deep(
                        ctx,
                        task,
                        bank["edmd"][task][1]["data"],
                        model=model,
                        ref=refs[task],
                        rest=rest,
                    )
                    bar.update(1)
                bar.close()
            metrics.setdefault("deep", {})["local_identification"] = {
                t: info for t, (_, info) in bank["deep"].items()
            }
    return bank


def _closed_loop_stage(
    ctx: RunContext, model, lms: dict, bank: dict, refs: dict, rest: np.ndarray
) -> dict:
    """Every model (its task bank if any) drives the physics plant through every task:
    ``{model: {task: ClosedLoopResult}}``; fills arrays and the per-model metrics."""
    from softkoop import closed_loop as cl

    cfg, st, metrics, arrays = ctx.cfg, ctx.st, ctx.metrics, ctx.arrays
    rc = cfg["references"]
    tasks = cfg["run"]["tasks"]
    dt = float(model.sample_dt)
    cl_res: dict[str, dict[str, Any]] = {name: {} for name in lms}
    window = max(1, int(round(cfg["closed_loop"]["final_window_s"] / dt)))
    for name, lm_global in lms.items():
        for task in tasks:
            lm = bank[name][task][0] if name in bank else lm_global
            ref = refs[task]["reference"].ravel()
            n_steps = int(
                round(
                    cfg["closed_loop"]["tip_duration_s" if task == "tip" else "shape_duration_s"]
                    / dt
                )
            )
            bar = st.bar(n_steps, f"{name} {task}", "step")
            res, ctrl = _closed_loop_task(
                cfg,
                model,
                lm,
                task,
                ref,
                rest,
                feedforward=refs[task].get("feedforward"),
                progress=lambda k, n, bar=bar: bar.update(1),
            )
            bar.close()
            cl_res[name][task] = res
            arrays[f"{name}_{task}_y"] = res.y
            arrays[f"{name}_{task}_u"] = res.u
            mm = metrics.setdefault(name, {})
            solve = {
                "solve_median_s": float(np.median(res.solve_s)),
                "solve_max_s": float(res.solve_s.max()),
                "qp_unsolved_steps": int(getattr(ctrl, "unsolved", 0)),
            }
            if task == "tip":
                dist = cl.point_distance(res.y, rc["tip_target"])
                tracked = ref.reshape(-1, 3)[-1]
                dist_tr = cl.point_distance(res.y, tracked)
                mm["tip"] = {
                    "target_m": list(rc["tip_target"]),
                    "final_error_m": float(dist[-1]),
                    "time_to_1cm_s": cl.time_to_within(res.t, dist, 0.01),
                    "min_error_m": float(dist.min()),
                    "target_reachable": bool(refs["tip"]["result"].reachable),
                    "best_achievable_m": refs["tip"]["result"].residual_rmse_m,
                    "tracked_reference_m": tracked.tolist(),
                    "final_error_to_tracked_m": float(dist_tr[-1]),
                    "time_to_1cm_of_tracked_s": cl.time_to_within(res.t, dist_tr, 0.01),
                    **solve,
                }
                arrays[f"{name}_tip_distance"] = dist
                arrays[f"{name}_tip_distance_tracked"] = dist_tr
            else:
                rmse = cl.tracking_rmse(res.y, ref, window=min(window, res.y.shape[0]))
                mm.setdefault("shape_control", {})[task] = {
                    "worst_rmse_m": cl.worst_rmse(rmse),
                    "rmse_m": rmse,
                    "final_max_distance_m": float(
                        np.linalg.norm(res.points()[-1] - ref.reshape(-1, 3), axis=1).max()
                    ),
                    **solve,
                }
    return cl_res


def _closed_loop_without_feedforward(
    ctx: RunContext, model, lms: dict, bank: dict, refs: dict, rest: np.ndarray
) -> None:
    """The feedforward tasks once more as plain MPC on a reference ramp (same model bank), as
    ``<model>.without_feedforward`` in the metrics (``closed_loop.compare_without_feedforward``)."""
    from softkoop import closed_loop as cl

    cfg, st, metrics = ctx.cfg, ctx.st, ctx.metrics
    rc = cfg["references"]
    tasks = cfg["run"]["tasks"]
    window = max(1, int(round(cfg["closed_loop"]["final_window_s"] / float(model.sample_dt))))
    ff_tasks = [t for t in tasks if t in cfg["closed_loop"]["feedforward_tasks"]]
    metrics["closed_loop"] = {
        "feedforward_tasks": ff_tasks,
        "feedforward_open_loop_s": cfg["closed_loop"]["feedforward_open_loop_s"],
    }
    if ff_tasks and cfg["closed_loop"]["compare_without_feedforward"]:
        plain = {**cfg, "closed_loop": {**cfg["closed_loop"], "feedforward_tasks": []}}
        with st.timed("closed_loop_without_feedforward"):
            for name, lm_global in lms.items():
                out = metrics.setdefault(name, {}).setdefault("without_feedforward", {})
                for task in ff_tasks:
                    lm = bank[name][task][0] if name in bank else lm_global
                    ref = refs[task]["reference"].ravel()
                    res, _ = _closed_loop_task(plain, model, lm, task, ref, rest)
                    if task == "tip":
                        dist = cl.point_distance(res.y, rc["tip_target"])
                        out["tip"] = {
                            "final_error_m": float(dist[-1]),
                            "time_to_1cm_s": cl.time_to_within(res.t, dist, 0.01),
                        }
                    else:
                        rmse = cl.tracking_rmse(res.y, ref, window=min(window, res.y.shape[0]))
                        out.setdefault("shape_control", {})[task] = {
                            "worst_rmse_m": cl.worst_rmse(rmse)
                        }


def _arm_figures(ctx: RunContext, lms: dict, refs: dict, cl_res: dict, rod_length: float) -> None:
    """Final shapes, per-point RMSE bars, tracking errors, tip distance and the timing figure."""
    from softkoop import shapes
    from softkoop.tasks import plots, report

    cfg, metrics, arrays = ctx.cfg, ctx.metrics, ctx.arrays
    rc = cfg["references"]
    tasks = cfg["run"]["tasks"]
    letters = [t for t in tasks if t != "tip"]
    if letters:
        shp = {}
        for task in letters:
            shp[task] = {
                "reference": refs[task]["reference"],
                "target": shapes.letter_curve(
                    task,
                    np.linspace(0, rod_length, 101),
                    length=rod_length,
                    base_fraction=rc["letters_base_fraction"],
                ),
                "models": {n: cl_res[n][task].points()[-1] for n in lms},
            }
        ctx.save(plots.plot_shapes(shp, title="final shapes vs reference"), "shapes_csu")
        for n in lms:
            ctx.save(
                plots.plot_rmse_bars(
                    {t: metrics[n]["shape_control"][t]["rmse_m"] for t in letters},
                    title=f"{n}: per-tracking-point RMSE",
                    target_m=report.TARGETS["worst_rmse_m"],
                ),
                f"rmse_bars_{n}",
            )
            for t in letters:
                r = cl_res[n][t]
                ctx.save(
                    plots.plot_tracking_errors(
                        r.t, r.y, r.reference, title=f"{n}: '{t}' tracking error"
                    ),
                    f"tracking_error_{n}_{t}",
                )
    if "tip" in tasks:
        r0 = next(iter(cl_res.values()))["tip"]
        dists = {f"{n} to target": arrays[f"{n}_tip_distance"] for n in lms}
        if not refs["tip"]["result"].reachable:
            dists.update(
                {f"{n} to reachable projection": arrays[f"{n}_tip_distance_tracked"] for n in lms}
            )
        ctx.save(plots.plot_tip_distance(r0.t, dists), "tip_distance")
    tm = metrics["timing"]
    ctx.save(
        plots.plot_timing(
            tm["steps"], tm["physics_s"], tm["koopman_s"], thesis=report.THESIS["table_2_3"]
        ),
        "timing",
    )
