"""The implicit midpoint stepper through the public API (``stepper="implicit"``): the steel
cantilever's static sag against the explicit engine at 100x its step, batch = single runs,
the arm at a step ten times the explicit default, and the error cases."""

from __future__ import annotations

import numpy as np
import pytest

import softkoop
import softkoop.rod as rod
from softkoop._core import rod as core


def _settled_sag(model):
    """Tip sag after 0.15 s under a critical uniform damper (released from straight)."""
    m = model.with_overrides(damping="uniform", damping_constant=140.0)
    res = m.simulate(np.zeros((150, 0)))
    sag = -res.tracking[-1, -1, 2]
    assert abs(res.tracking[-1, -1, 2] - res.tracking[-5, -1, 2]) < 1e-4 * sag  # at rest
    return sag, res


def test_cantilever_static_sag_matches_the_explicit_engine_at_100x_its_step():
    explicit = rod.cantilever(n_elements=20)  # dt = 4e-7 s, the explicit limit
    assert explicit.dt > 0.9 * explicit.stable_dt()
    sag_x, _ = _settled_sag(explicit)
    implicit = rod.cantilever(n_elements=20, stepper="implicit", dt=4e-5)
    sag_i, res = _settled_sag(implicit)
    # the same discrete model at rest: the same equilibrium
    assert sag_i == pytest.approx(sag_x, rel=1e-4)
    assert sag_i == pytest.approx(3.04e-3, rel=0.01)
    st = res.implicit_stats
    assert st["steps"] == 150 * 25 and st["rejected"] == 0
    assert st["min_dt"] == pytest.approx(4e-5)


def test_implicit_runs_beyond_the_stability_estimate_without_allow_unstable_dt():
    m = rod.cantilever(n_elements=20, stepper="implicit", dt=1e-3)
    assert m.dt > 1000 * m.stable_dt()
    m.check_dt()  # no ValueError: the estimate bounds the explicit steppers only
    explicit = rod.cantilever(n_elements=20, dt=1e-3)
    with pytest.raises(ValueError, match="stability estimate"):
        explicit.check_dt()


def test_arm_at_ten_times_the_explicit_step_tracks_a_converged_run():
    U = np.full((20, 10), 0.3)
    ref = rod.soft_arm(dt=2e-6).simulate(U)
    default = rod.soft_arm().simulate(U)  # explicit, dt = 1e-4
    imp = rod.soft_arm(stepper="implicit", dt=1e-3).simulate(U)
    err_default = np.linalg.norm(default.tracking - ref.tracking, axis=-1).max()
    err_imp = np.linalg.norm(imp.tracking - ref.tracking, axis=-1).max()
    assert err_imp < err_default
    assert imp.implicit_stats["steps"] >= 200


def test_arm_converges_at_second_order_with_its_factor_kept_across_steps():
    # The arm under a suddenly applied input: its fast modes make every step start far from
    # its root, so a step takes several simplified-Newton iterations whatever the Jacobian's
    # age. The factor is kept until the iterations it costs beyond those of its first step add
    # up to a new Jacobian's cost, rather than refreshed after every step that needs many
    # iterations, which would take a Jacobian every few steps on this input.
    U = np.full((20, 10), 0.3)
    ref = rod.soft_arm(stepper="implicit", dt=1.25e-4).simulate(U)
    err, stats = [], []
    for dt in (1e-3, 5e-4):
        res = rod.soft_arm(stepper="implicit", dt=dt).simulate(U)
        err.append(np.linalg.norm(res.tracking - ref.tracking, axis=-1).max())
        stats.append(res.implicit_stats)
    assert 3.0 < err[0] / err[1] < 5.5  # second order: 4 per halving
    assert err[0] < 1e-3
    st = stats[0]
    assert st["steps"] == 200 and st["rejected"] == 0
    assert st["steps"] >= 4 * st["jacobians"]
    assert st["newton_iterations"] <= 6 * st["steps"]
    # a forward-difference Jacobian: 23 colours + 1 residuals each
    assert st["residuals"] == st["newton_iterations"] + 24 * st["jacobians"]


def test_corotated_jacobian_reuse_keeps_the_result_and_saves_jacobians():
    # The arm at 20x the explicit step: its elements turn fast, and a factor reused as built
    # ages within a few steps; reused co-rotated with the elements it serves many more. Both
    # solve the same midpoint equations to the Newton tolerance.
    m = rod.soft_arm(stepper="implicit", dt=2e-3)
    U = np.full((20, 10), 0.3)
    out = {}
    for corotated in (True, False):
        sys = m.system()
        st = core.ImplicitStepper(sys, corotated_jacobian=corotated)
        args = (sys, U, m.steps_per_sample, m.dt, m.tracking_indices, False, False, False)
        out[corotated] = core.simulate(*args, "implicit", None, implicit_stepper=st)
    np.testing.assert_allclose(out[True]["tracking"], out[False]["tracking"], rtol=0, atol=1e-7)
    on, off = out[True]["implicit_stats"], out[False]["implicit_stats"]
    assert on["steps"] == off["steps"] == 100 and on["rejected"] == 0
    assert 2 * on["jacobians"] < off["jacobians"]
    assert on["residuals"] < off["residuals"]


def test_batch_equals_single_runs():
    m = rod.soft_arm(stepper="implicit", dt=1e-3, n_elements=10)
    rng = np.random.default_rng(0)
    U = rng.uniform(-0.3, 0.3, size=(3, 5, 10))
    batch = rod.simulate_batch(m, U, threads=2, progress=False)
    assert len(batch.implicit_stats) == 3
    for b in range(3):
        single = m.simulate(U[b])
        np.testing.assert_array_equal(batch.tracking[b], single.tracking)
        assert batch.implicit_stats[b] == single.implicit_stats  # per trajectory, its own


def test_batch_of_an_explicit_model_has_no_implicit_counters():
    m = rod.soft_arm(n_elements=10)
    batch = rod.simulate_batch(m, np.zeros((2, 2, 10)), threads=1, progress=False)
    assert batch.implicit_stats is None


def test_closed_loop_simulator_uses_the_implicit_stepper():
    m = rod.soft_arm(stepper="implicit", dt=1e-3, n_elements=10)
    sim = m.simulator()
    u = np.full(10, 0.2)
    y = [sim.step_sample(u) for _ in range(3)]
    ref = m.simulate(np.tile(u, (3, 1)))
    np.testing.assert_allclose(np.array(y), ref.y[1:], rtol=0, atol=1e-9)
    # one stepper across the samples: its counters are those of the one-call run (a stepper
    # rebuilt per sample would evaluate a fresh Jacobian in every sample)
    assert sim.implicit_stats == ref.implicit_stats
    sim.reset()
    assert sim.implicit_stats["steps"] == 0


def test_a_stepper_of_another_system_is_refused():
    m = rod.soft_arm(stepper="implicit", dt=1e-3, n_elements=10)
    other = core.ImplicitStepper(m.system())
    with pytest.raises(ValueError, match="implicit_stepper"):
        core.simulate(
            m.system(),
            np.zeros((1, 10)),
            1,
            1e-3,
            m.tracking_indices,
            stepper="implicit",
            implicit_stepper=other,
        )


def test_unknown_stepper_name_lists_the_choices():
    s = rod.soft_arm().system()
    with pytest.raises(ValueError, match="'implicit'"):
        core.simulate(s, np.zeros((1, 10)), 1, 1e-4, np.array([[0, -1]]), stepper="Implicit")


def test_newton_failure_raises_simulation_diverged_naming_rod_time_and_residual():
    s = core.RodSystem()
    s.add_straight_rod(
        6,
        np.zeros(3),
        np.array([0, 0, 1.0]),
        np.array([1.0, 0, 0]),
        1.0,
        0.05,
        1000.0,
        youngs_modulus=1e7,
        shear_modulus=1e7 / 3,
        name="arm",
    )
    s.add_one_end_fixed(0)
    s.add_endpoint_forces(0, np.zeros(3), np.array([0, 0, 1e300]), 1e-6)
    s.finalize()
    with pytest.raises(softkoop.SimulationDiverged, match=r"'arm'.*t = .*residual") as info:
        core.simulate(s, np.zeros((2, 0)), 10, 1e-3, np.array([[0, -1]]), stepper="implicit")
    assert info.value.rod == 0
