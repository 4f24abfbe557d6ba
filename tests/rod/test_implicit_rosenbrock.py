"""The Rosenbrock-W integrator of the implicit stepper (``ImplicitStepper(system,
integrator="rosenbrock")``): error against the converged explicit engine, second order from
two steps, stability far beyond the explicit limit on the steel cantilever, and the error
cases."""

from __future__ import annotations

import numpy as np
import pytest

import softkoop.rod as rod
from softkoop._core import rod as core


def _run(model, dt, T, integrator=None, refresh=10, U=None):
    """Tracking of `model` over T samples at step dt: the explicit engine (integrator None) or
    the implicit stepper with `integrator`."""
    m = model.with_overrides(dt=dt)
    s = m.system()
    U = np.zeros((T, m.n_inputs)) if U is None else U
    kw = {}
    stepper = "PositionVerlet"
    if integrator is not None:
        stepper = "implicit"
        kw["implicit_stepper"] = core.ImplicitStepper(
            s, integrator=integrator, rosenbrock_refresh=refresh
        )
    out = core.simulate(
        s, U, m.steps_per_sample, dt, m.tracking_indices, False, False, False, stepper, None, **kw
    )
    return out["tracking"], out.get("implicit_stats")


def _err(a, b):
    return float(np.linalg.norm(a - b, axis=-1).max())


# a short, damped cantilever released from straight: the sag transient
_CANT = dict(n_elements=10, sample_dt=1e-3, damping="uniform", damping_constant=140.0)


@pytest.fixture(scope="module")
def cantilever_reference():
    m = rod.cantilever(**_CANT)
    dt = 0.45 * m.stable_dt()  # 2·dt within the explicit limit
    dt = 1e-3 / (2 * np.ceil(0.5e-3 / dt))  # 2·dt divides the sample too
    fine, _ = _run(m, dt, 20)
    coarse, _ = _run(m, 2 * dt, 20)
    return m, 2 * fine - coarse  # Richardson: the explicit engine is first order with a damper


def test_rosenbrock_matches_the_converged_explicit_engine_at_second_order(cantilever_reference):
    m, ref = cantilever_reference
    e1, st1 = _run(m, 1e-4, 20, "rosenbrock")
    e2, st2 = _run(m, 5e-5, 20, "rosenbrock")
    err1, err2 = _err(e1, ref), _err(e2, ref)
    sag = float(np.abs(ref[:, -1, 2]).max())
    assert err1 < 1e-3 * sag
    order = np.log2(err1 / err2)
    # second order, reduced (stiff modes far beyond 1/h excited by the release from straight):
    # a first-order method would give 1
    assert 1.6 < order < 2.5, (err1, err2, order)
    assert st1["steps"] == 200 and st1["newton_iterations"] == 0
    assert st1["jacobians"] == 20  # a matrix every 10 steps


def test_rosenbrock_stays_second_order_with_the_initial_matrix_where_the_step_resolves_the_modes():
    # A W-method is second order for any matrix: on the arm at steps near the explicit limit
    # (no mode far beyond 1/h) the matrix of the initial state, kept for the whole run, gives
    # the order and nearly the errors of a fresh matrix per step. Reference: the midpoint
    # stepper at a step 10x below the smallest here.
    m = rod.soft_arm(sample_dt=0.005)
    U = np.full((4, m.n_inputs), 0.3)
    ref, _ = _run(m, 2.5e-6, 4, "midpoint", U=U)
    errs = {}
    for refresh in (1, 10**6):
        errs[refresh] = [
            _err(_run(m, h, 4, "rosenbrock", refresh, U=U)[0], ref) for h in (1e-4, 5e-5, 2.5e-5)
        ]
        orders = np.log2(np.array(errs[refresh][:-1]) / np.array(errs[refresh][1:]))
        assert (orders > 1.85).all() and (orders < 2.3).all(), (refresh, errs[refresh], orders)
    assert np.allclose(errs[10**6], errs[1], rtol=0.1)


def test_rosenbrock_is_stable_on_the_steel_cantilever_beyond_2000x_the_explicit_step():
    m = rod.cantilever(n_elements=20, sample_dt=1e-3)  # undamped beyond its model's default
    assert 1e-3 > 2000 * m.stable_dt()
    track, st = _run(m, 1e-3, 200, "rosenbrock")
    assert np.isfinite(track).all() and st["steps"] == 200
    # L-stable: the motion the step does not resolve is damped, so the tip stays within the
    # static-sag scale and its swing (peak to peak over 50 steps) shrinks from the first
    # window to the last although the model has no damping.
    z = track[:, -1, 2]
    assert np.abs(z).max() < 0.02
    assert np.ptp(z[-50:]) < 0.8 * np.ptp(z[:50]), (np.ptp(z[:50]), np.ptp(z[-50:]))


def test_rosenbrock_refuses_joined_rods_naming_the_integrator():
    s = rod.grid(2).system()
    with pytest.raises(NotImplementedError, match="integrator='rosenbrock'"):
        core.ImplicitStepper(s, integrator="rosenbrock")


def test_bad_integrator_and_refresh_are_named():
    s = rod.cantilever(n_elements=5).system()
    with pytest.raises(ValueError, match="integrator"):
        core.ImplicitStepper(s, integrator="radau")
    with pytest.raises(ValueError, match="rosenbrock_refresh"):
        core.ImplicitStepper(s, integrator="rosenbrock", rosenbrock_refresh=0)


def test_a_frozen_matrix_on_the_arm_is_refreshed_by_the_error_control_not_returned_metres_off():
    # The soft arm (u = 0.3) at dt = 1e-3 with the initial state's matrix kept for the run: the
    # stale matrix lets the bent arm drift by more than a metre within 0.19 s, and neither
    # divergence bound sees it. The embedded error estimate must reject those steps (refresh,
    # then shrink) so that the result stays within 0.1 m of the midpoint rule's (itself close
    # to the converged explicit engine, test_implicit.py). The case is deterministic and must
    # complete; the raise below the minimum step is tested in
    # cpp/tests/test_rod_implicit_rosenbrock.cpp.
    base = rod.soft_arm(sample_dt=0.01)
    U = np.full((19, base.n_inputs), 0.3)
    ref, _ = _run(base, 1e-3, 19, "midpoint", U=U)
    frozen, stats = _run(base, 1e-3, 19, "rosenbrock", refresh=2**31 - 1, U=U)
    assert stats["rejected"] > 0 and stats["jacobians"] > 1, stats
    assert stats["max_error"] <= 1.0, stats
    assert _err(frozen, ref) < 0.1, (_err(frozen, ref), stats)
