"""Convergence study of the implicit midpoint stepper against the explicit PositionVerlet engine.

Cases (docs/implicit.md):
  cantilever  the steel cantilever preset (L = 0.4 m, r = 1.2 mm, E = 207 GPa), n_e = 20 and 80.
              Static sag: released from straight with a critical uniform damper (140 1/s) and
              settled for 0.15 s; sag_rel_err against the explicit engine at its largest stable
              dt (the converged explicit value, same n_e). First frequency: undamped, from the
              tip's zero crossings over the horizon (2 s, --quick 0.2 s); f1_rel_err against the
              explicit engine's. wall_s is the time of the undamped run.
  arm         the soft-arm preset with every input held at u = 0.3 (its default damper), 0.2 s;
              tip_err_m = largest tracking-point distance over all samples to the reference:
              Richardson's extrapolation of the explicit engine at dt = 1e-6 s and 2e-6 s (it is
              first order in dt; reference_dt_err_m is the dt = 1e-6 run's distance to it).
  helix       a stress-free steel helix (r = 0.5 mm, 50 elements, 5 turns of radius 1 cm, pitch
              5 mm) clamped at its top and hanging under gravity, with a uniform damper (20 1/s);
              0.05 s; tip_err_m against the explicit engine at 0.9x its stability estimate.
  grid        the 4x4 grid preset (40 rods of 10 elements, FixedJoints at the junctions, its
              default damper) under random piecewise-constant inputs (held 0.05 s), 0.2 s;
              tip_err_m = largest tracking-point distance over all samples to Richardson's
              extrapolation of the explicit engine at dt = 1e-6 s and 2e-6 s.

Integrators: explicit (PositionVerlet), implicit (the implicit midpoint rule, Newton) and, for
the cantilever and the arm, rosenbrock (the implicit stepper's Rosenbrock-W integrator ROS2 with
a matrix every ROSENBROCK_REFRESH steps; rosenbrock_refresh in its counters).

One JSON line per (case, integrator, dt) on stdout, with keys case, integrator, n_elements, dt,
sag_rel_err / f1_rel_err (cantilever), tip_err_m (arm, helix), wall_s (the shortest of up to 3
runs, fewer for runs longer than 1 s; the cantilever's always 3), wall_ratio = the explicit
engine's wall time at its largest stable dt divided by this row's (same run, same horizon),
cpu_s and cpu_ratio the same for the process CPU time (cantilever, arm, grid),
the implicit stepper's counters, commit and machine. Run:
    PYTHONPATH=python python benchmarks/bench_implicit.py [--quick] [--record | --out FILE]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import softkoop.rod as rod
from _record import commit  # the benchmarks' common commit stamp
from bench_mpc import machine  # the benchmarks' common machine description
from softkoop._core import rod as core

META = {"commit": commit(), "machine": machine()}
RECORD = Path(__file__).resolve().parent / "results" / "implicit.jsonl"
ROSENBROCK_REFRESH = 10  # steps per matrix of the Rosenbrock-W rows


def emit(rows: list, out, **kw):
    row = {**kw, **META}
    rows.append(row)
    line = json.dumps(row)
    print(line, flush=True)
    if out is not None:
        out.write(line + "\n")
        out.flush()


class Timing(float):
    """The shortest wall time [s] of some identical calls (the float's value), and as `cpu_s`
    the shortest process CPU time (`time.process_time`) of the same calls [s]: on a shared
    machine CPU time is less disturbed by other jobs than wall time."""

    def __new__(cls, wall_s, cpu_s):
        obj = super().__new__(cls, wall_s)
        obj.cpu_s = cpu_s
        return obj


def timed(run, budget_s=1.0, repeats=3):
    """The result of `run()` and the Timing of up to `repeats` identical calls (fewer once
    they have taken `budget_s`): on a shared machine the minimum is the least disturbed."""
    best, best_cpu, spent = float("inf"), float("inf"), 0.0
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        res = run()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        best, best_cpu, spent = min(best, wall), min(best_cpu, cpu), spent + wall
        if spent > budget_s:
            break
    return res, Timing(best, best_cpu)


def cpu_fields(timing, timing_ref):
    """cpu_s and cpu_ratio (the explicit reference's CPU time / this row's) of two Timings."""
    return {"cpu_s": timing.cpu_s, "cpu_ratio": timing_ref.cpu_s / timing.cpu_s}


def timed_model(model, U, **kw):
    """`timed` of `model.simulate(U)`."""
    return timed(lambda: model.simulate(U), **kw)


class _Run:
    """The tracking and counters of one core-level run (as SimResult's)."""

    def __init__(self, out):
        self.tracking, self.implicit_stats = out["tracking"], out.get("implicit_stats")
        self.t = out["t"]


def timed_rosenbrock(model, U, refresh=ROSENBROCK_REFRESH, **kw):
    """`timed` of `model` under U with the implicit stepper's Rosenbrock-W integrator (each
    call on a fresh system and stepper, built outside the timing)."""

    def run(sys, st):
        return _Run(
            core.simulate(
                sys,
                U,
                model.steps_per_sample,
                model.dt,
                model.tracking_indices,
                False,
                False,
                False,
                "implicit",
                None,
                implicit_stepper=st,
            )
        )

    systems = []

    def fresh():
        sys = model.system()
        systems.append(sys)  # kept alive while its stepper runs
        return sys, core.ImplicitStepper(sys, integrator="rosenbrock", rosenbrock_refresh=refresh)

    pending = [fresh() for _ in range(kw.get("repeats", 3))]
    return timed(lambda: run(*pending.pop()), **kw)


def explicit_dt(model, sample_dt):
    """The largest stable explicit dt that divides the sample interval (0.95 of the estimate)."""
    dt = 0.95 * model.stable_dt()
    n = int(np.ceil(sample_dt / dt))
    return sample_dt / n


def first_frequency(res):
    z = res.tracking[:, -1, 2]
    zc = z - 0.5 * (z.max() + z.min())
    i = np.where((zc[:-1] < 0) & (zc[1:] >= 0))[0]
    tc = res.t[i] - zc[i] * (res.t[i + 1] - res.t[i]) / (zc[i + 1] - zc[i])
    return 1.0 / np.mean(np.diff(tc))


def cantilever_case(n_e, horizon, implicit_dts, rows, out, rosenbrock_dts=()):
    sample = 1e-3
    base = rod.cantilever(n_elements=n_e, sample_dt=sample)
    dt_x = explicit_dt(base, sample)
    U_f, U_s = np.zeros((int(round(horizon / sample)), 0)), np.zeros((150, 0))

    def run(integrator, dt):
        # every run timed 3 times, however long, so that the explicit reference is no single run
        m = base.with_overrides(dt=dt, stepper=integrator)
        res_f, wall = timed_model(m, U_f, budget_s=float("inf"))
        res_s, _ = timed_model(m.with_overrides(damping="uniform", damping_constant=140.0), U_s)
        return first_frequency(res_f), -res_s.tracking[-1, -1, 2], wall, res_f.implicit_stats

    f_ref, sag_ref, wall_ref, _ = run("PositionVerlet", dt_x)
    runs = [("explicit", dt_x, (f_ref, sag_ref, wall_ref, None))]
    runs += [("implicit", dt, run("implicit", dt)) for dt in implicit_dts]
    for dt in rosenbrock_dts:
        m = base.with_overrides(dt=dt)
        res_f, wall = timed_rosenbrock(m, U_f)
        res_s, _ = timed_rosenbrock(
            m.with_overrides(damping="uniform", damping_constant=140.0), U_s
        )
        stats = dict(res_f.implicit_stats, rosenbrock_refresh=ROSENBROCK_REFRESH)
        runs.append(
            ("rosenbrock", dt, (first_frequency(res_f), -res_s.tracking[-1, -1, 2], wall, stats))
        )
    for integrator, dt, (f1, sag, wall, stats) in runs:
        emit(
            rows,
            out,
            case="cantilever",
            integrator=integrator,
            n_elements=n_e,
            dt=dt,
            horizon_s=horizon,
            sag_m=sag,
            f1_hz=f1,
            sag_rel_err=abs(sag - sag_ref) / sag_ref,
            f1_rel_err=abs(f1 - f_ref) / f_ref,
            wall_s=wall,
            wall_ratio=wall_ref / wall,
            **cpu_fields(wall, wall_ref),
            **({"implicit_stats": stats} if stats else {}),
        )


class RichardsonReference:
    """The converged tracking of `model` under U: the explicit engine with a damper is first
    order in dt, so Richardson's extrapolation of the runs at ref_dt and 2·ref_dt removes the
    leading error term. `gap` is the ref_dt run's distance to it [m]."""

    def __init__(self, model, U, ref_dt, repeats=3):
        fine, self.wall = timed_model(model.with_overrides(dt=ref_dt), U, repeats=repeats)
        coarse, _ = timed_model(model.with_overrides(dt=2 * ref_dt), U, repeats=repeats)
        self.tracking = 2 * fine.tracking - coarse.tracking
        self.gap = self.err(fine)
        self.label = (
            f"Richardson of explicit dt={ref_dt:g}, {2 * ref_dt:g} (wall {self.wall:.3g} s)"
        )

    def err(self, res):
        """Largest tracking-point distance to the reference over all samples [m]."""
        return float(np.linalg.norm(res.tracking - self.tracking, axis=-1).max())


def emit_tracking_rows(rows, out, results, wall_ref, reference, case, n_elements, **extra):
    """One line per (integrator, dt, tip_err_m, wall_s, implicit_stats) of `results`."""
    for integrator, dt, e, wall, stats in results:
        emit(
            rows,
            out,
            case=case,
            integrator=integrator,
            n_elements=n_elements,
            dt=dt,
            **extra,
            reference=reference.label,
            reference_dt_err_m=reference.gap,
            tip_err_m=e,
            wall_s=wall,
            wall_ratio=wall_ref / wall,
            **cpu_fields(wall, wall_ref),
            **({"implicit_stats": stats} if stats else {}),
        )


def tracking_runs(model, U, explicit_dts, implicit_dts, reference, rosenbrock_dts=()):
    """(integrator, dt, tip_err_m, wall_s, implicit_stats) of `model` under U at each dt."""
    results = []
    for dt in explicit_dts:
        res, wall = timed_model(model.with_overrides(dt=dt), U)
        results.append(("explicit", dt, reference.err(res), wall, None))
    for dt in implicit_dts:
        res, wall = timed_model(model.with_overrides(dt=dt, stepper="implicit"), U)
        results.append(("implicit", dt, reference.err(res), wall, res.implicit_stats))
    for dt in rosenbrock_dts:
        res, wall = timed_rosenbrock(model.with_overrides(dt=dt), U)
        stats = dict(res.implicit_stats, rosenbrock_refresh=ROSENBROCK_REFRESH)
        results.append(("rosenbrock", dt, reference.err(res), wall, stats))
    return results


def arm_case(horizon, explicit_dts, implicit_dts, rows, out, ref_dt=1e-6, rosenbrock_dts=()):
    sample = 0.01
    base = rod.soft_arm(sample_dt=sample)
    U = np.full((int(round(horizon / sample)), base.n_inputs), 0.3)
    reference = RichardsonReference(base, U, ref_dt)
    results = tracking_runs(base, U, explicit_dts, implicit_dts, reference, rosenbrock_dts)
    wall_ref = next(
        w for (i, dt, _, w, _) in results if i == "explicit" and dt == max(explicit_dts)
    )
    emit_tracking_rows(
        rows,
        out,
        results,
        wall_ref,
        reference,
        case="arm",
        n_elements=base.n_elements,
        horizon_s=horizon,
    )


def helix_system(n_e=50, turns=5, R=0.01, pitch=0.005, r=0.5e-3, gamma=20.0, dt=1e-4):
    """A stress-free helix of steel wire hanging from its clamped top end."""
    s = np.linspace(0.0, 1.0, n_e + 1)
    phi = 2 * np.pi * turns * s
    pos = np.stack([R * np.cos(phi), R * np.sin(phi), -pitch * turns * s], axis=1)
    t = np.diff(pos, axis=0)
    t /= np.linalg.norm(t, axis=1, keepdims=True)
    mid = 0.5 * (phi[1:] + phi[:-1])
    d1 = np.stack([np.cos(mid), np.sin(mid), np.zeros(n_e)], axis=1)  # radial, ⟂ tangent
    d1 -= (d1 * t).sum(1, keepdims=True) * t
    d1 /= np.linalg.norm(d1, axis=1, keepdims=True)
    d2 = np.cross(t, d1)
    Q = np.stack([d1, d2, t], axis=1)

    def build(rest_kappa=None):
        sys = core.RodSystem()
        sys.add_rod(
            pos,
            Q,
            r,
            8000.0,
            youngs_modulus=207e9,
            shear_modulus=207e9 / 3,
            rest_kappa=rest_kappa,
            name="helix",
        )
        return sys

    kappa = build().rod_data(0)["kappa"]  # the initial curvature becomes the rest curvature
    sys = build(kappa)
    sys.add_one_end_fixed(0)
    sys.add_gravity(0, np.array([0.0, 0.0, -9.81]))
    sys.add_damper(0, "uniform", dt, gamma)
    sys.finalize()
    return sys


def helix_case(horizon, implicit_dts, rows, out, sample=1e-3):
    T = int(round(horizon / sample))
    tracking = np.array([[0, -1]])

    def run(stepper, dt):
        sys = helix_system(dt=dt)  # built outside the timing; simulate advances it: one run
        steps = int(round(sample / dt))
        U = np.zeros((T, 0))
        return timed(lambda: core.simulate(sys, U, steps, dt, tracking, stepper=stepper), repeats=1)

    est = helix_system().stable_dt()
    n = int(np.ceil(sample / (0.9 * est)))
    dt_x = sample / n
    ref, wall_ref = run("PositionVerlet", dt_x)
    runs = [("explicit", dt_x, ref, wall_ref)]
    runs += [("implicit", dt, *run("implicit", dt)) for dt in implicit_dts]
    for integrator, dt, res, wall in runs:
        emit(
            rows,
            out,
            case="helix",
            integrator=integrator,
            n_elements=50,
            dt=dt,
            horizon_s=horizon,
            tip_err_m=float(np.linalg.norm(res["tracking"] - ref["tracking"], axis=-1).max()),
            tip_drop_m=float(-res["tracking"][-1, 0, 2] + res["tracking"][0, 0, 2]),
            wall_s=wall,
            wall_ratio=wall_ref / wall,
            **({"implicit_stats": res["implicit_stats"]} if integrator == "implicit" else {}),
        )


def grid_case(horizon, implicit_dts, rows, out, m=4, ref_dt=1e-6, hold=0.05):
    sample = 0.01
    base = rod.grid(m, sample_dt=sample)
    rng = np.random.default_rng(0)
    per = int(round(hold / sample))
    U = np.repeat(rng.uniform(-1, 1, (int(round(horizon / hold)), base.n_inputs)), per, axis=0)
    reference = RichardsonReference(base, U, ref_dt, repeats=1)
    dt_x = explicit_dt(base, sample)
    # the largest stable explicit dt, and smaller ones: the explicit wall at the implicit errors
    results = tracking_runs(base, U, [dt_x, dt_x / 4, dt_x / 10], implicit_dts, reference)
    wall_ref = results[0][3]
    emit_tracking_rows(
        rows,
        out,
        results,
        wall_ref,
        reference,
        case=f"grid{m}x{m}",
        n_elements=base.n_elements,
        n_rods=base.n_rods,
        horizon_s=horizon,
    )


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short horizons, n_e = 20 only (≤ 10 min)")
    ap.add_argument("--out", default=None, help="also append the JSON lines to this file")
    ap.add_argument(
        "--record", action="store_true", help=f"--out {RECORD.relative_to(RECORD.parents[2])}"
    )
    ap.add_argument("--cases", default="cantilever,arm,helix,grid")
    args = ap.parse_args(argv)
    cases = set(args.cases.split(","))
    rows = []
    if args.record:
        args.out = args.out or str(RECORD)
    out = open(args.out, "a") if args.out else None
    try:
        if "cantilever" in cases:
            for n_e in (20,) if args.quick else (20, 80):
                cantilever_case(
                    n_e,
                    0.2 if args.quick else 2.0,
                    [4e-5, 1e-4, 2.5e-4, 1e-3],
                    rows,
                    out,
                    rosenbrock_dts=[4e-5, 1e-4, 1e-3],
                )
        if "arm" in cases:
            arm_case(
                0.2,
                [1e-4, 5e-5, 2.5e-5],
                [1e-3, 5e-4, 2.5e-4, 1e-4],
                rows,
                out,
                rosenbrock_dts=[1e-3, 5e-4, 2.5e-4, 1e-4],
            )
        if "helix" in cases:
            helix_case(0.05, [1e-4, 2.5e-5], rows, out)
        if "grid" in cases:
            grid_case(0.2, [5e-3, 2.5e-3, 1e-3, 5e-4], rows, out)
    finally:
        if out is not None:
            out.close()
    return rows


if __name__ == "__main__":
    main()
