"""The main job's configs: schemas, the checks every job shares, the embedded default.

A job config is strict: :func:`resolve_arm_config` / :func:`resolve_grid_config` fill in
defaults and fail on an unknown key anywhere, naming it, before any simulation; the tables fed
to constructors (``[edmd]``, ``[deep.options]``, ``[mpc.options]``) are checked against their
signatures. The tables are documented key by key in docs/shape_control.md ("Configs").
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any, Mapping

from softkoop._validation import positive_int
from softkoop.config import REQUIRED, ConfigError, Field, resolve

__all__ = [
    "MODELS",
    "ARM_TASKS",
    "ARM_SCHEMA",
    "GRID_SCHEMA",
    "default_config_path",
    "resolve_arm_config",
    "resolve_grid_config",
    "check_models_and_figures",
    "check_values",
]

# Identifiers of the identified models a job can run.
MODELS = ("edmd", "deep")
# The arm job's closed-loop tasks: the tip set point and the letters C, S, inverted U.
ARM_TASKS = ("tip", "C", "S", "U")

ARM_SCHEMA: dict = {
    "run": {
        "job": Field(
            str, "arm", choices=("arm",), doc="which job: arm (this schema) or grid (GRID_SCHEMA)"
        ),
        "name": Field(str, "run", doc="title of the report"),
        "seed": Field(int, 0, minimum=0, doc="root seed (dataset, deep initialisation)"),
        "threads": Field(int, 2, minimum=1, doc="threads for batch simulation and training"),
        "models": Field(
            list, ["edmd", "deep"], item_type=str, doc="identifiers to run: edmd, deep"
        ),
        "tasks": Field(
            list, ["tip", "C", "S", "U"], item_type=str, doc="closed-loop tasks: tip, C, S, U"
        ),
    },
    "data": Field(
        dict,
        REQUIRED,
        doc="a softkoop.data dataset config: [data.system], [data.schedule], [data.dataset]",
    ),
    "edmd": Field(dict, {"delays": 1, "degree": 1}, doc="keyword arguments of softkoop.EDMD"),
    "deep": {
        "encoder": Field(
            list, [32, 32, 16], item_type=int, minimum=1, doc="encoder widths (last = latent size)"
        ),
        "decoder": Field(
            list, [16, 32, 32], item_type=int, minimum=1, doc="decoder widths (first = latent size)"
        ),
        "epochs": Field(int, 20, minimum=1, doc="training epochs"),
        "batch_size": Field(int, 128, minimum=1, doc="windows per minibatch"),
        "options": Field(
            dict, {}, doc="other keyword arguments of softkoop.DeepKoopman (lambda1, lr, ...)"
        ),
        "stage2": Field(
            dict,
            {},
            doc="a second training stage from the first one's weights and Adam state: "
            "epochs (required), n_steps (default: whole trajectories), batch_size, "
            "and DeepKoopman.set_training_options keys (lr, lr_schedule, lambda1, ...)",
        ),
    },
    "references": {
        "letters_base_fraction": Field(
            float, 0.2, minimum=0.0, maximum=0.9, doc="vertical base segment of the letters"
        ),
        "tip_target": Field(list, [0.1, 0.2, 0.3], item_type=float, doc="tip set point [m]"),
        "damping_constant": Field(
            float,
            2.5,
            minimum=0.0,
            exclusive_minimum=True,
            doc="damping [1/s] of the copy used for steady states (fastest settling ~2-3)",
        ),
        "settle_s": Field(
            float,
            2.5,
            minimum=0.0,
            exclusive_minimum=True,
            doc="hold time per steady state in the search [s]",
        ),
        "final_settle_s": Field(
            float,
            6.0,
            minimum=0.0,
            exclusive_minimum=True,
            doc="hold time of the final steady state that becomes the reference [s]",
        ),
        "input_bound": Field(
            float,
            None,
            minimum=0.0,
            exclusive_minimum=True,
            doc="search inputs in [-b, b] (default: the dataset amplitude, where the model is valid)",
        ),
        "good_enough_m": Field(
            float,
            None,
            minimum=0.0,
            exclusive_minimum=True,
            doc="skip the physics search when the warm start is already this close [m]",
        ),
        "warm_start": Field(
            bool, True, doc="start the physics search from a search on the identified model"
        ),
        "planar": Field(
            bool,
            False,
            doc="arm: shoot letters and the tip as planar bends, warm-started from the "
            "closed-form statics (softkoop.shapes.ArmPlanarStatics), letters fitted "
            "at every node; the tip's plane is the target's azimuth",
        ),
        "planar_starts": Field(
            int, 60, minimum=1, doc="multi-starts of the closed-form planar fit"
        ),
        "tip_selection": Field(
            str,
            "small",
            choices=("small", "fastest", "holdable"),
            doc="planar tip: of the exact solutions keep the smallest max |u|, the one "
            "whose constant hold brings the tip within 1 cm soonest on the plant, or the most "
            "holdable one (softkoop.tasks.stable_tip.stable_tip_reference, the suite's rule: a "
            "stable equilibrium if there is one, else the one whose out-of-plane mode grows "
            "slowest on the plant; its multi-start seeded by run.seed)",
        ),
        "tip_candidates": Field(
            int, 24, minimum=1, doc="exact tip solutions held on the plant for 'fastest'"
        ),
        "model_iterations": Field(
            int, 40, minimum=1, doc="iterations of the search on the identified model"
        ),
        "max_iterations": Field(
            int, 6, minimum=1, doc="Gauss-Newton iterations on the physics model"
        ),
        "tolerance_m": Field(
            float,
            0.02,
            minimum=0.0,
            exclusive_minimum=True,
            doc="RMS residual to the drawn target below which it counts as reachable [m]",
        ),
    },
    "mpc": {
        "horizon": Field(int, 25, minimum=1, doc="prediction horizon N_h (samples)"),
        "q": Field(
            float,
            1.0,
            minimum=0.0,
            exclusive_minimum=True,
            doc="weight of tracking errors (scaled outputs)",
        ),
        "q_terminal": Field(float, 1.0, minimum=0.0, doc="terminal weight as a multiple of q"),
        "r": Field(float, 1e-3, minimum=0.0, doc="input weight (scaled inputs)"),
        "feedforward_r": Field(
            float,
            None,
            minimum=0.0,
            exclusive_minimum=True,
            doc="input weight of the tasks in closed_loop.feedforward_tasks (default r): a "
            "small one lets the MPC keep the feedforward, which r pulls towards the "
            "input scaler's centre",
        ),
        "u_min": Field(float, -1.0, doc="input lower bound"),
        "u_max": Field(float, 1.0, doc="input upper bound"),
        "du_max": Field(
            float,
            None,
            minimum=0.0,
            exclusive_minimum=True,
            doc="bound on |u_k - u_{k-1}| (none by default)",
        ),
        "r_delta": Field(float, 0.0, minimum=0.0, doc="weight on input changes (scaled inputs)"),
        "options": Field(dict, {}, doc="other keyword arguments of softkoop.DenseMPC"),
    },
    "closed_loop": {
        "tip_duration_s": Field(
            float, 1.0, minimum=0.0, exclusive_minimum=True, doc="tip run length [s]"
        ),
        "shape_duration_s": Field(
            float, 2.0, minimum=0.0, exclusive_minimum=True, doc="C/S/U run length [s]"
        ),
        "final_window_s": Field(
            float,
            0.1,
            minimum=0.0,
            exclusive_minimum=True,
            doc="final window over which the tracking RMSE is taken [s]",
        ),
        "integral_gain": Field(
            float,
            0.0,
            minimum=0.0,
            maximum=1.0,
            doc="offset-free integral action around the MPC (0 = pure MPC)",
        ),
        "integral_max_correction_m": Field(
            float,
            0.5,
            minimum=0.0,
            exclusive_minimum=True,
            doc="anti-windup bound of the integral correction per channel [m]",
        ),
        "reference_ramp_s": Field(
            float,
            0.0,
            minimum=0.0,
            doc="move the reference linearly from the rest shape over this time (0 = step)",
        ),
        "tip_ramp_s": Field(float, 0.0, minimum=0.0, doc="the same for the tip task"),
        "integral_projection": Field(
            bool,
            False,
            doc="integrate only the error the inputs can remove at steady "
            "state (the model's steady-gain range): no wind-up in the "
            "directions 15 tracked outputs have and 10 inputs lack",
        ),
        "tip_weighting": Field(
            str,
            "tip",
            choices=("tip", "shape"),
            doc="tip task: weight the tip only (thesis), or the whole shot steady shape "
            "whose tip is the (reachable) set point",
        ),
        "feedforward_tasks": Field(
            list,
            [],
            item_type=str,
            doc="tasks that track a feedforward instead of a reference ramp: the shot inputs "
            "applied from rest (the tip: held, a step; letters: ramped over "
            "reference_ramp_s), their plant response recorded, and the MPC run along it "
            "with the model's prediction error along it removed "
            "(softkoop.closed_loop.FeedforwardTracker)",
        ),
        "feedforward_open_loop_s": Field(
            float,
            0.0,
            minimum=0.0,
            doc="feedforward tasks: apply the feedforward without feedback for this "
            "long before the MPC takes over [s]",
        ),
        "feedforward_authority": Field(
            float,
            None,
            minimum=0.0,
            exclusive_minimum=True,
            doc="feedforward tasks: bound the MPC's inputs to the range the feedforward "
            "spans ± this (within the input box), so a poor model can move the arm "
            "only so far from the feedforward (default: the whole input box)",
        ),
        "compare_without_feedforward": Field(
            bool,
            True,
            doc="also run the feedforward tasks as plain MPC on a reference ramp "
            "(same model bank) and report them as <model>.without_feedforward",
        ),
    },
    "local": {
        "enabled": Field(
            bool,
            False,
            doc="task-local identification: one EDMD per task from data around its "
            "reference inputs (a model bank)",
        ),
        "deep": Field(
            bool,
            False,
            doc="also a task-local deep bank: per task a DeepKoopman ([deep] widths and "
            "options, n_delays = [edmd] delays) trained on the same local data set "
            "the EDMD bank collected (its closed-loop rounds included)",
        ),
        "deep_epochs": Field(int, 100, minimum=1, doc="epochs of each task-local deep model"),
        "deep_iterations": Field(
            int,
            0,
            minimum=0,
            doc="closed-loop rounds driven by the deep model itself for the "
            "tasks in deep_iterate_tasks: run the task with the current "
            "deep model plus exploration noise, add the runs, continue "
            "training for deep_round_epochs",
        ),
        "deep_iterate_tasks": Field(
            list, ["U"], item_type=str, doc="tasks that get the deep-driven rounds"
        ),
        "deep_runs_per_iteration": Field(
            int, 8, minimum=1, doc="closed-loop runs added per deep round"
        ),
        "deep_round_epochs": Field(
            int, 30, minimum=1, doc="further training epochs after each deep round"
        ),
        "n_trajectories": Field(int, 32, minimum=1, doc="local trajectories per task"),
        "duration_s": Field(
            float, 2.0, minimum=0.0, exclusive_minimum=True, doc="length of each [s]"
        ),
        "amplitude": Field(
            float,
            0.1,
            minimum=0.0,
            exclusive_minimum=True,
            doc="piecewise perturbations in [-a, a] on every input, around the ramp to u*",
        ),
        "hold_s": Field(
            float,
            0.2,
            minimum=0.0,
            exclusive_minimum=True,
            doc="hold of each perturbation level [s]",
        ),
        "end_scale": Field(
            list, [0.8, 1.1], item_type=float, doc="the ramp ends at c·u*, c uniform in this range"
        ),
        "include_global": Field(bool, False, doc="add the global dataset to every local fit"),
        "iterations": Field(
            int,
            3,
            minimum=0,
            doc="closed-loop re-identification rounds: run the task with the "
            "current model plus exploration noise, add the runs, refit",
        ),
        "iterate_tasks": Field(
            list,
            ["tip", "C", "S", "U"],
            item_type=str,
            doc="tasks that get the closed-loop rounds (e.g. only those whose reference is "
            "open-loop unstable, where open-loop data cannot stay near it)",
        ),
        "runs_per_iteration": Field(int, 6, minimum=1, doc="closed-loop runs added per round"),
        "noise": Field(
            float,
            0.05,
            minimum=0.0,
            doc="exploration noise amplitude (held hold_s/2) in those runs",
        ),
    },
    "suite": {
        "enabled": Field(
            bool, True, doc="run the robustness suite of the model-only controller (the headline)"
        ),
        "model": Field(
            str, "edmd", choices=("edmd",), doc="the identified model the controller uses"
        ),
        "controller": Field(
            str,
            "kinematic_sensor_noise",
            doc="the model-only controller (softkoop.tasks.robustness_models.make_controller "
            "option): model_only, input_bias_model (offset-free MPC on suite.model), kinematic, "
            "kinematic_metric, kinematic_integral, kinematic_guarded, kinematic_noise, "
            "kinematic_sensor_noise (the guarded integrator with the measurement noise learnt "
            "on the positions), kinematic_learnt, kinematic_learnt_fast (offset-free MPC on the "
            "kinematic coordinates, [edmd] delays and degree); kinematic_path, "
            "kinematic_path_qramp, kinematic_path_qramp_direct, "
            "kinematic_path_qramp_direct_noise (the same on a local model of the controller's "
            "own closed-loop identification rounds along a path from rest to each task's "
            "reference, built once per seed and task in suite.processes processes; the last "
            "ramps the task run straight to the reference and learns the sensor noise); the "
            "local_data options use plant knowledge and are not allowed; pod_modes (the grid's "
            "controller) and kinematic_path_prior (its prior-centred model cannot come back "
            "from a worker process) are not allowed either",
        ),
        "processes": Field(
            int,
            2,
            minimum=1,
            doc="worker processes of the path options' identification rounds (one task per "
            "process at a time, one BLAS thread each; 1: in the job's process); the results "
            "do not depend on it",
        ),
        "seeds": Field(
            list,
            [],
            item_type=int,
            minimum=0,
            doc="identification-data seeds (empty: run.seed, the job's own dataset; another "
            "seed generates a dataset of the [data] table with that seed)",
        ),
        "scenarios": Field(
            list,
            ["nominal", "input_bias", "tip_load", "noise", "mismatch"],
            item_type=str,
            doc="scenarios: nominal, input_bias, tip_load, noise, mismatch",
        ),
        "duration_s": Field(float, 4.0, minimum=0.0, exclusive_minimum=True, doc="run length [s]"),
        "step_s": Field(
            float, 2.0, minimum=0.0, exclusive_minimum=True, doc="time of the scenario's step [s]"
        ),
        "final_window_s": Field(
            float, 0.5, minimum=0.0, exclusive_minimum=True, doc="window of worst_rmse_m [s]"
        ),
        "w_d": Field(
            float, 1e-4, minimum=0.0, doc="disturbance random-walk variance of the filter (scaled²)"
        ),
        "validation_runs": Field(
            int,
            4,
            minimum=0,
            doc="closed-loop runs (DenseMPC on suite.model, random reachable references) the "
            "model is validated on beside the open-loop job set (0: off)",
        ),
        "validation_steps": Field(int, 200, minimum=1, doc="samples per closed-loop run"),
    },
    "timing": {
        "steps": Field(
            list,
            [1, 10, 100, 1000],
            item_type=int,
            minimum=1,
            doc="samples simulated per timing case",
        ),
        "repeats": Field(int, 5, minimum=1, doc="repeats (median reported)"),
    },
    "figures": {
        "formats": Field(list, ["png", "pdf"], item_type=str, doc="file formats of every figure"),
    },
}


def _grid_schema() -> dict:
    # the [deep] and [figures] tables are the arm job's
    return {
        "run": {
            "job": Field(str, "grid", choices=("grid",), doc="the grid shape-control job"),
            "name": Field(str, "grid", doc="title of the report"),
            "seed": Field(int, 0, minimum=0, doc="root seed"),
            "threads": Field(int, 2, minimum=1, doc="threads for batch simulation and training"),
            "models": Field(list, ["edmd"], item_type=str, doc="identifiers to run: edmd, deep"),
            "shapes": Field(
                list, ["fold", "bowl", "franke"], item_type=str, doc="grid target shapes"
            ),
        },
        "data": Field(
            dict, REQUIRED, doc="a softkoop.data dataset config with system.kind = 'grid'"
        ),
        "edmd": Field(dict, {"delays": 0, "degree": 1}, doc="keyword arguments of softkoop.EDMD"),
        "deep": ARM_SCHEMA["deep"],
        "references": {
            "amplitude": Field(
                float,
                0.05,
                minimum=0.0,
                exclusive_minimum=True,
                doc="peak out-of-plane deflection of the target surfaces [m]",
            ),
            "damping_constant": Field(
                float,
                2.5,
                minimum=0.0,
                exclusive_minimum=True,
                doc="damping [1/s] of the copy used for the fitting holds (equilibria do not depend on it)",
            ),
            "settle_s": Field(
                float,
                2.5,
                minimum=0.0,
                exclusive_minimum=True,
                doc="hold time per steady state of the fit [s]",
            ),
            "final_settle_s": Field(
                float,
                6.0,
                minimum=0.0,
                exclusive_minimum=True,
                doc="hold of the fitted forces on the plant itself (own damping): the reference [s]",
            ),
            "input_bound": Field(
                float,
                0.8,
                minimum=0.0,
                exclusive_minimum=True,
                doc="fit the forces in [-b, b]; below the controller's bound to leave it headroom",
            ),
            "ridge": Field(
                float,
                1e-3,
                minimum=0.0,
                doc="ridge weight of the force fit, relative to |G|² per input",
            ),
            "gain_step": Field(
                float,
                0.5,
                minimum=0.0,
                exclusive_minimum=True,
                doc="central-difference step of the steady-state Jacobian (input units)",
            ),
            "max_iterations": Field(
                int,
                2,
                minimum=0,
                doc="quasi-Newton corrections on the physics (one hold per shape each)",
            ),
            "tolerance_m": Field(
                float,
                0.01,
                minimum=0.0,
                exclusive_minimum=True,
                doc="RMS residual to the ideal surface below which it counts as reachable [m]",
            ),
        },
        "control": {
            "kind": Field(
                str,
                "mpc",
                choices=("mpc", "lqr"),
                doc="DenseMPC or LQRTracker (needs a stabilisable model)",
            ),
            "horizon": Field(int, 10, minimum=1, doc="MPC horizon (samples)"),
            "q": Field(float, 1.0, minimum=0.0, exclusive_minimum=True, doc="output weight"),
            "weighting": Field(
                str,
                "metric",
                choices=("metric", "scaled"),
                doc="output weights: 'metric' = error in metres (softkoop.output_weights.metric_output_weights), "
                "'scaled' = uniform on the model's per-channel scaled outputs",
            ),
            "r": Field(
                float, 1e-4, minimum=0.0, exclusive_minimum=True, doc="input weight (scaled inputs)"
            ),
            "r_delta": Field(
                float, 0.0, minimum=0.0, doc="MPC: weight on input changes (scaled inputs)"
            ),
            "q_state": Field(float, 0.0, minimum=0.0, doc="LQR: extra state weight (times I)"),
            "u_min": Field(float, -1.0, doc="input lower bound"),
            "u_max": Field(float, 1.0, doc="input upper bound"),
            "integral_gain": Field(
                float, 0.0, minimum=0.0, maximum=1.0, doc="offset-free integral action (0 = off)"
            ),
            "integral_max_correction_m": Field(
                float,
                0.05,
                minimum=0.0,
                exclusive_minimum=True,
                doc="anti-windup bound of the integral correction per channel [m]",
            ),
        },
        "closed_loop": {
            "duration_s": Field(
                float, 2.0, minimum=0.0, exclusive_minimum=True, doc="run length per shape [s]"
            ),
            "final_window_s": Field(
                float,
                0.1,
                minimum=0.0,
                exclusive_minimum=True,
                doc="final window of the steady-state RMSE [s]",
            ),
        },
        "figures": ARM_SCHEMA["figures"],
    }


GRID_SCHEMA: dict = _grid_schema()


def default_config_path() -> Path:
    """The embedded default config (the package copy of configs/arm_csu.toml)."""
    return Path(__file__).resolve().parent.parent / "configs" / "arm_csu.toml"


def resolve_arm_config(raw: Mapping[str, Any]) -> dict:
    """Validate a raw arm-job config and fill in defaults (strict, see :data:`ARM_SCHEMA`).

    The ``[data]`` table is resolved by :func:`softkoop.data.resolve_dataset_config` and the
    ``[edmd]`` / ``[deep.options]`` / ``[mpc.options]`` tables are checked against the
    constructors they feed, so every unknown key fails here, before any simulation.

    Raises
    ------
    ConfigError
        Naming the offending key and what is allowed.
    """
    from softkoop.data import resolve_dataset_config

    cfg = resolve(raw, ARM_SCHEMA)
    cfg["data"] = resolve_dataset_config(cfg["data"])
    for m in cfg["run"]["models"]:
        if m not in MODELS:
            raise ConfigError(
                f"config key 'run.models': item {m!r} is not allowed; allowed: {', '.join(MODELS)}"
            )
    if not cfg["run"]["models"]:
        raise ConfigError("config key 'run.models': give at least one model (edmd, deep)")
    for key, items in (
        ("run.tasks", cfg["run"]["tasks"]),
        ("local.iterate_tasks", cfg["local"]["iterate_tasks"]),
        ("local.deep_iterate_tasks", cfg["local"]["deep_iterate_tasks"]),
        ("closed_loop.feedforward_tasks", cfg["closed_loop"]["feedforward_tasks"]),
    ):
        for t in items:
            if t not in ARM_TASKS:
                raise ConfigError(
                    f"config key '{key}': item {t!r} is not allowed; allowed: 'tip', 'C', 'S', 'U'"
                )
    if (
        len(cfg["local"]["end_scale"]) != 2
        or not 0 < cfg["local"]["end_scale"][0] <= cfg["local"]["end_scale"][1]
    ):
        raise ConfigError(
            f"config key 'local.end_scale': expected [low, high] with 0 < low <= high, "
            f"got {cfg['local']['end_scale']!r}"
        )
    from softkoop.tasks.robustness_scenarios import SCENARIOS

    for scen in cfg["suite"]["scenarios"]:
        if scen not in SCENARIOS:
            raise ConfigError(
                f"config key 'suite.scenarios': item {scen!r} is not allowed; allowed: "
                + ", ".join(SCENARIOS)
            )
    from softkoop.tasks.suite_stage import HEADLINE_CONTROLLERS

    ctrl = cfg["suite"]["controller"]
    if ctrl not in HEADLINE_CONTROLLERS:
        if ctrl.startswith("local_data"):
            why = "it uses plant knowledge (the task's shot inputs), the headline is model-only"
        elif ctrl == "kinematic_path_prior":
            why = "its prior-centred model cannot come back from a worker process"
        else:
            why = "unknown controller"
        raise ConfigError(
            f"config key 'suite.controller': value {ctrl!r} is not allowed ({why}); allowed: "
            + ", ".join(HEADLINE_CONTROLLERS)
        )
    if not cfg["suite"]["step_s"] < cfg["suite"]["duration_s"]:
        raise ConfigError(
            "config keys 'suite.step_s' / 'suite.duration_s': need step_s < duration_s"
        )
    if len(cfg["references"]["tip_target"]) != 3:
        raise ConfigError(
            f"config key 'references.tip_target': expected 3 coordinates, got {cfg['references']['tip_target']!r}"
        )
    if not cfg["mpc"]["u_min"] < cfg["mpc"]["u_max"]:
        raise ConfigError("config keys 'mpc.u_min' / 'mpc.u_max': need u_min < u_max")
    check_models_and_figures(cfg)
    _check_kwargs(
        "mpc.options",
        cfg["mpc"]["options"],
        "softkoop.control",
        "DenseMPC",
        reserved=("horizon", "Q", "R", "Q_terminal", "u_min", "u_max", "du_max"),
        required=False,
    )
    return cfg


def resolve_grid_config(raw: Mapping[str, Any]) -> dict:
    """Validate a raw grid-job config (``run.job = "grid"``) and fill in defaults.

    Strict like the arm job's: an unknown key anywhere fails here, naming it, before any
    simulation (see :data:`GRID_SCHEMA`).

    Raises
    ------
    ConfigError
    """
    from softkoop.data import resolve_dataset_config
    from softkoop.shapes import GRID_SHAPES

    cfg = resolve(raw, GRID_SCHEMA)
    cfg["data"] = resolve_dataset_config(cfg["data"])
    if cfg["data"]["system"]["kind"] not in ("grid", "custom"):
        raise ConfigError(
            f"config key 'data.system.kind': the grid job needs 'grid', got {cfg['data']['system']['kind']!r}"
        )
    for m in cfg["run"]["models"]:
        if m not in MODELS:
            raise ConfigError(
                f"config key 'run.models': item {m!r} is not allowed; allowed: {', '.join(MODELS)}"
            )
    if not cfg["run"]["models"]:
        raise ConfigError("config key 'run.models': give at least one model (edmd, deep)")
    if not cfg["run"]["shapes"]:
        raise ConfigError("config key 'run.shapes': give at least one shape (fold, bowl, franke)")
    for s in cfg["run"]["shapes"]:
        if s not in GRID_SHAPES:
            raise ConfigError(
                f"config key 'run.shapes': item {s!r} is not allowed; allowed: {', '.join(GRID_SHAPES)}"
            )
    c = cfg["control"]
    if not c["u_min"] < c["u_max"]:
        raise ConfigError("config keys 'control.u_min' / 'control.u_max': need u_min < u_max")
    b = cfg["references"]["input_bound"]
    if not (c["u_min"] <= -b and b <= c["u_max"]):
        raise ConfigError(
            f"config key 'references.input_bound': the references must be fitted inside the "
            f"controller's box [{c['u_min']}, {c['u_max']}], got ±{b}"
        )
    check_models_and_figures(cfg)
    return cfg


def check_models_and_figures(cfg: dict) -> None:
    """Checks every job config shares: figure formats, and the [edmd] / [deep.options] keyword
    arguments against the constructors they feed (so a typo fails before any simulation)."""
    for fmt in cfg["figures"]["formats"]:
        if fmt not in ("png", "pdf", "svg"):
            raise ConfigError(
                f"config key 'figures.formats': item {fmt!r} is not allowed; allowed: 'png', 'pdf', 'svg'"
            )
    _check_kwargs(
        "edmd", cfg["edmd"], "softkoop.edmd", "EDMD", required="edmd" in cfg["run"]["models"]
    )
    _check_kwargs(
        "deep.options",
        cfg["deep"]["options"],
        "softkoop.deep",
        "DeepKoopman",
        reserved=("encoder", "decoder", "threads", "seed"),
        required="deep" in cfg["run"]["models"],
    )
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
                raise ConfigError(
                    f"config key 'deep.stage2.{key}': expected a positive integer, "
                    f"got {stage2.get(key)!r}"
                ) from None
    try:
        from softkoop.deep import DeepKoopman
    except ImportError:
        return
    allowed = sorted(set(DeepKoopman._TRAINING_OPTIONS) - set(counts))
    for k in stage2:
        if k not in counts and k not in allowed:
            raise ConfigError(
                f"config key 'deep.stage2.{k}' is unknown; allowed: {', '.join(counts + tuple(allowed))}"
            )


def _check_kwargs(
    key: str, kwargs: Mapping, module: str, cls: str, *, reserved=(), required: bool
) -> None:
    """Fail fast on keys the target constructor does not take (or that the job sets)."""
    for k in kwargs:
        if k in reserved:
            raise ConfigError(f"config key '{key}.{k}' is set by the pipeline itself; remove it")
    try:
        import importlib

        target = getattr(importlib.import_module(module), cls)
    except (ImportError, AttributeError):
        if required and kwargs:
            raise ConfigError(
                f"config key '{key}': {module}.{cls} is not available in this build"
            ) from None
        return
    params = inspect.signature(target.__init__).parameters
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values()):
        return
    allowed = [n for n in params if n != "self" and n not in reserved]
    for k in kwargs:
        if k not in params:
            raise ConfigError(
                f"config key '{key}.{k}' is unknown (not a parameter of {cls}); allowed: {', '.join(allowed)}"
            )


def check_values(cfg: dict) -> None:
    """Check the values of a resolved job config by building what each table feeds, without
    simulating (beyond the one-step probe of :func:`softkoop.data.plan_dataset` when the dataset
    records states): the dataset plan (its physics model, whose ``dt`` must be stable), the EDMD and
    DeepKoopman estimators (``[deep.stage2]`` applied to the latter), the task-local deep model,
    and the MPC on a stand-in model of the plant's sizes. :func:`softkoop.tasks.run` calls it
    before it touches the run directory, so a bad value costs no previous run and no simulation.

    Raises
    ------
    ConfigError
        Naming the table and what its constructor refused.
    """
    import numpy as np

    from softkoop.data import plan_dataset

    plan = plan_dataset(cfg["data"])  # raises ConfigError itself, naming the [data] key
    models = cfg["run"]["models"]
    _construct("edmd", "softkoop.edmd", "EDMD", required="edmd" in models, **cfg["edmd"])
    d = cfg["deep"]
    deep_kw = dict(threads=1, seed=cfg["run"]["seed"], **d["options"])
    net = _construct(
        "deep.options",
        "softkoop.deep",
        "DeepKoopman",
        d["encoder"],
        d["decoder"],
        required="deep" in models,
        **deep_kw,
    )
    stage2 = {k: v for k, v in d["stage2"].items() if k not in ("epochs", "n_steps", "batch_size")}
    if net is not None and stage2:
        try:
            net.set_training_options(**stage2)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"config table 'deep.stage2': {exc}") from None
    local = cfg.get("local", {})
    if local.get("enabled") and local.get("deep") and "deep" in models:
        # the task-local deep models see the EDMD's delays and export their state (tasks.arm)
        _construct(
            "local.deep",
            "softkoop.deep",
            "DeepKoopman",
            d["encoder"],
            d["decoder"],
            required=True,
            **{**deep_kw, "n_delays": int(cfg["edmd"].get("delays", 1)), "output_map": "state"},
        )
    p, m = int(plan.n_outputs), int(plan.n_inputs)
    if "mpc" in cfg:  # the arm job
        c = cfg["mpc"]
        mpc_kw = {
            "horizon": c["horizon"],
            "Q": c["q"] * np.ones(p),
            "R": c["r"],
            "Q_terminal": c["q_terminal"] * c["q"] * np.ones(p),
            "u_min": c["u_min"],
            "u_max": c["u_max"],
            "du_max": c["du_max"],
            "R_delta": c["r_delta"] or None,
            **c["options"],
        }  # as tasks.arm builds it
        table = "mpc"
    elif cfg["control"]["kind"] == "mpc":  # the grid job
        c = cfg["control"]
        mpc_kw = dict(
            horizon=c["horizon"],
            Q=c["q"] * np.ones(p),
            R=c["r"],
            R_delta=c["r_delta"] or None,
            u_min=c["u_min"],
            u_max=c["u_max"],
        )
        table = "control"
    else:
        return
    _construct(
        table, "softkoop.control", "DenseMPC", _stand_in_model(p, m), required=True, **mpc_kw
    )


def _stand_in_model(n_outputs: int, n_inputs: int):
    """A stable LinearModel with the plant's numbers of outputs and inputs (identity scalers):
    enough for a controller's constructor to check its arguments' values and shapes."""
    import numpy as np

    from softkoop.linear_model import LinearModel

    return LinearModel(
        0.5 * np.eye(n_outputs), np.full((n_outputs, n_inputs), 0.1), np.eye(n_outputs)
    )


def _construct(table: str, module: str, cls: str, *args, required: bool, **kwargs):
    """``module.cls(*args, **kwargs)``, its refusal (TypeError/ValueError) as a ConfigError naming
    ``table``; None if the class is not in this build and the job does not need it."""
    import importlib

    try:
        target = getattr(importlib.import_module(module), cls)
    except (ImportError, AttributeError):
        if required:
            raise ConfigError(
                f"config table '{table}': {module}.{cls} is not available in this build"
            ) from None
        return None
    try:
        return target(*args, **kwargs)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"config table '{table}': {exc}") from None
