"""Thesis Table 2.3: rollout time of the Koopman model vs softkoop physics vs PyElastica.

For T = 1, 10, ..., 100 000 sample intervals (Ts = 0.01 s; one physics sample = 100 steps of
dt = 1e-4 s on the 20-element thesis arm): wall time of
  * koopman  : LinearModel.simulate (C++ rollout, N = 47) of T steps, median of repeats
               (for T = 1 also LinearModel.step, the one-step call, as ``t_koopman_step_s``);
  * physics  : softkoop.rod RodModel.simulate of T sample intervals (measured up to
               --max-physics, beyond that per-sample time x T, flagged "extrapolated");
  * pyelastica: PyElastica 1.0.0 on the same arm (the rod team's reference builder), per-step
               time measured on a block after JIT warm-up, x 100 T ("extrapolated" beyond 10).
ratio = physics / koopman (target >= 200x per sample interval; thesis: ~12x).
With ``--model kinematic`` the Koopman side is the model-only controller's model instead
(softkoop.model_only: KinematicEDMD, d = 2, on the torque-80 control arm): its rollout
KinematicModel.simulate (the C++ linear rollout over the kinematic coordinates plus the exact
forward-kinematics read-out of KinematicChains, N = 66) and, for T = 1, one step plus its
read-out (``step`` + ``output``, the controller's per-sample use).
One JSON line per T. Run: PYTHONPATH=python python benchmarks/bench_koopman_vs_physics.py
[--model kinematic]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

import numpy as np

import _record
import softkoop.rod as rod
from softkoop import _core
from softkoop.edmd import EDMD

MACHINE = f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores (shared)"


def median_time(fn, repeats, number=1):
    """Median over `repeats` of the mean time of `number` back-to-back calls (timeit style:
    microsecond calls are timed in loops so the clock reads do not dominate)."""
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        for _ in range(number):
            fn()
        ts.append((time.perf_counter() - t) / number)
    return statistics.median(ts)


def pyelastica_seconds_per_step(model, u, steps=2000):
    sys.path.insert(
        0, os.path.join(os.path.dirname(__file__), "..", "tests")
    )  # the tests' helpers package
    try:
        import elastica as ea
        from helpers.elastica_reference import Sim, SplineMuscleTorquesReference, straight_rod
    except ImportError as exc:
        return None, f"PyElastica reference unavailable: {exc}"
    cfg = model.config
    sim = Sim()
    r = straight_rod(
        cfg["n_elements"],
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
    sim.dampen(r).using(ea.AnalyticalLinearDamper, damping_constant=1.2732, time_step=model.dt)
    sim.finalize()
    stepper = ea.PositionVerlet()
    t = 0.0
    for _ in range(200):  # JIT warm-up
        t = stepper.step(sim, t, model.dt)
    t0 = time.perf_counter()
    for _ in range(steps):
        t = stepper.step(sim, t, model.dt)
    return (time.perf_counter() - t0) / steps, None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-physics", type=int, default=1000, help="largest T run on the physics")
    ap.add_argument("--record", action="store_true", help=_record.HELP)
    ap.add_argument(
        "--model",
        choices=["edmd", "kinematic"],
        default="edmd",
        help="edmd: EDMD d = 1 on the thesis arm; kinematic: the model-only controller's model",
    )
    args = ap.parse_args()
    if args.record:
        _record.tee_json_lines(__file__)
    arm = rod.soft_arm() if args.model == "edmd" else rod.soft_arm(torque_scale=80.0)
    rng = np.random.default_rng(0)
    m = arm.n_inputs
    # A real identified model (small training set; timing does not depend on the values).
    U = np.repeat(rng.uniform(-1, 1, (6, 1, m)), 400, axis=1)
    res = rod.simulate_batch(arm, U, progress=False)
    Ys = [np.asarray(res.y)[i] for i in range(6)]
    Us = [np.concatenate([U[i], U[i, -1:]]) for i in range(6)]
    if args.model == "edmd":
        model = EDMD(delays=1).fit(Ys, Us).model_
    else:
        from softkoop.kinematic_model import KinematicEDMD

        model = KinematicEDMD(arm, delays=2).fit(Ys, Us).model_
    d = model.n_delays
    z0 = model.lift_history(Ys[0][: d + 1], Us[0][:d])
    u_scaled = model.u_scaler.transform(Us[0][0])
    pe_step, pe_note = pyelastica_seconds_per_step(arm, Us[0][0])
    phys_per_sample = None
    for T in [1, 10, 100, 1000, 10000, 100000]:
        Uk = np.repeat(u_scaled[None], T, axis=0)
        rep = 200 if T <= 100 else (20 if T <= 10000 else 5)
        inner = 100 if T <= 10 else 1
        t_k = median_time(lambda: model.simulate(z0, Uk), rep, inner)
        Up = np.repeat(Us[0][:1], T, axis=0)
        if T <= args.max_physics:
            t_p = median_time(lambda: arm.simulate(Up), 5 if T <= 10 else (3 if T <= 100 else 1))
            phys_per_sample = t_p / T
            extrap = False
        else:
            t_p = phys_per_sample * T
            extrap = True
        line = {
            "case": f"T={T}" if args.model == "edmd" else f"kinematic T={T}",
            "model": "edmd_d1" if args.model == "edmd" else "kinematic_linear_d2",
            "n_state": int(model.n_state),
            "steps": T,
            "t_koopman_s": t_k,
            "t_physics_s": t_p,
            "physics_extrapolated": extrap,
            "ratio": t_p / t_k,
            "koopman_us_per_step": 1e6 * t_k / T,
            "machine": MACHINE,
            "loadavg_1min": os.getloadavg()[0],
            "thesis_ratio": 12,
            "koopman_kernel": _core.koopman.LinearRollout.kernel_isa(),
        }
        if T == 1:
            t_s = median_time(lambda: model.step(z0, u_scaled), rep, inner)
            line["t_koopman_step_s"] = t_s
            line["ratio_step"] = t_p / t_s
            if args.model == "kinematic":  # the controller's per-sample use: step + read-out
                t_so = median_time(lambda: model.output(model.step(z0, u_scaled)), rep, inner)
                line["t_koopman_step_output_s"] = t_so
                line["ratio_step_output"] = t_p / t_so
            # Closed-loop usage: each model call follows a physics sample (cold caches), one
            # call per clock read, as the pipeline's timing table measures it.
            cold = []
            for _ in range(rep):
                arm.simulate(Up)
                t = time.perf_counter()
                model.simulate(z0, Uk)
                cold.append(time.perf_counter() - t)
            line["t_koopman_cold_single_call_s"] = statistics.median(cold)
            line["ratio_cold_single_call"] = t_p / statistics.median(cold)
        if pe_step is not None:
            line["t_pyelastica_s"] = pe_step * 100 * T
            line["pyelastica_extrapolated"] = True
            line["ratio_pyelastica"] = pe_step * 100 * T / t_k
        else:
            line["pyelastica"] = pe_note
        print(json.dumps(line), flush=True)


if __name__ == "__main__":
    main()
