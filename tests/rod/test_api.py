"""The documented Python API of softkoop.rod: shapes, consistency, determinism, bad input."""

from __future__ import annotations

import copy
import json

import numpy as np
import pytest

import softkoop
import softkoop.rod as rod
from softkoop._core import rod as core


@pytest.fixture(scope="module")
def arm():
    return rod.soft_arm()


@pytest.fixture(scope="module")
def schedule(arm):
    return np.random.default_rng(0).uniform(-1, 1, (20, arm.n_inputs))


def test_arm_contract(arm):
    assert (arm.n_inputs, arm.n_outputs, arm.n_tracking) == (10, 18, 6)
    assert arm.dt == 1e-4 and arm.sample_dt == 0.01 and arm.steps_per_sample == 100
    assert arm.n_rods == 1 and arm.n_nodes == 21
    assert arm.tracking_indices.tolist() == [[0, i] for i in (0, 4, 8, 12, 16, 20)]
    cfg = json.loads(json.dumps(arm.config))
    assert cfg["damping_constant"] == pytest.approx(1.2732, abs=1e-4)
    assert cfg["gravity"] is False
    assert arm.stable_dt() == pytest.approx(
        4.35e-4, rel=0.01
    )  # theory/rod.md §9: 4.3e-4 at n_e = 20


def test_simulate_shapes_and_outputs(arm, schedule):
    res = arm.simulate(schedule, record=("tracking", "positions", "velocities", "directors"))
    T = schedule.shape[0]
    assert res.t.shape == (T + 1,) and res.t[0] == 0.0
    assert res.t[-1] == pytest.approx(T * arm.sample_dt, rel=1e-12)
    assert res.tracking.shape == (T + 1, 6, 3)
    assert res.y.shape == (T + 1, 18)
    np.testing.assert_array_equal(res.y, res.tracking.reshape(T + 1, -1))
    assert res.positions.shape == (T + 1, 21, 3)
    assert res.velocities.shape == (T + 1, 21, 3)
    assert res.directors.shape == (T + 1, 20, 3, 3)
    np.testing.assert_array_equal(res.tracking[:, :, :], res.positions[:, [0, 4, 8, 12, 16, 20], :])
    np.testing.assert_array_equal(res.tracking[:, 0], np.zeros((T + 1, 3)))  # clamped base
    np.testing.assert_allclose(res.positions[0, :, 2], np.linspace(0, 1, 21), atol=1e-15)
    assert np.abs(res.tracking[-1, -1] - [0, 0, 1]).max() > 0.05  # inputs bend the arm


def test_batch_equals_single_and_is_thread_independent(arm, schedule):
    rng = np.random.default_rng(1)
    U = rng.uniform(-1, 1, (5, 8, arm.n_inputs))
    U[0] = schedule[:8]
    b1 = rod.simulate_batch(arm, U, threads=1, progress=False)
    b2 = rod.simulate_batch(arm, U, threads=2, progress=False)
    b3 = rod.simulate_batch(arm, U, threads=3, progress=False, record=("positions",))
    np.testing.assert_array_equal(b1.y, b2.y)
    np.testing.assert_array_equal(b1.y, b3.y)
    assert b1.y.shape == (5, 9, 18) and b1.tracking.shape == (5, 9, 6, 3)
    assert b3.positions.shape == (5, 9, 21, 3)
    single = arm.simulate(U[0])
    np.testing.assert_array_equal(b1.y[0], single.y)
    assert len(b1) == 5


def test_batch_progress_callback(arm):
    seen = []
    rod.simulate_batch(
        arm, np.zeros((3, 2, 10)), progress=lambda d, t: seen.append((d, t)), threads=2
    )
    assert seen and seen[-1] == (3, 3)


def test_batch_progress_can_stop(arm):
    with pytest.raises(softkoop.Interrupted):
        rod.simulate_batch(arm, np.zeros((40, 20, 10)), threads=1, progress=lambda d, t: False)


def test_simulator_matches_simulate_and_snapshots(arm, schedule):
    res = arm.simulate(schedule)
    sim = arm.simulator()
    np.testing.assert_array_equal(sim.y, res.y[0])
    ys = []
    snap = None
    for k, u in enumerate(schedule):
        ys.append(sim.step_sample(u))
        if k == 9:
            snap = sim.state
    np.testing.assert_array_equal(np.array(ys), res.y[1:])
    np.testing.assert_array_equal(sim.y, res.y[-1])
    assert sim.t == pytest.approx(res.t[-1])
    # continuing from a snapshot reproduces the second half exactly
    cont = arm.simulate(schedule[10:], initial_state=snap)
    np.testing.assert_array_equal(cont.y, res.y[10:])
    assert copy.deepcopy(snap).time == pytest.approx(snap.time)
    sim.reset(snap)
    np.testing.assert_array_equal(sim.y, res.y[10])
    sim.reset()
    np.testing.assert_array_equal(sim.y, res.y[0])


def test_final_state_continues_run(arm, schedule):
    a = arm.simulate(schedule[:7])
    b = arm.simulate(schedule[7:], initial_state=a.final_state)
    full = arm.simulate(schedule)
    np.testing.assert_array_equal(np.vstack([a.y, b.y[1:]]), full.y)


def test_steady_state_is_at_rest_and_reproducible(arm):
    u = np.r_[
        0.5 * 40.0 / arm.config["torque_scale"] * np.ones(5), np.zeros(5)
    ]  # 20 N·m per element
    tr, info = rod.steady_state(arm, u, t_max=8.0, tol=1e-4, return_result=True)
    assert info["converged"] and info["max_speed"] < 1e-4
    assert tr.shape == (6, 3)
    assert abs(tr[-1, 0]) < 1e-9  # normal muscle bends in the y-z plane only
    assert abs(tr[-1, 1]) > 0.1
    # longer run stays there
    longer = arm.simulate(np.tile(u, (int(round(info["time"] / arm.sample_dt)) + 100, 1)))
    np.testing.assert_allclose(longer.tracking[-1], tr, atol=2e-4)


def test_with_overrides_and_unknown_keys(arm):
    a40 = arm.with_overrides(n_elements=40)
    assert a40.n_nodes == 41 and a40.tracking_indices[:, 1].tolist() == [0, 8, 16, 24, 32, 40]
    assert arm.n_nodes == 21
    with pytest.raises(ValueError, match="unknown parameter"):
        arm.with_overrides(n_elemnts=40)
    with pytest.raises(ValueError, match="unknown parameter"):
        rod.soft_arm(torque=3)


def test_cantilever_and_grid_contracts():
    c = rod.cantilever()
    assert c.n_inputs == 0 and c.n_outputs == 18 and c.steps_per_sample == 2500
    assert c.dt <= c.stable_dt()
    g2, g4 = rod.grid(2), rod.grid(4)
    assert (g2.n_rods, g2.n_inputs, g2.n_tracking, g2.n_outputs) == (12, 12, 72, 216)
    assert (g4.n_rods, g4.n_inputs, g4.n_tracking, g4.n_outputs) == (40, 40, 240, 720)
    assert len(g4.plot_segments()) == 40 and g4.plot_segments()[0].shape == (11, 3)
    json.dumps(g4.config)
    json.dumps(g4.geometry)
    g1 = rod.grid(1)
    assert g1.n_rods == 4


def test_grid_records_per_rod():
    g = rod.grid(2)
    res = g.simulate(np.zeros((2, 12)), record=("positions", "directors"))
    assert res.positions.shape == (3, 12, 11, 3)
    assert res.directors.shape == (3, 12, 10, 3, 3)
    segs = g.plot_segments(res.positions[-1])
    assert len(segs) == 12
    b = rod.simulate_batch(g, np.zeros((2, 2, 12)), progress=False, record=("positions",))
    assert b.positions.shape == (2, 3, 12, 11, 3)


# --------------------------------------------------------------------------- the raw engine
def _rod_system(**kw):
    s = core.RodSystem()
    args = dict(
        n_elements=10,
        start=np.zeros(3),
        direction=np.array([0.0, 0.0, 1.0]),
        normal=np.array([1.0, 0.0, 0.0]),
        base_length=1.0,
        base_radius=0.05,
        density=1000.0,
    )
    args.update(kw)
    s.add_straight_rod(
        args.pop("n_elements"),
        args.pop("start"),
        args.pop("direction"),
        args.pop("normal"),
        args.pop("base_length"),
        args.pop("base_radius"),
        args.pop("density"),
        youngs_modulus=1e7,
        shear_modulus=1e7 / 3,
    )
    return s


def test_initialisation_matches_section_2():
    r = np.linspace(0.05, 0.03, 10)  # tapered
    s = _rod_system(base_radius=r)
    s.finalize()
    d = s.rod_data(0)
    A = np.pi * r**2
    np.testing.assert_allclose(d["shear_matrix"][:, 0, 0], 27 / 28 * 1e7 / 3 * A, rtol=1e-15)
    np.testing.assert_allclose(d["shear_matrix"][:, 2, 2], 1e7 * A, rtol=1e-15)
    I1 = A**2 / (4 * np.pi)
    Be = 1e7 * I1
    lh = 0.1
    np.testing.assert_allclose(
        d["bend_matrix"][:, 0, 0], (Be[1:] * lh + Be[:-1] * lh) / (2 * lh), rtol=1e-14
    )
    m = 1000 * A * lh
    np.testing.assert_allclose(
        d["mass"], np.r_[m[0] / 2, (m[1:] + m[:-1]) / 2, m[-1] / 2], rtol=1e-14
    )
    np.testing.assert_allclose(
        d["mass_second_moment_of_inertia"][:, 2, 2], 1000 * lh * 2 * I1, rtol=1e-14
    )
    np.testing.assert_allclose(d["sigma"], 0, atol=1e-12)
    np.testing.assert_allclose(d["kappa"], 0, atol=1e-12)
    np.testing.assert_allclose(d["radius"], r, rtol=1e-12)


def test_live_views_are_zero_copy():
    s = _rod_system()
    s.finalize()
    x = s.position(0)
    assert x.shape == (11, 3)
    x[5, 0] += 1e-3  # perturb through the view
    assert s.position(0)[5, 0] == x[5, 0]
    assert s.director(0).shape == (10, 3, 3)


def test_external_forces_written_through_a_view_act_on_a_torque_only_rod():
    # The arm has only torque forcings, so its kick leaves F_ext out (Rod::external_forces_idle)
    # -- until Python holds a view of it: then a force written there must act, once (the step
    # consumes it), exactly as on a rod whose F_ext is in use.
    m = rod.soft_arm(n_elements=10)
    u = np.full(m.n_inputs, 0.3)
    a, b = m.system(), m.system()
    for s in (a, b):
        s.set_inputs(u)
    f = b.external_forces(0)
    f[-1, 0] = 0.5  # N on the tip, lab x
    a.step(m.dt, 1)
    b.step(m.dt, 1)
    m_tip = b.rod_data(0)["mass"][-1]
    dv = b.velocity(0)[-1, 0] - a.velocity(0)[-1, 0]
    assert dv == pytest.approx(m.dt * 0.5 / m_tip, rel=1e-3)  # the damper's factor is ~1 - 1e-4
    assert np.all(b.external_forces(0) == 0.0)  # consumed by the step
    # a third copy that never exposed F_ext follows `a` bit for bit over many steps
    c = m.system()
    c.set_inputs(u)
    a.step(m.dt, 200)
    c.step(m.dt, 201)
    assert np.array_equal(a.position(0), c.position(0))


def test_step_allocation_free_is_checked_in_cpp():
    """The allocation test lives in cpp/tests/test_rod_system.cpp (needs a debug build)."""
    assert hasattr(core.RodSystem, "step")


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(direction=np.array([0.0, 0.0, 2.0])), "direction: must be a unit vector"),
        (dict(direction=np.zeros(3)), "direction: must be a unit vector"),
        (dict(normal=np.array([0.0, 0.0, 1.0])), "normal: must be perpendicular"),
        (dict(normal=np.zeros(3)), "normal: must be a non-zero"),
        (dict(n_elements=1), "at least 2 elements"),
        (dict(base_radius=-0.05), "radius: must be > 0"),
        (dict(density=0.0), "density: must be > 0"),
        (dict(start=np.array([np.nan, 0.0, 0.0])), "start: must be finite"),
        (dict(base_radius=np.ones(3)), "base_radius"),
    ],
)
def test_bad_rod_construction(kw, match):
    with pytest.raises(ValueError, match=match):
        _rod_system(**kw)


def test_bad_moduli_and_presets():
    s = core.RodSystem()
    with pytest.raises(ValueError, match="youngs_modulus"):
        s.add_straight_rod(
            5,
            np.zeros(3),
            np.array([1.0, 0, 0]),
            np.array([0, 1.0, 0]),
            1.0,
            0.1,
            1.0,
            youngs_modulus=-1.0,
            shear_modulus=1.0,
        )
    with pytest.raises(ValueError, match="shear_modulus"):
        rod.soft_arm(shear_modulus=0.0)
    with pytest.raises(ValueError, match="youngs_modulus"):
        rod.soft_arm(youngs_modulus=-1e7)
    with pytest.raises(ValueError, match="n_elements"):
        rod.soft_arm(n_elements=1)
    with pytest.raises(ValueError, match="m: the grid needs m >= 1"):
        rod.grid(0)
    with pytest.raises(ValueError, match="direction"):
        rod.soft_arm(direction=[0, 0, 3])


def test_bad_schedules(arm):
    with pytest.raises(ValueError, match=r"U: expected shape \(T, n_inputs\) with n_inputs = 10"):
        arm.simulate(np.zeros((5, 9)))
    with pytest.raises(ValueError, match="U: expected a 2-D"):
        arm.simulate(np.zeros(10))
    U = np.zeros((3, 10))
    U[1, 4] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        arm.simulate(U)
    with pytest.raises(ValueError, match=r"\(B, T, n_inputs\)"):
        rod.simulate_batch(arm, np.zeros((2, 3, 4)), progress=False)
    with pytest.raises(ValueError, match="record"):
        arm.simulate(np.zeros((1, 10)), record=("forces",))
    with pytest.raises(ValueError, match="u: expected shape"):
        arm.simulator().step_sample(np.zeros(3))
    g = rod.grid(2)
    with pytest.raises(ValueError, match="n_inputs = 12"):
        g.simulate(np.zeros((2, 11)))


def test_unstable_dt_refused_with_estimate_and_flag():
    a = rod.soft_arm(dt=1e-3, sample_dt=0.01)
    with pytest.raises(
        ValueError, match=r"exceeds the stability estimate 0\.00043\d s.*allow_unstable_dt=True"
    ):
        a.simulate(np.zeros((1, 10)))
    with pytest.raises(ValueError, match="allow_unstable_dt"):
        a.simulator()
    with pytest.raises(ValueError, match="allow_unstable_dt"):
        rod.simulate_batch(a, np.zeros((1, 1, 10)), progress=False)


def _poisoned(model, rod_index=0, at=0.05):
    """A state whose rod `rod_index` carries a NaN velocity: the next step must diverge.
    (A dt above the estimate makes the rod blow up but, with PyElastica's clipped kernels,
    usually stays finite; that case is refused up front by the dt check.)"""
    sim = model.simulator()
    for _ in range(int(round(at / model.sample_dt))):
        sim.step_sample(np.zeros(model.n_inputs))
    st = sim.state
    st._system.velocity(rod_index)[3, 1] = np.nan
    return st


def test_divergence_raises_simulation_diverged_naming_step_time_rod(arm):
    st = _poisoned(arm)
    with pytest.raises(softkoop.SimulationDiverged) as ei:
        arm.simulate(np.zeros((3, 10)), initial_state=st)
    e = ei.value
    assert isinstance(e, RuntimeError)
    assert e.rod == 0 and e.step == 501 and e.time == pytest.approx(0.0501, rel=1e-9)
    assert "arm" in str(e) and "step 501" in str(e)
    with pytest.raises(
        softkoop.SimulationDiverged, match="trajectory 0: simulation diverged at step 501"
    ):
        rod.simulate_batch(arm, np.zeros((2, 3, 10)), progress=False, initial_state=st)


def test_grid_divergence_names_rod_and_joints():
    g = rod.grid(2)
    st = _poisoned(g, rod_index=7)
    with pytest.raises(
        softkoop.SimulationDiverged, match=r"grid rod 7 has non-finite.*attached joints: FixedJoint"
    ) as ei:
        g.simulate(np.zeros((2, 12)), initial_state=st)
    assert ei.value.rod == 7


def test_bad_joints():
    s = _rod_system()
    s.add_straight_rod(
        10,
        np.array([0.0, 0, 1.0]),
        np.array([0.0, 0, 1.0]),
        np.array([1.0, 0, 0]),
        1.0,
        0.05,
        1000.0,
        youngs_modulus=1e7,
        shear_modulus=1e7 / 3,
    )
    with pytest.raises(ValueError, match="joined to itself"):
        s.add_free_joint(0, 3, 0, 3, 1.0, 0.0)
    with pytest.raises(ValueError, match="out of range for rod 1"):
        s.add_free_joint(0, -1, 1, 10, 1.0, 0.0)
    with pytest.raises(ValueError, match="rod 5 does not exist"):
        s.add_free_joint(0, -1, 5, 0, 1.0, 0.0)
    with pytest.raises(ValueError, match="rest_rotation_matrix"):
        s.add_fixed_joint(0, -1, 1, 0, 1.0, 0.0, 1.0, 0.0, 2 * np.eye(3))
    with pytest.raises(ValueError, match="rest_rotation_matrix"):
        s.add_fixed_joint(0, -1, 1, 0, 1.0, 0.0, 1.0, 0.0, np.diag([1.0, 1.0, -1.0]))
    s.add_fixed_joint(0, -1, 1, 0, 1.0, 0.0, 1.0, 0.0, np.eye(3))


def test_damper_dt_mismatch_and_unfinalized_step():
    s = _rod_system()
    s.add_damper(0, "uniform", 1e-4, 1.0)
    with pytest.raises(ValueError, match="finalize"):
        s.step(1e-4)
    s.finalize()
    with pytest.raises(ValueError, match="time_step = 0.0001"):
        s.step(2e-4)
    with pytest.raises(ValueError, match="protocol"):
        s2 = _rod_system()
        s2.add_damper(0, "viscous", 1e-4, 1.0)
    with pytest.raises(ValueError, match="finalized"):
        s.add_gravity(0, np.zeros(3))


def test_numba_float64_arrays_accepted():
    """Arrays made by numba carry a distinct (equal) float64 descriptor; they must work."""
    ea = pytest.importorskip("elastica")
    r = ea.CosseratRod.straight_rod(
        5,
        np.zeros(3),
        np.array([1.0, 0, 0]),
        np.array([0, 1.0, 0]),
        1.0,
        0.1,
        1000.0,
        youngs_modulus=1e6,
    )
    s = core.RodSystem()
    s.add_rod(
        np.ascontiguousarray(r.position_collection.T),
        np.moveaxis(r.director_collection, 2, 0).copy(),
        r.radius,
        r.density,
        youngs_modulus=1e6,
        shear_modulus=1e6 / 3,
    )
    s.finalize()
    np.testing.assert_allclose(s.position(0), r.position_collection.T)


def test_batch_tqdm_progress_bar_runs(arm, capsys):
    b = rod.simulate_batch(arm, np.zeros((2, 2, 10)), progress=True)
    assert b.y.shape == (2, 3, 18)


def test_batch_ctrl_c_stops_cleanly(arm):
    """SIGINT during a batch raises KeyboardInterrupt promptly; the interpreter stays usable."""
    import os
    import signal
    import threading
    import time

    timer = threading.Timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT))
    timer.start()
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt):
        rod.simulate_batch(arm, np.zeros((400, 300, 10)), threads=2, progress=False)
    timer.join()
    assert time.perf_counter() - t0 < 30.0  # 400 x 3 s would take minutes
    assert arm.simulate(np.zeros((1, 10))).y.shape == (2, 18)
