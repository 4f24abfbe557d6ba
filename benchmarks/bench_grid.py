"""Grid benchmark: per-step time of softkoop vs PyElastica 1.0.0 for the 2×2 and 4×4 grids.

Identical configurations in both engines: 10 elements per rod, FreeJoints at every pair of rod
ends meeting at a junction (k = 0.25·EA/l̂, nu = 0), clamped bottom edge, one UniformForces per
rod (constant random inputs), the damping_constant damper on every rod, dt = 1e-4.
Medians of repeated blocks after warm-up (numba JIT excluded); wall and CPU time. One JSON
line per case. Usage: python benchmarks/bench_grid.py [--quick]
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(
    0, os.path.join(os.path.dirname(__file__), "..", "tests")
)  # the tests' helpers package

import elastica as ea  # noqa: E402
from helpers.elastica_reference import Sim, positions, straight_rod  # noqa: E402

import softkoop.rod as rod  # noqa: E402
from softkoop.rod.presets import grid_layout  # noqa: E402
from _side_by_side import emit, per_step_figures, timed_pairs  # noqa: E402
import _record  # noqa: E402


def pyelastica_grid(model, u):
    """The same grid as `model` (joint="free") built in PyElastica, constant inputs u."""
    cfg, geo = model.config, model.geometry
    edge, n = geo["edge_length"], cfg["n_elements"]
    E = cfg["youngs_modulus"]
    sim = Sim()
    refs = []
    for start, d, _ in grid_layout(geo["m"], edge, np.zeros(3)):
        r = straight_rod(
            n, start, d, np.array([0.0, 1.0, 0.0]), edge, cfg["radius"], cfg["density"], E, E / 3
        )
        sim.append(r)
        refs.append(r)
    clamped = {tuple(c) for c in geo["clamped_junctions"]}
    for k, rd in enumerate(geo["rods"]):
        ja, jb = map(tuple, rd["junctions"])
        if ja in clamped and jb in clamped:
            sim.constrain(refs[k]).using(
                ea.FixedConstraint,
                constrained_position_idx=(0, -1),
                constrained_director_idx=(0, -1),
            )
        elif ja in clamped:
            sim.constrain(refs[k]).using(
                ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
            )
    A = np.pi * cfg["radius"] ** 2
    k_j = 0.25 * E * A / (edge / n)
    for ra, ia, rb, ib in geo["joints"]:
        sim.connect(refs[ra], refs[rb], first_connect_idx=ia, second_connect_idx=ib).using(
            ea.FreeJoint, k=k_j, nu=0.0
        )
    for k, r in enumerate(refs):
        sim.add_forcing_to(r).using(
            ea.UniformForces, force=cfg["force_scale"] * u[k], direction=np.array([0.0, 1.0, 0.0])
        )
    for r in refs:
        sim.dampen(r).using(
            ea.AnalyticalLinearDamper, damping_constant=cfg["damping_constant"], time_step=cfg["dt"]
        )
    sim.finalize()
    return sim, refs


def case(m, repeats, steps_ref, steps_sk):
    model = rod.grid(m, joint="free")
    u = np.random.default_rng(m).uniform(-1, 1, model.n_inputs)
    dt = model.dt
    sim, refs = pyelastica_grid(model, u)
    sk = model.system()
    sk.set_inputs(u)
    stepper = ea.PositionVerlet()
    st = {"t": np.float64(0.0)}

    def ref_block():
        t = st["t"]
        for _ in range(steps_ref):
            t = stepper.step(sim, t, dt)
        st["t"] = t

    def sk_block():
        sk.step(dt, steps_sk)

    ref_block()
    sk_block()
    (rw, rc), (sw, sc), _ = timed_pairs(ref_block, sk_block, repeats)
    # equal step counts from t = 0 give equal states (checked here on a fresh pair)
    sim2, refs2 = pyelastica_grid(model, u)
    sk2 = model.system()
    sk2.set_inputs(u)
    t = np.float64(0.0)
    for _ in range(500):
        t = stepper.step(sim2, t, dt)
    sk2.step(dt, 500)
    maxdiff = max(float(np.abs(sk2.position(k) - positions(r)).max()) for k, r in enumerate(refs2))
    out = {
        "case": f"grid_{m}x{m}",
        "n_rods": model.n_rods,
        "n_joints": len(model.geometry["joints"]),
        **per_step_figures((rw, rc), (sw, sc), steps_ref, steps_sk, "ms"),
        "max_node_diff_500_steps_m": maxdiff,
        "repeats": repeats,
    }
    return emit(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--record", action="store_true", help=_record.HELP)
    args = ap.parse_args(argv)
    if args.record:
        _record.tee_json_lines(__file__)
    repeats = 5 if args.quick else 11
    case(2, repeats, 100, 2000)
    case(4, repeats, 40, 1000)


if __name__ == "__main__":
    main()
