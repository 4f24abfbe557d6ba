"""Dataset generation benchmarks: one JSON line per case on stdout.

Cases
-----
store_overhead
    Schedules + zarr writes + commit records for 1000 x 300-step trajectories with a zero-cost
    simulator (outputs precomputed), against ``numpy.save`` of the same arrays: the price of
    chunked, crash-safe storage. ``ratio`` = our wall / numpy.save wall.
arm_1000x3s_local, arm_1000x3s_dask2
    The thesis deep set (configs/data_deep.toml: 1000 arm trajectories x 300 steps = 3 s) generated
    and written by ``softkoop.data.generate`` on the batch C++ simulator (2 threads), and as Dask
    tasks on a 2-worker LocalCluster. Target: <= 60 s wall on 2 cores. Reference: PyElastica
    1.0.0 running the same arm on the same inputs, *measured on a sample* of trajectories and
    extrapolated linearly to 1000 (serial time / 2 for 2 cores, i.e. an ideal 2-process run).
    ``ratio`` = extrapolated PyElastica wall / our wall (throughput ratio, > 1 means faster).

Usage: ``PYTHONPATH=python python benchmarks/bench_data.py [--cases ...] [--n N] [--ref-sample K]``
"""
from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
MACHINE = {"cpus": 2, "processor": platform.processor() or platform.machine()}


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
    cfg = {"system": {"kind": "custom", "factory": "bench_data:make_zero_cost"},
           "schedule": {"kind": "piecewise", "hold": 0.5},
           "dataset": {"n_train": int(0.8 * n), "n_validation": n - int(0.8 * n), "n_steps": 300, "chunk_size": 50}}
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
    emit(case="store_overhead", n_trajectories=n, n_steps=300, wall_s=round(w, 3), numpy_save_s=round(r, 3),
         ratio=round(w / r, 2), repeats=repeats, note="zero-cost simulator; ratio = ours / numpy.save")


def _arm_config(n: int) -> dict:
    from softkoop.config import load_toml, merge

    cfg = load_toml(REPO / "configs" / "data_deep.toml")
    return merge(cfg, {"dataset": {"n_train": int(0.8 * n), "n_validation": n - int(0.8 * n)}})


def _pyelastica_per_trajectory(cfg: dict, k: int) -> float:
    """Median PyElastica wall time of one trajectory, over the first ``k`` trajectories' inputs."""
    from softkoop.data import Schedule, plan_dataset
    from softkoop.data.pyelastica_reference import simulate_arm_pyelastica

    plan = plan_dataset(cfg)
    sched = Schedule.from_config(plan.config["schedule"])
    times = []
    for i in range(k):
        U = sched.sample(plan.n_steps, plan.n_inputs, plan.sample_dt, plan.config["dataset"]["seed"], i)
        t0 = time.perf_counter()
        simulate_arm_pyelastica(plan.model_config, U)
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def case_arm(n: int, ref_sample: int, dask: bool, per_traj_ref: float | None) -> float | None:
    from softkoop.data import generate
    from softkoop.data.cluster import dask_client

    cfg = _arm_config(n)
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "ds"
        t0 = time.perf_counter()
        if dask:
            with dask_client(n_workers=2) as client:
                t1 = time.perf_counter()
                generate(cfg, out, client=client, progress=False)
                wall = time.perf_counter() - t1
            startup = t1 - t0
        else:
            generate(cfg, out, threads=2, progress=False)
            wall, startup = time.perf_counter() - t0, 0.0
        size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
    if per_traj_ref is None and ref_sample > 0:
        per_traj_ref = _pyelastica_per_trajectory(cfg, ref_sample)
    row = dict(case=f"arm_{n}x3s_{'dask2' if dask else 'local'}", n_trajectories=n, n_steps=300,
               wall_s=round(wall, 2), target_s=60.0 * n / 1000, trajectories_per_s=round(n / wall, 1),
               disk_mb=round(size / 1e6, 1))
    if dask:
        row["cluster_startup_s"] = round(startup, 2)
    if per_traj_ref is not None:
        est = per_traj_ref * n / 2
        row.update(pyelastica_s_per_traj=round(per_traj_ref, 3), pyelastica_sample=ref_sample,
                   pyelastica_est_wall_s=round(est, 1), ratio=round(est / wall, 1),
                   note="PyElastica measured on a sample, extrapolated to n trajectories on 2 ideal cores")
    else:
        row.update(ratio=None, note="no PyElastica reference measured")
    emit(**row)
    return per_traj_ref


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cases", nargs="*", default=["store_overhead", "arm_local", "arm_dask2"])
    ap.add_argument("--n", type=int, default=1000, help="trajectories (default 1000)")
    ap.add_argument("--ref-sample", type=int, default=3, help="PyElastica trajectories to time (0 = skip)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    per_traj = None
    if "store_overhead" in args.cases:
        case_store_overhead(args.n, args.repeats)
    if "arm_local" in args.cases:
        per_traj = case_arm(args.n, args.ref_sample, dask=False, per_traj_ref=None)
    if "arm_dask2" in args.cases:
        case_arm(args.n, args.ref_sample, dask=True, per_traj_ref=per_traj)
    return 0


if __name__ == "__main__":
    sys.exit(main())
