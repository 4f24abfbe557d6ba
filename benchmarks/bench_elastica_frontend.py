"""softkoop.elastica vs pyelastica 1.0.0: the same PyElastica script end to end.

Two groups of cases (``--only arm | examples | scaling``, all by default).

**arm**: arm n_e = 20 (thesis arm: L = 1, r = 0.05, rho = 1000, E = 1e7), clamped, 1 s at dt = 1e-4
(10 000 steps), a position/velocity/director callback every 100 steps. Each backend first runs
the script once (numba JIT, imports), then `--repeats` timed runs; the median is reported.
One JSON line per case on stdout: case, pyelastica_s, softkoop_s, ratio (= pyelastica/softkoop,
wall time), the same for process CPU time (cpu_ratio),
max position difference at the callback samples, machine.

**examples**: the long-rod scripts of elastica_example_scripts.py (catenary n_e = 500,
dynamic cantilever n_e = 200, Timoshenko beam n_e = 100), each driven by ``integrate`` and by
the script's own ``timestepper.step`` loop. After one warm-up run per backend, the repeats
alternate the backends (so both see the same machine load); the loop (integrate or the step
loop, with its callbacks) and the setup (construction to finalize) are timed apart. ``ratio``
is PyElastica's median loop time over softkoop's (wall), ``cpu_ratio`` the same in process CPU
time, ``total_ratio`` the same for setup + loop; the breakdown line divides PyElastica's loop
CPU time by the bare C++ ``advance`` of the compiled system.

**scaling**: the catenary's per-step cost against n_e (PyElastica's step loop, softkoop's bare
engine), the per-element cost in ns.

    PYTHONPATH=python python benchmarks/bench_elastica_frontend.py [--repeats 5] [--only examples]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import json
import os
import platform
import statistics
import time
import warnings
from collections import defaultdict

import numpy as np

import _record
import elastica_example_scripts as examples
from softkoop.elastica import MuscleTorquesWithVaryingBetaSplines as _SplineMuscles

# Steps per example run: long enough that the rods reach their bent/stretched states (the
# catenary's stretch sets the damper's cost), short enough for several repeats.
EXAMPLE_STEPS = {"catenary": 5000, "dynamic_cantilever": 3000, "timoshenko": 3000}
SCALING_N = (100, 200, 500, 1000)


def script(ea, case: str, final_time=1.0, n_steps=10_000, n_elem=20, engine_only=False):
    """The user's script; only `ea` changes between the two runs."""

    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping, ea.CallBacks):
        pass

    class Record(ea.CallBackBaseClass):
        def __init__(self, step_skip, store):
            super().__init__()
            self.every, self.store = step_skip, store

        def make_callback(self, system, time, current_step):
            if current_step % self.every == 0:
                self.store["time"].append(time)
                self.store["position"].append(system.position_collection.copy())
                self.store["velocity"].append(system.velocity_collection.copy())
                self.store["directors"].append(system.director_collection.copy())

    dt = final_time / n_steps
    sim = Sim()
    rod = ea.CosseratRod.straight_rod(
        n_elem,
        np.zeros(3),
        np.array([0.0, 0.0, 1.0]),
        np.array([1.0, 0.0, 0.0]),
        1.0,
        0.05,
        1000.0,
        youngs_modulus=1e7,
    )
    sim.append(rod)
    sim.constrain(rod).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    g = np.array([0.0, 0.0, -9.81])
    if case == "arm_user_python_forcing":

        class UserGravity(ea.NoForces):  # the slow path: Python code called every stage
            def apply_forces(self, system, time=0.0):
                system.external_forces += system.mass * g[:, None]

        sim.add_forcing_to(rod).using(UserGravity)
    else:
        sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=g)
    if case == "arm_user_python_forcing":
        sim.add_forcing_to(rod).using(
            ea.UniformTorques, torque=1.0, direction=np.array([0.0, 1.0, 0.0])
        )
    elif case == "arm_muscle_torques":
        sim.add_forcing_to(rod).using(
            ea.MuscleTorques,
            base_length=1.0,
            b_coeff=np.array([0.0, 10.0, 20.0, 10.0, 0.0]),
            period=1.0,
            wave_number=2 * np.pi,
            phase_shift=0.0,
            direction=np.array([0.0, 1.0, 0.0]),
            rest_lengths=rod.rest_lengths,
            ramp_up_time=0.2,
            with_spline=True,
        )
    else:  # the soft-arm control setup: two RL spline muscle forcings
        cls = getattr(ea, "MuscleTorquesWithVaryingBetaSplines", None) or type(
            "MuscleTorquesWithVaryingBetaSplines", (_SplineMuscles, ea.NoForces), {}
        )
        for direction, pts in (
            ("normal", [0.5, -0.2, 0.3, 0.8, -0.4]),
            ("binormal", [-0.3, 0.6, 0.1, -0.5, 0.2]),
        ):
            sim.add_forcing_to(rod).using(
                cls,
                base_length=1.0,
                number_of_control_points=5,
                points_func_array=pts,
                muscle_torque_scale=10.0,
                direction=direction,
                step_skip=100,
                max_rate_of_change_of_activation=np.inf,
            )
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, damping_constant=1.2732, time_step=dt)
    store = defaultdict(list)
    sim.collect_diagnostics(rod).using(Record, step_skip=100, store=store)
    sim.finalize()
    if engine_only:  # breakdown: the bare C++ loop of the compiled system, no callbacks
        c0 = time.process_time()
        sim._compiled.engine.advance(n_steps, dt, False)
        return time.process_time() - c0
    with contextlib.redirect_stdout(io.StringIO()):  # integrate prints the final time
        ea.integrate(ea.PositionVerlet(), sim, final_time, n_steps, progress_bar=False)
    return np.asarray(store["position"])


def timed(ea, case, repeats):
    """Median wall time and median process CPU time of `repeats` runs after a warm-up.

    The CPU time (time.process_time) excludes the time the process waits for a core, which
    makes it the more stable figure on a shared, oversubscribed machine; wall time is the
    headline figure."""
    script(ea, case)  # warm-up: numba JIT / first-call costs excluded
    wall, cpu, out = [], [], None
    for _ in range(repeats):
        c0, t0 = time.process_time(), time.perf_counter()
        out = script(ea, case)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu), out


def _median(runs, key):
    return statistics.median(t[key] for t in runs)


def _split_mode(mode):
    """Set softkoop's element split policy (softkoop.rod.set_element_split) unless None."""
    if mode is not None:
        importlib.import_module("softkoop.rod").set_element_split(mode)


def example_cases(ref, ours, repeats, machine, rod_isa, split_modes=()) -> None:
    """One JSON line per (example, loop) and one breakdown line per example. With split_modes
    (e.g. "off", "on", "auto": softkoop.rod.set_element_split), softkoop runs once per mode in
    every alternated round, and the line gives each mode's loop time and ratio."""
    variants = [("ours", None)] if not split_modes else [(f"ours_{m}", m) for m in split_modes]
    for example in examples.EXAMPLES:
        n_steps = EXAMPLE_STEPS[example]
        by_loop = {}
        for loop in examples.LOOPS:
            for ea in (ref, ours):  # warm-up: numba JIT / first-call costs excluded
                examples.run(ea, example, loop, 20)
            runs = {"ref": [], **{key: [] for key, _ in variants}}
            x = {}
            for _ in range(repeats):
                for key, ea, mode in (("ref", ref, None), *((k, ours, m) for k, m in variants)):
                    _split_mode(mode)
                    x[key], t = examples.run(ea, example, loop, n_steps)
                    runs[key].append(t)
            _split_mode("auto" if split_modes else None)
            med = {k: {f: _median(v, f) for f in v[0]} for k, v in runs.items()}
            first = variants[0][0]
            r, o = by_loop[loop] = med["ref"], med[first]
            x["ours"] = x[first]
            per_mode = {}
            for key, mode in variants[1:] if split_modes else ():
                per_mode[f"softkoop_{mode}_loop_s"] = round(med[key]["loop_s"], 5)
                per_mode[f"ratio_{mode}"] = round(r["loop_s"] / med[key]["loop_s"], 2)
                per_mode[f"cpu_ratio_{mode}"] = round(r["loop_cpu_s"] / med[key]["loop_cpu_s"], 2)
                per_mode[f"max_position_diff_m_{mode}_vs_{variants[0][1]}"] = float(
                    np.max(np.abs(x[key] - x[first]))
                )
            print(
                json.dumps(
                    {
                        "case": f"{example}_{loop}",
                        "n_elem": examples.N_ELEM[example],
                        "n_steps": n_steps,
                        "pyelastica_loop_s": round(r["loop_s"], 5),
                        "softkoop_loop_s": round(o["loop_s"], 5),
                        "pyelastica_us_per_step": round(r["loop_s"] / n_steps * 1e6, 3),
                        "softkoop_us_per_step": round(o["loop_s"] / n_steps * 1e6, 3),
                        "ratio": round(r["loop_s"] / o["loop_s"], 2),
                        "cpu_ratio": round(r["loop_cpu_s"] / o["loop_cpu_s"], 2),
                        "pyelastica_setup_s": round(r["setup_s"], 5),
                        "softkoop_setup_s": round(o["setup_s"], 5),
                        "total_ratio": round(
                            (r["setup_s"] + r["loop_s"]) / (o["setup_s"] + o["loop_s"]), 2
                        ),
                        "max_position_diff_m": float(np.max(np.abs(x["ref"] - x["ours"]))),
                        **({"element_split": variants[0][1], **per_mode} if split_modes else {}),
                        "repeats": repeats,
                        "machine": machine,
                        "rod_isa": rod_isa,
                        "load_average_1min": os.getloadavg()[0],
                    }
                ),
                flush=True,
            )
        engine_cpu = statistics.median(
            examples.run(ours, example, "integrate", n_steps, engine_only=True)[1]["loop_cpu_s"]
            for _ in range(repeats)
        )
        print(
            json.dumps(
                {
                    "case": f"{example}_breakdown",
                    "n_elem": examples.N_ELEM[example],
                    "engine_advance_cpu_s": round(engine_cpu, 5),
                    "engine_us_per_step_cpu": round(engine_cpu / n_steps * 1e6, 3),
                    "engine_ns_per_element_cpu": round(
                        engine_cpu / n_steps / examples.N_ELEM[example] * 1e9, 2
                    ),
                    "integrate_overhead_us_per_step_cpu": round(
                        (by_loop["integrate"][1]["loop_cpu_s"] - engine_cpu) / n_steps * 1e6, 3
                    ),
                    "step_loop_overhead_us_per_step_cpu": round(
                        (by_loop["step"][1]["loop_cpu_s"] - engine_cpu) / n_steps * 1e6, 3
                    ),
                    "ratio": round(by_loop["integrate"][0]["loop_cpu_s"] / engine_cpu, 2),
                    "ratio_of": "pyelastica integrate cpu / engine_advance_cpu",
                    "machine": machine,
                }
            ),
            flush=True,
        )


def scaling_cases(ref, ours, repeats, machine) -> None:
    """Per-step and per-element cost of the catenary against n_e, both engines."""
    n_default = examples.N_ELEM["catenary"]
    try:
        for n in SCALING_N:
            examples.N_ELEM["catenary"] = n
            n_steps = 2000
            examples.run(ref, "catenary", "step", 20)
            pe, sk = [], []
            for _ in range(repeats):
                pe.append(examples.run(ref, "catenary", "step", n_steps)[1]["loop_cpu_s"])
                sk.append(
                    examples.run(ours, "catenary", "integrate", n_steps, engine_only=True)[1][
                        "loop_cpu_s"
                    ]
                )
            pe_s, sk_s = statistics.median(pe), statistics.median(sk)
            print(
                json.dumps(
                    {
                        "case": f"catenary_scaling_n{n}",
                        "n_elem": n,
                        "n_steps": n_steps,
                        "pyelastica_us_per_step_cpu": round(pe_s / n_steps * 1e6, 3),
                        "engine_us_per_step_cpu": round(sk_s / n_steps * 1e6, 3),
                        "pyelastica_ns_per_element_cpu": round(pe_s / n_steps / n * 1e9, 1),
                        "engine_ns_per_element_cpu": round(sk_s / n_steps / n * 1e9, 2),
                        "ratio": round(pe_s / sk_s, 2),
                        "ratio_of": "pyelastica step-loop cpu / engine_advance_cpu",
                        "repeats": repeats,
                        "machine": machine,
                        "load_average_1min": os.getloadavg()[0],
                    }
                ),
                flush=True,
            )
    finally:
        examples.N_ELEM["catenary"] = n_default


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument(
        "--only", choices=("arm", "examples", "scaling"), default=None, help="one group of cases"
    )
    ap.add_argument(
        "--split",
        nargs="+",
        choices=("off", "on", "auto"),
        default=None,
        help="examples: run softkoop once per element split mode in every round (first: ratio)",
    )
    ap.add_argument("--record", action="store_true", help=_record.HELP)
    args = ap.parse_args()
    if args.record:
        _record.tee_json_lines(__file__)
    warnings.simplefilter("ignore")
    ref = importlib.import_module("elastica")
    ours = importlib.import_module("softkoop.elastica")
    machine = f"{platform.processor() or platform.machine()}, 2 cores shared"
    rod_isa = importlib.import_module("softkoop._core").isa("rod")  # the cap is read once
    if args.only in (None, "examples"):
        example_cases(ref, ours, args.repeats, machine, rod_isa, args.split or ())
    if args.only in (None, "scaling"):
        scaling_cases(ref, ours, args.repeats, machine)
    if args.only not in (None, "arm"):
        return
    for case in ("arm_muscle_torques", "arm_rl_spline_muscles", "arm_user_python_forcing"):
        t_ref, c_ref, x_ref = timed(ref, case, args.repeats)
        t_ours, c_ours, x_ours = timed(ours, case, args.repeats)
        print(
            json.dumps(
                {
                    "case": case,
                    "n_elem": 20,
                    "n_steps": 10_000,
                    "dt": 1e-4,
                    "callback_every": 100,
                    "pyelastica_s": round(t_ref, 5),
                    "softkoop_s": round(t_ours, 5),
                    "pyelastica_us_per_step": round(t_ref / 1e4 * 1e6, 3),
                    "softkoop_us_per_step": round(t_ours / 1e4 * 1e6, 3),
                    "ratio": round(t_ref / t_ours, 2),
                    "pyelastica_cpu_s": round(c_ref, 5),
                    "softkoop_cpu_s": round(c_ours, 5),
                    "cpu_ratio": round(c_ref / c_ours, 2),
                    "max_position_diff_m": float(np.max(np.abs(x_ref - x_ours))),
                    "repeats": args.repeats,
                    "machine": machine,
                    "rod_isa": rod_isa,
                    "load_average_1min": os.getloadavg()[0],
                }
            ),
            flush=True,
        )
        engine_cpu = statistics.median(
            script(ours, case, engine_only=True) for _ in range(args.repeats)
        )
        print(
            json.dumps(
                {
                    "case": f"{case}_breakdown",
                    "softkoop_cpu_s": round(c_ours, 5),
                    "engine_advance_cpu_s": round(engine_cpu, 5),
                    "engine_us_per_step_cpu": round(engine_cpu / 1e4 * 1e6, 3),
                    "frontend_overhead_cpu_s": round(c_ours - engine_cpu, 5),
                    "ratio": round(c_ref / engine_cpu, 2),
                    "ratio_of": "pyelastica_cpu / engine_advance_cpu",
                    "machine": machine,
                }
            ),
            flush=True,
        )


if __name__ == "__main__":
    main()
