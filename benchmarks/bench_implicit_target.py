"""The steel cantilever's speed target of the implicit stepper: 2 s simulated at dt = 4e-5 s
against the explicit engine at its largest stable dt (bench_implicit.explicit_dt), n_e = 20 and
80, undamped, released from straight.

Three rounds alternating the explicit and the implicit run in one process, so that both see
the same load; wall time (time.perf_counter) and process CPU time (time.process_time) of every
run. One JSON line per n_e with the sorted times, wall_ratio_min (shortest explicit / shortest
implicit wall), cpu_ratio_min and cpu_ratio_median, commit and machine. About 1.5 min of CPU.
Run:
    PYTHONPATH=python python benchmarks/bench_implicit_target.py [--record]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import softkoop.rod as rod
from bench_implicit import META, explicit_dt

RECORD = Path(__file__).resolve().parent / "results" / "implicit_target.jsonl"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--record", action="store_true", help="append the lines to " + RECORD.name)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args(argv)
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
        for _ in range(args.rounds):
            for k, m in runs.items():
                t0, c0 = time.perf_counter(), time.process_time()
                m.simulate(U)
                wall[k].append(time.perf_counter() - t0)
                cpu[k].append(time.process_time() - c0)
        wall = {k: sorted(v) for k, v in wall.items()}
        cpu = {k: sorted(v) for k, v in cpu.items()}
        mid = args.rounds // 2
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
    if args.record:
        with open(RECORD, "a") as f:
            f.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
