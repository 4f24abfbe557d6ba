"""One rod's explicit step over two threads by element ranges (softkoop.rod.set_element_split):
the trajectories must be bit-identical to the single-threaded step, through the model API, the
batch simulator (whose worker threads never split) and a PyElastica-style script; the switch
rejects bad values naming the argument, also from the environment at import."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

import softkoop.rod as rod


@pytest.fixture
def restore_split():
    mode, bound = rod.element_split(), rod.element_split_min_elements()
    yield
    rod.set_element_split(mode, bound)


def _arm_run(mode: str, n_e: int = 96):
    rod.set_element_split(mode)
    arm = rod.soft_arm(n_elements=n_e, gravity=True, dt=2e-5)
    U = np.random.default_rng(n_e).uniform(-1, 1, (3, arm.n_inputs))
    res = arm.simulate(U, record=("positions", "velocities", "directors"))
    return res.positions, res.velocities, res.directors


def test_model_simulation_is_bit_identical(restore_split):
    rod.set_element_split("on")
    if not rod.element_split_active(96):
        pytest.skip("no vector rod kernels here: nothing is split")
    before = rod.element_split_stats()
    split = _arm_run("on")
    after = rod.element_split_stats()  # the steps went through the team
    assert after["jobs"] > before["jobs"] and after["chunks"] >= 2 * after["jobs"]
    assert 0 <= after["worker_chunks"] - before["worker_chunks"] <= after["chunks"] - before["chunks"]
    serial = _arm_run("off")
    assert not rod.element_split_active(96)
    for a, b in zip(split, serial):
        np.testing.assert_array_equal(a, b)
    assert np.ptp(split[0], axis=0).max() > 1e-6  # the rod moved


def test_batch_workers_do_not_split_and_agree(restore_split):
    rod.set_element_split("on")
    arm = rod.soft_arm(n_elements=64, dt=2e-5)
    U = np.random.default_rng(1).uniform(-1, 1, (3, 2, arm.n_inputs))
    before = rod.element_split_stats()["jobs"]
    threaded = rod.simulate_batch(arm, U, threads=2, progress=False).y
    assert rod.element_split_stats()["jobs"] == before  # no step of the workers was split
    alone = rod.simulate_batch(arm, U, threads=1, progress=False).y  # may split: one thread
    rod.set_element_split("off")
    serial = rod.simulate_batch(arm, U, threads=1, progress=False).y
    np.testing.assert_array_equal(threaded, serial)
    np.testing.assert_array_equal(alone, serial)


def test_elastica_script_is_bit_identical(restore_split):
    import softkoop.elastica as ea

    def run(mode):
        rod.set_element_split(mode)

        class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping):
            pass

        sim = Sim()
        r = ea.CosseratRod.straight_rod(
            80, np.zeros(3), np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), 1.0, 0.01, 636.6,
            youngs_modulus=1e5, shear_modulus=1e5 / 1.5,
        )
        sim.append(r)
        sim.constrain(r).using(ea.OneEndFixedBC, constrained_position_idx=(0,),
                               constrained_director_idx=(0,))
        sim.add_forcing_to(r).using(ea.GravityForces, acc_gravity=np.array([0, 0, -9.81]))
        sim.dampen(r).using(ea.AnalyticalLinearDamper, damping_constant=0.1, time_step=1e-5)
        sim.finalize()
        stepper = ea.PositionVerlet()
        t = 0.0
        for _ in range(200):  # the examples' own step loop
            t = stepper.step(sim, t, 1e-5)
        return r.position_collection.copy(), r.omega_collection.copy(), r.kappa.copy()

    split, serial = run("on"), run("off")
    for a, b in zip(split, serial):
        np.testing.assert_array_equal(a, b)


def test_bad_values_name_the_argument(restore_split):
    with pytest.raises(ValueError, match="mode: expected 'off', 'on' or 'auto'"):
        rod.set_element_split("sometimes")
    with pytest.raises(ValueError, match="min_elements: .* from 32 elements"):
        rod.set_element_split("auto", 8)
    rod.set_element_split("auto", 200)
    assert rod.element_split() == "auto" and rod.element_split_min_elements() == 200
    assert not rod.element_split_active(199)


def test_environment_variable_is_checked_at_import():
    for bad in ("sometimes", "1"):  # only the mode names
        env = dict(os.environ, SOFTKOOP_ROD_SPLIT=bad)
        proc = subprocess.run([sys.executable, "-c", "import softkoop"], env=env,
                              capture_output=True, text=True)
        assert proc.returncode != 0
        assert "SOFTKOOP_ROD_SPLIT: expected off, on or auto" in proc.stderr
    show = [sys.executable, "-c", "import softkoop.rod as r; print(r.element_split())"]
    for value, mode in (("auto", "auto"), ("on", "on"), (None, "off")):  # unset: the default
        if value is None:
            env.pop("SOFTKOOP_ROD_SPLIT")
        else:
            env["SOFTKOOP_ROD_SPLIT"] = value
        out = subprocess.run(show, env=env, capture_output=True, text=True, check=True).stdout
        assert out.strip() == mode
