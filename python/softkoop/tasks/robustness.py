"""The robustness suite of the model-only controller on the physics plant: shape control from
the model alone.

The controller sees only the reference (tracking-point positions shot on the physics: reference
generation, :mod:`softkoop.tasks.robustness_references`), the measured outputs (noisy in the
``noise`` scenario) and its own inputs. Its model is an EDMD model of task-agnostic open-loop
data (the grid's ``pod_modes``: a POD model of the moving outputs, :mod:`softkoop.pod_model`);
the controller is :class:`softkoop.OffsetFreeMPC` (Kalman filter with disturbance states,
steady-state target, dense MPC on the deviations), built by
:func:`softkoop.tasks.robustness_models.make_controller`. It never calls the simulator nor reads
its state; the loop (:func:`softkoop.tasks.robustness_scenarios.run_loop`) alone does.

:func:`run_suite` runs every (seed, controller, task, scenario) of a :class:`SuiteConfig` and
returns one record per run (the JSON lines of ``benchmarks/bench_control.py`` and of the main
job's suite stage): task, scenario, seed, controller, worst_rmse_m, time_to_1cm_s, recovery_s,
ctrl_ms_median / max / p99, ctrl_cpu_ms_median / p99 / max, qp_failures
(:mod:`softkoop.tasks.robustness_metrics`), wall_s,
and, on the grid, rmse_percent_of_edge.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from softkoop.tasks.path_builds import build_path, path_rounds, path_task_controller
from softkoop.tasks.robustness_metrics import (
    controller_cpu_figures,
    controller_figures,
    run_figures,
)
from softkoop.tasks.robustness_models import (
    CONTROLLERS,
    PATH_OPTIONS,
    IdentificationSettings,
    adapt_figures,
    identification_data,
    identify_model,
    local_data,
    make_controller,
    pod_model,
)
from softkoop.tasks.robustness_references import TIP_TARGET, arm_references, grid_references
from softkoop.tasks.robustness_scenarios import (
    ARM_TASKS,
    GRID_TASKS,
    SCENARIOS,
    plant_model,
    run_loop,
)

__all__ = ["RunTiming", "SuiteConfig", "failed_record", "run_one", "run_suite"]


@dataclass
class SuiteConfig:
    """What the suite runs.

    system : "arm" or "grid" (the 4×4 grid); tasks : of ``ARM_TASKS`` or ``GRID_TASKS``
    (default all of the system's); scenarios, seeds, controllers (of ``CONTROLLERS``);
    duration_s / step_s : run length and the scenario's step [s]; final_window_s : the window
    of worst_rmse_m [s]; load_n : the tip_load force [N] (default: the arm 2, the grid 0.5);
    identification : the data and model (default :meth:`IdentificationSettings.for_system`);
    threads : simulation threads of data and references; plant_overrides : config entries of
    the plant's preset (e.g. the arm's ``{"muscle_profile": "current"}``) for the plant that
    makes the data and references and the plant of every run alike (empty: the suite's plant).
    """

    system: str = "arm"
    tasks: tuple = ()
    scenarios: tuple = SCENARIOS
    seeds: tuple = (0, 1, 2, 3, 4)
    controllers: tuple = ("model_only",)
    duration_s: float = 4.0
    step_s: float = 2.0
    final_window_s: float = 0.5
    load_n: float | None = None
    identification: IdentificationSettings | None = None
    threads: int = 2
    plant_overrides: dict = field(default_factory=dict)

    def __post_init__(self):
        known = {"arm": ARM_TASKS, "grid": GRID_TASKS}
        if self.system not in known:
            raise ValueError(f"system: expected 'arm' or 'grid', got {self.system!r}")
        self.tasks = tuple(self.tasks) or known[self.system]
        bad = [t for t in self.tasks if t not in known[self.system]]
        if bad:
            raise ValueError(f"tasks: {bad} are not {self.system} tasks; use {known[self.system]}")
        bad = [s for s in self.scenarios if s not in SCENARIOS]
        if bad:
            raise ValueError(f"scenarios: unknown {bad}; use {SCENARIOS}")
        bad = [c for c in self.controllers if c not in CONTROLLERS]
        if bad:
            raise ValueError(f"controllers: unknown {bad}; use {CONTROLLERS}")
        if not 0 < self.step_s < self.duration_s:
            raise ValueError(
                f"step_s: the step must fall inside the run (0 < step_s < duration_s = "
                f"{self.duration_s}), got {self.step_s}"
            )
        if self.load_n is None:
            self.load_n = 2.0 if self.system == "arm" else 0.5
        if self.identification is None:
            self.identification = IdentificationSettings.for_system(self.system)

    def ramp_s(self, task: str) -> float:
        """The reference ramp from rest [s]: the tip 0.3, the letters 1.5, the grid none (it is
        stiff and settles within a few samples)."""
        if self.system == "grid":
            return 0.0
        return 0.3 if task == "tip" else 1.5


@dataclass(frozen=True)
class RunTiming:
    """Samples of one run: its length, the scenario's step, the final window, and the
    reference ramp per task (``ramp_steps``), at the sample period ``dt`` [s]."""

    dt: float
    n_steps: int
    step_k: int
    window: int
    ramp_steps: dict

    @classmethod
    def of(cls, cfg: SuiteConfig, dt: float) -> "RunTiming":
        return cls(
            dt=dt,
            n_steps=int(round(cfg.duration_s / dt)),
            step_k=int(round(cfg.step_s / dt)),
            window=max(1, int(round(cfg.final_window_s / dt))),
            ramp_steps={t: int(round(cfg.ramp_s(t) / dt)) for t in cfg.tasks},
        )


def failed_record(task: str, scenario: str, seed: int, exc: Exception, *, what: str = "") -> dict:
    """The record of a run that could not be made or diverged: null figures and the error
    (``what`` names the part that failed, e.g. "controller")."""
    msg = f"{type(exc).__name__}: {exc}"
    return {
        "task": task,
        "scenario": scenario,
        "seed": seed,
        "worst_rmse_m": None,
        "time_to_1cm_s": None,
        "recovery_s": None,
        "qp_failures": 0,
        "error": (f"{what}: {msg}" if what else msg)[:300],
    }


def run_one(
    plant,
    ctrl,
    reference,
    rest,
    *,
    task: str,
    scenario: str,
    seed: int,
    timing: RunTiming,
    load_n: float,
    edge_m: float | None = None,
    tip_target=TIP_TARGET,
) -> tuple[dict, np.ndarray | None]:
    """One closed-loop run of ``ctrl`` on ``plant`` under ``scenario``; returns its record
    (task, scenario, seed, the figures of :mod:`softkoop.tasks.robustness_metrics`, wall_s) and
    the outputs Y (T + 1, p), or None with an ``error`` entry if the plant or the estimator
    diverged (recorded, never dropped)."""
    rng = np.random.default_rng(seed * 7919 + 17)
    rec = {"task": task, "scenario": scenario, "seed": seed}
    tic = time.perf_counter()
    Y = None
    cpu_ns: list = []
    try:
        Y = run_loop(
            plant,
            ctrl,
            reference,
            rest,
            n_steps=timing.n_steps,
            ramp_steps=timing.ramp_steps.get(task, 0),
            step_k=timing.step_k,
            scenario=scenario,
            rng=rng,
            load=load_n,
            step_cpu_ns=cpu_ns,
        )
        rec.update(
            run_figures(
                task,
                Y,
                reference,
                timing.dt,
                timing.step_k,
                timing.window,
                scenario,
                tip_target=tip_target,
                edge_m=edge_m,
            )
        )
    except Exception as exc:  # divergence of plant or estimator: recorded, not hidden
        Y = None
        rec = failed_record(task, scenario, seed, exc)
    rec.update(controller_figures(ctrl))
    rec.update(controller_cpu_figures(cpu_ns))
    rec["wall_s"] = time.perf_counter() - tic
    rec.update(adapt_figures(ctrl))
    return rec, Y


def _references(cfg: SuiteConfig, model, seed: int, cache: dict):
    """The seed's references; the grid's do not depend on the seed and are made once."""
    if cfg.system == "grid":
        if "grid" not in cache:
            cache["grid"] = grid_references(model, cfg.tasks, cfg.threads)
        return cache["grid"]
    return arm_references(model, cfg.tasks, seed, cfg.threads)


def run_suite(
    cfg: SuiteConfig,
    *,
    stamp: dict | None = None,
    on_line: Callable[[dict], None] | None = None,
    on_run: Callable[[dict, np.ndarray, np.ndarray], None] | None = None,
    log: Callable[[str], None] | None = None,
) -> list[dict]:
    """Run the suite; returns one record per (seed, controller, task, scenario).

    ``stamp`` (e.g. commit and machine) is added to every record; ``on_line(record)`` is called
    as each run finishes, ``on_run(record, Y, reference)`` with the run's outputs Y (T + 1, p)
    (None if it failed) and its reference (p,); ``log`` gets one progress message per seed.
    A run whose plant or estimator diverges is recorded with ``error`` and null figures, never
    dropped.
    """
    ident = cfg.identification
    lines = []
    ref_cache: dict = {}
    for seed in cfg.seeds:
        model = plant_model(cfg.system, overrides=cfg.plant_overrides)
        t0 = time.perf_counter()
        data = identification_data(model, seed, ident, cfg.threads)
        fits = {"batch": identify_model(data, ident)}
        refs = _references(cfg, model, seed, ref_cache)
        if log:
            log(f"seed {seed}: data + EDMD + references {time.perf_counter() - t0:.1f} s")
        timing = RunTiming.of(cfg, float(model.sample_dt))
        rest = np.asarray(model.simulator().y, dtype=float)
        for option in cfg.controllers:
            for task in cfg.tasks:
                for scen in cfg.scenarios:
                    plant = plant_model(
                        cfg.system, mismatch=(scen == "mismatch"), overrides=cfg.plant_overrides
                    )
                    fit, run_data = fits["batch"], data
                    if option == "pod_modes":  # one POD model per seed, not one per run
                        if "pod" not in fits:
                            fits["pod"] = pod_model(data)
                        fit = fits["pod"]
                    elif option == "online_rls":  # a fresh RLS state per run
                        fit = identify_model(data, ident, online=True)
                    elif option.startswith("local_data"):  # NOT model-only: data around u*
                        if task not in fits:
                            local = local_data(model, refs.shot_inputs[task], seed, cfg.threads)
                            fits[task] = (identify_model(local, ident), local)
                        fit, run_data = fits[task]
                    elif option in PATH_OPTIONS:  # model-only: rounds along a path
                        path_of = path_rounds(option)  # shared by the options of the same rounds
                        if (path_of, task) not in fits:
                            fits[(path_of, task)] = build_path(
                                model,
                                data,
                                refs.reference[task],
                                seed,
                                option=path_of,
                                delays=ident.delays,
                                degree=ident.degree,
                                progress=log,
                            )
                    try:
                        if option in PATH_OPTIONS:
                            ctrl = path_task_controller(
                                fits[(path_of, task)],
                                rod_model=model,
                                reference=refs.reference[task],
                                option=option,
                                delays=ident.delays,
                                degree=ident.degree,
                            )
                        else:
                            ctrl = make_controller(
                                fit,
                                run_data,
                                option=option,
                                w_d=ident.w_d,
                                system=cfg.system,
                                rod_model=model,
                                reference=refs.reference[task],
                            )
                    except ValueError as exc:  # e.g. an undetectable disturbance model
                        rec = {
                            "system": cfg.system,
                            "controller": option,
                            **failed_record(task, scen, seed, exc, what="controller"),
                            **(stamp or {}),
                        }
                        lines.append(rec)
                        if on_line:
                            on_line(rec)
                        continue
                    rec, Y = run_one(
                        plant,
                        ctrl,
                        refs.reference[task],
                        rest,
                        task=task,
                        scenario=scen,
                        seed=seed,
                        timing=timing,
                        load_n=cfg.load_n,
                        edge_m=refs.edge_m,
                    )
                    rec = {"system": cfg.system, "controller": option, "w_d": ident.w_d, **rec}
                    if option in PATH_OPTIONS:
                        rec.update(fits[(path_of, task)].summary())
                    rec.update(stamp or {})
                    lines.append(rec)
                    if on_line:
                        on_line(rec)
                    if on_run:
                        on_run(rec, Y, refs.reference[task])
    return lines
