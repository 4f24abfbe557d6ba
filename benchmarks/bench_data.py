"""Dataset generation benchmarks: one JSON line per case on stdout.

Cases
-----
store_overhead
    Schedules + zarr writes + commit records for 1000 x 300-step trajectories with a zero-cost
    simulator (outputs precomputed), against ``numpy.save`` of the same arrays: the price of
    chunked, crash-safe storage. ``ratio`` = our wall / numpy.save wall.
arm_local, arm_dask2 (JSON cases arm_1000x3s_local, arm_1000x3s_dask2)
    The thesis deep set (configs/data_deep.toml: 1000 arm trajectories x 300 steps = 3 s) generated
    and written by ``softkoop.data.generate`` on the batch C++ simulator (2 threads), and as Dask
    tasks on a 2-worker LocalCluster. Target: <= 60 s wall on 2 cores. Reference: PyElastica
    1.0.0 running the same arm on the same inputs, *measured on a sample* of trajectories and
    extrapolated linearly to 1000 (serial time / 2 for 2 cores, i.e. an ideal 2-process run).
    ``ratio`` = extrapolated PyElastica wall / our wall (throughput ratio, > 1 means faster);
    ``ratio_cpu`` compares CPU seconds for the same work. The machine is shared, so each line
    also reports the 1-minute load average, ``cpu_s`` (this process's CPU seconds for the local
    run; the sum of the chunks' CPU seconds from their commit records for Dask) and
    ``idle_2core_est_s`` = cpu_s / 2, a load-independent estimate of the wall on 2 idle cores.

Usage: ``PYTHONPATH=python python benchmarks/bench_data.py [--cases ...] [--n N] [--ref-sample K]``
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import _record

REPO = Path(__file__).resolve().parents[1]


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


MACHINE = {"cpus": os.cpu_count(), "processor": _cpu_model()}


def emit(**row):
    print(json.dumps({**row, "machine": MACHINE}), flush=True)


class _ZeroCostSystem:
    """Returns precomputed outputs instantly: isolates schedule + storage costs."""

    def __init__(self, n_inputs=10, n_outputs=18, sample_dt=0.01):
        self.n_inputs, self.n_outputs, self.sample_dt = n_inputs, n_outputs, sample_dt
        self.config = {"kind": "zero-cost"}
        self._y = None

    def simulate_batch(self, U, threads=None, record_state=False):
        B, T, _ = U.shape
        if self._y is None or self._y.shape[1] != T + 1:
            self._y = np.random.default_rng(0).standard_normal((1, T + 1, self.n_outputs))
        return {"y": np.broadcast_to(self._y, (B, T + 1, self.n_outputs))}


def make_zero_cost(**kw):
    return _ZeroCostSystem(**kw)


def case_store_overhead(n: int, repeats: int) -> None:
    from softkoop.data import generate, open_dataset

    sys.modules.setdefault("bench_data", sys.modules[__name__])
    cfg = {
        "system": {"kind": "custom", "factory": "bench_data:make_zero_cost"},
        "schedule": {"kind": "piecewise", "hold": 0.5},
        "dataset": {
            "n_train": int(0.8 * n),
            "n_validation": n - int(0.8 * n),
            "n_steps": 300,
            "chunk_size": 50,
        },
    }
    ours, ref = [], []
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            generate(cfg, Path(tmp) / "ds", progress=False)
            ours.append(time.perf_counter() - t0)
            ds = open_dataset(Path(tmp) / "ds")
            y, u = ds.load("all").y, ds.load("all").u
            t0 = time.perf_counter()
            np.save(Path(tmp) / "y.npy", y)
            np.save(Path(tmp) / "u.npy", u)
            ref.append(time.perf_counter() - t0)
    w, r = statistics.median(ours), statistics.median(ref)
    emit(
        case="store_overhead",
        n_trajectories=n,
        n_steps=300,
        wall_s=round(w, 3),
        numpy_save_s=round(r, 3),
        ratio=round(w / r, 2),
        repeats=repeats,
        note="zero-cost simulator; ratio = ours / numpy.save",
    )


def _arm_config(n: int) -> dict:
    from softkoop.config import load_toml, merge

    cfg = load_toml(REPO / "configs" / "data_deep.toml")
    # The PyElastica reference re-evaluates the spline on the current arclength ("current").
    return merge(
        cfg,
        {
            "dataset": {"n_train": int(0.8 * n), "n_validation": n - int(0.8 * n)},
            "system": {"overrides": {"muscle_profile": "current"}},
        },
    )


def _arm_params(model_config: dict) -> dict:
    """The PyElastica parameters of a ``softkoop.rod.soft_arm`` model config.

    Refuses settings this reference does not reproduce (so the comparison is of the same arm).
    """
    c = model_config
    unsupported = {
        "damping": (c.get("damping"), "damping_constant"),
        "muscle_directions": (list(c.get("muscle_directions", [])), ["normal", "binormal"]),
        "max_rate_of_change": (c.get("max_rate_of_change"), None),
        "alpha_c": (c.get("alpha_c"), 27.0 / 28.0),  # hard-wired in PyElastica 1.0.0
        "stepper": (c.get("stepper"), "PositionVerlet"),
        "muscle_profile": (c.get("muscle_profile", "current"), "current"),
    }
    for key, (got, want) in unsupported.items():
        if got != want:
            raise ValueError(
                f"PyElastica reference: arm config {key} = {got!r} not supported (needs {want!r})"
            )
    E = float(c["youngs_modulus"])
    return {
        "n_elements": int(c["n_elements"]),
        "length": float(c["length"]),
        "radius": float(c["radius"]),
        "density": float(c["density"]),
        "youngs_modulus": E,
        "shear_modulus": E / 3.0 if c.get("shear_modulus") is None else float(c["shear_modulus"]),
        "damping_constant": float(c["damping_constant"]),
        "dt": float(c["dt"]),
        "sample_dt": float(c["sample_dt"]),
        "n_control_points": int(c["n_control_points"]),
        "torque_scale": float(c["torque_scale"]),
        "gravity": np.asarray(c["acc_gravity"], dtype=float) if c.get("gravity") else None,
        "start": np.asarray(c["start"], dtype=float),
        "direction": np.asarray(c["direction"], dtype=float),
        "normal": np.asarray(c["normal"], dtype=float),
        "n_tracking": int(c["n_tracking"]),
    }


def simulate_arm_pyelastica(model_config: dict, U: np.ndarray) -> np.ndarray:
    """The soft arm in PyElastica 1.0.0 with spline muscle torques (normal, binormal) held per sample.

    Returns the tracking-node positions (T+1, 3 n_tracking): nodes round(i n_e / (n_tracking - 1)).
    """
    import elastica as ea
    from scipy.interpolate import make_interp_spline

    p = _arm_params(model_config)
    n_e, L, dt = int(p["n_elements"]), float(p["length"]), float(p["dt"])
    n_cp, alpha = int(p["n_control_points"]), float(p["torque_scale"])
    substeps = int(round(p["sample_dt"] / dt))

    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
        pass

    class SplineMuscleTorques(ea.NoForces):
        """Per-element local couple alpha * spline(s_k) (Elastica-RL-control semantics, max_rate = inf)."""

        def __init__(self, component, activations):
            super().__init__()
            self.c, self.act, self.cached, self.profile = component, activations, None, None

        def apply_torques(self, system, time: float = 0.0):
            a = self.act[self.c]
            if self.cached is None or not np.array_equal(a, self.cached):
                x = np.linspace(0.0, L, n_cp + 2)
                y = np.concatenate([[0.0], a, [0.0]])
                s = np.cumsum(system.lengths)
                self.profile = alpha * make_interp_spline(x, y)(s)
                self.cached = a.copy()
            system.external_torques[self.c, :] += self.profile

    sim = Sim()
    rod = ea.CosseratRod.straight_rod(
        n_e,
        p["start"],
        p["direction"],
        p["normal"],
        L,
        p["radius"],
        p["density"],
        youngs_modulus=p["youngs_modulus"],
        shear_modulus=p["shear_modulus"],
    )
    sim.append(rod)
    sim.constrain(rod).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    activations = np.zeros((2, n_cp))
    sim.add_forcing_to(rod).using(SplineMuscleTorques, component=0, activations=activations)
    sim.add_forcing_to(rod).using(SplineMuscleTorques, component=1, activations=activations)
    if p["gravity"] is not None:
        sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=p["gravity"])
    sim.dampen(rod).using(
        ea.AnalyticalLinearDamper, damping_constant=p["damping_constant"], time_step=dt
    )
    sim.finalize()
    stepper = ea.PositionVerlet()
    nodes = [int(round(i * n_e / (p["n_tracking"] - 1))) for i in range(p["n_tracking"])]
    out = [rod.position_collection[:, nodes].T.ravel().copy()]
    t = np.float64(0.0)
    for k in range(U.shape[0]):
        activations[0], activations[1] = U[k, :n_cp], U[k, n_cp : 2 * n_cp]
        for _ in range(substeps):
            t = stepper.step(sim, t, dt)
        out.append(rod.position_collection[:, nodes].T.ravel().copy())
    return np.asarray(out)


def _cpu_s() -> float:
    """CPU seconds of this process, all threads (user + system)."""
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _pyelastica_reference(cfg: dict, k: int) -> dict:
    """PyElastica on the first ``k`` trajectories' inputs: median wall and CPU seconds per
    trajectory, and the largest |y_softkoop - y_pyelastica| (same trajectories, sanity check)."""
    from softkoop.data import Schedule, plan_dataset
    from softkoop.data.systems import build_model, simulate_batch

    plan = plan_dataset(cfg)
    sched = Schedule.from_config(plan.config["schedule"])
    model = build_model(plan.config["system"])
    simulate_arm_pyelastica(plan.model_config, np.zeros((1, plan.n_inputs)))  # numba JIT warm-up
    walls, cpus, err = [], [], 0.0
    for i in range(k):
        U = sched.sample(
            plan.n_steps, plan.n_inputs, plan.sample_dt, plan.config["dataset"]["seed"], i
        )
        t0, c0 = time.perf_counter(), _cpu_s()
        y_ref = simulate_arm_pyelastica(plan.model_config, U)
        walls.append(time.perf_counter() - t0)
        cpus.append(_cpu_s() - c0)
        y = simulate_batch(model, "arm", U[None], threads=1)["y"][0]
        err = max(err, float(np.max(np.abs(y - y_ref))))
    return {"wall": statistics.median(walls), "cpu": statistics.median(cpus), "err": err, "k": k}


def case_arm(n: int, ref_sample: int, dask: bool, ref: dict | None) -> dict | None:
    from softkoop.data import generate
    from softkoop.data.cluster import dask_client

    cfg = _arm_config(n)
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "ds"
        startup = 0.0
        c0 = _cpu_s()
        if dask:
            t0 = time.perf_counter()
            with dask_client(n_workers=2) as client:
                t1 = time.perf_counter()
                generate(cfg, out, client=client, progress=False)
                wall = time.perf_counter() - t1
            startup = t1 - t0
        else:
            t0 = time.perf_counter()
            generate(cfg, out, threads=2, progress=False)
            wall = time.perf_counter() - t0
        cpu = _cpu_s() - c0
        # Dask workers are other processes: sum the CPU seconds their commit records report.
        chunk_cpu = sum(
            json.loads(p.read_text())["cpu_s"] for p in (out / "commits").glob("*.json")
        )
        size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    load_after = os.getloadavg()[0]
    if ref is None and ref_sample > 0:
        ref = _pyelastica_reference(cfg, ref_sample)
    row = dict(
        case=f"arm_{n}x3s_{'dask2' if dask else 'local'}",
        n_trajectories=n,
        n_steps=300,
        wall_s=round(wall, 2),
        target_s=round(60.0 * n / 1000, 1),
        trajectories_per_s=round(n / wall, 1),
        disk_mb=round(size / 1e6, 1),
        loadavg_1min=[round(load_before, 1), round(load_after, 1)],
    )
    if dask:
        row["cluster_startup_s"] = round(startup, 2)
        cpu = chunk_cpu
    # Load-independent figure: the CPU work of the run spread over 2 otherwise idle cores.
    row.update(cpu_s=round(cpu, 1), idle_2core_est_s=round(cpu / 2, 1))
    if ref is not None:
        est_wall = ref["wall"] * n / 2
        row.update(
            pyelastica_wall_s_per_traj=round(ref["wall"], 3),
            pyelastica_cpu_s_per_traj=round(ref["cpu"], 3),
            pyelastica_sample=ref["k"],
            pyelastica_est_wall_s=round(est_wall, 1),
            ratio=round(est_wall / wall, 1),
            max_abs_y_diff_m=float(f"{ref['err']:.3g}"),
            note="PyElastica timed on a sample of trajectories, extrapolated linearly to n on 2 ideal "
            "cores (serial wall x n / 2); ratio = that / our wall",
        )
        row["ratio_cpu"] = round(ref["cpu"] * n / cpu, 1)
    else:
        row.update(ratio=None, note="no PyElastica reference measured")
    emit(**row)
    return ref


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--cases",
        nargs="*",
        default=["store_overhead", "arm_local", "arm_dask2"],
        choices=["store_overhead", "arm_local", "arm_dask2"],
    )
    ap.add_argument("--n", type=int, default=1000, help="trajectories (default 1000)")
    ap.add_argument(
        "--ref-sample", type=int, default=3, help="PyElastica trajectories to time (0 = skip)"
    )
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--record", action="store_true", help=_record.HELP)
    args = ap.parse_args(argv)
    if args.record:
        _record.tee_json_lines(__file__)
    ref = None
    if "store_overhead" in args.cases:
        case_store_overhead(args.n, args.repeats)
    if "arm_local" in args.cases:
        ref = case_arm(args.n, args.ref_sample, dask=False, ref=None)
    if "arm_dask2" in args.cases:
        case_arm(args.n, args.ref_sample, dask=True, ref=ref)
    return 0


if __name__ == "__main__":
    sys.exit(main())
