"""The implicit stepper's speed targets, each against the explicit engine in the same process.

--case cantilever (default): the steel cantilever, 2 s simulated at dt = 4e-5 s against the
explicit engine at its largest stable dt (bench_implicit.explicit_dt), n_e = 20 and 80,
undamped, released from straight. One JSON line per n_e with the sorted times, wall_ratio_min
(shortest explicit / shortest implicit wall), cpu_ratio_min and cpu_ratio_median.

--case arm: the soft arm (every input held at u = 0.3, 0.2 s) against the explicit default at
dt = 1e-4 s: the midpoint at dt = 1e-3, 2e-3, 2.5e-3, 5e-3, 1e-2 s (its Jacobian reused
co-rotated, the default) and at 1e-3 s with the Jacobian reused as built; the Rosenbrock-W
integrator at dt = 1e-3 s with a matrix every 1, 3, 10, 30 steps and with the initial state's
matrix for the whole run (refresh 2^31 - 1). tip_err_m against bench_implicit's Richardson reference of the explicit engine.
Every run on a fresh system (and stepper) built outside the timing. One JSON line per
integrator setting with tip_err_m (null and the message under `diverged` if the run
diverged; its CPU times are then those up to the divergence), the sorted CPU times,
cpu_ratio_median (median explicit / median of the row) and cpu_ratio_min, the stepper's
counters.

Rounds alternate every run in one process, so that all see the same load; wall time
(time.perf_counter) and process CPU time (time.process_time) of every run; commit and machine
on every line. Run:
    PYTHONPATH=python python benchmarks/bench_implicit_target.py [--case arm] [--record]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import softkoop.rod as rod
from bench_implicit import META, RichardsonReference, explicit_dt
from softkoop import SimulationDiverged
from softkoop._core import rod as core

RESULTS = Path(__file__).resolve().parent / "results"
RECORD = {"cantilever": RESULTS / "implicit_target.jsonl", "arm": RESULTS / "implicit_arm.jsonl"}
FROZEN = 2**31 - 1  # rosenbrock_refresh that keeps the initial state's matrix for the run
ARM_REFRESH = (1, 3, 10, 30, FROZEN)
ARM_MIDPOINT_DT = (1e-3, 2e-3, 2.5e-3, 5e-3, 1e-2)


def core_run(model, U, stepper, make_stepper=None):
    """A timed-ready call: `core.simulate` of `model` under U on a system (and, for the
    Rosenbrock rows, a stepper) built now, outside the timing. Returns (run, system)."""
    sys = model.system()
    st = make_stepper(sys) if make_stepper else None
    args = (sys, U, model.steps_per_sample, model.dt, model.tracking_indices, False, False, False)

    def run():
        return core.simulate(*args, stepper, None, implicit_stepper=st)

    return run, sys


def arm(rounds):
    """The arm's lines (see the module docstring)."""
    sample = 0.01
    base = rod.soft_arm(sample_dt=sample)
    U = np.full((20, base.n_inputs), 0.3)  # 0.2 s
    reference = RichardsonReference(base, U, 1e-6, repeats=1)
    coarse = base.with_overrides(dt=1e-3)

    def rosenbrock(k):
        return lambda sys: core.ImplicitStepper(sys, integrator="rosenbrock", rosenbrock_refresh=k)

    def as_built(sys):  # the midpoint reusing its Jacobian as built, not co-rotated
        return core.ImplicitStepper(sys, corotated_jacobian=False)

    # keys: (integrator, dt, rosenbrock refresh, midpoint's co-rotated reuse)
    settings = {
        ("explicit", 1e-4, None, None): (base.with_overrides(dt=1e-4), "PositionVerlet", None),
        ("midpoint", 1e-3, None, False): (coarse, "implicit", as_built),
        **{
            ("midpoint", dt, None, True): (base.with_overrides(dt=dt), "implicit", None)
            for dt in ARM_MIDPOINT_DT
        },
        **{("rosenbrock", 1e-3, k, None): (coarse, "implicit", rosenbrock(k)) for k in ARM_REFRESH},
    }
    cpu = {key: [] for key in settings}
    wall = {key: [] for key in settings}
    last = {}
    for _ in range(rounds):
        for key, (model, stepper, make) in settings.items():
            run, sys = core_run(model, U, stepper, make)
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                out = run()
            except SimulationDiverged as e:  # a measured outcome of the setting: recorded
                out = {"diverged": str(e)}
            wall[key].append(time.perf_counter() - t0)
            cpu[key].append(time.process_time() - c0)
            last[key] = out
    mid = rounds // 2
    ref_key = ("explicit", 1e-4, None, None)
    cpu = {k: sorted(v) for k, v in cpu.items()}
    lines = []
    for key in settings:
        integrator, dt, refresh, corotated = key
        out = last[key]
        row = {
            "case": "arm",
            "n_elements": base.n_elements,
            "horizon_s": 0.2,
            "integrator": integrator,
            "dt": dt,
            **({"rosenbrock_refresh": refresh} if refresh else {}),
            **({"corotated_jacobian": corotated} if corotated is not None else {}),
            "frozen_matrix": refresh == FROZEN,
            "reference": reference.label,
            "tip_err_m": (
                None
                if "diverged" in out
                else float(np.linalg.norm(out["tracking"] - reference.tracking, axis=-1).max())
            ),
            **({"diverged": out["diverged"]} if "diverged" in out else {}),
            "cpu_s": cpu[key],
            "wall_s": sorted(wall[key]),
            "cpu_ratio_median": cpu[ref_key][mid] / cpu[key][mid],
            "cpu_ratio_min": cpu[ref_key][0] / cpu[key][0],
            **({"implicit_stats": out["implicit_stats"]} if out.get("implicit_stats") else {}),
            **META,
        }
        print(json.dumps(row), flush=True)
        lines.append(json.dumps(row))
    return lines


def cantilever(rounds):
    """The cantilever's lines (see the module docstring)."""
    U = np.zeros((2000, 0))  # 2 s at the preset's 1 ms samples
    lines = []
    for n_e in (20, 80):
        base = rod.cantilever(n_elements=n_e, sample_dt=1e-3)
        dt_x = explicit_dt(base, 1e-3)
        runs = {
            "explicit": base.with_overrides(dt=dt_x),
            "implicit": base.with_overrides(dt=4e-5, stepper="implicit"),
        }
        wall = {k: [] for k in runs}
        cpu = {k: [] for k in runs}
        for _ in range(rounds):
            for k, m in runs.items():
                t0, c0 = time.perf_counter(), time.process_time()
                m.simulate(U)
                wall[k].append(time.perf_counter() - t0)
                cpu[k].append(time.process_time() - c0)
        wall = {k: sorted(v) for k, v in wall.items()}
        cpu = {k: sorted(v) for k, v in cpu.items()}
        mid = rounds // 2
        row = {
            "case": "cantilever",
            "n_elements": n_e,
            "horizon_s": 2.0,
            "dt_explicit": dt_x,
            "dt_implicit": 4e-5,
            "wall_s": wall,
            "cpu_s": cpu,
            "wall_ratio_min": wall["explicit"][0] / wall["implicit"][0],
            "cpu_ratio_min": cpu["explicit"][0] / cpu["implicit"][0],
            "cpu_ratio_median": cpu["explicit"][mid] / cpu["implicit"][mid],
            **META,
        }
        print(json.dumps(row), flush=True)
        lines.append(json.dumps(row))
    return lines


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", choices=sorted(RECORD), default="cantilever")
    ap.add_argument("--record", action="store_true", help="append the lines to results/")
    ap.add_argument("--rounds", type=int, default=None, help="default: 3 (cantilever), 7 (arm)")
    args = ap.parse_args(argv)
    if args.case == "arm":
        lines = arm(args.rounds or 7)
    else:
        lines = cantilever(args.rounds or 3)
    if args.record:
        with open(RECORD[args.case], "a") as f:
            f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
