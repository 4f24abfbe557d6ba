"""The main job: simulate → dataset → EDMD (+ deep) → tip and C/S/U MPC on the physics plant.

``softkoop run [CONFIG] --out DIR`` calls :func:`run`. The stages, each a public function of
another module, are

1. dataset: :func:`softkoop.data.generate` from the ``[data]`` table (random inputs on the batch
   rod simulator), split by trajectory into training and validation sets;
2. identification: :class:`softkoop.EDMD` (``[edmd]``) and :class:`softkoop.DeepKoopman`
   (``[deep]``), each exported as a :class:`~softkoop.linear_model.LinearModel`, validated by
   open-loop rollouts (eq. 2.14);
3. references by shooting (:mod:`softkoop.shapes`) on a strongly damped copy of the physics
   model: C, S, inverted U and the tip set point;
4. closed loop (:mod:`softkoop.closed_loop`): every model drives the physics plant through
   :class:`softkoop.DenseMPC` (inputs held one sample, 0.01 s);
5. metrics.json, figures (PNG + PDF) and report.md in the run directory (:mod:`softkoop.report`).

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
    },
    "references": {
        "letters_base_fraction": Field(float, 0.2, minimum=0.0, maximum=0.9, doc="vertical base segment of the letters"),
        "tip_target": Field(list, [0.1, 0.2, 0.3], item_type=float, doc="tip set point [m]"),
        "damping_constant": Field(float, 15.0, minimum=0.0, exclusive_minimum=True,
                                  doc="damping [1/s] of the copy used for steady states"),
        "settle_s": Field(float, 2.0, minimum=0.0, exclusive_minimum=True, doc="hold time per steady state [s]"),
        "max_iterations": Field(int, 20, minimum=1, doc="Gauss-Newton iterations (Jacobian evaluations)"),
        "tolerance_m": Field(float, 0.02, minimum=0.0, exclusive_minimum=True,
                             doc="RMS residual to the drawn target below which it counts as reachable [m]"),
    },
    "mpc": {
        "horizon": Field(int, 25, minimum=1, doc="prediction horizon N_h (samples)"),
        "q": Field(float, 1.0, minimum=0.0, exclusive_minimum=True, doc="weight of tracking errors (scaled outputs)"),
        "q_terminal": Field(float, 1.0, minimum=0.0, doc="terminal weight as a multiple of q"),
        "r": Field(float, 1e-3, minimum=0.0, doc="input weight (scaled inputs)"),
        "u_min": Field(float, -1.0, doc="input lower bound"),
        "u_max": Field(float, 1.0, doc="input upper bound"),
        "du_max": Field(float, None, minimum=0.0, exclusive_minimum=True, doc="bound on |u_k - u_{k-1}| (none by default)"),
        "options": Field(dict, {}, doc="other keyword arguments of softkoop.DenseMPC"),
    },
    "closed_loop": {
        "tip_duration_s": Field(float, 1.0, minimum=0.0, exclusive_minimum=True, doc="tip run length [s]"),
        "shape_duration_s": Field(float, 2.0, minimum=0.0, exclusive_minimum=True, doc="C/S/U run length [s]"),
        "final_window_s": Field(float, 0.1, minimum=0.0, exclusive_minimum=True,
                                doc="final window over which the tracking RMSE is taken [s]"),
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

    cfg = resolve(raw, PIPELINE_SCHEMA)
    cfg["data"] = resolve_dataset_config(cfg["data"])
    for m in cfg["run"]["models"]:
        if m not in _MODELS:
            raise ConfigError(f"config key 'run.models': item {m!r} is not allowed; allowed: {', '.join(_MODELS)}")
    if not cfg["run"]["models"]:
        raise ConfigError("config key 'run.models': give at least one model (edmd, deep)")
    for t in cfg["run"]["tasks"]:
        if t not in ("tip", "C", "S", "U"):
            raise ConfigError(f"config key 'run.tasks': item {t!r} is not allowed; allowed: 'tip', 'C', 'S', 'U'")
    if len(cfg["references"]["tip_target"]) != 3:
        raise ConfigError(f"config key 'references.tip_target': expected 3 coordinates, got {cfg['references']['tip_target']!r}")
    if not cfg["mpc"]["u_min"] < cfg["mpc"]["u_max"]:
        raise ConfigError("config keys 'mpc.u_min' / 'mpc.u_max': need u_min < u_max")
    for fmt in cfg["figures"]["formats"]:
        if fmt not in ("png", "pdf", "svg"):
            raise ConfigError(f"config key 'figures.formats': item {fmt!r} is not allowed; allowed: 'png', 'pdf', 'svg'")
    _check_kwargs("edmd", cfg["edmd"], "softkoop.edmd", "EDMD", required="edmd" in cfg["run"]["models"])
    _check_kwargs("deep.options", cfg["deep"]["options"], "softkoop.deep", "DeepKoopman",
                  reserved=("encoder", "decoder", "threads", "seed"), required="deep" in cfg["run"]["models"])
    _check_kwargs("mpc.options", cfg["mpc"]["options"], "softkoop.control", "DenseMPC",
                  reserved=("horizon", "Q", "R", "Q_terminal", "u_min", "u_max", "du_max"), required=False)
    return cfg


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
    ``repeats``.
    """
    rng = np.random.default_rng(0)
    ph, ko = [], []
    m = int(lm.n_inputs)
    for n in steps:
        U = rng.uniform(-1, 1, (int(n), m))
        Us = lm.u_scaler.transform(U)
        z0 = np.zeros(lm.n_state)
        tp, tk = [], []
        for _ in range(repeats):
            tic = time.perf_counter()
            model.simulate(U)
            tp.append(time.perf_counter() - tic)
            tic = time.perf_counter()
            lm.simulate(z0, Us)
            tk.append(time.perf_counter() - tic)
        ph.append(float(np.median(tp)))
        ko.append(float(np.median(tk)))
    return {"steps": [int(s) for s in steps], "physics_s": ph, "koopman_s": ko,
            "speedup": [p / k for p, k in zip(ph, ko)]}


def _make_mpc(lm, cfg: dict, weights: np.ndarray):
    """DenseMPC on ``lm`` with diagonal output weights ``weights`` (p,) (scaled outputs)."""
    from softkoop.control import DenseMPC

    c = cfg["mpc"]
    m = lm.n_inputs
    q = c["q"] * weights
    kw = dict(horizon=c["horizon"], Q=np.diag(q), R=c["r"] * np.eye(m), Q_terminal=np.diag(c["q_terminal"] * q),
              u_min=np.full(m, c["u_min"]), u_max=np.full(m, c["u_max"]))
    if c["du_max"] is not None:
        kw["du_max"] = np.full(m, c["du_max"])
    kw.update(c["options"])
    return DenseMPC(lm, **kw)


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


def _tracking_geometry(steady, n_inputs: int, n_points: int):
    """Rest positions of the tracking points and their arclengths along the straight rod."""
    rest = steady(np.zeros((1, n_inputs)))[0]
    seg = np.linalg.norm(np.diff(rest, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    return rest, s


def run(config, out, *, force: bool = False, progress: bool = True) -> RunResult:
    """Run the main job and write the run directory ``out``.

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
    from softkoop import closed_loop as cl
    from softkoop import data as skdata
    from softkoop import plots, report, shapes
    from softkoop.data.systems import build_model

    t_start = time.perf_counter()
    if config is None or isinstance(config, (str, Path)):
        cfg = load_config(config)
    else:
        cfg = resolve_config(config)
    run_dir = report.prepare_run_dir(out, force=force)
    (run_dir / "config.json").write_text(json.dumps(cfg, indent=2, sort_keys=True) + "\n")
    fig_dir = run_dir / "figures"
    fmts = tuple(cfg["figures"]["formats"])
    st = _Stages(progress)
    threads = cfg["run"]["threads"]
    metrics: dict = {"config_name": cfg["run"]["name"], "models": list(cfg["run"]["models"])}
    arrays: dict[str, np.ndarray] = {}
    figures: dict[str, str] = {}

    def save(fig, name):
        paths = plots.save_figure(fig, fig_dir, name, fmts)
        figures[name] = str(paths[0].relative_to(run_dir))

    # 1. dataset ---------------------------------------------------------------------------
    with st.timed("dataset"):
        gen = skdata.generate(cfg["data"], run_dir / "dataset", threads=threads, progress=progress)
        ds = skdata.open_dataset(gen.path)
        train, val = ds.train, ds.validation
        model = build_model(cfg["data"]["system"])
    n_in, n_out = int(model.n_inputs), int(model.n_outputs)
    n_pts = n_out // 3
    metrics["dataset"] = {"n_train": len(train), "n_validation": len(val), "n_steps": int(ds.n_steps),
                          "sample_dt_s": float(ds.sample_dt), "wall_s": gen.wall_s}
    if len(val) == 0:
        val = train

    # 2. identification -------------------------------------------------------------------
    lms: dict[str, Any] = {}
    steady = shapes.rod_steady_state(model, damping_constant=cfg["references"]["damping_constant"],
                                     settle_s=cfg["references"]["settle_s"], threads=threads)
    rest, arclen = _tracking_geometry(steady, n_in, n_pts)
    rod_length = float(arclen[-1])
    if "edmd" in cfg["run"]["models"]:
        with st.timed("edmd"):
            from softkoop.edmd import EDMD

            est = EDMD(**cfg["edmd"]).fit(list(train.y), list(train.u))
            lms["edmd"] = est.model_
    if "deep" in cfg["run"]["models"]:
        with st.timed("deep"):
            from softkoop.deep import DeepKoopman

            d = cfg["deep"]
            net = DeepKoopman(d["encoder"], d["decoder"], threads=threads, seed=cfg["run"]["seed"], **d["options"])
            net.fit(train.y, train.u, d["epochs"], d["batch_size"], validation=(val.y, val.u), progress=progress)
            lms["deep"] = net.to_linear_model()
            metrics.setdefault("deep", {})["training"] = {
                "epochs": net.epochs_done, "final_loss": net.history_[-1].get("loss") if net.history_ else None,
                "final_val_loss": net.history_[-1].get("val_loss") if net.history_ else None}
    with st.timed("validation"):
        val_err = {}
        for name, lm in lms.items():
            v = validation_errors(lm, val.y, val.u, length=rod_length)
            val_err[name] = v
            metrics.setdefault(name, {})["identification"] = {
                "n_state": lm.n_state, "n_delays": lm.n_delays,
                "validation_mean_error_max": float(v["mean_error"].max()),
                "validation_mean_error_min": float(v["mean_error"].min()),
                "validation_worst_rmse_m": float(v["rmse_m"].max()),
                "validation_max_abs_error_m": v["max_abs_error_m"]}
        t_val = np.asarray(val.t)
        for name, v in val_err.items():
            i_max, i_min = int(np.argmax(v["mean_error"])), int(np.argmin(v["mean_error"]))
            tt = t_val[lms[name].n_delays:]
            save(plots.plot_prediction_error(tt, {"max mean error": v["error_mean_t"][i_max],
                                                  "min mean error": v["error_mean_t"][i_min]},
                                             title=f"{name}: validation prediction error (eq. 2.14)"),
                 f"prediction_error_{name}")
        d0 = max(lm.n_delays for lm in lms.values())
        preds = {n: v["prediction"][0][d0 - lms[n].n_delays:] for n, v in val_err.items()}
        save(plots.plot_prediction_traces(t_val[d0:], val.y[0][d0:], preds), "prediction_traces")

    # 3. references by shooting ------------------------------------------------------------
    refs: dict[str, dict] = {}
    tasks = cfg["run"]["tasks"]
    with st.timed("references"):
        rc = cfg["references"]
        for task in tasks:
            bar = st.bar(rc["max_iterations"] * (n_in + 1) + 1, f"shooting {task}", "sim")

            def tick(n, r, bar=bar):
                bar.n = min(n, bar.total)
                bar.set_postfix(residual=f"{r:.3g}")
                bar.refresh()

            if task == "tip":
                res = shapes.shoot_point(steady, rc["tip_target"], n_points=n_pts, n_inputs=n_in,
                                         tolerance_m=rc["tolerance_m"], max_iterations=rc["max_iterations"],
                                         progress=tick)
                ref = res.reference.copy()
                ref[-1] = rc["tip_target"]  # the set point is tracked as given (reported if unreachable)
            else:
                res = shapes.shoot_letter(steady, task, arclen, n_inputs=n_in, length=rod_length,
                                          base_fraction=rc["letters_base_fraction"],
                                          tolerance_m=rc["tolerance_m"], max_iterations=rc["max_iterations"],
                                          progress=tick)
                ref = res.reference
            bar.close()
            refs[task] = {"result": res, "reference": ref}
            arrays[f"reference_{task}"] = ref
            arrays[f"u_star_{task}"] = res.u
    metrics["references"] = {k: v["result"].summary() for k, v in refs.items()}

    # 4. closed loop on the physics plant --------------------------------------------------
    dt = float(model.sample_dt)
    cl_res: dict[str, dict[str, Any]] = {name: {} for name in lms}
    window = max(1, int(round(cfg["closed_loop"]["final_window_s"] / dt)))
    with st.timed("closed_loop"):
        for name, lm in lms.items():
            for task in tasks:
                ref = refs[task]["reference"].ravel()
                w = np.ones(n_out)
                w[:3] = 0.0  # the clamped base point cannot move
                if task == "tip":
                    w = np.zeros(n_out)
                    w[-3:] = 1.0
                dur = cfg["closed_loop"]["tip_duration_s" if task == "tip" else "shape_duration_s"]
                n_steps = int(round(dur / dt))
                ctrl = _make_mpc(lm, cfg, w)
                plant = model.simulator()
                bar = st.bar(n_steps, f"{name} {task}", "step")
                res = cl.run_closed_loop(plant, ctrl, ref, n_steps=n_steps, n_delays=lm.n_delays,
                                         u_init=np.zeros(n_in), progress=lambda k, n, bar=bar: bar.update(1))
                bar.close()
                cl_res[name][task] = res
                arrays[f"{name}_{task}_y"] = res.y
                arrays[f"{name}_{task}_u"] = res.u
                mm = metrics.setdefault(name, {})
                solve = {"solve_median_s": float(np.median(res.solve_s)), "solve_max_s": float(res.solve_s.max())}
                if task == "tip":
                    dist = cl.point_distance(res.y, rc["tip_target"])
                    mm["tip"] = {"target_m": list(rc["tip_target"]), "final_error_m": float(dist[-1]),
                                 "time_to_1cm_s": cl.time_to_within(res.t, dist, 0.01),
                                 "min_error_m": float(dist.min()),
                                 "best_achievable_m": refs["tip"]["result"].residual_rmse_m, **solve}
                    arrays[f"{name}_tip_distance"] = dist
                else:
                    rmse = cl.tracking_rmse(res.y, ref, window=min(window, res.y.shape[0]))
                    mm.setdefault("shape_control", {})[task] = {
                        "worst_rmse_m": cl.worst_rmse(rmse), "rmse_m": rmse,
                        "final_max_distance_m": float(np.linalg.norm(res.points()[-1] - ref.reshape(-1, 3), axis=1).max()),
                        **solve}
    primary = cfg["run"]["models"][0]
    for key in ("tip", "shape_control"):
        if key in metrics.get(primary, {}):
            metrics[key] = metrics[primary][key]

    # 5. timing, figures, report -----------------------------------------------------------
    with st.timed("timing"):
        first = next(iter(lms.values()))
        metrics["timing"] = time_models(model, first, cfg["timing"]["steps"], cfg["timing"]["repeats"])
        metrics["timing"]["model"] = next(iter(lms))
    with st.timed("figures"):
        letters = [t for t in tasks if t != "tip"]
        if letters:
            shp = {}
            for task in letters:
                shp[task] = {"reference": refs[task]["reference"], "target": shapes.letter_curve(
                    task, np.linspace(0, rod_length, 101), length=rod_length,
                    base_fraction=cfg["references"]["letters_base_fraction"]),
                    "models": {n: cl_res[n][task].points()[-1] for n in lms}}
            save(plots.plot_shapes(shp, title="final shapes vs reference"), "shapes_csu")
            for n in lms:
                save(plots.plot_rmse_bars({t: metrics[n]["shape_control"][t]["rmse_m"] for t in letters},
                                          title=f"{n}: per-tracking-point RMSE", target_m=report.TARGETS["worst_rmse_m"]),
                     f"rmse_bars_{n}")
                for t in letters:
                    r = cl_res[n][t]
                    save(plots.plot_tracking_errors(r.t, r.y, r.reference, title=f"{n}: '{t}' tracking error"),
                         f"tracking_error_{n}_{t}")
        if "tip" in tasks:
            r0 = next(iter(cl_res.values()))["tip"]
            save(plots.plot_tip_distance(r0.t, {n: arrays[f"{n}_tip_distance"] for n in lms}), "tip_distance")
        tm = metrics["timing"]
        save(plots.plot_timing(tm["steps"], tm["physics_s"], tm["koopman_s"]), "timing")
    metrics["stage_s"] = dict(st.times)
    metrics["wall_s"] = time.perf_counter() - t_start
    np.savez_compressed(run_dir / "arrays.npz", **arrays)
    report.write_metrics(run_dir / "metrics.json", metrics)
    (run_dir / "report.md").write_text(report.render_report(
        report.to_jsonable(metrics), figures=figures, title=f"softkoop run: {cfg['run']['name']}"))
    return RunResult(path=run_dir, metrics=report.to_jsonable(metrics))
