"""Grid shape control (thesis 4.4.3): reachable references from per-rod forces, MPC weighted in metres.

Two pieces the grid job (``softkoop run configs/grid4.toml``) is built from:

* **References.** A target surface (fold, bowl, Franke: :func:`softkoop.shapes.grid_target`)
  is not an equilibrium of the grid. The steady state under constant per-rod forces is close to
  linear in the forces for the deflections used here (a few centimetres on 0.25 m rods), so one
  central-difference Jacobian ``G`` of the steady state (2·m + 1 holds, shared by every shape,
  :func:`steady_state_gain`) turns the fit into a bounded ridge least-squares problem
  (:func:`fit_forces`). Quasi-Newton corrections with the same ``G`` then remove what the
  linearisation missed (:func:`shoot_grid`): each costs one hold per shape, all shapes in one
  batch. The reference handed to the controller is the physics steady state under the fitted
  forces; its residual to the ideal surface is reported, never hidden.
  The forces are fitted inside ``input_bound`` (default 0.8) below the controller's bound 1, so
  the controller keeps headroom to reject the model's error; the ridge term stops the fit from
  buying millimetres with antagonistic full-scale forces on neighbouring rods.

* **Control.** DenseMPC (or LQR) on the identified model with output weights that measure the
  error *in metres* (:func:`metric_output_weights`). A LinearModel works in per-channel scaled
  outputs, each coordinate's data range mapped to [-1, 1]. On the 4×4 grid the out-of-plane
  coordinates move ±21 mm (median) in the data, the in-plane ones ±0.1–0.4 mm and points next
  to the clamped edge ±1 µm, so a uniform weight on scaled outputs counts a millimetre in-plane
  50–200× (and next to the clamp 10⁴×) more than one out of plane: the MPC chases in-plane
  errors that uniform out-of-plane forces barely move and the model predicts worst, and the
  deflection drifts off (measured: 1–3 % of the edge). Weighting each channel by its squared
  half-range makes the MPC cost the Euclidean error in metres, the RMSE the job reports. A small
  input weight (1e-4) then leaves no offset of note (1e-2 leaves ~0.5 mm); the integral action of
  :class:`softkoop.closed_loop.IntegralAction` stays available.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Mapping

import numpy as np

from softkoop._validation import as_array, positive_float, positive_int
from softkoop.config import REQUIRED, ConfigError, Field, resolve

__all__ = [
    "GRID_SCHEMA",
    "SteadyStateGain",
    "steady_state_gain",
    "fit_forces",
    "shoot_grid",
    "metric_output_weights",
    "resolve_grid_config",
    "run_grid_job",
]


# --------------------------------------------------------------------------------------------
# References: per-rod forces fitted by least squares
# --------------------------------------------------------------------------------------------

@dataclass
class SteadyStateGain:
    """Linearisation of the steady state P(u) ≈ rest + G u around u = 0.

    Attributes
    ----------
    rest : (n_points, 3) ndarray
        Steady tracking points without input [m].
    G : (3·n_points, m) ndarray
        dP/du [m per input unit], rows point-major (x0, y0, z0, x1, ...).
    step : float
        Central-difference step (input units).
    n_evaluations : int
        Steady-state holds spent (2·m + 1).
    """

    rest: np.ndarray
    G: np.ndarray
    step: float
    n_evaluations: int

    @property
    def n_inputs(self) -> int:
        return int(self.G.shape[1])

    def predict(self, u) -> np.ndarray:
        """Linearised steady state (n_points, 3) [m] for constant inputs ``u`` (m,)."""
        u = as_array(u, "u", shape=(self.n_inputs,))
        return self.rest + (self.G @ u).reshape(-1, 3)


def steady_state_gain(steady: Callable[[np.ndarray], np.ndarray], n_inputs: int, *,
                      step: float = 0.5) -> SteadyStateGain:
    """Central-difference Jacobian of ``steady(U)`` at u = 0, in one batch of 2·m + 1 holds.

    Parameters
    ----------
    steady : callable
        ``steady(U)``: (B, m) constant inputs → (B, n_points, 3) steady positions [m], e.g.
        :class:`softkoop.shapes.RodSteadyState` (which runs the batch on threads).
    n_inputs : int
    step : float
        Difference step in input units. A central difference cancels the even (quadratic) part
        of the response, so a large step (0.5 of the unit box) is accurate and far above the
        settling noise of the holds.
    """
    m = positive_int(n_inputs, "n_inputs")
    h = positive_float(step, "step")
    U = np.vstack([np.zeros(m), h * np.eye(m), -h * np.eye(m)])
    P = np.asarray(steady(U), dtype=np.float64)
    if P.ndim != 3 or P.shape[0] != 2 * m + 1 or P.shape[2] != 3:
        raise ValueError(f"steady: expected output shape ({2 * m + 1}, n_points, 3), got {P.shape}")
    n = P.shape[1]
    G = ((P[1:m + 1] - P[m + 1:]) / (2.0 * h)).reshape(m, 3 * n).T
    return SteadyStateGain(rest=P[0].copy(), G=G, step=h, n_evaluations=2 * m + 1)


def _ridge_lambda(G: np.ndarray, ridge: float) -> float:
    # Relative to the mean squared column norm of G: ridge is scale free (1e-3 = a thousandth
    # of a typical input's own effect).
    return float(ridge) * float(np.mean(np.sum(G * G, axis=0)))


def fit_forces(gain: SteadyStateGain, target, *, bounds=(-1.0, 1.0), ridge: float = 1e-3,
               u_start=None, residual=None) -> np.ndarray:
    """Constant inputs minimising ``|G δ − r|² + λ|u₀ + δ|²`` in the box; returns u₀ + δ (m,).

    Without ``u_start``/``residual`` this is the linear fit from rest: u₀ = 0 and r = target − rest.
    With them it is one quasi-Newton correction of the same regularised problem from ``u_start``,
    whose measured steady-state residual is ``residual`` = target − P(u_start).

    Parameters
    ----------
    gain : SteadyStateGain
    target : (n_points, 3) array_like [m]
    bounds : (low, high)
        Input box.
    ridge : float
        λ relative to the mean squared column norm of G (0 = plain least squares).
    """
    from scipy.optimize import lsq_linear

    G = gain.G
    m = gain.n_inputs
    tgt = as_array(target, "target", shape=gain.rest.shape)
    lo, hi = float(bounds[0]), float(bounds[1])
    if not lo < hi:
        raise ValueError(f"bounds: expected low < high, got {bounds}")
    if ridge < 0 or not np.isfinite(ridge):
        raise ValueError(f"ridge: must be a finite number >= 0, got {ridge}")
    u0 = np.zeros(m) if u_start is None else as_array(u_start, "u_start", shape=(m,))
    r = (tgt - gain.rest).ravel() if residual is None else as_array(residual, "residual", shape=tgt.shape).ravel()
    lam = _ridge_lambda(G, ridge)
    # Stack the ridge rows: min |[G; √λ I] δ − [r; −√λ u₀]|², with u₀ + δ in the box.
    A = np.vstack([G, np.sqrt(lam) * np.eye(m)]) if lam > 0 else G
    b = np.concatenate([r, -np.sqrt(lam) * u0]) if lam > 0 else r
    sol = lsq_linear(A, b, bounds=(lo - u0, hi - u0), method="bvls", lsmr_tol="auto")
    return np.clip(u0 + sol.x, lo, hi)


def shoot_grid(steady, gain: SteadyStateGain, targets: Mapping[str, np.ndarray], *,
               bounds=(-0.8, 0.8), ridge: float = 1e-3, iterations: int = 2,
               tolerance_m: float = 0.01, progress: Callable[[int, int], None] | None = None) -> dict:
    """Per-rod forces for every target surface, fitted by ridge least squares and refined on
    the physics; returns ``{name: ShootingResult}`` whose ``reference`` is the steady state.

    Iteration 0 is the linear fit (:func:`fit_forces`); each of ``iterations`` corrections
    evaluates the steady state of every shape in one ``steady`` batch and re-fits the residual
    with the same G. The best iterate of the regularised objective is kept; ``reference`` is
    always a *measured* steady state, never the linear prediction.

    Parameters
    ----------
    steady : callable ``steady(U) -> (B, n_points, 3)`` (see :func:`steady_state_gain`)
    gain : SteadyStateGain
    targets : mapping name → (n_points, 3) target positions [m]
    bounds, ridge : as in :func:`fit_forces`
    iterations : int
        Physics corrections (≥ 0); the final steady state is always evaluated.
    tolerance_m : float
        RMS residual to the target below which it counts as reachable [m].
    progress : callable, optional
        ``progress(i, iterations + 1)`` after each batch of holds.
    """
    from softkoop.shapes import ShootingResult

    names = list(targets)
    if not names:
        raise ValueError("targets: give at least one target surface")
    iterations = positive_int(iterations, "iterations", minimum=0)
    tolerance_m = positive_float(tolerance_m, "tolerance_m")
    tg = {k: as_array(v, f"targets[{k!r}]", shape=gain.rest.shape) for k, v in targets.items()}
    lam = _ridge_lambda(gain.G, ridge)
    u = {k: fit_forces(gain, tg[k], bounds=bounds, ridge=ridge) for k in names}
    best: dict[str, tuple] = {}
    n_eval = 0
    for it in range(iterations + 1):
        P = np.asarray(steady(np.stack([u[k] for k in names])), dtype=np.float64)
        n_eval += len(names)
        for k, p in zip(names, P):
            res = tg[k] - p
            cost = float(np.sum(res**2) + lam * np.sum(u[k] ** 2))
            if k not in best or cost < best[k][0]:
                best[k] = (cost, u[k].copy(), p.copy(), it)
            if it < iterations:
                u[k] = fit_forces(gain, tg[k], bounds=bounds, ridge=ridge, u_start=u[k], residual=res)
        if progress is not None:
            progress(it + 1, iterations + 1)
    out = {}
    for k in names:
        _, uk, pk, it = best[k]
        dist = np.linalg.norm(pk - tg[k], axis=1)
        rmse = float(np.sqrt(np.mean(dist**2)))
        lin = np.linalg.norm(gain.predict(uk) - pk, axis=1)
        out[k] = ShootingResult(
            u=uk, reference=pk, target=tg[k], weights=np.ones(len(dist)), residual_rmse_m=rmse,
            max_residual_m=float(dist.max()), reachable=rmse <= tolerance_m, tolerance_m=tolerance_m,
            n_evaluations=n_eval + gain.n_evaluations,
            info={"best_iteration": it,
                  "active_bounds": int(np.sum(np.isclose(uk, bounds[0]) | np.isclose(uk, bounds[1]))),
                  "max_abs_input": float(np.abs(uk).max()),
                  "linearisation_error_rmse_m": float(np.sqrt(np.mean(lin**2)))})
    return out


# --------------------------------------------------------------------------------------------
# Control
# --------------------------------------------------------------------------------------------

def metric_output_weights(model, moving=None) -> np.ndarray:
    """Diagonal output weights (p,) on the model's *scaled* outputs whose quadratic form is the
    squared Euclidean error in metres (up to one overall factor).

    A scaled output is ``(y − centre) / half_range`` per channel, so weighting it by
    ``half_range²`` (normalised by the largest) turns ``Σ w_i (ŷ_i − r̂_i)²`` back into the
    physical ``Σ (y_i − r_i)²`` / max half_range². Channels that are constant in the data (the
    clamped points) and channels with ``moving == 0`` get weight 0.

    Parameters
    ----------
    model : LinearModel
    moving : (p,) array_like, optional
        Non-zero for the channels to track (default: every non-constant channel).
    """
    sc = model.y_scaler
    half = np.asarray(sc.half_range, dtype=np.float64)
    keep = ~np.asarray(sc.constant, dtype=bool)
    if moving is not None:
        keep &= as_array(moving, "moving", shape=(half.shape[0],)) != 0
    if not keep.any():
        raise ValueError("moving: no output channel left to track")
    w = np.where(keep, half**2, 0.0)
    return w / w.max()


# --------------------------------------------------------------------------------------------
# The grid job (softkoop run configs/grid4.toml)
# --------------------------------------------------------------------------------------------

def _schema() -> dict:
    from softkoop.pipeline import PIPELINE_SCHEMA  # the shared [deep] and [figures] tables

    return {
        "run": {
            "job": Field(str, "grid", choices=("grid",), doc="the grid shape-control job"),
            "name": Field(str, "grid", doc="title of the report"),
            "seed": Field(int, 0, minimum=0, doc="root seed"),
            "threads": Field(int, 2, minimum=1, doc="threads for batch simulation and training"),
            "models": Field(list, ["edmd"], item_type=str, doc="identifiers to run: edmd, deep"),
            "shapes": Field(list, ["fold", "bowl", "franke"], item_type=str, doc="grid target shapes"),
        },
        "data": Field(dict, REQUIRED, doc="a softkoop.data dataset config with system.kind = 'grid'"),
        "edmd": Field(dict, {"delays": 0, "degree": 1}, doc="keyword arguments of softkoop.EDMD"),
        "deep": PIPELINE_SCHEMA["deep"],
        "references": {
            "amplitude": Field(float, 0.05, minimum=0.0, exclusive_minimum=True,
                               doc="peak out-of-plane deflection of the target surfaces [m]"),
            "damping_constant": Field(float, 2.5, minimum=0.0, exclusive_minimum=True,
                                      doc="damping [1/s] of the copy used for the fitting holds (equilibria do not depend on it)"),
            "settle_s": Field(float, 2.5, minimum=0.0, exclusive_minimum=True, doc="hold time per steady state of the fit [s]"),
            "final_settle_s": Field(float, 6.0, minimum=0.0, exclusive_minimum=True,
                                    doc="hold of the fitted forces on the plant itself (own damping): the reference [s]"),
            "input_bound": Field(float, 0.8, minimum=0.0, exclusive_minimum=True,
                                 doc="fit the forces in [-b, b]; below the controller's bound to leave it headroom"),
            "ridge": Field(float, 1e-3, minimum=0.0, doc="ridge weight of the force fit, relative to |G|² per input"),
            "gain_step": Field(float, 0.5, minimum=0.0, exclusive_minimum=True,
                               doc="central-difference step of the steady-state Jacobian (input units)"),
            "max_iterations": Field(int, 2, minimum=0, doc="quasi-Newton corrections on the physics (one hold per shape each)"),
            "tolerance_m": Field(float, 0.01, minimum=0.0, exclusive_minimum=True,
                                 doc="RMS residual to the ideal surface below which it counts as reachable [m]"),
        },
        "control": {
            "kind": Field(str, "mpc", choices=("mpc", "lqr"), doc="DenseMPC or LQRTracker (needs a stabilisable model)"),
            "horizon": Field(int, 10, minimum=1, doc="MPC horizon (samples)"),
            "q": Field(float, 1.0, minimum=0.0, exclusive_minimum=True, doc="output weight"),
            "weighting": Field(str, "metric", choices=("metric", "scaled"),
                               doc="output weights: 'metric' = error in metres (metric_output_weights), "
                                   "'scaled' = uniform on the model's per-channel scaled outputs"),
            "r": Field(float, 1e-4, minimum=0.0, exclusive_minimum=True, doc="input weight (scaled inputs)"),
            "r_delta": Field(float, 0.0, minimum=0.0, doc="MPC: weight on input changes (scaled inputs)"),
            "q_state": Field(float, 0.0, minimum=0.0, doc="LQR: extra state weight (times I)"),
            "u_min": Field(float, -1.0, doc="input lower bound"),
            "u_max": Field(float, 1.0, doc="input upper bound"),
            "integral_gain": Field(float, 0.0, minimum=0.0, maximum=1.0, doc="offset-free integral action (0 = off)"),
            "integral_max_correction_m": Field(float, 0.05, minimum=0.0, exclusive_minimum=True,
                                               doc="anti-windup bound of the integral correction per channel [m]"),
        },
        "closed_loop": {
            "duration_s": Field(float, 2.0, minimum=0.0, exclusive_minimum=True, doc="run length per shape [s]"),
            "final_window_s": Field(float, 0.1, minimum=0.0, exclusive_minimum=True,
                                    doc="final window of the steady-state RMSE [s]"),
        },
        "figures": PIPELINE_SCHEMA["figures"],
    }


GRID_SCHEMA: dict = _schema()


def resolve_grid_config(raw: Mapping[str, Any]) -> dict:
    """Validate a raw grid-job config (``run.job = "grid"``) and fill in defaults.

    Strict like the arm job's: an unknown key anywhere fails here, naming it, before any
    simulation (see :data:`GRID_SCHEMA`).

    Raises
    ------
    ConfigError
    """
    from softkoop.data import resolve_dataset_config
    from softkoop.pipeline import _MODELS, check_models_and_figures
    from softkoop.shapes import GRID_SHAPES

    cfg = resolve(raw, GRID_SCHEMA)
    cfg["data"] = resolve_dataset_config(cfg["data"])
    if cfg["data"]["system"]["kind"] not in ("grid", "custom"):
        raise ConfigError(f"config key 'data.system.kind': the grid job needs 'grid', got {cfg['data']['system']['kind']!r}")
    for m in cfg["run"]["models"]:
        if m not in _MODELS:
            raise ConfigError(f"config key 'run.models': item {m!r} is not allowed; allowed: {', '.join(_MODELS)}")
    if not cfg["run"]["models"]:
        raise ConfigError("config key 'run.models': give at least one model (edmd, deep)")
    if not cfg["run"]["shapes"]:
        raise ConfigError("config key 'run.shapes': give at least one shape (fold, bowl, franke)")
    for s in cfg["run"]["shapes"]:
        if s not in GRID_SHAPES:
            raise ConfigError(f"config key 'run.shapes': item {s!r} is not allowed; allowed: {', '.join(GRID_SHAPES)}")
    c = cfg["control"]
    if not c["u_min"] < c["u_max"]:
        raise ConfigError("config keys 'control.u_min' / 'control.u_max': need u_min < u_max")
    b = cfg["references"]["input_bound"]
    if not (c["u_min"] <= -b and b <= c["u_max"]):
        raise ConfigError(f"config key 'references.input_bound': the references must be fitted inside the "
                          f"controller's box [{c['u_min']}, {c['u_max']}], got ±{b}")
    check_models_and_figures(cfg)
    return cfg


def _time_below(t: np.ndarray, err: np.ndarray, tol: float):
    """First time [s] after which ``err`` stays ≤ ``tol`` to the end (None if never)."""
    outside = np.nonzero(err > tol)[0]
    if outside.size == 0:
        return 0.0
    k = int(outside[-1]) + 1
    return None if k >= t.shape[0] else float(t[k] - t[0])


def _controller(lm, cfg: dict, moving: np.ndarray):
    from softkoop.control import DenseMPC, LQRTracker
    from softkoop.pipeline import _CountingController

    lc = cfg["control"]
    w = metric_output_weights(lm, moving) if lc["weighting"] == "metric" else moving.astype(float)
    if lc["kind"] == "lqr":
        return LQRTracker(lm, Q=lc["q"] * w, R=lc["r"], Q_state=lc["q_state"] or None,
                          u_min=lc["u_min"], u_max=lc["u_max"])
    return _CountingController(DenseMPC(lm, horizon=lc["horizon"], Q=lc["q"] * w, R=lc["r"],
                                        R_delta=lc["r_delta"] or None, u_min=lc["u_min"], u_max=lc["u_max"]))


def run_grid_job(ctx) -> "Any":
    """The grid job on a prepared ``softkoop.pipeline`` run context; returns its RunResult.

    dataset → identification → one steady-state Jacobian → per-shape force fit and physics
    corrections → final hold on the plant (the reference) → closed loop per model and shape on
    the physics plant → metrics (steady RMSE as % of the cell edge and of the grid side, and the
    reference's residual to the ideal surface), figures, report.
    """
    from softkoop import closed_loop as cl
    from softkoop import plots, shapes

    cfg, st, metrics, arrays = ctx.cfg, ctx.st, ctx.metrics, ctx.arrays
    model, train, val, steady = ctx.dataset_and_steady_state()
    n_in, n_out = int(model.n_inputs), int(model.n_outputs)
    rc = cfg["references"]
    lms = ctx.identify(train, val, 1.0)

    with st.timed("references"):
        bar = st.bar(2 * n_in + 1 + (rc["max_iterations"] + 1) * len(cfg["run"]["shapes"]), "references", "hold")
        gain = steady_state_gain(steady, n_in, step=rc["gain_step"])
        bar.update(gain.n_evaluations)
        rest = gain.rest
        side = float(max(np.ptp(rest[:, 0]), np.ptp(rest[:, 2])))
        m_cells = int(cfg["data"]["system"].get("grid_size", 1)) if cfg["data"]["system"]["kind"] == "grid" else 1
        edge = side / m_cells
        targets = {s: shapes.grid_target(s, rest, amplitude=rc["amplitude"]) for s in cfg["run"]["shapes"]}
        b = rc["input_bound"]
        refs = shoot_grid(steady, gain, targets, bounds=(-b, b), ridge=rc["ridge"], iterations=rc["max_iterations"],
                          tolerance_m=rc["tolerance_m"], progress=lambda i, n: bar.update(len(targets)))
        bar.close()
        # The reference is the steady state of the plant itself (its own damping) under the
        # fitted forces; the damped copy only sped the fit up.
        final = shapes.RodSteadyState(model, damping_constant=None, settle_s=rc["final_settle_s"], threads=ctx.threads)
        finals = final(np.stack([refs[s].u for s in refs]))
        for s, ref in zip(refs, finals):
            r = refs[s]
            r.info.update(search_vs_final_m=float(np.abs(ref - r.reference).max()), search_drift_m=steady.drift_m,
                          reference_drift_m=final.drift_m)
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
    metrics["references_gain"] = {"holds": gain.n_evaluations, "step": gain.step,
                                  "input_bound": b, "ridge": rc["ridge"]}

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
                ctrl = (cl.IntegralAction(inner, lc["integral_gain"], weights=moving,
                                          max_correction=lc["integral_max_correction_m"])
                        if lc["integral_gain"] > 0 else inner)
                bar = st.bar(n_steps, f"{name} {shape}", "step")
                unsolved0 = int(getattr(inner, "unsolved", 0))
                res = cl.run_closed_loop(model.simulator(), ctrl, ref, n_steps=n_steps, n_delays=lm.n_delays,
                                         u_init=np.zeros(n_in), progress=lambda k, n, bar=bar: bar.update(1))
                bar.close()
                err_t = np.sqrt(np.mean(np.sum((res.points() - res_ref.reference[None]) ** 2, axis=2), axis=1))
                pct = cl.grid_rmse_percent(res.y, ref, edge, window=window)
                metrics.setdefault(name, {}).setdefault("grid", {})[shape] = {
                    "rmse_percent_of_edge": pct, "edge_length_m": edge, "side_length_m": side,
                    "rmse_percent_of_side": cl.grid_rmse_percent(res.y, ref, side, window=window),
                    "rmse_m": float(np.sqrt(np.mean(err_t[-window:] ** 2))), "initial_rmse_m": float(err_t[0]),
                    "worst_point_error_m": float(np.linalg.norm(res.points()[-1] - res_ref.reference, axis=1).max()),
                    "time_to_1_percent_s": _time_below(res.t, err_t, 0.01 * edge),
                    "reference_residual_rmse_m": res_ref.residual_rmse_m,
                    "reference_residual_percent_of_edge": 100.0 * res_ref.residual_rmse_m / edge,
                    "final_max_abs_input": float(np.abs(res.u[-1]).max()),
                    "solve_median_s": float(np.median(res.solve_s)),
                    "qp_unsolved_steps": int(getattr(inner, "unsolved", 0)) - unsolved0}
                arrays[f"{name}_{shape}_y"] = res.y
                arrays[f"{name}_{shape}_u"] = res.u
                arrays[f"{name}_{shape}_rmse"] = err_t
                if name == cfg["run"]["models"][0]:
                    grid_fig[shape] = {"reference": res_ref.reference, "final": res.points()[-1], "t": res.t,
                                       "rmse": err_t, "rmse_percent": pct}
    primary = cfg["run"]["models"][0]
    metrics["grid"] = {"shapes": {s: {"rmse_percent": v["rmse_percent_of_edge"], **v}
                                  for s, v in metrics[primary]["grid"].items()}, "model": primary}
    with st.timed("figures"):
        ctx.save(plots.plot_grid_shapes(grid_fig), "grid_shapes")
    return ctx.finish(f"softkoop run: {cfg['run']['name']}")
