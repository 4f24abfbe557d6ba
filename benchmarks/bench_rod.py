"""Rod engine benchmark: per-step time of softkoop vs PyElastica 1.0.0, side by side.

Cases (identical configurations in both engines):
  arm_ne20 / arm_ne50 / arm_ne100 — the thesis arm: clamped, two spline muscle forcings with
      constant random inputs, damping_constant damper (dt 1e-4; 5e-5 for n_e = 100, where 1e-4
      exceeds the docs/theory/rod.md §9 estimate);
  cantilever — steel cantilever under gravity, dt 4e-7, undamped;
  batch_arm — 1000 arm trajectories × 3 s (30 000 steps each) with simulate_batch on all cores
      (reported against the 60 s target and against PyElastica's per-step time × steps);
  split_ne* (--split) — softkoop alone: one long rod's step on one thread against the same step
      split over two threads by element ranges (softkoop.rod.set_element_split), alternated.

Per-step figures are medians of repeated blocks (JIT/warm-up excluded), wall clock and CPU
time (process_time; the machine is shared, CPU time is less sensitive to load). One JSON line
per case on stdout. Usage: python benchmarks/bench_rod.py [--quick] [--no-batch] [--split N ...]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(
    0, os.path.join(os.path.dirname(__file__), "..", "tests")
)  # the tests' helpers package

import elastica as ea  # noqa: E402
from helpers.elastica_reference import Sim, SplineMuscleTorquesReference, positions, straight_rod  # noqa: E402

import softkoop.rod as rod  # noqa: E402
from _side_by_side import emit, min_median_max, per_step_figures, timed_pairs  # noqa: E402
import _record  # noqa: E402


# The per-step cost does not depend on the torque magnitude; the benchmark keeps the scale its
# earlier figures were measured at (40 N·m). At the calibrated preset (80) the constant |u| <= 1
# inputs curl the 100-element arm past a full turn and it diverges at dt = 5e-5 s after ~1.1 s.
BENCH_TORQUE_SCALE = 40.0


def arm_pair(n_e: int, dt: float, u: np.ndarray):
    """softkoop system and PyElastica simulator of the arm with constant inputs u (10,)."""
    model = rod.soft_arm(
        n_elements=n_e,
        dt=dt,
        sample_dt=dt * 100,
        allow_unstable_dt=False,
        torque_scale=BENCH_TORQUE_SCALE,
        muscle_profile="current",
    )
    sk = model.system()
    sk.set_inputs(u)
    cfg = model.config
    sim = Sim()
    r = straight_rod(
        n_e,
        np.zeros(3),
        np.array([0.0, 0.0, 1.0]),
        np.array([1.0, 0.0, 0.0]),
        1.0,
        0.05,
        1000.0,
        1e7,
        1e7 / 3,
    )
    sim.append(r)
    sim.constrain(r).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    sim.add_forcing_to(r).using(
        SplineMuscleTorquesReference, 1.0, 5, cfg["torque_scale"], 0, u[:5].copy()
    )
    sim.add_forcing_to(r).using(
        SplineMuscleTorquesReference, 1.0, 5, cfg["torque_scale"], 1, u[5:].copy()
    )
    sim.dampen(r).using(
        ea.AnalyticalLinearDamper, damping_constant=cfg["damping_constant"], time_step=dt
    )
    sim.finalize()
    return sk, sim, r


def cantilever_pair(n_e: int = 20, dt: float = 4e-7):
    model = rod.cantilever(n_elements=n_e, dt=dt, sample_dt=dt * 2500)
    sk = model.system()
    sim = Sim()
    r = straight_rod(
        n_e,
        np.zeros(3),
        np.array([1.0, 0.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        0.4,
        0.0012,
        8000.0,
        207e9,
        207e9 / 3,
    )
    sim.append(r)
    sim.constrain(r).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    sim.add_forcing_to(r).using(ea.GravityForces, acc_gravity=np.array([0.0, 0.0, -9.81]))
    sim.finalize()
    return sk, sim, r


def per_step_case(name, sk, sim, ref, dt, steps_ref, steps_sk, repeats):
    stepper = ea.PositionVerlet()
    state = {"t": np.float64(0.0)}

    def ref_block():
        t = state["t"]
        for _ in range(steps_ref):
            t = stepper.step(sim, t, dt)
        state["t"] = t

    def sk_block():
        sk.step(dt, steps_sk)

    ref_block()  # JIT warm-up
    sk_block()
    (ref_wall, ref_cpu), (sk_wall, sk_cpu), pairs = timed_pairs(ref_block, sk_block, repeats)
    # agreement check on the same number of steps from the same state is done in the tests;
    # here only report that both stayed finite
    finite = bool(np.all(np.isfinite(positions(ref)))) and bool(np.all(np.isfinite(sk.position(0))))
    out = {
        "case": name,
        **per_step_figures((ref_wall, ref_cpu), (sk_wall, sk_cpu), steps_ref, steps_sk, "us"),
        # each adjacent (PyElastica block, softkoop block) pair's per-step ratio: min, median, max
        "pair_ratio_min_median_max": min_median_max(pairs, steps_sk / steps_ref),
        "repeats": repeats,
        "finite": finite,
    }
    return emit(out)


def batch_case(n_traj: int, seconds: float, ref_us_per_step: float | None):
    model = rod.soft_arm(torque_scale=BENCH_TORQUE_SCALE)
    T = int(round(seconds / model.sample_dt))
    rng = np.random.default_rng(0)
    U = rng.uniform(-1, 1, (n_traj, T, model.n_inputs))
    w0, c0 = time.perf_counter(), time.process_time()
    res = rod.simulate_batch(model, U, progress=False)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    steps = n_traj * T * model.steps_per_sample
    out = {
        "case": f"batch_arm_{n_traj}x{seconds:g}s",
        "wall_s": wall,
        "target_s": 60.0 * n_traj / 1000 * seconds / 3.0,
        "steps": steps,
        "softkoop_us_per_step_effective": 1e6 * wall / steps,
        "cpu_s_all_threads": cpu,
        "projected_wall_s_on_idle_cores": cpu / (os.cpu_count() or 1),
        "threads": os.cpu_count(),
        "finite": bool(np.all(np.isfinite(res.y))),
    }
    if ref_us_per_step:
        out["pyelastica_serial_estimate_s"] = ref_us_per_step * 1e-6 * steps
        out["ratio"] = out["pyelastica_serial_estimate_s"] / wall
    return emit(out)


def split_case(n_e: int, repeats: int, steps_elements: int = 4_000_000):
    """Per-step time of the arm with n_e elements (softkoop only) stepped on one thread and
    split over two (element ranges), in alternated blocks of about steps_elements element-steps;
    the states after both are compared exactly (the split is bit-identical)."""
    u = np.random.default_rng(1).uniform(-1, 1, 10)
    # the torque per element scaled by 20 / n_e: the total muscle torque of the 20-element arm
    # (a bent arm that stays clear of a full curl over the run)
    kw = dict(n_elements=n_e, torque_scale=BENCH_TORQUE_SCALE * 20 / n_e, muscle_profile="current")
    dt = 0.5 * rod.soft_arm(dt=1e-6, sample_dt=1e-4, **kw).stable_dt()  # half the §9 estimate
    model = rod.soft_arm(dt=dt, sample_dt=dt * 100, allow_unstable_dt=False, **kw)
    serial, split, serial2, tuned = (model.system() for _ in range(4))
    for system in (serial, split, serial2, tuned):
        system.set_inputs(u)
    steps = max(200, steps_elements // n_e)
    saved = rod.element_split(), rod.element_split_min_elements()

    def run(system, mode):
        def block():
            rod.set_element_split(mode)
            system.step(dt, steps)
        return block

    try:
        run(serial, "off")()
        run(split, "on")()
        before = rod.element_split_stats()
        (off_wall, off_cpu), (on_wall, on_cpu), pairs = timed_pairs(
            run(serial, "off"), run(split, "on"), repeats
        )
        after = rod.element_split_stats()
        # "auto" (not the default, "off"): a measured choice per rod size, from a bound of 32 here
        rod.set_element_split("auto", 32)
        run(serial2, "off")()
        run(tuned, "auto")()
        (off2_wall, _), (auto_wall, auto_cpu), auto_pairs = timed_pairs(
            run(serial2, "off"), run(tuned, "auto"), repeats
        )
        # the fastest of many short alternated blocks: the time of a stretch during which both
        # threads had a core (the shared machine's other load absent), serial vs "on"
        short = max(20, steps // 100)
        best = {"off": float("inf"), "on": float("inf")}
        for _ in range(20 * repeats):
            for system, mode in ((serial, "off"), (split, "on")):
                rod.set_element_split(mode)
                w0 = time.perf_counter()
                system.step(dt, short)
                best[mode] = min(best[mode], time.perf_counter() - w0)
    finally:
        rod.set_element_split(*saved)
    identical = bool(
        np.array_equal(serial.position(0), split.position(0))
        and np.array_equal(serial2.position(0), tuned.position(0))
    )
    out = {
        "case": f"split_ne{n_e}",
        "n_elements": n_e,
        "dt": dt,
        "steps_per_block": steps,
        "serial_us_per_step": 1e6 * off_wall / steps,
        "split_us_per_step": 1e6 * on_wall / steps,
        "serial_ns_per_element_step": 1e9 * off_wall / steps / n_e,
        "split_ns_per_element_step": 1e9 * on_wall / steps / n_e,
        "speedup": off_wall / on_wall,
        # of the split blocks' chunks (element ranges of a pass), the share the worker ran
        "worker_chunk_share": (after["worker_chunks"] - before["worker_chunks"])
        / max(1, after["chunks"] - before["chunks"]),
        "pair_speedup_min_median_max": min_median_max(pairs),
        "serial_cpu_us_per_step": 1e6 * off_cpu / steps,
        "split_cpu_us_per_step": 1e6 * on_cpu / steps,
        "auto_us_per_step": 1e6 * auto_wall / steps,
        "auto_speedup": off2_wall / auto_wall,
        "auto_pair_speedup_min_median_max": min_median_max(auto_pairs),
        "auto_cpu_us_per_step": 1e6 * auto_cpu / steps,
        "short_block_steps": short,
        "fastest_short_block_serial_us_per_step": 1e6 * best["off"] / short,
        "fastest_short_block_split_us_per_step": 1e6 * best["on"] / short,
        "fastest_short_block_speedup": best["off"] / best["on"],
        "identical": identical,
        "repeats": repeats,
    }
    return emit(out)


def convergence_case(n_elements_list=(10, 20, 40, 80)):
    """Steel cantilever vs beam theory under mesh refinement (static sag and f1)."""
    rows = []
    for n_e in n_elements_list:
        c = rod.cantilever(n_elements=n_e)
        dt = min(4e-7, 0.95 * c.stable_dt())
        damped = c.with_overrides(
            dt=dt, sample_dt=dt * round(1e-3 / dt), damping="uniform", damping_constant=140.0
        )
        sag = -damped.simulate(np.zeros((150, 0))).tracking[-1, -1, 2]
        free = c.with_overrides(dt=dt, sample_dt=dt * round(1e-4 / dt))
        res = free.simulate(np.zeros((2000, 0)))
        z = res.tracking[:, -1, 2]
        zc = z - 0.5 * (z.max() + z.min())
        i = np.where((zc[:-1] < 0) & (zc[1:] >= 0))[0]
        tc = res.t[i] - zc[i] * (res.t[i + 1] - res.t[i]) / (zc[i + 1] - zc[i])
        f1 = 1.0 / np.mean(np.diff(tc))
        row = {
            "case": f"cantilever_convergence_ne{n_e}",
            "n_elements": n_e,
            "dt": dt,
            "sag_mm": 1e3 * sag,
            "sag_over_beam": sag / 3.370e-3,
            "f1_hz": f1,
            "f1_over_beam": f1 / 10.67,
        }
        if rows:
            prev = rows[-1]
            row["richardson_sag_over_beam"] = (2 * row["sag_mm"] - prev["sag_mm"]) / 3.370
            row["richardson_f1_over_beam"] = (2 * f1 - prev["f1_hz"]) / 10.67
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="fewer repeats and a 100-trajectory batch")
    ap.add_argument("--no-batch", action="store_true")
    ap.add_argument(
        "--batch-only", type=int, default=0, help="only the batch case with this many trajectories"
    )
    ap.add_argument(
        "--convergence", action="store_true", help="only the cantilever mesh-refinement table"
    )
    ap.add_argument(
        "--n-elements",
        type=int,
        nargs="+",
        default=[10, 20, 40, 80, 160, 320],
        help="meshes of the refinement table (--convergence); each doubles the previous for Richardson",
    )
    ap.add_argument(
        "--split",
        type=int,
        nargs="*",
        default=None,
        help="only the one-rod-over-two-threads cases at these n_e (default 100 200 500 1000)",
    )
    ap.add_argument("--record", action="store_true", help=_record.HELP)
    args = ap.parse_args(argv)
    if args.record:
        _record.tee_json_lines(__file__)
    if args.split is not None:
        for n_e in args.split or [100, 200, 500, 1000]:
            split_case(n_e, 5 if args.quick else 15)
        return
    if args.convergence:
        convergence_case(args.n_elements)
        return
    if args.batch_only:
        batch_case(args.batch_only, 3.0, None)
        return
    repeats = 5 if args.quick else 15
    u = np.random.default_rng(1).uniform(-1, 1, 10)
    results = {}
    for n_e, dt in ((20, 1e-4), (50, 1e-4), (100, 5e-5)):
        sk, sim, r = arm_pair(n_e, dt, u)
        results[n_e] = per_step_case(f"arm_ne{n_e}", sk, sim, r, dt, 300, 20000, repeats)
    sk, sim, r = cantilever_pair()
    per_step_case("cantilever_ne20", sk, sim, r, 4e-7, 300, 20000, repeats)
    if not args.no_batch:
        n = 100 if args.quick else 1000
        batch_case(n, 3.0, results[20]["pyelastica_us_per_step"])


if __name__ == "__main__":
    main()
