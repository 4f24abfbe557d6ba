"""Every kernel ISA of the rod engine (SOFTKOOP_ROD_ISA = scalar / avx2 / avx512 / auto, or the
common cap SOFTKOOP_ISA) gives the same trajectories. The vector kernels repeat the scalar IEEE
operations lane by lane, fusing (FMA) exactly the products the scalar path fuses, so the results
are compared exactly. Each ISA runs in its own interpreter because the choice is read once per
process; an ISA the CPU lacks falls back to the best one below it."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

import softkoop

SCRIPT = r"""
import sys
import numpy as np
import softkoop.rod as rod

out = {}
for n_e in (13, 20, 40):  # 13: partial 4- and 8-wide blocks; 40: AVX-512 under "auto"
    arm = rod.soft_arm(n_elements=n_e, gravity=True)
    U = np.random.default_rng(n_e).uniform(-1, 1, (12, arm.n_inputs))
    res = arm.simulate(U, record=("positions", "velocities", "directors"))
    out[f"arm{n_e}_x"], out[f"arm{n_e}_v"], out[f"arm{n_e}_Q"] = res.positions, res.velocities, res.directors
g = rod.grid(2, dt=1e-5, sample_dt=1e-3)
U = np.random.default_rng(7).uniform(-1, 1, (8, g.n_inputs))
out["grid_x"] = g.simulate(U, record=("positions",)).positions

# A soft rod held at both ends, sagging under gravity with strong rotational damping: strains
# e - 1 of 0.1-0.5 at log c = -1.2 put the damper's c^e in its mid and wide exp ranges.
import contextlib, io
import softkoop.elastica as ea
for n_e in (13, 22):
    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
        pass
    sim = Sim()
    cat = ea.CosseratRod.straight_rod(n_e, np.zeros(3), np.array([1.0, 0, 0]),
                                      np.array([0, 0, 1.0]), 1.0, 0.01, 636.6,
                                      youngs_modulus=1e4, shear_modulus=1e4 / 1.5)
    sim.append(cat)
    sim.constrain(cat).using(ea.FixedConstraint, constrained_position_idx=(0, -1),
                             constrained_director_idx=(0, -1))
    sim.add_forcing_to(cat).using(ea.GravityForces, acc_gravity=np.array([0, 0, -9.81]))
    sim.dampen(cat).using(ea.AnalyticalLinearDamper, damping_constant=0.3, time_step=1e-4)
    sim.finalize()
    with contextlib.redirect_stdout(io.StringIO()):
        ea.integrate(ea.PositionVerlet(), sim, 0.3, 3000, progress_bar=False)
    out[f"cat{n_e}_x"] = cat.position_collection.copy()
    out[f"cat{n_e}_w"] = cat.omega_collection.copy()
    out[f"cat{n_e}_e"] = cat.dilatation.copy()
np.savez(sys.argv[1], **out)
"""


def run_with_isa(isa: str, path, variable: str = "SOFTKOOP_ROD_ISA") -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("SOFTKOOP_ISA", "SOFTKOOP_ROD_ISA")}
    env[variable] = isa
    # the child imports the very package under test
    env["PYTHONPATH"] = (
        os.path.dirname(os.path.dirname(softkoop.__file__)) + os.pathsep + env.get("PYTHONPATH", "")
    )
    subprocess.run([sys.executable, "-c", SCRIPT, str(path)], env=env, check=True, timeout=300)
    with np.load(path) as f:
        return {k: f[k] for k in f.files}


@pytest.fixture(scope="module")
def scalar_run(tmp_path_factory):
    return run_with_isa("scalar", tmp_path_factory.mktemp("isa") / "scalar.npz")


@pytest.mark.parametrize("isa", ["avx2", "avx512", "auto"])
def test_isa_trajectories_identical_to_scalar(isa, scalar_run, tmp_path):
    got = run_with_isa(isa, tmp_path / f"{isa}.npz")
    assert got.keys() == scalar_run.keys()
    for key, ref in scalar_run.items():
        assert np.all(np.isfinite(ref)), key
        np.testing.assert_array_equal(got[key], ref, err_msg=f"{isa}: {key}")
    # the runs moved (a trivially static state would make the comparison vacuous)
    assert np.abs(scalar_run["arm20_x"][-1] - scalar_run["arm20_x"][0]).max() > 0.05
    assert np.abs(scalar_run["grid_x"][-1] - scalar_run["grid_x"][0]).max() > 1e-6
    # the sagging rod reached the damper's wide exp range: |(e - 1) log c| > 0.1, log c = -1.2
    assert scalar_run["cat13_e"].max() - 1.0 > 0.1 / 1.2


@pytest.mark.parametrize("cap", ["baseline", "avx2"])
def test_common_isa_cap_gives_the_same_trajectories(cap, scalar_run, tmp_path):
    got = run_with_isa(cap, tmp_path / f"common_{cap}.npz", variable="SOFTKOOP_ISA")
    assert got.keys() == scalar_run.keys()
    for key, ref in scalar_run.items():
        np.testing.assert_array_equal(got[key], ref, err_msg=f"SOFTKOOP_ISA={cap}: {key}")
