"""softkoop.references (grid force fits) against numpy/scipy references, and one small closed loop
on the physics plant (a 1×1 grid)."""

import numpy as np
import pytest

from softkoop import references
from softkoop.output_weights import metric_output_weights

try:
    from softkoop import rod
    from softkoop.control import DenseMPC
    from softkoop.edmd import EDMD

    HAVE_CORE = True
except ImportError:  # no compiled core in this build
    HAVE_CORE = False

needs_core = pytest.mark.skipif(not HAVE_CORE, reason="needs the compiled core")


def _toy_steady(G, rest, quad=0.0):
    """P(u) = rest + G u + quad·(Σu²)·e_z per point: a steady-state map with an even part."""

    def steady(U):
        U = np.atleast_2d(U)
        lin = rest[None] + (U @ G.T).reshape(U.shape[0], -1, 3)
        lin[:, :, 2] -= quad * np.sum(U**2, axis=1)[:, None]
        return lin

    return steady


@pytest.fixture
def toy():
    rng = np.random.default_rng(1)
    n_pts, m = 12, 5
    rest = np.column_stack([rng.uniform(0, 1, n_pts), np.zeros(n_pts), rng.uniform(0, 1, n_pts)])
    G = rng.normal(0.0, 0.02, (3 * n_pts, m))
    return rest, G


def test_central_difference_gain_cancels_the_even_part(toy):
    rest, G = toy
    gain = references.steady_state_gain(_toy_steady(G, rest, quad=0.05), G.shape[1], step=0.5)
    np.testing.assert_allclose(gain.G, G, atol=1e-12)
    np.testing.assert_allclose(gain.rest, rest, atol=1e-15)
    assert gain.n_evaluations == 2 * G.shape[1] + 1
    u = np.linspace(-0.3, 0.3, G.shape[1])
    np.testing.assert_allclose(gain.predict(u), rest + (G @ u).reshape(-1, 3), atol=1e-15)


def test_gain_rejects_a_wrong_steady_shape(toy):
    rest, G = toy
    with pytest.raises(ValueError, match="steady"):
        references.steady_state_gain(lambda U: np.zeros((3, 4)), G.shape[1])


def test_unbounded_fits_match_numpy(toy):
    rest, G = toy
    gain = references.SteadyStateGain(rest, G, 0.5, 0)
    u_true = np.array([0.4, -0.2, 0.1, 0.3, -0.5])
    target = gain.predict(u_true) + 1e-4 * np.random.default_rng(2).normal(size=rest.shape)
    r = (target - rest).ravel()
    u_ls = references.fit_forces(gain, target, bounds=(-10, 10), ridge=0.0)
    np.testing.assert_allclose(u_ls, np.linalg.lstsq(G, r, rcond=None)[0], atol=1e-9)
    lam = 1e-2 * np.mean(np.sum(G * G, axis=0))
    u_ridge = references.fit_forces(gain, target, bounds=(-10, 10), ridge=1e-2)
    np.testing.assert_allclose(
        u_ridge, np.linalg.solve(G.T @ G + lam * np.eye(5), G.T @ r), atol=1e-9
    )
    assert np.linalg.norm(u_ridge) < np.linalg.norm(u_ls)


def test_bounded_fit_matches_scipy_minimize(toy):
    from scipy.optimize import minimize

    rest, G = toy
    gain = references.SteadyStateGain(rest, G, 0.5, 0)
    target = gain.predict(np.array([1.5, -0.2, 0.9, 0.3, -1.4]))  # outside the box
    u = references.fit_forces(gain, target, bounds=(-0.8, 0.8), ridge=1e-3)
    assert np.all(np.abs(u) <= 0.8 + 1e-12) and np.isclose(np.abs(u).max(), 0.8)
    r = (target - rest).ravel()
    lam = 1e-3 * np.mean(np.sum(G * G, axis=0))

    def cost(x):
        e = G @ x - r
        return e @ e + lam * x @ x, 2 * G.T @ e + 2 * lam * x

    ref = minimize(
        cost,
        np.zeros(5),
        jac=True,
        bounds=[(-0.8, 0.8)] * 5,
        method="L-BFGS-B",
        options={"ftol": 1e-15, "gtol": 1e-12},
    )
    np.testing.assert_allclose(u, ref.x, atol=1e-6)


def test_fit_rejects_bad_arguments(toy):
    rest, G = toy
    gain = references.SteadyStateGain(rest, G, 0.5, 0)
    with pytest.raises(ValueError, match="bounds"):
        references.fit_forces(gain, rest, bounds=(1, -1))
    with pytest.raises(ValueError, match="ridge"):
        references.fit_forces(gain, rest, ridge=-1.0)
    with pytest.raises(ValueError, match="target"):
        references.fit_forces(gain, rest[:3])


def test_shoot_grid_corrects_the_linearisation_on_the_true_map(toy):
    rest, G = toy
    steady = _toy_steady(G, rest, quad=0.01)  # the linear model misses the even part
    gain = references.steady_state_gain(steady, G.shape[1])
    u_true = np.array([0.5, -0.4, 0.3, 0.2, -0.5])
    target = steady(u_true[None])[0]
    res0 = references.shoot_grid(
        steady, gain, {"t": target}, bounds=(-0.8, 0.8), ridge=0.0, iterations=0
    )["t"]
    res = references.shoot_grid(
        steady, gain, {"t": target}, bounds=(-0.8, 0.8), ridge=0.0, iterations=4
    )["t"]
    # the reference is the measured steady state under the returned inputs, never the prediction
    np.testing.assert_allclose(res.reference, steady(res.u[None])[0], atol=1e-15)
    assert res.residual_rmse_m < 0.2 * res0.residual_rmse_m
    assert res.reachable and res.n_evaluations == 5 + gain.n_evaluations
    far = references.shoot_grid(steady, gain, {"t": target + [0.0, 1.0, 0.0]}, tolerance_m=0.01)[
        "t"
    ]
    assert not far.reachable and far.residual_rmse_m > 0.5  # reported with its residual


@needs_core
def test_fold_on_a_one_cell_grid_plant_within_one_percent():
    """End to end on the physics: 1×1 grid (4 rods, 4 forces), EDMD, force-fit fold reference,
    DenseMPC with metric weights on the plant; steady RMSE against the reachable reference."""
    from softkoop import closed_loop as cl
    from softkoop import shapes
    from softkoop.data import piecewise_constant, trajectory_rng

    g = rod.grid(1)
    U = np.stack(
        [piecewise_constant(120, g.n_inputs, trajectory_rng(5, i), hold_steps=30) for i in range(8)]
    )
    Y = rod.simulate_batch(g, U, threads=2, progress=False).y
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the clamped points are constant channels
        lm = EDMD(delays=0, degree=1).fit(list(Y), [np.vstack([u, u[-1:]]) for u in U]).model_
    steady = shapes.RodSteadyState(g, damping_constant=2.5, settle_s=1.5, threads=2)
    gain = references.steady_state_gain(steady, g.n_inputs)
    target = shapes.grid_target("fold", gain.rest, amplitude=0.02)
    ref = references.shoot_grid(steady, gain, {"fold": target}, bounds=(-0.8, 0.8), iterations=1)[
        "fold"
    ]
    assert np.abs(ref.u).max() <= 0.8 + 1e-12
    moving = (np.ptp(Y.reshape(-1, g.n_outputs), axis=0) > 1e-9).astype(float)
    mpc = DenseMPC(lm, horizon=10, Q=metric_output_weights(lm, moving), R=1e-4, u_min=-1, u_max=1)
    run = cl.run_closed_loop(
        g.simulator(),
        mpc,
        ref.reference.ravel(),
        n_steps=100,
        n_delays=0,
        u_init=np.zeros(g.n_inputs),
    )
    edge = 1.0
    start = cl.grid_rmse_percent(run.y[:1], ref.reference, edge)
    pct = cl.grid_rmse_percent(run.y, ref.reference, edge, window=10)
    assert start > 0.5  # the reference is away from rest ...
    assert pct < 0.1 * start and pct < 1.0  # ... and reached on the plant
