"""softkoop.elastica vs pyelastica 1.0.0: the same PyElastica script end to end.

Arm n_e = 20 (thesis arm: L = 1, r = 0.05, rho = 1000, E = 1e7), clamped, 1 s at dt = 1e-4
(10 000 steps), a position/velocity/director callback every 100 steps. Each backend first runs
the script once (numba JIT, imports), then `--repeats` timed runs; the median is reported.
One JSON line per case on stdout: case, pyelastica_s, softkoop_s, ratio (= pyelastica/softkoop,
wall time), the same for process CPU time (cpu_ratio),
max position difference at the callback samples, machine.

    PYTHONPATH=python python benchmarks/bench_elastica_frontend.py [--repeats 5]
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

from softkoop.elastica import MuscleTorquesWithVaryingBetaSplines as _SplineMuscles
import _record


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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--record", action="store_true", help=_record.HELP)
    args = ap.parse_args()
    if args.record:
        _record.tee_json_lines(__file__)
    warnings.simplefilter("ignore")
    ref = importlib.import_module("elastica")
    ours = importlib.import_module("softkoop.elastica")
    machine = f"{platform.processor() or platform.machine()}, 2 cores shared"
    rod_isa = importlib.import_module("softkoop._core").isa("rod")  # the cap is read once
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
