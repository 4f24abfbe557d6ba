"""softkoop.elastica vs pyelastica 1.0.0 on the contact scripts (tests/helpers/contact_scripts.py):
a continuum snake on a plane with anisotropic friction, a rod falling onto a plane, crossing
rods, a rod curling onto itself, rods dropped onto a fixed cylinder and a fixed sphere.

Each case runs the same script under both packages, driven by ``integrate`` and by the
examples' own ``stepper.step`` loop; each backend first runs 200 steps (numba JIT, imports),
then the best of ``--repeats`` timed runs (the two packages alternated) is kept. One JSON line
per case and driver on stdout (also appended to benchmarks/results/bench_contact.jsonl): case,
driver, n_steps, pyelastica_us_per_step, softkoop_us_per_step, ratio (= pyelastica / softkoop,
wall time), the same in process CPU time (cpu_ratio), and the load average.

    PYTHONPATH=python python benchmarks/bench_contact.py [--repeats 3] [--only snake]
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import io
import json
import os
import sys
import time
import warnings

sys.path.insert(
    0, os.path.join(os.path.dirname(__file__), "..", "tests")
)  # the tests' helpers package

import _record  # noqa: E402
import elastica  # noqa: E402
import softkoop.elastica as sk  # noqa: E402
from helpers import contact_scripts as scripts  # noqa: E402

CASES = {
    "snake n_e=50 (RodPlaneContactWithAnisotropicFriction)": (
        functools.partial(scripts.snake, n_elem=50),
        4000,
    ),
    "snake n_e=20 (RodPlaneContactWithAnisotropicFriction)": (scripts.snake, 4000),
    "rod falling on a plane n_e=12 (RodPlaneContact)": (scripts.falling_rod, 3000),
    "crossing rods n_e=10+8 (RodRodContact)": (scripts.crossing_rods, 3000),
    "rod curling onto itself n_e=30 (RodSelfContact)": (scripts.curling_rod, 3000),
    "rod on a fixed cylinder n_e=16 (RodCylinderContact, friction)": (
        functools.partial(scripts.rod_on_body, friction=0.4),
        3000,
    ),
    "rod on a fixed sphere n_e=16 (RodSphereContact, friction)": (
        functools.partial(scripts.rod_on_body, friction=0.4, sphere=True),
        3000,
    ),
}


def seconds(ea, build, n_steps: int, step_loop: bool) -> tuple[float, float]:
    """Wall and process CPU time [s] of ``n_steps`` steps of the script (finalize excluded)."""
    sim = build(ea, n_steps=n_steps)[0]
    sim.finalize()
    stepper = ea.PositionVerlet()
    t0, c0 = time.perf_counter(), time.process_time()
    if step_loop:
        t = 0.0
        for _ in range(n_steps):
            t = stepper.step(sim, t, scripts.DT)
    else:
        with contextlib.redirect_stdout(io.StringIO()):  # pyelastica prints its final time
            ea.integrate(stepper, sim, n_steps * scripts.DT, n_steps, progress_bar=False)
    return time.perf_counter() - t0, time.process_time() - c0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--only", default="", help="run the cases whose name contains this")
    args = parser.parse_args()
    _record.tee_json_lines(__file__)
    warnings.simplefilter("ignore", sk.SlowPathWarning)
    for case, (build, n_steps) in CASES.items():
        if args.only not in case:
            continue
        for step_loop in (False, True):
            for ea in (elastica, sk):
                seconds(ea, build, 200, step_loop)
            runs = {"ref": [], "ours": []}
            for _ in range(args.repeats):  # alternated: both see the same load
                runs["ref"].append(seconds(elastica, build, n_steps, step_loop))
                runs["ours"].append(seconds(sk, build, n_steps, step_loop))
            (ref, ref_cpu), (ours, ours_cpu) = (
                (min(w for w, _ in r), min(c for _, c in r)) for r in runs.values()
            )
            print(
                json.dumps(
                    {
                        "case": case,
                        "driver": "step loop" if step_loop else "integrate",
                        "n_steps": n_steps,
                        "pyelastica_us_per_step": round(ref / n_steps * 1e6, 2),
                        "softkoop_us_per_step": round(ours / n_steps * 1e6, 3),
                        "ratio": round(ref / ours, 1),
                        "pyelastica_cpu_us_per_step": round(ref_cpu / n_steps * 1e6, 2),
                        "softkoop_cpu_us_per_step": round(ours_cpu / n_steps * 1e6, 3),
                        "cpu_ratio": round(ref_cpu / ours_cpu, 1),
                        "load_average_1min": os.getloadavg()[0],
                    }
                ),
                flush=True,
            )


if __name__ == "__main__":
    main()
