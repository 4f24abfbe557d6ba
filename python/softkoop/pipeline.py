"""The main job: simulate → dataset → EDMD (+ deep) → tip and C/S/U MPC on the physics plant.

``softkoop run [CONFIG] --out DIR`` calls :func:`run`. The stages, each a public function of
another module, are

1. dataset: :func:`softkoop.data.generate` from the ``[data]`` table (random inputs on the batch
   rod simulator), split by trajectory into training and validation sets;
2. identification: :class:`softkoop.EDMD` (``[edmd]``) and :class:`softkoop.DeepKoopman`
   (``[deep]``), each exported as a :class:`~softkoop.linear_model.LinearModel`, validated by
   open-loop rollouts (eq. 2.14);
3. references by shooting (:mod:`softkoop.shapes`) on the physics model: C, S, inverted U and
   the tip set point (``references.planar``: muscle inputs from the arm's closed-form planar
   statics, the reference a hold of them on the plant; otherwise a model warm start refined by
   Gauss–Newton on a strongly damped copy);
4. optionally (``[local]``) a task-local EDMD per task, identified on data around its reference
   inputs, with closed-loop re-identification rounds for the tasks listed (a model bank);
5. closed loop (:mod:`softkoop.closed_loop`): every model drives the physics plant through
   :class:`softkoop.DenseMPC` (inputs held one sample, 0.01 s), on a reference ramp or, for the
   tasks in ``closed_loop.feedforward_tasks``, along the recorded response of the shot inputs
   (:class:`softkoop.closed_loop.FeedforwardTracker`, plain-MPC figures reported beside);
6. metrics.json, figures (PNG + PDF) and report.md in the run directory (:mod:`softkoop.report`).

The config is strict: an unknown key anywhere fails before any simulation, naming it.
"""
from __future__ import annotations

import inspect
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from softkoop._validation import positive_int
from softkoop.config import REQUIRED, ConfigError, Field, load_toml, merge, resolve

__all__ = [
    "PIPELINE_SCHEMA",
    "default_config_path",
    "load_config",
    "resolve_config",
    "RunResult",
    "run",
    "validation_errors",
    "time_models",
]

_MODELS = ("edmd", "deep")

PIPELINE_SCHEMA: dict = {
    "run": {
        "job": Field(str, "arm", choices=("arm",), doc="which job: arm (this schema) or grid (softkoop.grid_control.GRID_SCHEMA)"),
        "name": Field(str, "run", doc="title of the report"),
        "seed": Field(int, 0, minimum=0, doc="root seed (dataset, deep initialisation)"),
        "threads": Field(int, 2, minimum=1, doc="threads for batch simulation and training"),
        "models": Field(list, ["edmd", "deep"], item_type=str, doc="identifiers to run: edmd, deep"),
        "tasks": Field(list, ["tip", "C", "S", "U"], item_type=str, doc="closed-loop tasks: tip, C, S, U"),
    },
    "data": Field(dict, REQUIRED, doc="a softkoop.data dataset config: [data.system], [data.schedule], [data.dataset]"),
    "edmd": Field(dict, {"delays": 1, "degree": 1}, doc="keyword arguments of softkoop.EDMD"),
    "deep": {
        "encoder": Field(list, [32, 32, 16], item_type=int, minimum=1, doc="encoder widths (last = latent size)"),
        "decoder": Field(list, [16, 32, 32], item_type=int, minimum=1, doc="decoder widths (first = latent size)"),
        "epochs": Field(int, 20, minimum=1, doc="training epochs"),
        "batch_size": Field(int, 128, minimum=1, doc="windows per minibatch"),
        "options": Field(dict, {}, doc="other keyword arguments of softkoop.DeepKoopman (lambda1, lr, ...)"),
        "stage2": Field(dict, {}, doc="a second training stage from the first one's weights and Adam state: "
                                      "epochs (required), n_steps (default: whole trajectories), batch_size, "
                                      "and DeepKoopman.set_training_options keys (lr, lr_schedule, lambda1, ...)"),
    },
    "references": {
        "letters_base_fraction": Field(float, 0.2, minimum=0.0, maximum=0.9, doc="vertical base segment of the letters"),
        "tip_target": Field(list, [0.1, 0.2, 0.3], item_type=float, doc="tip set point [m]"),
        "damping_constant": Field(float, 2.5, minimum=0.0, exclusive_minimum=True,
                                  doc="damping [1/s] of the copy used for steady states (fastest settling ~2-3)"),
        "settle_s": Field(float, 2.5, minimum=0.0, exclusive_minimum=True, doc="hold time per steady state in the search [s]"),
        "final_settle_s": Field(float, 6.0, minimum=0.0, exclusive_minimum=True,
                                doc="hold time of the final steady state that becomes the reference [s]"),
        "input_bound": Field(float, None, minimum=0.0, exclusive_minimum=True,
                             doc="search inputs in [-b, b] (default: the dataset amplitude, where the model is valid)"),
        "good_enough_m": Field(float, None, minimum=0.0, exclusive_minimum=True,
                               doc="skip the physics search when the warm start is already this close [m]"),
        "warm_start": Field(bool, True, doc="start the physics search from a search on the identified model"),
        "planar": Field(bool, False, doc="arm: shoot letters and the tip as planar bends, warm-started from the "
                                         "closed-form statics (softkoop.shapes.ArmPlanarStatics), letters fitted "
                                         "at every node; the tip's plane is the target's azimuth"),
        "planar_starts": Field(int, 60, minimum=1, doc="multi-starts of the closed-form planar fit"),
        "tip_selection": Field(str, "small", choices=("small", "fastest"),
                               doc="planar tip: of the exact solutions keep the smallest max |u|, or the one "
                                   "whose constant hold brings the tip within 1 cm soonest on the plant"),
        "tip_candidates": Field(int, 24, minimum=1, doc="exact tip solutions held on the plant for 'fastest'"),
        "model_iterations": Field(int, 40, minimum=1, doc="iterations of the search on the identified model"),
        "max_iterations": Field(int, 6, minimum=1, doc="Gauss-Newton iterations on the physics model"),
        "tolerance_m": Field(float, 0.02, minimum=0.0, exclusive_minimum=True,
                             doc="RMS residual to the drawn target below which it counts as reachable [m]"),
    },
    "mpc": {
        "horizon": Field(int, 25, minimum=1, doc="prediction horizon N_h (samples)"),
        "q": Field(float, 1.0, minimum=0.0, exclusive_minimum=True, doc="weight of tracking errors (scaled outputs)"),
        "q_terminal": Field(float, 1.0, minimum=0.0, doc="terminal weight as a multiple of q"),
        "r": Field(float, 1e-3, minimum=0.0, doc="input weight (scaled inputs)"),
        "feedforward_r": Field(float, None, minimum=0.0, exclusive_minimum=True,
                               doc="input weight of the tasks in closed_loop.feedforward_tasks (default r): a "
                                   "small one lets the MPC keep the feedforward, which r pulls towards the "
                                   "input scaler's centre"),
        "u_min": Field(float, -1.0, doc="input lower bound"),
        "u_max": Field(float, 1.0, doc="input upper bound"),
        "du_max": Field(float, None, minimum=0.0, exclusive_minimum=True, doc="bound on |u_k - u_{k-1}| (none by default)"),
        "r_delta": Field(float, 0.0, minimum=0.0, doc="weight on input changes (scaled inputs)"),
        "options": Field(dict, {}, doc="other keyword arguments of softkoop.DenseMPC"),
    },
    "closed_loop": {
        "tip_duration_s": Field(float, 1.0, minimum=0.0, exclusive_minimum=True, doc="tip run length [s]"),
        "shape_duration_s": Field(float, 2.0, minimum=0.0, exclusive_minimum=True, doc="C/S/U run length [s]"),
        "final_window_s": Field(float, 0.1, minimum=0.0, exclusive_minimum=True,
                                doc="final window over which the tracking RMSE is taken [s]"),
        "integral_gain": Field(float, 0.0, minimum=0.0, maximum=1.0,
                               doc="offset-free integral action around the MPC (0 = pure MPC)"),
        "integral_max_correction_m": Field(float, 0.5, minimum=0.0, exclusive_minimum=True,
                                           doc="anti-windup bound of the integral correction per channel [m]"),
        "reference_ramp_s": Field(float, 0.0, minimum=0.0,
                                  doc="move the reference linearly from the rest shape over this time (0 = step)"),
        "tip_ramp_s": Field(float, 0.0, minimum=0.0, doc="the same for the tip task"),
        "integral_projection": Field(bool, False, doc="integrate only the error the inputs can remove at steady "
                                                      "state (the model's steady-gain range): no wind-up in the "
                                                      "directions 15 tracked outputs have and 10 inputs lack"),
        "tip_weighting": Field(str, "tip", choices=("tip", "shape"),
                               doc="tip task: weight the tip only (thesis), or the whole shot steady shape "
                                   "whose tip is the (reachable) set point"),
        "feedforward_tasks": Field(list, [], item_type=str,
                                   doc="tasks that track a feedforward instead of a reference ramp: the shot inputs "
                                       "applied from rest (the tip: held, a step; letters: ramped over "
                                       "reference_ramp_s), their plant response recorded, and the MPC run along it "
                                       "with the model's prediction error along it removed "
                                       "(softkoop.closed_loop.FeedforwardTracker)"),
        "feedforward_open_loop_s": Field(float, 0.0, minimum=0.0,
                                         doc="feedforward tasks: apply the feedforward without feedback for this "
                                             "long before the MPC takes over [s]"),
        "feedforward_authority": Field(float, None, minimum=0.0, exclusive_minimum=True,
                                       doc="feedforward tasks: bound the MPC's inputs to the range the feedforward "
                                           "spans ± this (within the input box), so a poor model can move the arm "
                                           "only so far from the feedforward (default: the whole input box)"),
        "compare_without_feedforward": Field(bool, True,
                                             doc="also run the feedforward tasks as plain MPC on a reference ramp "
                                                 "(same model bank) and report them as <model>.without_feedforward"),
    },
    "local": {
        "enabled": Field(bool, False, doc="task-local identification: one EDMD per task from data around its "
                                          "reference inputs (a model bank)"),
        "deep": Field(bool, False, doc="also a task-local deep bank: per task a DeepKoopman ([deep] widths and "
                                       "options, n_delays = [edmd] delays) trained on the same local data set "
                                       "the EDMD bank collected (its closed-loop rounds included)"),
        "deep_epochs": Field(int, 100, minimum=1, doc="epochs of each task-local deep model"),
        "deep_iterations": Field(int, 0, minimum=0, doc="closed-loop rounds driven by the deep model itself for the "
                                                        "tasks in deep_iterate_tasks: run the task with the current "
                                                        "deep model plus exploration noise, add the runs, continue "
                                                        "training for deep_round_epochs"),
        "deep_iterate_tasks": Field(list, ["U"], item_type=str, doc="tasks that get the deep-driven rounds"),
        "deep_runs_per_iteration": Field(int, 8, minimum=1, doc="closed-loop runs added per deep round"),
        "deep_round_epochs": Field(int, 30, minimum=1, doc="further training epochs after each deep round"),
        "n_trajectories": Field(int, 32, minimum=1, doc="local trajectories per task"),
        "duration_s": Field(float, 2.0, minimum=0.0, exclusive_minimum=True, doc="length of each [s]"),
        "amplitude": Field(float, 0.1, minimum=0.0, exclusive_minimum=True,
                           doc="piecewise perturbations in [-a, a] on every input, around the ramp to u*"),
        "hold_s": Field(float, 0.2, minimum=0.0, exclusive_minimum=True, doc="hold of each perturbation level [s]"),
        "end_scale": Field(list, [0.8, 1.1], item_type=float, doc="the ramp ends at c·u*, c uniform in this range"),
        "include_global": Field(bool, False, doc="add the global dataset to every local fit"),
        "iterations": Field(int, 3, minimum=0, doc="closed-loop re-identification rounds: run the task with the "
                                                    "current model plus exploration noise, add the runs, refit"),
        "iterate_tasks": Field(list, ["tip", "C", "S", "U"], item_type=str,
                               doc="tasks that get the closed-loop rounds (e.g. only those whose reference is "
                                   "open-loop unstable, where open-loop data cannot stay near it)"),
        "runs_per_iteration": Field(int, 6, minimum=1, doc="closed-loop runs added per round"),
        "noise": Field(float, 0.05, minimum=0.0, doc="exploration noise amplitude (held hold_s/2) in those runs"),
    },
    "timing": {
        "steps": Field(list, [1, 10, 100, 1000], item_type=int, minimum=1, doc="samples simulated per timing case"),
        "repeats": Field(int, 5, minimum=1, doc="repeats (median reported)"),
    },
    "figures": {
        "formats": Field(list, ["png", "pdf"], item_type=str, doc="file formats of every figure"),
    },
}


def default_config_path() -> Path:
    """The embedded default config (the package copy of configs/arm_csu.toml)."""
    return Path(__file__).with_name("configs") / "arm_csu.toml"


def resolve_config(raw: Mapping[str, Any]) -> dict:
    """Validate a raw pipeline config and fill in defaults (strict, see :data:`PIPELINE_SCHEMA`).

    The ``[data]`` table is resolved by :func:`softkoop.data.resolve_dataset_config` and the
    ``[edmd]`` / ``[deep.options]`` / ``[mpc.options]`` tables are checked against the
    constructors they feed, so every unknown key fails here, before any simulation.

    Raises
    ------
    ConfigError
        Naming the offending key and what is allowed.
    """
    from softkoop.data import resolve_dataset_config

    job = (raw.get("run") or {}).get("job", "arm") if isinstance(raw, Mapping) else "arm"
    if job == "grid":
        return _resolve_grid(raw)
    cfg = resolve(raw, PIPELINE_SCHEMA)
    cfg["data"] = resolve_dataset_config(cfg["data"])
    for m in cfg["run"]["models"]:
        if m not in _MODELS:
            raise ConfigError(f"config key 'run.models': item {m!r} is not allowed; allowed: {', '.join(_MODELS)}")
    if not cfg["run"]["models"]:
        raise ConfigError("config key 'run.models': give at least one model (edmd, deep)")
    for key, items in (("run.tasks", cfg["run"]["tasks"]), ("local.iterate_tasks", cfg["local"]["iterate_tasks"]),
                       ("local.deep_iterate_tasks", cfg["local"]["deep_iterate_tasks"]),
                       ("closed_loop.feedforward_tasks", cfg["closed_loop"]["feedforward_tasks"])):
        for t in items:
            if t not in ("tip", "C", "S", "U"):
                raise ConfigError(f"config key '{key}': item {t!r} is not allowed; allowed: 'tip', 'C', 'S', 'U'")
    if len(cfg["local"]["end_scale"]) != 2 or not 0 < cfg["local"]["end_scale"][0] <= cfg["local"]["end_scale"][1]:
        raise ConfigError(f"config key 'local.end_scale': expected [low, high] with 0 < low <= high, "
                          f"got {cfg['local']['end_scale']!r}")
    if len(cfg["references"]["tip_target"]) != 3:
        raise ConfigError(f"config key 'references.tip_target': expected 3 coordinates, got {cfg['references']['tip_target']!r}")
    if not cfg["mpc"]["u_min"] < cfg["mpc"]["u_max"]:
        raise ConfigError("config keys 'mpc.u_min' / 'mpc.u_max': need u_min < u_max")
    check_models_and_figures(cfg)
    _check_kwargs("mpc.options", cfg["mpc"]["options"], "softkoop.control", "DenseMPC",
                  reserved=("horizon", "Q", "R", "Q_terminal", "u_min", "u_max", "du_max"), required=False)
    return cfg


def _resolve_grid(raw: Mapping[str, Any]) -> dict:
    """The grid job's config (schema and checks: :func:`softkoop.grid_control.resolve_grid_config`)."""
    from softkoop.grid_control import resolve_grid_config

    return resolve_grid_config(raw)


def check_models_and_figures(cfg: dict) -> None:
    """Checks every job config shares: figure formats, and the [edmd] / [deep.options] keyword
    arguments against the constructors they feed (so a typo fails before any simulation)."""
    for fmt in cfg["figures"]["formats"]:
        if fmt not in ("png", "pdf", "svg"):
            raise ConfigError(f"config key 'figures.formats': item {fmt!r} is not allowed; allowed: 'png', 'pdf', 'svg'")
    _check_kwargs("edmd", cfg["edmd"], "softkoop.edmd", "EDMD", required="edmd" in cfg["run"]["models"])
    _check_kwargs("deep.options", cfg["deep"]["options"], "softkoop.deep", "DeepKoopman",
                  reserved=("encoder", "decoder", "threads", "seed"), required="deep" in cfg["run"]["models"])
    _check_stage2(cfg["deep"]["stage2"])


def _check_stage2(stage2: Mapping) -> None:
    """[deep.stage2]: epochs (required), n_steps and batch_size positive integers, the rest keys
    that DeepKoopman.set_training_options takes (its own checks run on the values)."""
    if not stage2:
        return
    counts = ("epochs", "n_steps", "batch_size")
    for key in counts:
        if key in stage2 or key == "epochs":
            try:
                positive_int(stage2.get(key), key)
            except (TypeError, ValueError):
                raise ConfigError(f"config key 'deep.stage2.{key}': expected a positive integer, "
                                  f"got {stage2.get(key)!r}") from None
    try:
        from softkoop.deep import DeepKoopman
    except ImportError:
        return
    allowed = sorted(set(DeepKoopman._TRAINING_OPTIONS) - set(counts))
    for k in stage2:
        if k not in counts and k not in allowed:
            raise ConfigError(f"config key 'deep.stage2.{k}' is unknown; allowed: {', '.join(counts + tuple(allowed))}")


def _check_kwargs(key: str, kwargs: Mapping, module: str, cls: str, *, reserved=(), required: bool) -> None:
    """Fail fast on keys the target constructor does not take (or that the pipeline sets)."""
    for k in kwargs:
        if k in reserved:
            raise ConfigError(f"config key '{key}.{k}' is set by the pipeline itself; remove it")
    try:
        import importlib

        target = getattr(importlib.import_module(module), cls)
    except (ImportError, AttributeError):
        if required and kwargs:
            raise ConfigError(f"config key '{key}': {module}.{cls} is not available in this build") from None
        return
    params = inspect.signature(target.__init__).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    allowed = [n for n in params if n != "self" and n not in reserved]
    for k in kwargs:
        if k not in params:
            raise ConfigError(f"config key '{key}.{k}' is unknown (not a parameter of {cls}); allowed: {', '.join(allowed)}")


def load_config(path=None, *, seed: int | None = None) -> dict:
    """Load and resolve a pipeline TOML file (default: the embedded ``arm_csu.toml``)."""
    raw = load_toml(default_config_path() if path is None else path)
    if seed is not None:
        raw = merge(raw, {"run": {"seed": int(seed)}, "data": {"dataset": {"seed": int(seed)}}})
    return resolve_config(raw)


# ------------------------------------------------------------------------------------------
# Stages
# ------------------------------------------------------------------------------------------

def validation_errors(lm, Y, U, *, length: float = 1.0) -> dict:
    """Open-loop validation of a LinearModel on physical trajectories.

    Each trajectory is rolled out from the lift of its first ``n_delays + 1`` samples under
    its inputs. Returns eq. 2.14's Error_mean(t) per trajectory (T', ) stacked (B, T'),
    its time mean per trajectory (``mean_error``), the per-point RMSE (n_points, 3) over
    everything, and the rollouts themselves (physical, aligned with ``Y[:, d:]``).
    """
    Y = np.asarray(Y, dtype=np.float64)
    U = np.asarray(U, dtype=np.float64)
    d = int(lm.n_delays)
    preds = []
    for y, u in zip(Y, U):
        z0 = lm.lift_history(y[: d + 1], u[:d])
        ys = lm.simulate(z0, lm.u_scaler.transform(u[d:]))
        preds.append(lm.y_scaler.inverse_transform(ys))
    P = np.stack(preds)  # (B, T+1-d, p)
    err = P - Y[:, d:]
    e_mean = np.sqrt(np.mean(err**2, axis=2)) / length  # eq. 2.14, L = rod length
    rmse = np.sqrt(np.mean(err.reshape(err.shape[0], err.shape[1], -1, 3) ** 2, axis=(0, 1)))
    return {"error_mean_t": e_mean, "mean_error": e_mean.mean(axis=1), "rmse_m": rmse, "prediction": P,
            "max_abs_error_m": float(np.abs(err).max())}


def time_models(model, lm, steps, repeats: int = 5) -> dict:
    """Wall time of ``steps`` samples on the physics model vs the LinearModel (Table 2.3).

    Both advance the same number of 0.01 s samples from rest under random inputs; medians of
    ``repeats``. A Koopman rollout of a few samples takes microseconds, below what one clock
    read resolves reliably, so each of its repeats times a loop of calls lasting >= 2 ms and
    reports the time per call (as benchmarks/bench_koopman_vs_physics.py does).
    """
    rng = np.random.default_rng(0)
    ph, ko = [], []
    m = int(lm.n_inputs)
    for n in steps:
        U = rng.uniform(-1, 1, (int(n), m))
        Us = lm.u_scaler.transform(U)
        z0 = np.zeros(lm.n_state)
        tic = time.perf_counter()
        lm.simulate(z0, Us)
        loops = int(min(10_000, max(1, 2e-3 // max(time.perf_counter() - tic, 1e-9))))
        tp, tk = [], []
        for _ in range(repeats):
            tic = time.perf_counter()
            model.simulate(U)
            tp.append(time.perf_counter() - tic)
            tic = time.perf_counter()
            for _ in range(loops):
                lm.simulate(z0, Us)
            tk.append((time.perf_counter() - tic) / loops)
        ph.append(float(np.median(tp)))
        ko.append(float(np.median(tk)))
    return {"steps": [int(s) for s in steps], "physics_s": ph, "koopman_s": ko,
            "speedup": [p / k for p, k in zip(ph, ko)]}


class _CountingController:
    """Wraps a DenseMPC: on an unsolved QP apply the clipped unconstrained optimum and count it,
    so a run finishes and the report states how often that happened."""

    def __init__(self, mpc):
        self.mpc = mpc
        self.model = mpc.model
        self.n_inputs = mpc.model.n_inputs
        self.unsolved = 0
        self.iterations: list[int] = []

    def control(self, y_history, u_history, reference):
        u = self.mpc.control(y_history, u_history, reference, fallback="clip")
        sol = self.mpc.last_solution
        if sol is not None:
            self.unsolved += int(not sol.solved)
            self.iterations.append(int(sol.iterations))
        return u


def _make_mpc(lm, cfg: dict, weights: np.ndarray, *, r: float | None = None, bounds=None):
    """DenseMPC on ``lm`` with diagonal output weights ``q·weights`` (p,) on scaled outputs,
    input weight ``r`` (default ``mpc.r``) and input bounds ``bounds`` = (u_min, u_max)
    (default ``mpc.u_min`` / ``mpc.u_max``)."""
    from softkoop.control import DenseMPC

    c = cfg["mpc"]
    q = c["q"] * np.asarray(weights, dtype=np.float64)
    lo, hi = (c["u_min"], c["u_max"]) if bounds is None else bounds
    kw = dict(horizon=c["horizon"], Q=q, R=c["r"] if r is None else r, Q_terminal=c["q_terminal"] * q,
              u_min=lo, u_max=hi, du_max=c["du_max"], R_delta=c["r_delta"] or None)
    kw.update(c["options"])
    return _CountingController(DenseMPC(lm, **kw))


@dataclass
class RunResult:
    """What :func:`run` produced: the run directory and the metrics written to metrics.json."""

    path: Path
    metrics: dict


class _Stages:
    """Timing and tqdm progress per stage."""

    def __init__(self, progress: bool):
        self.progress = progress
        self.times: dict[str, float] = {}

    def bar(self, total, desc, unit="it"):
        from tqdm.auto import tqdm

        return tqdm(total=total, desc=desc, unit=unit, disable=not self.progress, file=sys.stderr, leave=False)

    def timed(self, name):
        stages = self

        class _T:
            def __enter__(self):
                self.t = time.perf_counter()
                if stages.progress:
                    print(f"softkoop run: {name} ...", file=sys.stderr)

            def __exit__(self, *exc):
                stages.times[name] = stages.times.get(name, 0.0) + time.perf_counter() - self.t

        return _T()


def _model_steady(lm, rest_y: np.ndarray, n_samples: int):
    """``steady(U)`` on a LinearModel: hold each constant input for ``n_samples`` from the lift
    of the rest outputs; returns (B, n_points, 3) physical outputs (cheap: no physics)."""
    d = int(lm.n_delays)
    z = lm.lift_history(np.repeat(rest_y.reshape(1, -1), d + 1, axis=0), np.zeros((d, lm.n_inputs)))
    # z_n = A^n z0 + (sum_{k<n} A^k) B u for a held u: precompute both once, then each
    # evaluation is one small product.
    S = np.zeros_like(lm.B)
    M = lm.B.copy()
    for _ in range(n_samples):
        S += M
        M = lm.A @ M
        z = lm.A @ z
    CS, Cz = lm.C @ S, lm.C @ z

    def steady(U):
        Us = lm.u_scaler.transform(np.atleast_2d(U))
        Y = lm.y_scaler.inverse_transform(Cz[None] + Us @ CS.T)
        return Y.reshape(Us.shape[0], -1, 3)

    return steady


def _shoot_reference(ctx, steady, target, weights, lm, rest, name: str):
    """Warm start on the model, refine on the physics, then settle the reference for long."""
    from softkoop import shapes

    rc = ctx.cfg["references"]
    n_in = steady.n_inputs
    u0 = None
    info = {}
    if rc["warm_start"] and lm is not None:
        b0 = rc["input_bound"] if rc["input_bound"] is not None else ctx.cfg["data"]["schedule"]["amplitude"]
        warm = shapes.shoot(_model_steady(lm, rest, steady.n_samples), target, n_inputs=n_in, weights=weights,
                            tolerance_m=rc["tolerance_m"], max_iterations=rc["model_iterations"], bounds=(-b0, b0))
        u0 = warm.u
        info["model_residual_rmse_m"] = warm.residual_rmse_m
    bar, tick = _shoot_bar(ctx.st, rc["max_iterations"] * (n_in + 1) + 1, f"shooting {name}")
    b = rc["input_bound"] if rc["input_bound"] is not None else ctx.cfg["data"]["schedule"]["amplitude"]
    res = shapes.shoot(steady, target, n_inputs=n_in, weights=weights, u0=u0, tolerance_m=rc["tolerance_m"],
                       max_iterations=rc["max_iterations"], bounds=(-b, b), good_enough_m=rc["good_enough_m"],
                       progress=tick)
    info["input_bound"] = b
    bar.close()
    if u0 is not None:
        start = steady(u0[None])[0]
        dist = np.linalg.norm(start - target, axis=1)
        info["warm_start_physics_residual_rmse_m"] = float(np.sqrt(np.sum(weights * dist**2) / np.sum(weights)))
    final = shapes.RodSteadyState(steady.model, damping_constant=None, settle_s=rc["final_settle_s"],
                                  threads=ctx.threads)
    ref = final(res.u[None])[0]
    info.update(search_drift_m=steady.drift_m, reference_drift_m=final.drift_m,
                search_vs_final_m=float(np.abs(ref - res.reference).max()))
    res.reference = ref
    dist = np.linalg.norm(ref - target, axis=1)
    res.residual_rmse_m = float(np.sqrt(np.sum(weights * dist**2) / np.sum(weights)))
    res.max_residual_m = float(dist[weights > 0].max())
    res.reachable = res.residual_rmse_m <= res.tolerance_m
    res.info.update(info)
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
        raise ValueError("references.planar: needs the soft arm with muscle_directions = ['normal', 'binormal']")
    rc = ctx.cfg["references"]
    b = rc["input_bound"] if rc["input_bound"] is not None else 1.0
    ncp = int(cfg["n_control_points"])
    statics = shapes.ArmPlanarStatics(cfg)
    n_el = statics.n
    L = statics.length
    s_nodes = np.linspace(0.0, L, n_el + 1)
    if task == "tip":
        tip = np.asarray(target[-1], dtype=np.float64)
        phi = float(np.arctan2(tip[1], tip[0]))
        cs, sn = np.cos(phi), np.sin(phi)
        dense = np.zeros((n_el + 1, 2))
        dense[-1] = [np.hypot(tip[0], tip[1]), tip[2]]
        w_dense = np.zeros(n_el + 1)
        w_dense[-1] = 1.0
        bound_y = b / max(abs(cs), abs(sn))
        fit, t_ol = None, None
        if rc["tip_selection"] == "fastest":
            fit, t_ol = _fastest_tip_solution(ctx, model if plant is None else plant, statics, dense, w_dense,
                                              bound_y, phi, tip)
        if fit is None:
            fit = statics.fit(dense, weights=w_dense, bound=bound_y, n_starts=rc["planar_starts"],
                              seed=ctx.cfg["run"]["seed"], prefer_small=True)
        u = np.concatenate([-sn * fit.values, cs * fit.values])
    else:
        phi, cs, sn = 0.0, 1.0, 0.0
        dense = shapes.letter_curve(task, s_nodes, length=L, base_fraction=rc["letters_base_fraction"])[:, [0, 2]]
        fit = statics.fit(dense, bound=b, n_starts=rc["planar_starts"], seed=ctx.cfg["run"]["seed"])
        u = np.concatenate([np.zeros(ncp), fit.values])
    u_planar = np.concatenate([np.zeros(ncp), fit.values])
    rot = np.array([[cs, -sn, 0.0], [sn, cs, 0.0], [0.0, 0.0, 1.0]])
    final = shapes.RodSteadyState(model, damping_constant=None, settle_s=rc["final_settle_s"], threads=ctx.threads)
    dense_model = shapes.RodSteadyState(model.with_overrides(n_tracking=n_el + 1), damping_constant=rc["damping_constant"],
                                        settle_s=rc["final_settle_s"], threads=ctx.threads)
    ref = final(u_planar[None])[0] @ rot.T
    nodes = dense_model(u_planar[None])[0]
    planar_err = float(np.abs(nodes[:, [0, 2]] - fit.nodes).max())
    w = np.asarray(weights, dtype=np.float64)
    dist = np.linalg.norm(ref - target, axis=1)
    rmse = float(np.sqrt(np.sum(w * dist**2) / np.sum(w)))
    info = {"method": "planar", "azimuth_rad": phi,
            **(t_ol if task == "tip" and t_ol else {}), "planar_statics_vs_physics_m": planar_err,
            "planar_residual_rmse_m": fit.residual_rmse_m, "reference_drift_m": final.drift_m,
            "input_bound": b, "max_abs_u": float(np.abs(u).max())}
    if task != "tip":
        d_nodes = np.linalg.norm(nodes[1:, [0, 2]] - dense[1:], axis=1)
        info["letter_rmse_nodes_m"] = float(np.sqrt(np.mean(d_nodes**2)))
        info["letter_max_nodes_m"] = float(d_nodes.max())
    return shapes.ShootingResult(
        u=u, reference=ref, target=np.asarray(target, dtype=np.float64), weights=w, residual_rmse_m=rmse,
        max_residual_m=float(dist[w > 0].max()), reachable=rmse <= rc["tolerance_m"], tolerance_m=rc["tolerance_m"],
        n_evaluations=3, info=info)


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


def _closed_loop_task(cfg: dict, model, lm, task: str, ref: np.ndarray, rest: np.ndarray, *,
                      noise: np.ndarray | None = None, feedforward=None, progress=None):
    """One closed-loop run of ``task`` on a fresh physics plant: DenseMPC on ``lm`` (+ integral
    action), the reference ramped from rest. ``noise`` (n_steps, m), if given, is added to the
    controller's inputs (clipped to the input bounds): exploration for re-identification.

    A task in ``closed_loop.feedforward_tasks`` instead tracks ``feedforward`` = (U_ff, Y_ff)
    (:func:`_task_feedforward`) through :class:`softkoop.closed_loop.FeedforwardTracker`."""
    from softkoop import closed_loop as cl

    dt = float(model.sample_dt)
    n_in, n_out = int(model.n_inputs), int(model.n_outputs)
    w = _task_weights(cfg, task, n_out)
    n_steps = int(round(cfg["closed_loop"]["tip_duration_s" if task == "tip" else "shape_duration_s"] / dt))
    clc = cfg["closed_loop"]
    tracks_ff = task in clc["feedforward_tasks"]
    bounds = None
    if tracks_ff and clc["feedforward_authority"] is not None and feedforward is not None:
        a, U_ff = clc["feedforward_authority"], np.asarray(feedforward[0])
        bounds = (np.clip(np.minimum(U_ff.min(axis=0), 0.0) - a, cfg["mpc"]["u_min"], cfg["mpc"]["u_max"]),
                  np.clip(np.maximum(U_ff.max(axis=0), 0.0) + a, cfg["mpc"]["u_min"], cfg["mpc"]["u_max"]))
    ctrl = _make_mpc(lm, cfg, w, r=cfg["mpc"]["feedforward_r"] if tracks_ff else None, bounds=bounds)
    gain = clc["integral_gain"]
    if tracks_ff:
        if feedforward is None:
            raise ValueError(f"closed_loop.feedforward_tasks: task {task!r} needs its feedforward (U_ff, Y_ff)")
        U_ff, Y_ff = feedforward
        if U_ff.shape[0] < n_steps:
            raise ValueError(f"feedforward: {U_ff.shape[0]} samples, the {task!r} run needs {n_steps}")
        U_ff, Y_ff = U_ff[:n_steps], Y_ff[:n_steps + 1]
        nh = int(cfg["mpc"]["horizon"])
        outer = cl.FeedforwardTracker(ctrl, U_ff, Y_ff, ref, horizon=nh,
                                      bias=cl.model_prediction_bias(lm, Y_ff, U_ff, nh),
                                      open_loop_steps=int(round(clc["feedforward_open_loop_s"] / dt)),
                                      integral_gain=gain,
                                      weights=w, max_correction=clc["integral_max_correction_m"])
        n_ramp = 0
    else:
        proj = cl.steady_gain_projection(lm, w) if clc["integral_projection"] else None
        outer = (cl.IntegralAction(ctrl, gain, weights=w, max_correction=clc["integral_max_correction_m"],
                                   projection=proj)
                 if gain > 0 else ctrl)
        n_ramp = int(round(clc["tip_ramp_s" if task == "tip" else "reference_ramp_s"] / dt))
    if noise is not None:
        outer = _Exploring(outer, noise, cfg["mpc"]["u_min"], cfg["mpc"]["u_max"])
    schedule = cl.ramp_reference(rest.ravel(), ref, n_steps, n_ramp) if n_ramp else ref
    res = cl.run_closed_loop(model.simulator(), outer, schedule, n_steps=n_steps, n_delays=lm.n_delays,
                             u_init=np.zeros(n_in), progress=progress)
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
    """EDMD identified on data around one task (koopman_mpc.md: a linear model is only good near
    where it was identified): open-loop ramps from rest to c·u* (c in ``end_scale``, the ramp of
    the task's reference) plus piecewise perturbations on every input, then ``iterations`` rounds
    of closed-loop runs of the task with exploration noise, refitting after each round.
    Returns (LinearModel, info)."""
    import softkoop.rod as rod
    from softkoop.edmd import EDMD

    cfg = ctx.cfg
    lc = cfg["local"]
    dt = float(model.sample_dt)
    m = int(model.n_inputs)
    seed = cfg["run"]["seed"] * 1000 + ("tip", "C", "S", "U").index(task) + 1
    rng = np.random.default_rng(seed)
    n_steps = max(2, int(round(lc["duration_s"] / dt)))
    hold = max(1, int(round(lc["hold_s"] / dt)))
    n_ramp = max(1, int(round(cfg["closed_loop"]["tip_ramp_s" if task == "tip" else "reference_ramp_s"] / dt)))
    lo, hi = float(lc["end_scale"][0]), float(lc["end_scale"][-1])
    u_star = np.asarray(ref["result"].u, dtype=np.float64)
    ramp = np.minimum(1.0, np.arange(1, n_steps + 1) / n_ramp)[:, None] * u_star[None]
    n = lc["n_trajectories"]
    U = ramp[None] * rng.uniform(lo, hi, (n, 1, 1)) + _piecewise_noise(rng, n, n_steps, m, lc["amplitude"], hold)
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
    n_cl = int(round(cfg["closed_loop"]["tip_duration_s" if task == "tip" else "shape_duration_s"] / dt))
    rounds = lc["iterations"] if task in lc["iterate_tasks"] else 0
    bar = ctx.st.bar(rounds * lc["runs_per_iteration"], f"local id {task}", "run")
    for _ in range(rounds):
        noise = _piecewise_noise(rng, lc["runs_per_iteration"], n_cl, m, lc["noise"], max(1, hold // 2))
        for k in range(lc["runs_per_iteration"]):
            res, _ = _closed_loop_task(cfg, model, lm, task, ref_y, rest, noise=noise[k],
                                       feedforward=ref.get("feedforward"))
            Ys.append(res.y)
            Us.append(res.u)
            bar.update(1)
        lm = fit()
    bar.close()
    return lm, {"n_trajectories": len(Ys), "n_samples": int(sum(len(u) for u in Us)), "closed_loop_rounds": rounds,
                "data": (Ys, Us)}


def _identify_task_local_deep(ctx, task: str, data, *, model=None, ref: dict | None = None,
                              rest: np.ndarray | None = None) -> tuple:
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
    seed = cfg["run"]["seed"] * 1000 + ("tip", "C", "S", "U").index(task) + 101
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
        n_cl = int(round(cfg["closed_loop"]["tip_duration_s" if task == "tip" else "shape_duration_s"] / dt))
        hold = max(1, int(round(lc["hold_s"] / dt)) // 2)
        ref_y = ref["reference"].ravel()
        with tempfile.TemporaryDirectory() as tmp:
            ckpt = Path(tmp) / "deep.npz"
            net.fit(Ys, Us, lc["deep_epochs"], d["batch_size"], progress=False, checkpoint=ckpt, checkpoint_every=10**6)
            lm = net.to_linear_model()
            for _ in range(rounds):
                noise = _piecewise_noise(rng, lc["deep_runs_per_iteration"], n_cl, m, lc["noise"], hold)
                for k in range(lc["deep_runs_per_iteration"]):
                    res, _ = _closed_loop_task(cfg, model, lm, task, ref_y, rest, noise=noise[k],
                                               feedforward=ref.get("feedforward"))
                    Ys.append(res.y)
                    Us.append(res.u)
                net.fit(Ys, Us, net.epochs_done + lc["deep_round_epochs"], d["batch_size"], progress=False,
                        checkpoint=ckpt, checkpoint_every=10**6, resume=True)
                lm = net.to_linear_model()
    last = net.history_[-1] if net.history_ else {}
    return lm, {"n_trajectories": len(Ys), "n_samples": int(sum(len(u) for u in Us)),
                "epochs": net.epochs_done, "final_loss": last.get("loss"), "closed_loop_rounds": rounds,
                "koopman": net.koopman_norm()}


def _fastest_tip_solution(ctx, model, statics, dense, w_dense, bound_y, phi, tip):
    """Of the exact planar tip solutions (smallest max |u| first, ``tip_candidates`` of them),
    the one whose constant 3-D hold from rest on the plant brings the tip within 1 cm soonest
    and keeps it there to the end of the tip run, or, if none does (the equilibrium is unstable,
    a hold can pass by it), the one that enters soonest, then the one that passes closest: the open-loop feedforward the controller has to correct least.
    Returns (PlanarFit or None if there is no exact solution, dict of what the holds did)."""
    import softkoop.rod as rod
    from softkoop import closed_loop as cl
    from softkoop import shapes

    rc = ctx.cfg["references"]
    sols = statics.exact_solutions(dense, weights=w_dense, bound=bound_y, n_starts=rc["planar_starts"],
                                   seed=ctx.cfg["run"]["seed"])[: rc["tip_candidates"]]
    if len(sols) == 0:
        return None, None
    cs, sn = np.cos(phi), np.sin(phi)
    U = np.concatenate([-sn * sols, cs * sols], axis=1)
    n = int(round(ctx.cfg["closed_loop"]["tip_duration_s"] / float(model.sample_dt)))
    Y = np.asarray(rod.simulate_batch(model, np.repeat(U[:, None], n, axis=1), threads=ctx.threads,
                                      progress=False).y)
    t = np.arange(n + 1) * float(model.sample_dt)
    keys = []
    for y in Y:
        d = cl.point_distance(y, tip)
        stay = cl.time_to_within(t, d, 0.01)
        inside = np.nonzero(d <= 0.01)[0]
        keys.append((np.inf if stay is None else stay, float(t[inside[0]]) if inside.size else np.inf,
                     float(d.min())))
    # ties (times are whole samples): the smaller max |u| (sorted), i.e. the most headroom
    k = min(range(len(keys)), key=lambda i: (keys[i][0], keys[i][1], i if np.isfinite(keys[i][1]) else keys[i][2]))
    y = sols[k]
    fit = shapes.PlanarFit(values=y, nodes=statics.nodes(y), residual_rmse_m=float(np.sqrt(
        np.sum(w_dense[:, None] * (statics.nodes(y) - dense) ** 2) / w_dense.sum())), n_starts=rc["planar_starts"])
    return fit, {"open_loop_time_to_1cm_s": keys[k][0] if np.isfinite(keys[k][0]) else None,
                 "open_loop_first_within_1cm_s": keys[k][1] if np.isfinite(keys[k][1]) else None,
                 "open_loop_closest_m": keys[k][2], "n_exact_solutions_held": len(sols)}


def _tracking_geometry(steady, n_inputs: int, n_points: int):
    """Rest positions of the tracking points and their arclengths along the straight rod."""
    rest = steady(np.zeros((1, n_inputs)))[0]
    seg = np.linalg.norm(np.diff(rest, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    return rest, s


class _Run:
    """State shared by the stages of one run: config, directory, figures, arrays, metrics."""

    def __init__(self, cfg: dict, out, force: bool, progress: bool):
        from softkoop import report

        self.t_start = time.perf_counter()
        self.cfg = cfg
        self.dir = report.prepare_run_dir(out, force=force)
        (self.dir / "config.json").write_text(json.dumps(cfg, indent=2, sort_keys=True) + "\n")
        self.fig_dir = self.dir / "figures"
        self.formats = tuple(cfg["figures"]["formats"])
        self.st = _Stages(progress)
        self.progress = progress
        self.threads = cfg["run"]["threads"]
        self.metrics: dict = {"config_name": cfg["run"]["name"], "job": cfg["run"]["job"],
                              "models": list(cfg["run"]["models"])}
        self.arrays: dict[str, np.ndarray] = {}
        self.figures: dict[str, str] = {}

    def save(self, fig, name: str) -> None:
        from softkoop import plots

        paths = plots.save_figure(fig, self.fig_dir, name, self.formats)
        self.figures[name] = str(paths[0].relative_to(self.dir))

    def dataset(self):
        """Generate the dataset into the run directory; returns (model, train, validation)."""
        from softkoop import data as skdata
        from softkoop.data.systems import build_model

        cfg = self.cfg
        with self.st.timed("dataset"):
            gen = skdata.generate(cfg["data"], self.dir / "dataset", threads=self.threads, progress=self.progress)
            ds = skdata.open_dataset(gen.path)
            train, val = ds.train, ds.validation
            model = build_model(cfg["data"]["system"])
        self.metrics["dataset"] = {"n_train": len(train), "n_validation": len(val), "n_steps": int(ds.n_steps),
                                   "sample_dt_s": float(ds.sample_dt), "wall_s": gen.wall_s}
        return model, train, (val if len(val) else train)

    def dataset_and_steady_state(self):
        """The dataset plus a steady-state solver on its physics model (for shooting)."""
        from softkoop import shapes

        model, train, val = self.dataset()
        rc = self.cfg["references"]
        steady = shapes.rod_steady_state(model, damping_constant=rc["damping_constant"],
                                         settle_s=rc["settle_s"], threads=self.threads)
        return model, train, val, steady

    def identify(self, train, val, length: float) -> dict:
        """Fit every configured model; validate each by open-loop rollouts; returns LinearModels."""
        from softkoop import plots

        cfg = self.cfg
        lms: dict[str, Any] = {}
        if "edmd" in cfg["run"]["models"]:
            with self.st.timed("edmd"):
                from softkoop.edmd import EDMD

                # EDMD pairs Y[k] with the input applied at the same instant, so U gets as many
                # rows as Y; the padded last row (a repeat, inside the data range) is never used.
                U_pad = [np.vstack([u, u[-1:]]) for u in train.u]
                est = EDMD(**cfg["edmd"]).fit(list(train.y), U_pad)
                lms["edmd"] = est.model_
        if "deep" in cfg["run"]["models"]:
            with self.st.timed("deep"):
                from softkoop.deep import DeepKoopman

                d = cfg["deep"]
                net = DeepKoopman(d["encoder"], d["decoder"], threads=self.threads, seed=cfg["run"]["seed"],
                                  **d["options"])
                net.fit(train.y, train.u, d["epochs"], d["batch_size"], validation=(val.y, val.u),
                        progress=self.progress)
                stage2 = dict(d["stage2"])
                if stage2:  # a horizon curriculum: then whole trajectories (deep.py "Staged training")
                    epochs2, batch2 = stage2.pop("epochs"), stage2.pop("batch_size", d["batch_size"])
                    n_min = min(len(u) for u in train.u)
                    stage2["n_steps"] = stage2.get("n_steps", n_min - net.n_delays)
                    net.set_training_options(**stage2)
                    net.fit(train.y, train.u, net.epochs_done + epochs2, batch2, validation=(val.y, val.u),
                            progress=self.progress, keep_weights=True)
                lms["deep"] = net.to_linear_model()
                last = net.history_[-1] if net.history_ else {}
                self.metrics.setdefault("deep", {})["training"] = {
                    "epochs": net.epochs_done, "final_loss": last.get("loss"), "final_val_loss": last.get("val_loss"),
                    "stage2_n_steps": stage2.get("n_steps")}
        with self.st.timed("validation"):
            val_err = {}
            for name, lm in lms.items():
                v = validation_errors(lm, val.y, val.u, length=length)
                val_err[name] = v
                self.metrics.setdefault(name, {})["identification"] = {
                    "n_state": lm.n_state, "n_delays": lm.n_delays,
                    "validation_mean_error_max": float(v["mean_error"].max()),
                    "validation_mean_error_min": float(v["mean_error"].min()),
                    "validation_worst_rmse_m": float(v["rmse_m"].max()),
                    "validation_max_abs_error_m": v["max_abs_error_m"]}
            t_val = np.asarray(val.t)
            for name, v in val_err.items():
                i_max, i_min = int(np.argmax(v["mean_error"])), int(np.argmin(v["mean_error"]))
                tt = t_val[lms[name].n_delays:]
                self.save(plots.plot_prediction_error(tt, {"max mean error": v["error_mean_t"][i_max],
                                                           "min mean error": v["error_mean_t"][i_min]},
                                                      title=f"{name}: validation prediction error (eq. 2.14)"),
                          f"prediction_error_{name}")
            d0 = max(lm.n_delays for lm in lms.values())
            preds = {n: v["prediction"][0][d0 - lms[n].n_delays:] for n, v in val_err.items()}
            self.save(plots.plot_prediction_traces(t_val[d0:], val.y[0][d0:], preds), "prediction_traces")
        return lms

    def finish(self, title: str) -> RunResult:
        from softkoop import report

        self.metrics["stage_s"] = dict(self.st.times)
        self.metrics["wall_s"] = time.perf_counter() - self.t_start
        np.savez_compressed(self.dir / "arrays.npz", **self.arrays)
        report.write_metrics(self.dir / "metrics.json", self.metrics)
        clean = report.to_jsonable(self.metrics)
        (self.dir / "report.md").write_text(report.render_report(clean, figures=self.figures, title=title))
        return RunResult(path=self.dir, metrics=clean)


def _shoot_bar(st: _Stages, total: int, desc: str):
    bar = st.bar(total, desc, "sim")

    def tick(n, r):
        bar.n = min(n, bar.total)
        bar.set_postfix(residual=f"{r:.3g}")
        bar.refresh()

    return bar, tick


def run(config, out, *, force: bool = False, progress: bool = True) -> RunResult:
    """Run the job a config describes (``run.job``: the arm main job, or the grid job) into ``out``.

    Parameters
    ----------
    config : mapping or path or None
        A raw or resolved pipeline config, a TOML path, or None for the embedded default.
    out : path
        Run directory; refused if it exists and is not empty, unless ``force`` (and it was
        written by a previous run).
    progress : bool
        Progress bars and stage messages on stderr.

    Returns
    -------
    RunResult
    """
    import matplotlib

    matplotlib.use("Agg")
    if config is None or isinstance(config, (str, Path)):
        cfg = load_config(config)
    else:
        cfg = resolve_config(config)
    ctx = _Run(cfg, out, force, progress)
    if cfg["run"]["job"] == "grid":
        return _run_grid(ctx)
    return _run_arm(ctx)


def _run_arm(ctx: _Run) -> RunResult:
    from softkoop import closed_loop as cl
    from softkoop import plots, report, shapes

    cfg, st, metrics, arrays = ctx.cfg, ctx.st, ctx.metrics, ctx.arrays
    model, train, val, steady = ctx.dataset_and_steady_state()
    n_in, n_out = int(model.n_inputs), int(model.n_outputs)
    n_pts = n_out // 3
    rc = cfg["references"]
    rest, arclen = _tracking_geometry(steady, n_in, n_pts)
    rod_length = float(arclen[-1])
    lms = ctx.identify(train, val, rod_length)

    # references by shooting
    refs: dict[str, dict] = {}
    tasks = cfg["run"]["tasks"]
    warm_lm = lms.get("edmd", next(iter(lms.values())))
    with st.timed("references"):
        for task in tasks:
            if task == "tip":
                w = np.zeros(n_pts)
                w[-1] = 1.0
                target = np.zeros((n_pts, 3))
                target[-1] = rc["tip_target"]
            else:
                target = shapes.letter_curve(task, arclen, length=rod_length, base_fraction=rc["letters_base_fraction"])
                w = np.where(arclen > 1e-12, 1.0, 0.0)  # the clamped base is not fitted
            if rc["planar"]:
                res = _shoot_planar_reference(ctx, steady, task, target, w, plant=model)
            else:
                res = _shoot_reference(ctx, steady, target, w, warm_lm, rest, task)
            ref = res.reference.copy()
            if task == "tip" and res.reachable:
                ref[-1] = rc["tip_target"]  # reachable: the set point is tracked as given
            # unreachable: track the closest steady state found; metrics report both distances
            refs[task] = {"result": res, "reference": ref}
            arrays[f"reference_{task}"] = ref
            arrays[f"u_star_{task}"] = res.u
            if task in cfg["closed_loop"]["feedforward_tasks"]:
                refs[task]["feedforward"] = _task_feedforward(cfg, model, task, res.u)
                if task == "tip":
                    res.info["feedforward_time_to_1cm_s"] = _time_to_1cm(refs[task]["feedforward"][1],
                                                                         rc["tip_target"], float(model.sample_dt))
    metrics["references"] = {k: {**v["result"].summary(), **{i: v["result"].info[i] for i in v["result"].info
                                                              if i.endswith(("_m", "_s"))}} for k, v in refs.items()}

    # task-local identification (a model bank), then the closed loop on the physics plant
    dt = float(model.sample_dt)
    bank: dict[str, dict[str, Any]] = {}
    if cfg["local"]["enabled"] and "edmd" in lms:
        with st.timed("local_identification"):
            bank["edmd"] = {task: _identify_task_local(ctx, model, train, task, refs[task], rest)
                            for task in tasks}
        metrics.setdefault("edmd", {})["local_identification"] = {
            t: {k: info[k] for k in ("n_trajectories", "n_samples", "closed_loop_rounds")}
            for t, (_, info) in bank["edmd"].items()}
        if cfg["local"]["deep"] and "deep" in lms:
            with st.timed("local_identification_deep"):
                bar = st.bar(len(tasks), "local deep", "model")
                bank["deep"] = {}
                for task in tasks:
                    bank["deep"][task] = _identify_task_local_deep(ctx, task, bank["edmd"][task][1]["data"], model=model,
                                                                   ref=refs[task], rest=rest)
                    bar.update(1)
                bar.close()
            metrics.setdefault("deep", {})["local_identification"] = {t: info for t, (_, info) in bank["deep"].items()}
    cl_res: dict[str, dict[str, Any]] = {name: {} for name in lms}
    window = max(1, int(round(cfg["closed_loop"]["final_window_s"] / dt)))
    with st.timed("closed_loop"):
        for name, lm_global in lms.items():
            for task in tasks:
                lm = bank[name][task][0] if name in bank else lm_global
                ref = refs[task]["reference"].ravel()
                n_steps = int(round(cfg["closed_loop"]["tip_duration_s" if task == "tip" else "shape_duration_s"] / dt))
                bar = st.bar(n_steps, f"{name} {task}", "step")
                res, ctrl = _closed_loop_task(cfg, model, lm, task, ref, rest, feedforward=refs[task].get("feedforward"),
                                              progress=lambda k, n, bar=bar: bar.update(1))
                bar.close()
                cl_res[name][task] = res
                arrays[f"{name}_{task}_y"] = res.y
                arrays[f"{name}_{task}_u"] = res.u
                mm = metrics.setdefault(name, {})
                solve = {"solve_median_s": float(np.median(res.solve_s)), "solve_max_s": float(res.solve_s.max()),
                         "qp_unsolved_steps": int(getattr(ctrl, "unsolved", 0))}
                if task == "tip":
                    dist = cl.point_distance(res.y, rc["tip_target"])
                    tracked = ref.reshape(-1, 3)[-1]
                    dist_tr = cl.point_distance(res.y, tracked)
                    mm["tip"] = {"target_m": list(rc["tip_target"]), "final_error_m": float(dist[-1]),
                                 "time_to_1cm_s": cl.time_to_within(res.t, dist, 0.01),
                                 "min_error_m": float(dist.min()),
                                 "target_reachable": bool(refs["tip"]["result"].reachable),
                                 "best_achievable_m": refs["tip"]["result"].residual_rmse_m,
                                 "tracked_reference_m": tracked.tolist(),
                                 "final_error_to_tracked_m": float(dist_tr[-1]),
                                 "time_to_1cm_of_tracked_s": cl.time_to_within(res.t, dist_tr, 0.01), **solve}
                    arrays[f"{name}_tip_distance"] = dist
                    arrays[f"{name}_tip_distance_tracked"] = dist_tr
                else:
                    rmse = cl.tracking_rmse(res.y, ref, window=min(window, res.y.shape[0]))
                    mm.setdefault("shape_control", {})[task] = {
                        "worst_rmse_m": cl.worst_rmse(rmse), "rmse_m": rmse,
                        "final_max_distance_m": float(np.linalg.norm(res.points()[-1] - ref.reshape(-1, 3), axis=1).max()),
                        **solve}
    ff_tasks = [t for t in tasks if t in cfg["closed_loop"]["feedforward_tasks"]]
    metrics["closed_loop"] = {"feedforward_tasks": ff_tasks,
                              "feedforward_open_loop_s": cfg["closed_loop"]["feedforward_open_loop_s"]}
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
                        out["tip"] = {"final_error_m": float(dist[-1]),
                                      "time_to_1cm_s": cl.time_to_within(res.t, dist, 0.01)}
                    else:
                        rmse = cl.tracking_rmse(res.y, ref, window=min(window, res.y.shape[0]))
                        out.setdefault("shape_control", {})[task] = {"worst_rmse_m": cl.worst_rmse(rmse)}
    primary = cfg["run"]["models"][0]
    for key in ("tip", "shape_control"):
        if key in metrics.get(primary, {}):
            metrics[key] = metrics[primary][key]

    with st.timed("timing"):
        first = next(iter(lms))
        metrics["timing"] = time_models(model, lms[first], cfg["timing"]["steps"], cfg["timing"]["repeats"])
        metrics["timing"]["model"] = first
    with st.timed("figures"):
        letters = [t for t in tasks if t != "tip"]
        if letters:
            shp = {}
            for task in letters:
                shp[task] = {"reference": refs[task]["reference"], "target": shapes.letter_curve(
                    task, np.linspace(0, rod_length, 101), length=rod_length, base_fraction=rc["letters_base_fraction"]),
                    "models": {n: cl_res[n][task].points()[-1] for n in lms}}
            ctx.save(plots.plot_shapes(shp, title="final shapes vs reference"), "shapes_csu")
            for n in lms:
                ctx.save(plots.plot_rmse_bars({t: metrics[n]["shape_control"][t]["rmse_m"] for t in letters},
                                              title=f"{n}: per-tracking-point RMSE",
                                              target_m=report.TARGETS["worst_rmse_m"]), f"rmse_bars_{n}")
                for t in letters:
                    r = cl_res[n][t]
                    ctx.save(plots.plot_tracking_errors(r.t, r.y, r.reference, title=f"{n}: '{t}' tracking error"),
                             f"tracking_error_{n}_{t}")
        if "tip" in tasks:
            r0 = next(iter(cl_res.values()))["tip"]
            dists = {f"{n} to target": arrays[f"{n}_tip_distance"] for n in lms}
            if not refs["tip"]["result"].reachable:
                dists.update({f"{n} to reachable projection": arrays[f"{n}_tip_distance_tracked"] for n in lms})
            ctx.save(plots.plot_tip_distance(r0.t, dists), "tip_distance")
        tm = metrics["timing"]
        ctx.save(plots.plot_timing(tm["steps"], tm["physics_s"], tm["koopman_s"], thesis=report.THESIS["table_2_3"]),
                 "timing")
    return ctx.finish(f"softkoop run: {cfg['run']['name']}")


def _run_grid(ctx: _Run) -> RunResult:
    """Grid shape control (thesis 4.4.3): fold / bowl / Franke references from per-rod forces
    fitted by least squares on the physics, MPC tracking on the physics plant, steady RMSE as %
    of the edge (:func:`softkoop.grid_control.run_grid_job`)."""
    from softkoop.grid_control import run_grid_job

    return run_grid_job(ctx)
