"""The main job's headline stage: the robustness suite of the model-only controller
(:mod:`softkoop.tasks.robustness`) on the job's plant, references and identified model.

The controller is the ``suite.controller`` option of
:func:`softkoop.tasks.robustness_models.make_controller` (one of :data:`HEADLINE_CONTROLLERS`:
offset-free MPC on the job's EDMD model of its task-agnostic dataset, or on a model over the
rod's kinematic coordinates identified on the same data with the ``[edmd]`` delays and degree,
or, for the path options, on a local model of the controller's own closed-loop identification
rounds along a path from rest to the task's reference, built once per seed and task before the
task's runs, in ``suite.processes`` worker processes: :mod:`softkoop.tasks.path_builds`).
It sees the reference, the measured outputs and its own inputs only. Per ``[suite]`` seed:
run.seed uses the job's own dataset and model; another seed generates the ``[data]`` dataset
with that seed and identifies the same ``[edmd]`` model on it. Every (seed, task, scenario) run is one record in
``metrics.suite.lines``; ``metrics.suite.summary`` has the median and worst over seeds per task
× scenario; one recovery figure per task.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softkoop.tasks.path_builds import PathBuilds, path_task_controller
from softkoop.tasks.robustness import RunTiming, SuiteConfig, failed_record, run_one
from softkoop.tasks.robustness_metrics import error_trace
from softkoop.tasks.robustness_models import PATH_OPTIONS, make_controller
from softkoop.tasks.robustness_scenarios import mismatched

__all__ = [
    "HEADLINE_CONTROLLERS",
    "PATH_HEADLINE_CONTROLLERS",
    "headline_controller",
    "SuitePathBuilds",
    "run_suite_stage",
    "start_path_builds",
    "summarise",
]

# The model-only options of make_controller (not local_data*: those use the task's shot inputs;
# not online_rls: it needs an OnlineEDMD estimator the job does not fit; not pod_modes: the
# grid's controller; not kinematic_path_prior: its prior-centred model cannot come back from a
# worker process). The path options identify a local model per task by their own rounds.
PATH_HEADLINE_CONTROLLERS = tuple(o for o in PATH_OPTIONS if o != "kinematic_path_prior")
HEADLINE_CONTROLLERS = (
    "model_only",
    "input_bias_model",
    "kinematic",
    "kinematic_metric",
    "kinematic_integral",
    "kinematic_guarded",
    "kinematic_noise",
    "kinematic_sensor_noise",
    "kinematic_learnt",
    "kinematic_learnt_fast",
    *PATH_HEADLINE_CONTROLLERS,
)

SUMMARY_KEYS = ("worst_rmse_m", "time_to_1cm_s", "recovery_s", "ctrl_ms_median", "ctrl_ms_max")


def _padded(U):
    # EDMD pairs Y[k] with the input at the same instant: U gets as many rows as Y
    return [np.vstack([u, u[-1:]]) for u in U]


def _seed_model(ctx, train, lms, seed: int):
    """(LinearModel, (Ys, Us)) the controller of ``seed`` uses."""
    cfg = ctx.cfg
    name = cfg["suite"]["model"]
    if seed == cfg["run"]["seed"]:
        return lms[name], (list(train.y), _padded(train.u))
    from softkoop import data as skdata
    from softkoop.config import merge
    from softkoop.edmd import EDMD

    gen = skdata.generate(
        merge(cfg["data"], {"dataset": {"seed": int(seed)}}),
        ctx.dir / "suite" / f"dataset_seed{seed}",
        threads=ctx.threads,
        progress=False,
    )
    ds = skdata.open_dataset(gen.path)
    data = (list(ds.train.y), _padded(ds.train.u))
    return EDMD(**cfg["edmd"]).fit(*data).model_, data


def headline_controller(cfg, plant, lm, data, reference, *, path_build=None):
    """The ``suite.controller`` of ``cfg`` on the LinearModel ``lm`` and its data (Ys, Us);
    the kinematic options identify their own model on ``data`` over the kinematic coordinates
    of ``plant`` with the ``[edmd]`` delays and degree, weighted at ``reference`` (p,) [m]; the
    path options build theirs on the task's ``path_build``
    (:class:`~softkoop.tasks.path_builds.PathBuild`, :func:`start_path_builds`)."""
    option = cfg["suite"]["controller"]
    if option in PATH_HEADLINE_CONTROLLERS:
        if path_build is None:
            raise ValueError(f"path_build: the {option} option needs the task's path build")
        return path_task_controller(
            path_build,
            rod_model=plant,
            reference=reference,
            option=option,
            delays=cfg["edmd"]["delays"],
            degree=cfg["edmd"]["degree"],
        )
    fit = lm
    if option.startswith("kinematic"):
        from softkoop.edmd import EDMD

        fit = EDMD(**cfg["edmd"])  # unfitted: it carries the job's delays and degree
    return make_controller(
        fit,
        data,
        option=option,
        w_d=cfg["suite"]["w_d"],
        rod_model=plant,
        reference=reference,
    )


@dataclass
class SuitePathBuilds:
    """The path options' identification rounds of a job's suite, started by
    :func:`start_path_builds`: ``seed_models`` {seed: (LinearModel, (Ys, Us))} the models and
    data of the seeds, ``pending`` the :class:`~softkoop.tasks.path_builds.PathBuilds` of every
    (seed, task)."""

    seed_models: dict
    pending: PathBuilds


def _suite_seeds(cfg) -> list:
    return list(cfg["suite"]["seeds"]) or [int(cfg["run"]["seed"])]


def start_path_builds(ctx, model, train, lms: dict, refs: dict) -> SuitePathBuilds | None:
    """Start the identification rounds of a path ``suite.controller`` for every ``[suite]``
    seed and task, in ``suite.processes`` worker processes (the tips first: their rounds take
    longest), so that the job can go on with other stages meanwhile; :func:`run_suite_stage`
    collects them (from ``ctx.suite_path_builds``, which this sets). None (and nothing
    started) when the suite is off, lacks its model, or its controller is no path option."""
    cfg = ctx.cfg
    sc = cfg["suite"]
    if (
        not sc["enabled"]
        or sc["model"] not in lms
        or sc["controller"] not in PATH_HEADLINE_CONTROLLERS
    ):
        return None
    tasks = sorted(cfg["run"]["tasks"], key=lambda t: t != "tip")
    seeds = _suite_seeds(cfg)
    seed_models = {seed: _seed_model(ctx, train, lms, seed) for seed in seeds}
    jobs = {
        (seed, task): (
            seed_models[seed][1],
            np.asarray(refs[task]["reference"], dtype=float).ravel(),
            seed,
        )
        for task in tasks
        for seed in seeds
    }
    ctx.suite_path_builds = SuitePathBuilds(
        seed_models,
        PathBuilds(
            model,
            jobs,
            option=sc["controller"],
            delays=cfg["edmd"]["delays"],
            degree=cfg["edmd"]["degree"],
            processes=sc["processes"],
        ),
    )
    return ctx.suite_path_builds


def summarise(lines) -> dict:
    """``{task: {scenario: {key: {"median", "worst", "never"}}}}`` over the seeds of ``lines``
    for ``SUMMARY_KEYS`` (worst = max; ``never`` counts null entries: never reached, or the
    run failed), plus ``qp_failures`` (sum) and ``seeds``."""
    groups: dict = {}
    for r in lines:
        groups.setdefault(r["task"], {}).setdefault(r["scenario"], []).append(r)
    out: dict = {}
    for task, by_scen in groups.items():
        for scen, rs in by_scen.items():
            entry = {
                "seeds": len(rs),
                "qp_failures": sum(int(r.get("qp_failures") or 0) for r in rs),
            }
            for key in SUMMARY_KEYS:
                vals = [r.get(key) for r in rs]
                ok = [float(v) for v in vals if v is not None]
                entry[key] = {
                    "median": float(np.median(ok)) if ok else None,
                    "worst": float(max(ok)) if ok else None,
                    "never": len(vals) - len(ok),
                }
            out.setdefault(task, {})[scen] = entry
    return out


def run_suite_stage(ctx, model, train, lms: dict, refs: dict, rest: np.ndarray) -> dict:
    """Run the ``[suite]`` on the job's plant ``model``, references ``refs`` ({task:
    {"reference": (n_points, 3)}}) and models ``lms``; fills ``metrics["suite"]`` and saves the
    recovery figures. Returns the metrics entry ({} if ``suite.enabled`` is false)."""
    from softkoop.tasks import plots

    cfg, st = ctx.cfg, ctx.st
    sc = cfg["suite"]
    if not sc["enabled"]:
        return {}
    if sc["model"] not in lms:  # a job without that model: said in metrics and report
        entry = {"skipped": f"suite.model {sc['model']!r} is not among run.models {list(lms)}"}
        ctx.metrics["suite"] = entry
        return entry
    tasks = list(cfg["run"]["tasks"])
    seeds = _suite_seeds(cfg)
    suite = SuiteConfig(
        system="arm",
        tasks=tuple(tasks),
        scenarios=tuple(sc["scenarios"]),
        seeds=tuple(seeds),
        duration_s=sc["duration_s"],
        step_s=sc["step_s"],
        final_window_s=sc["final_window_s"],
        threads=ctx.threads,
    )
    dt = float(model.sample_dt)
    timing = RunTiming.of(suite, dt)
    tip_target = np.asarray(cfg["references"]["tip_target"], dtype=float)
    rest = np.asarray(rest, dtype=float).ravel()
    option = sc["controller"]
    lines, traces, paths = [], {}, []
    ctx.controlled_model = None  # the run.seed controller's model, for the validation stage
    model_task = None  # the task of that model, when it is a task's local model
    seed_models, builds = {}, {}  # per seed: (lm, data); per (seed, task) the path build
    if option in PATH_HEADLINE_CONTROLLERS:  # the rounds first: the suite's runs need them
        with st.timed("suite_path_identification"):  # what is left of them, when started early
            started = getattr(ctx, "suite_path_builds", None)
            started = started or start_path_builds(ctx, model, train, lms, refs)
            path_bar = st.bar(len(started.pending.jobs), "path identification", "task")

            def done(key, build):
                path_bar.set_postfix_str(
                    f"seed {key[0]} {key[1]}: alpha {build.result.reached_alpha:.2f}"
                )
                path_bar.update(1)

            seed_models, builds = started.seed_models, started.pending.result(on_done=done)
            path_bar.close()
            ctx.suite_path_builds = None
        for seed in seeds:
            for task in tasks:
                paths.append({"seed": seed, "task": task, **builds[(seed, task)].summary()})
    with st.timed("suite"):
        bar = st.bar(len(seeds) * len(tasks) * len(suite.scenarios), "suite", "run")
        for seed in seeds:
            lm, data = seed_models.get(seed) or _seed_model(ctx, train, lms, seed)
            for task in tasks:
                ref = np.asarray(refs[task]["reference"], dtype=float).ravel()
                path_build = builds.get((seed, task))
                # identified and built once per seed and task; reset() before every run
                try:
                    ctrl = headline_controller(cfg, model, lm, data, ref, path_build=path_build)
                except ValueError as exc:  # e.g. an undetectable disturbance model
                    ctrl, ctrl_error = None, exc
                else:
                    if seed == cfg["run"]["seed"] and ctx.controlled_model is None:
                        ctx.controlled_model = ctrl.model
                        if path_build is not None:  # a local model: say whose
                            model_task = task
                for scen in suite.scenarios:
                    Y, rec = None, {}
                    try:
                        plant = mismatched(model) if scen == "mismatch" else model
                    except (ValueError, TypeError) as exc:  # a plant without the parameters
                        rec = failed_record(task, scen, seed, exc, what="plant")
                    else:
                        if ctrl is None:
                            rec = failed_record(task, scen, seed, ctrl_error, what="controller")
                    if ctrl is not None and "error" not in rec:
                        ctrl.reset()
                        rec, Y = run_one(
                            plant,
                            ctrl,
                            ref,
                            rest,
                            task=task,
                            scenario=scen,
                            seed=seed,
                            timing=timing,
                            load_n=suite.load_n,
                            tip_target=tip_target,
                        )
                    rec = {"controller": option, "model": sc["model"], **rec}
                    if path_build is not None:
                        rec.update(path_build.summary())
                    lines.append(rec)
                    if seed == seeds[0] and Y is not None:
                        traces.setdefault(task, {})[scen] = error_trace(
                            task, Y, ref, tip_target=tip_target
                        )
                    bar.update(1)
        bar.close()
    entry = {
        "controller": option,
        "model": sc["model"],
        "seeds": seeds,
        "scenarios": list(suite.scenarios),
        "lines": lines,
        "summary": summarise(lines),
        **({"path_identification": paths} if paths else {}),
        **({"controlled_model_task": model_task} if model_task else {}),
    }
    ctx.metrics["suite"] = entry
    with st.timed("figures"):
        t = dt * np.arange(timing.n_steps + 1)
        for task, by_scen in traces.items():
            errs = {s: e for s, e in by_scen.items()}
            ctx.save(
                plots.plot_recovery(
                    t,
                    {s: e[0] for s, e in errs.items()},
                    step_s=sc["step_s"],
                    tol=next(iter(errs.values()))[1],
                    title=f"{option}, '{task}': recovery (seed {seeds[0]})",
                ),
                f"suite_recovery_{task}",
            )
    return entry
