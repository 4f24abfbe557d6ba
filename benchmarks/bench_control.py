"""Robustness suite of the model-only controller on the physics plant (the arm, or the 4x4 grid).

A thin CLI over :func:`softkoop.tasks.robustness.run_suite` (the suite's code, shared with the
main job): the controller sees only the reference (shot on the physics: reference generation),
the measured outputs (noisy in the ``noise`` scenario) and its own inputs; its model is an EDMD
model of task-agnostic open-loop data; the controller is :class:`softkoop.OffsetFreeMPC` (on the
grid by default on a POD model of the moving outputs, the ``pod_modes`` option).

Tasks: the arm's tip set point, letters C, S, U (``--system arm``); the grid's fold, bowl and
Franke (``--system grid``). Scenarios (all ``--duration`` s, the step at ``--step-s``): nominal,
input_bias (+0.05 on every input), tip_load (the arm: 2 N in −x at the tip; the grid: 0.5 N in
+y at the middle node of the top edge), noise (σ = 1 mm on every output), mismatch (E +20 %,
damping ×1.5).

One JSON line per run (task, scenario, seed, worst_rmse_m, time_to_1cm_s, recovery_s,
ctrl_ms_median, ctrl_ms_max, qp_failures, controller, commit, machine) is appended to
``--out``; ``--page`` regenerates the median/worst tables over seeds. ``--quick``: seeds 0–1,
the tip (arm) or every grid task. ``--muscle-profile`` sets the arm's ``muscle_profile`` for
the plant that makes the data and references and the plant of every run; a profile other than
the preset's labels the lines' controller ``<controller>@<profile>_profile`` (their own table
rows) and records ``plant_overrides``.

    PYTHONPATH=python python3 benchmarks/bench_control.py --quick
    PYTHONPATH=python python3 benchmarks/bench_control.py --system grid --seeds 0 1 \
        --scenarios nominal tip_load
    PYTHONPATH=python python3 benchmarks/bench_control.py --seeds 0 1 --tasks C S U \
        --scenarios nominal input_bias --controllers kinematic_sensor_noise --muscle-profile current
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
from pathlib import Path

from softkoop.tasks.robustness import SuiteConfig, run_suite
from softkoop.tasks.robustness_models import CONTROLLERS, IdentificationSettings
from softkoop.tasks.robustness_scenarios import ARM_TASKS, GRID_TASKS, SCENARIOS
from softkoop.tasks.robustness_table import latest_lines, write_page

HERE = Path(__file__).resolve().parent


def machine() -> str:
    try:
        load = os.getloadavg()[0]
    except OSError:
        load = float("nan")
    return f"{platform.machine()} {os.cpu_count()} cores, load {load:.1f}"


def plant_overrides(system: str, muscle_profile: str | None) -> tuple[dict, str]:
    """The plant's config overrides of the flags and the controller label suffix of their lines
    ("" when the plant is the suite's own)."""
    if muscle_profile is None:
        return {}, ""
    if system != "arm":
        raise SystemExit("--muscle-profile: only the arm has muscles; drop it with --system grid")
    import softkoop.rod as rod

    if muscle_profile == rod.soft_arm().config["muscle_profile"]:
        return {"muscle_profile": muscle_profile}, ""
    return {"muscle_profile": muscle_profile}, f"@{muscle_profile}_profile"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="seeds 0-1, the tip only (arm)")
    ap.add_argument("--system", choices=["arm", "grid"], default="arm")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    ap.add_argument("--tasks", nargs="+", default=None, choices=ARM_TASKS + GRID_TASKS)
    ap.add_argument("--scenarios", nargs="+", default=list(SCENARIOS), choices=SCENARIOS)
    ap.add_argument(
        "--controllers",
        nargs="+",
        default=None,
        choices=CONTROLLERS,
        help="default: model_only on the arm, pod_modes on the grid",
    )
    ap.add_argument("--duration", type=float, default=4.0, help="run length [s] (>= 4 s)")
    ap.add_argument("--step-s", type=float, default=2.0, help="time of the scenario's step [s]")
    ap.add_argument("--n-train", type=int, default=None, help="identification runs")
    ap.add_argument(
        "--w-d", type=float, default=1e-4, help="disturbance random-walk variance (scaled²)"
    )
    ap.add_argument(
        "--muscle-profile",
        choices=["material", "current"],
        default=None,
        help="the arm's muscle_profile (data, references and plant; default: the preset's)",
    )
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=HERE / "results" / "control.jsonl")
    ap.add_argument("--page", type=Path, default=HERE / "results" / "control.md")
    args = ap.parse_args(argv)
    if args.quick:
        args.seeds = [0, 1]
        if args.system == "arm":
            args.tasks = ["tip"]
    from _record import commit as git_commit  # benchmarks/ is the script's directory

    overrides, label = plant_overrides(args.system, args.muscle_profile)
    stamp = {"commit": git_commit(), "machine": machine()}
    if overrides:
        stamp["plant_overrides"] = overrides

    def labelled(r: dict) -> dict:
        if label and not r["controller"].endswith(label):
            r["controller"] += label
        return r

    cfg = SuiteConfig(
        system=args.system,
        tasks=tuple(args.tasks or ()),
        scenarios=tuple(args.scenarios),
        seeds=tuple(args.seeds),
        controllers=tuple(
            args.controllers or (["pod_modes"] if args.system == "grid" else ["model_only"])
        ),
        duration_s=args.duration,
        step_s=args.step_s,
        identification=IdentificationSettings.for_system(
            args.system, n_train=args.n_train, w_d=args.w_d
        ),
        threads=args.threads,
        plant_overrides=overrides,
    )
    new_lines = run_suite(
        cfg,
        stamp=stamp,
        on_line=lambda r: print(json.dumps(labelled(r)), flush=True),
        log=lambda s: print(s, file=sys.stderr),
    )
    new_lines = [labelled(r) for r in new_lines]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with open(args.out, "a") as fh:
        for r in new_lines:
            fh.write(json.dumps(r) + "\n")
    all_lines = [json.loads(s) for s in args.out.read_text().splitlines() if s.strip()]
    write_page(latest_lines(all_lines), args.page)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
