"""metrics.json and the Markdown report of a shape-control run (the directory: :mod:`softkoop.tasks.run_dir`).

Metrics are nested dicts in metres and seconds; dotted names in the docs, e.g.
``edmd.shape_control.C.worst_rmse_m`` is ``metrics["edmd"]["shape_control"]["C"]["worst_rmse_m"]``.
A figure that could not be computed is ``null`` (never a made-up number).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

__all__ = [
    "to_jsonable",
    "write_metrics",
    "render_report",
    "TARGETS",
    "THESIS",
]

# The project's targets (on the physics plant, docs/shape_control.md "Metrics") and the thesis
# figures they are read against.
TARGETS = {"worst_rmse_m": 0.005, "tip_time_to_1cm_s": 0.5, "grid_rmse_percent": 1.0}
THESIS = {
    "worst_rmse_m": {"C": 0.0084, "U": 0.0011},  # tables 4.1 / 4.2, worst axis of TP6
    "tip_time_to_1cm_s": 0.5,  # fig. 4.3 ("within 0.5 s")
    "grid_rmse_percent": 3.0,  # fig. 4.6 ("less than 3%")
    "edmd_validation_mean_error": {"max": 3.5e-3, "min": 6.78e-4},  # eq. 2.14, fig. 2.7
    "table_2_3": {  # mean time per loop [s]; PyElastica physics vs Koopman (16 GB, 2.6 GHz)
        "steps": [1, 10, 100, 1000, 10000, 100000],
        "physics_s": [1.7e-3, 2.21e-3, 9.14e-3, 60.8e-3, 0.568, 5.6],
        "koopman_s": [188e-6, 159e-6, 696e-6, 4.75e-3, 44.6e-3, 0.435],
    },
}


def to_jsonable(obj: Any) -> Any:
    """Nested dicts/lists/arrays -> plain JSON values; NaN/inf become None (JSON null)."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer, int)):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if obj is None or isinstance(obj, str):
        return obj
    return str(obj)


def write_metrics(path, metrics: Mapping) -> Path:
    """Write ``metrics`` as indented, key-sorted JSON (strict: no NaN tokens)."""
    p = Path(path)
    p.write_text(json.dumps(to_jsonable(metrics), indent=2, sort_keys=True, allow_nan=False) + "\n")
    return p


# ------------------------------------------------------------------------------------------
# Markdown
# ------------------------------------------------------------------------------------------


def _mm(v) -> str:
    return (
        "n/a"
        if v is None or (isinstance(v, float) and not math.isfinite(v))
        else f"{1e3 * float(v):.2f} mm"
    )


def _s(v) -> str:
    return "never" if v is None else f"{float(v):.2f} s"


def _verdict(ok: bool | None) -> str:
    return "n/a" if ok is None else ("met" if ok else "**missed**")


def _model_section(name: str, m: Mapping) -> list[str]:
    out = [f"## Model: {name}", ""]
    info = m.get("identification", {})
    if info:
        out += ["| identification | value |", "|---|---|"]
        for k, v in info.items():
            out.append(f"| {k} | {v if not isinstance(v, float) else f'{v:.4g}'} |")
        out.append("")
    tip = m.get("tip")
    if tip:
        ok = (
            tip.get("time_to_1cm_s") is not None
            and tip["time_to_1cm_s"] <= TARGETS["tip_time_to_1cm_s"]
        )
        tgt = tip.get("target_m", [0.1, 0.2, 0.3])
        out += [
            f"**Tip** to {[round(float(v), 4) for v in tgt]} m from rest: final error {_mm(tip.get('final_error_m'))}, "
            f"time to stay within 1 cm {_s(tip.get('time_to_1cm_s'))} (target ≤ 0.5 s: "
            f"{_verdict(ok)}; thesis ≈ 0.5 s).",
            "",
        ]
        if tip.get("target_reachable") is False:
            out += [
                f"The target is **not reachable** with inputs in the search box: the closest steady state "
                f"found puts the tip {_mm(tip.get('best_achievable_m'))} from it, so the controller tracked "
                f"that steady state {[round(float(v), 4) for v in tip.get('tracked_reference_m', [])]} instead: "
                f"final error to it {_mm(tip.get('final_error_to_tracked_m'))}, within 1 cm of it after "
                f"{_s(tip.get('time_to_1cm_of_tracked_s'))}.",
                "",
            ]
    for letter, sc in m.get("shape_control", {}).items():
        w = sc.get("worst_rmse_m")
        ok = None if w is None else w <= TARGETS["worst_rmse_m"]
        thesis = THESIS["worst_rmse_m"].get(letter)
        th = f"thesis {_mm(thesis)}" if thesis else "thesis: no table"
        out += [
            f"**'{letter}'**: worst tracking-point RMSE {_mm(w)} (target ≤ 5 mm: {_verdict(ok)}; {th}).",
            "",
            "| TP | x RMSE [m] | y RMSE [m] | z RMSE [m] |",
            "|---|---|---|---|",
        ]
        for j, row in enumerate(sc.get("rmse_m", [])):
            if j == 0:
                continue  # static base point, as in the thesis tables
            out.append(f"| {j + 1} | " + " | ".join(f"{v:.4g}" for v in row) + " |")
        out.append("")
    return out


def _missed_model_targets(per_model: Mapping, label: str) -> list[str]:
    """Missed C/S/U and tip targets of one model's metrics, each phrase prefixed by ``label``."""
    out = []
    for letter, sc in per_model.get("shape_control", {}).items():
        w = sc.get("worst_rmse_m")
        if w is None or w > TARGETS["worst_rmse_m"]:
            out.append(f"{label} '{letter}' worst TP RMSE {_mm(w)} (target ≤ 5 mm)")
    tip = per_model.get("tip")
    if tip:
        t1 = tip.get("time_to_1cm_s")
        if t1 is None or t1 > TARGETS["tip_time_to_1cm_s"]:
            when = "never within 1 cm" if t1 is None else f"within 1 cm after {_s(t1)}"
            out.append(
                f"{label} tip {when} (target ≤ 0.5 s; final error {_mm(tip.get('final_error_m'))})"
            )
    return out


def _missed_targets(metrics: Mapping, models) -> list[str]:
    """One phrase per missed arm target, with the measured figure (the report never hides one)."""
    out = []
    for m in models:
        out += _missed_model_targets(metrics[m], m)
    wall = metrics.get("wall_s")
    if metrics.get("job", "arm") == "arm" and wall is not None and wall > 300.0:
        out.append(f"wall time {wall:.0f} s (target ≤ 5 min)")
    return out


def _missed_plain_mpc_targets(metrics: Mapping, models) -> list[str]:
    """The same targets for the comparison run without feedforward (plain MPC on a ramp)."""
    out = []
    for m in models:
        wf = metrics[m].get("without_feedforward")
        if wf:
            out += _missed_model_targets(wf, f"{m} plain MPC")
    return out


# Targets of the model-only controller (the suite's headline figures).
SUITE_TARGETS = {"worst_rmse_m": 0.005, "tip_final_m": 0.002, "recovery_s": 1.0, "ctrl_ms": 1.0}


def _missed_suite_targets(summary: Mapping) -> list[str]:
    """One phrase per missed headline target (worst over seeds), with the measured figure."""
    out = []
    for task, by_scen in summary.items():
        for scen, e in by_scen.items():
            w = e["worst_rmse_m"]
            lim = 0.01 if (task == "tip" or scen == "mismatch") else SUITE_TARGETS["worst_rmse_m"]
            if task != "tip" and (w["never"] or (w["worst"] or 0.0) > lim):
                out.append(f"{task} {scen} worst RMSE {_mm(w['worst'])} (target ≤ {_mm(lim)})")
            if task == "tip" and scen == "nominal":
                t1 = e["time_to_1cm_s"]
                if t1["never"] or (t1["worst"] or 0.0) > TARGETS["tip_time_to_1cm_s"]:
                    got = "never" if t1["never"] else _s(t1["worst"])
                    out.append(f"tip within 1 cm: {got} (target ≤ 0.5 s)")
            if scen in ("input_bias", "tip_load"):
                r = e["recovery_s"]
                if r["never"] or (r["worst"] or 0.0) > SUITE_TARGETS["recovery_s"]:
                    got = "never" if r["never"] else _s(r["worst"])
                    out.append(f"{task} {scen} recovery {got} (target ≤ 1 s)")
            c = e["ctrl_ms_median"]["median"]
            if c is not None and c > SUITE_TARGETS["ctrl_ms"]:
                out.append(f"{task} {scen} controller median {c:.2f} ms (target ≤ 1 ms)")
    return out


def _suite_section(suite: Mapping) -> list[str]:
    """The headline: the robustness suite's table (median / worst over seeds per task ×
    scenario) and its missed targets."""
    from softkoop.tasks.robustness_table import suite_table

    seeds = ", ".join(str(s) for s in suite.get("seeds", []))
    missed = _missed_suite_targets(suite.get("summary", {}))
    ctrl = suite.get("controller", "model_only")
    paths = suite.get("path_identification") or []
    if ctrl.startswith("kinematic_path"):
        form = (
            "on a local model over the rod's kinematic coordinates (EDMD with the job's delays "
            "and degree, exact forward-kinematics read-out) identified per task on its own "
            "closed-loop rounds along a path from rest to the task's reference, starting from "
            f"the {suite.get('model')} model's task-agnostic dataset"
        )
    elif ctrl.startswith("kinematic"):
        form = (
            "on a model over the rod's kinematic coordinates (EDMD with the job's delays and "
            f"degree, exact forward-kinematics read-out) identified on the {suite.get('model')} "
            "model's task-agnostic dataset"
        )
    else:
        form = f"on the {suite.get('model')} model of the task-agnostic dataset"
    return [
        "## Headline: the model-only controller (robustness suite)",
        "",
        f"Controller `{ctrl}` (suite.controller): offset-free MPC (Kalman filter with a "
        f"disturbance model, steady-state target, dense MPC) {form}. It sees the "
        "reference, the measured outputs and its own inputs only: no shot inputs, no data "
        f"around them, no simulator state. Seeds: {seeds}. Scenarios: {', '.join(suite.get('scenarios', []))} "
        "(step at the scenario's time; recovery: back within 5 mm for shapes, 1 cm for the tip).",
        "",
        *(
            [
                "Path identification (per seed and task: the last accepted α of the path, 1 = "
                "the task's reference; steps tried; build time): "
                + "; ".join(
                    f"seed {p['seed']} {p['task']} α {p['path_reached_alpha']:.2f}, "
                    f"{p['path_steps']} steps, {p['path_build_s']:.0f} s"
                    for p in paths
                )
                + ".",
                "",
            ]
            if paths
            else []
        ),
        *suite_table(suite.get("lines", [])),
        "",
        "**Missed headline targets:** " + ("; ".join(missed) if missed else "none") + ".",
        "",
        *_validation_lines(suite.get("validation") or {}, suite.get("model")),
    ]


def _headline_nominal(suite: Mapping) -> dict:
    """The headline's nominal figures for the options table, worst over the suite's seeds:
    ``{letter: worst RMSE, "tip_time": time to 1 cm, "tip_final": final tip error}`` as text
    ("never" / "failed" when a seed never got there or its run failed)."""
    out = {}
    runs: dict = {}
    for r in suite.get("lines", []):
        if r.get("scenario") == "nominal":
            runs.setdefault(r["task"], []).append(r)

    def worst(rs, key, fmt):
        vals = [r.get(key) for r in rs]
        if any("error" in r for r in rs):
            return "failed"
        return "never" if any(v is None for v in vals) else fmt(max(vals))

    for task, rs in runs.items():
        if task == "tip":
            out["tip_time"] = worst(rs, "time_to_1cm_s", _s)
            out["tip_final"] = worst(rs, "tip_final_m", _mm)
        else:
            out[task] = worst(rs, "worst_rmse_m", _mm)
    return out


def _validation_lines(v: Mapping, model) -> list[str]:
    """The controlled model's eq. 2.14 on the closed-loop set beside the open-loop job set."""
    if not v or v.get("skipped"):
        return [f"Closed-loop validation: not run ({v['skipped']}).", ""] if v else []
    rows = [
        f"Validation of the controlled model ({v.get('model', model)}), eq. 2.14 mean error per trajectory "
        "(max / min) against the physics floor (the plant against itself under 1e-9 input "
        "noise), figure `validation_closed_loop`:",
        "",
        "| data set | trajectories | model max | model min | physics floor max |",
        "|---|---|---|---|---|",
    ]
    for key, label in (
        ("open_loop_job_set", "open-loop job set"),
        ("closed_loop_set", "closed-loop set"),
    ):
        e = v.get(key)
        if e:
            rows.append(
                f"| {label} | {e['n_trajectories']} | {e['mean_error_max']:.3g} | "
                f"{e['mean_error_min']:.3g} | {e['floor_mean_error_max']:.3g} |"
            )
    return rows + [""]


def render_report(
    metrics: Mapping, *, figures: Mapping[str, str] | None = None, title: str = "softkoop run"
) -> str:
    """The run's Markdown report: targets vs measured vs thesis, per model, then figures."""
    lines = [f"# {title}", ""]
    models = [k for k in ("edmd", "deep") if k in metrics]
    lines += ["Measured on the physics plant (the C++ rod simulator), not on the model.", ""]
    suite = metrics.get("suite")
    if suite and suite.get("skipped"):
        lines += [f"**The model-only headline was not run:** {suite['skipped']}.", ""]
    elif suite:
        lines += _suite_section(suite)
        lines += [
            "## Options that use plant knowledge",
            "",
            "Not the headline: the model columns below **use plant knowledge** (the shot inputs "
            "u* as a two-degree-of-freedom feedforward for the feedforward tasks, and task-local "
            "data around u* when ``[local]`` is on), reported beside the model-only controller "
            "(first column: the headline's nominal runs, worst over its seeds).",
            "",
        ]
    # the headline's nominal figures beside the options' (one column, when the suite ran)
    hl = _headline_nominal(suite) if suite and not suite.get("skipped") else None
    cols = ([f"headline `{suite.get('controller')}` (nominal)"] if hl is not None else []) + models
    head = "| figure | target | thesis | " + " | ".join(cols) + " |"
    lines += [head, "|" + "---|" * (3 + len(cols))]
    hcol = (lambda key: [hl.get(key, "—")]) if hl is not None else (lambda key: [])
    for letter in ("C", "S", "U"):
        vals = [
            _mm(metrics[m].get("shape_control", {}).get(letter, {}).get("worst_rmse_m"))
            for m in models
        ]
        if all(v == "n/a" for v in vals) and hl is None:
            continue
        th = THESIS["worst_rmse_m"].get(letter)
        lines.append(
            f"| '{letter}' worst TP RMSE | ≤ 5 mm | {_mm(th) if th else '—'} | "
            + " | ".join(hcol(letter) + vals)
            + " |"
        )
    tip_vals = [
        _s(metrics[m].get("tip", {}).get("time_to_1cm_s")) for m in models if "tip" in metrics[m]
    ]
    if tip_vals and any(metrics[m].get("tip", {}).get("target_reachable") is False for m in models):
        lines.append(
            "| tip time to 1 cm of the reachable reference | — | — | "
            + " | ".join(
                hcol("")
                + [_s(metrics[m].get("tip", {}).get("time_to_1cm_of_tracked_s")) for m in models]
            )
            + " |"
        )
    if tip_vals or (hl is not None and "tip_time" in hl):
        lines.append(
            "| tip time to 1 cm | ≤ 0.5 s | ≈ 0.5 s | "
            + " | ".join(hcol("tip_time") + tip_vals)
            + " |"
        )
        lines.append(
            "| tip final error | — | — | "
            + " | ".join(
                hcol("tip_final")
                + [_mm(metrics[m].get("tip", {}).get("final_error_m")) for m in models]
            )
            + " |"
        )
    wf = [metrics[m].get("without_feedforward", {}) for m in models]
    if any(wf):
        for letter in ("C", "S", "U"):
            vals = [_mm(w.get("shape_control", {}).get(letter, {}).get("worst_rmse_m")) for w in wf]
            if not all(v == "n/a" for v in vals):
                lines.append(
                    f"| '{letter}' worst TP RMSE, plain MPC (no feedforward) | ≤ 5 mm | — | "
                    + " | ".join(hcol("") + vals)
                    + " |"
                )
        if any("tip" in w for w in wf):
            lines.append(
                "| tip time to 1 cm, plain MPC (no feedforward) | ≤ 0.5 s | — | "
                + " | ".join(hcol("") + [_s(w.get("tip", {}).get("time_to_1cm_s")) for w in wf])
                + " |"
            )
    grid = metrics.get("grid")
    if grid:
        for shape, g in grid.get("shapes", {}).items():
            lines.append(
                f"| grid {shape} steady RMSE | ≤ 1 % edge | < 3 % | {g.get('rmse_percent', float('nan')):.3g} % |"
            )
    if metrics.get("job", "arm") == "arm":
        missed = _missed_targets(metrics, models)
        lines += ["", "**Missed targets:** " + ("; ".join(missed) if missed else "none") + "."]
        if any(metrics[m].get("without_feedforward") for m in models):
            plain = _missed_plain_mpc_targets(metrics, models)
            lines += [
                "",
                "**Missed by the plain-MPC comparison (no feedforward):** "
                + ("; ".join(plain) if plain else "none")
                + ".",
            ]
        ff = metrics.get("closed_loop", {}).get("feedforward_tasks")
        if ff:
            lines += [
                "",
                f"Tasks {', '.join(ff)} track a feedforward (two-degree-of-freedom control): the shot "
                "inputs applied from rest (the tip: held; letters: ramped), their plant response recorded "
                "as the reference trajectory, the model's prediction error along it removed, the MPC "
                "correcting deviations from it. The feedforward alone already reaches a reachable "
                "reference on an undisturbed plant (the reference is its steady state), so these figures "
                "measure how well the loop keeps it there; the rows 'plain MPC (no feedforward)' are the "
                "same models on a reference ramp, where the model alone has to get there.",
            ]
    lines += [
        "",
        f"Wall time: {metrics.get('wall_s', float('nan')):.1f} s "
        f"(stages: {', '.join(f'{k} {v:.1f} s' for k, v in metrics.get('stage_s', {}).items())}).",
        "",
    ]
    refs = metrics.get("references", {})
    if refs:
        lines += [
            "## References by shooting",
            "",
            "| reference | residual RMS to target | max residual | reachable (tolerance) | "
            "RMS to the drawn curve, every node | largest input | evaluations |",
            "|---|---|---|---|---|---|---|",
        ]
        for name, r in refs.items():
            u = r.get("u")
            umax = f"{max(abs(v) for v in u):.2f}" if u else "—"
            nodes = (
                _mm(r["letter_rmse_nodes_m"]) if r.get("letter_rmse_nodes_m") is not None else "—"
            )
            lines.append(
                f"| {name} | {_mm(r.get('residual_rmse_m'))} | {_mm(r.get('max_residual_m'))} | "
                f"{'yes' if r.get('reachable') else '**no**'} ({_mm(r.get('tolerance_m'))}) | "
                f"{nodes} | {umax} | {r.get('n_evaluations')} |"
            )
        lines += [
            "",
            "A reference is the steady state under the best inputs found, so the controller "
            "tracks a reachable shape; the residual says how far that shape is from the drawn "
            "letter or surface. A reachable tip target is tracked as given; an unreachable one is "
            "reported with the closest distance any constant input in the box gets, and the "
            "closest steady state is tracked instead.",
            "",
        ]
    for m in models:
        lines += _model_section(m, metrics[m])
    timing = metrics.get("timing")
    if timing:
        lines += [
            "## Timing (thesis Table 2.3)",
            "",
            "| samples (0.01 s) | physics [s] | Koopman [s] | speed-up |",
            "|---|---|---|---|",
        ]
        for n, ph, ko in zip(timing["steps"], timing["physics_s"], timing["koopman_s"]):
            lines.append(f"| {n} | {ph:.3g} | {ko:.3g} | {ph / ko:.1f}× |")
        lines += [
            "",
            "One step here is one sample period (0.01 s, i.e. 100 internal rod steps of 1e-4 s) "
            "for both models; medians of repeats in this process.",
            "",
        ]
    if figures:
        lines += ["## Figures", ""]
        for name, path in figures.items():
            lines.append(f"- {name}: ![{name}]({path})")
        lines.append("")
    return "\n".join(lines)
