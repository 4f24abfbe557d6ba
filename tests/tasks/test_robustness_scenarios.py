"""softkoop.tasks.robustness_scenarios: the plants, the loaded-plant switch and the loop."""

import numpy as np
import pytest

from softkoop.tasks.robustness_scenarios import plant_model, run_loop, switch_to_loaded


def _same_then_loaded(plant, force, u, n=30):
    a, b = plant.simulator(), plant.simulator()
    for _ in range(n):
        a.step_sample(u)
        b.step_sample(u)
    switch_to_loaded(b, plant, 0.0)  # zero force: the same motion
    for _ in range(n):
        ya, yb = a.step_sample(u), b.step_sample(u)
    assert np.abs(ya - yb).max() < 1e-4 and abs(a.t - b.t) < 1e-12
    switch_to_loaded(b, plant, force)
    for _ in range(n):
        ya, yb = a.step_sample(u), b.step_sample(u)
    return ya, yb


def test_arm_load_pushes_the_tip_along_minus_x():
    plant = plant_model("arm")
    ya, yb = _same_then_loaded(plant, 2.0, np.full(plant.n_inputs, 0.05))
    assert yb[-3] < ya[-3] - 1e-3


def test_grid_load_pushes_the_top_middle_node_along_plus_y():
    plant = plant_model("grid", grid_size=2)
    u = np.zeros(plant.n_inputs)
    ya, yb = _same_then_loaded(plant, 0.5, u, n=20)
    P_a, P_b = ya.reshape(-1, 3), yb.reshape(-1, 3)
    rest = np.asarray(plant.simulator().y).reshape(-1, 3)
    k = int(np.argmax(P_b[:, 1] - P_a[:, 1]))
    assert P_b[k, 1] - P_a[k, 1] > 1e-4  # pushed along +y
    assert abs(rest[k, 2] - rest[:, 2].max()) < 1e-9  # on the top edge
    assert abs(rest[k, 0] - 0.5 * (rest[:, 0].min() + rest[:, 0].max())) < 1e-9  # the middle


def test_plant_overrides_change_the_plant_and_name_unknown_entries():
    base = plant_model("arm")
    cur = plant_model("arm", overrides={"muscle_profile": "current"}, mismatch=True)
    assert base.config["muscle_profile"] == "material" and cur.config["muscle_profile"] == "current"
    assert cur.config["youngs_modulus"] == pytest.approx(1.2 * base.config["youngs_modulus"])
    # the profile changes the response once the arm has stretched and the inputs change
    a, b = base.simulator(), plant_model("arm", overrides={"muscle_profile": "current"}).simulator()
    rng = np.random.default_rng(0)
    for _ in range(20):
        u = rng.uniform(-0.5, 0.5, base.n_inputs)
        ya, yb = np.asarray(a.step_sample(u)), np.asarray(b.step_sample(u))
    assert np.abs(ya - yb).max() > 1e-6
    with pytest.raises(ValueError, match="overrides: unknown arm config entries \\['muscle'\\]"):
        plant_model("arm", overrides={"muscle": "current"})


def test_mismatch_and_bad_arguments():
    base, mis = plant_model("arm"), plant_model("arm", mismatch=True)
    assert mis.config["youngs_modulus"] == pytest.approx(1.2 * base.config["youngs_modulus"])
    assert mis.config["damping_constant"] == pytest.approx(1.5 * base.config["damping_constant"])
    with pytest.raises(ValueError, match="system"):
        plant_model("snake")
    with pytest.raises(ValueError, match="scenario"):
        run_loop(
            base,
            None,
            np.zeros(3),
            np.zeros(3),
            n_steps=1,
            ramp_steps=0,
            step_k=0,
            scenario="wind",
            rng=None,
        )


def test_loop_applies_the_input_bias_from_the_step():
    plant = plant_model("arm")
    seen = []

    class Hold:
        def control(self, y, r):
            seen.append(np.array(r))
            return np.zeros(plant.n_inputs)

    rest = np.asarray(plant.simulator().y)
    ref = rest + 0.01
    Y = run_loop(
        plant, Hold(), ref, rest, n_steps=6, ramp_steps=4, step_k=3, scenario="input_bias", rng=None
    )
    assert np.allclose(seen[1], rest + 0.5 * 0.01) and np.allclose(seen[-1], ref)
    assert np.abs(Y[3] - rest).max() < 1e-9  # zero input until the step: at rest
    assert np.abs(Y[6] - rest).max() > 1e-6  # the bias moves it


def test_loop_records_the_controllers_cpu_time_not_its_sleep():
    import time

    plant = plant_model("arm")

    class SleepThenWork:
        def control(self, y, r):
            time.sleep(0.02)  # waiting: wall time, no CPU time
            t = time.thread_time()
            while time.thread_time() - t < 0.005:  # work: 5 ms of CPU time
                pass
            return np.zeros(plant.n_inputs)

    rest = np.asarray(plant.simulator().y)
    cpu = []
    run_loop(
        plant,
        SleepThenWork(),
        rest,
        rest,
        n_steps=3,
        ramp_steps=0,
        step_k=1,
        scenario="nominal",
        rng=None,
        step_cpu_ns=cpu,
    )
    assert len(cpu) == 3
    assert all(4.5e6 <= c < 15e6 for c in cpu), cpu  # the 5 ms of work, not the 20 ms sleep


def test_mismatched_grid_lowers_dt_within_the_stiffer_plants_estimate():
    from softkoop.tasks.robustness_scenarios import mismatched, plant_model

    base = plant_model("grid")
    assert base.dt > mismatched(base).stable_dt()  # the nominal step is unstable for it
    g = mismatched(base)
    assert g.dt <= g.stable_dt() and g.dt < base.dt
    ratio = g.sample_dt / g.dt
    assert abs(ratio - round(ratio)) < 1e-9 and g.sample_dt == base.sample_dt
    g.check_dt()
    arm = plant_model("arm")
    assert mismatched(arm).dt == arm.dt  # stable as it is: unchanged
