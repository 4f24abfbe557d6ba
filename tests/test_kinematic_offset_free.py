"""Offset-free MPC in kinematic coordinates: the same controller as OffsetFreeMPC on q, the
projected integrator removing the offset on a shape a small arm holds, bad input."""

from __future__ import annotations

import numpy as np
import pytest

import softkoop.rod as rod
from helpers.arm_open_loop import final_error, kinematic_fit
from softkoop.kinematic_offset_free import KinematicOffsetFreeMPC
from softkoop.offset_free import OffsetFreeMPC

MPC = dict(horizon=10, R=1e-2, R_delta=0.3, u_min=-1.0, u_max=1.0)


@pytest.fixture(scope="module")
def arm():
    return rod.soft_arm(n_elements=6)


@pytest.fixture(scope="module")
def fitted(arm):
    return kinematic_fit(arm)


def test_is_offset_free_mpc_on_the_kinematic_coordinates(arm, fitted):
    est, data = fitted
    chains = est.model_.chains
    kin = KinematicOffsetFreeMPC(est.model_, residuals=data, **MPC)
    Q = [chains.encode(y) for y in data[0]]
    ref = OffsetFreeMPC(est.model_.inner, Q=1.0, estimator=dict(residuals=(Q, data[1])), **MPC)
    y, r = data[0][3][40], data[0][5][-1]
    for k in range(5):
        u = kin.control(y, r)
        np.testing.assert_allclose(u, ref.control(chains.encode(y), chains.encode(r)), atol=1e-12)
        y = data[0][3][41 + k]
    assert len(kin.timings["encode"]) == 5 and kin.qp_failures == 0
    kin.reset()
    assert kin.timings["encode"] == [] and kin.timings["total"] == []


@pytest.fixture(scope="module")
def held_offset(arm, fitted):
    """A shape the arm holds, the controller options, and the plain controller's final error
    there (no integrator)."""
    est, data = fitted
    u_star = np.random.default_rng(7).uniform(-0.3, 0.3, arm.n_inputs)
    target = arm.simulate(np.repeat(u_star[None], 300, axis=0)).y[-1]
    opts = dict(residuals=data, estimator=dict(W_d=1e-3), **MPC)
    return target, opts, final_error(arm, KinematicOffsetFreeMPC(est.model_, **opts), target)


def test_projected_integrator_removes_the_least_squares_offset(arm, fitted, held_offset):
    est, _ = fitted
    target, opts, plain = held_offset
    integ = KinematicOffsetFreeMPC(est.model_, integral_gain=0.05, **opts)
    with_integrator = final_error(arm, integ, target)
    # more coordinates than inputs: the output-disturbance target alone keeps an offset
    assert plain > 0.01
    assert with_integrator < 3e-3 and with_integrator < 0.2 * plain
    assert np.abs(integ.correction).max() > 0
    integ.reset()
    assert not integ.correction.any()


def test_metric_weights_are_the_scaled_position_error_gauss_newton_matrix(fitted):
    est, data = fitted
    km = est.model_
    ref = data[0][4][-1]
    W = KinematicOffsetFreeMPC.metric_weights(km, ref)
    # finite differences of the scaled positions with respect to the scaled coordinates
    q0 = km.chains.encode(ref)
    hq, hy = km.q_scaler.half_range, km.y_scaler.half_range
    n = q0.size
    J = np.empty((ref.size, n))
    for i in range(n):
        dq = np.zeros(n)
        dq[i] = 1e-6 * hq[i]
        J[:, i] = (km.chains.decode(q0 + dq) - km.chains.decode(q0 - dq)) / (2e-6 * hy)
    np.testing.assert_allclose(W, J.T @ J, rtol=1e-6, atol=1e-8 * np.abs(W).max())
    kin = KinematicOffsetFreeMPC(km, Q="metric", metric_reference=ref, **MPC)
    np.testing.assert_allclose(kin.inner._base.Q, W, rtol=1e-12, atol=1e-14)


def test_bad_input(fitted):
    est, data = fitted
    with pytest.raises(TypeError, match="model: expected a KinematicModel"):
        KinematicOffsetFreeMPC(est.model_.inner, **MPC)
    with pytest.raises(ValueError, match="metric_reference"):
        KinematicOffsetFreeMPC(est.model_, Q="metric", **MPC)
    with pytest.raises(ValueError, match="Q: expected"):
        KinematicOffsetFreeMPC(est.model_, Q="metres", **MPC)
    with pytest.raises(ValueError, match="integral_gain"):
        KinematicOffsetFreeMPC(est.model_, integral_gain=2.0, **MPC)
    with pytest.raises(TypeError, match="residuals"):
        KinematicOffsetFreeMPC(est.model_, residuals=3, **MPC)
    with pytest.raises(ValueError, match="noise_window"):
        KinematicOffsetFreeMPC(est.model_, noise_model="positions", **MPC)
    with pytest.raises(ValueError, match="noise_window"):
        KinematicOffsetFreeMPC(est.model_, noise_order=3, **MPC)
    with pytest.raises(ValueError, match="noise_order"):
        KinematicOffsetFreeMPC(est.model_, noise_order=1, **MPC)
    with pytest.raises(ValueError, match="noise_order"):
        KinematicOffsetFreeMPC(est.model_, noise_window=50, noise_order=1, **MPC)
    kin = KinematicOffsetFreeMPC(est.model_, residuals=data, **MPC)
    with pytest.raises(ValueError, match="reference"):
        kin.control(data[0][0][0], np.zeros(3))
    with pytest.raises(ValueError, match="riccati_rtol"):
        kin.inner.estimator.riccati_rtol = 0.0


def test_integrator_guards(arm, fitted):
    """Held references only; the residual schedule slows the gain; conditional integration
    projects onto the gain of the unsaturated inputs only."""
    est, data = fitted
    opts = dict(residuals=data, integral_gain=0.05, **MPC)
    y, r = data[0][3][40], data[0][5][-1]
    held = KinematicOffsetFreeMPC(est.model_, hold_samples=3, **opts)
    for _ in range(3):
        held.control(y, r)
        assert not held.correction.any()  # the reference has not been held 3 samples yet
    held.control(y, r)
    assert held.correction.any()
    held.control(y, r + 1e-3)  # a moved reference stops the integrator again
    c = held.correction.copy()
    held.control(y, r + 1e-3)
    np.testing.assert_array_equal(held.correction, c)

    plain = KinematicOffsetFreeMPC(est.model_, **opts)
    slow = KinematicOffsetFreeMPC(est.model_, residual_scale=1e-3, **opts)
    for _ in range(2):
        plain.control(y, r)
        slow.control(y, r)
    rho = slow.last_target.residual_m
    assert rho > 0
    step_plain = np.abs(plain.correction).max()
    assert 0 < np.abs(slow.correction).max() < step_plain

    cond = KinematicOffsetFreeMPC(est.model_, anti_windup=True, **opts)
    free = np.ones(arm.n_inputs, dtype=bool)
    free[:4] = False
    P = cond._projection(free)
    from softkoop.closed_loop import gain_range_projection

    np.testing.assert_allclose(P, gain_range_projection(cond.gain[:, 4:]), atol=1e-14)
    np.testing.assert_allclose(P @ P, P, atol=1e-12)
    assert np.linalg.matrix_rank(P, tol=1e-8) < np.linalg.matrix_rank(cond.projection, tol=1e-8)
    assert not cond._projection(np.zeros(arm.n_inputs, dtype=bool)).any()
    with pytest.raises(ValueError, match="hold_samples"):
        KinematicOffsetFreeMPC(est.model_, hold_samples=-1, **opts)
    with pytest.raises(ValueError, match="residual_scale"):
        KinematicOffsetFreeMPC(est.model_, residual_scale=0.0, **opts)


def test_directional_conditional_integration_frees_the_bounds_the_step_leaves(arm, fitted):
    """anti_windup="directional": an input on a bound stays in the integrator's projection
    when the step's least-squares input change moves it back inside, and is frozen when the
    step pushes it further out."""
    from softkoop.target import SteadyTarget

    est, data = fitted
    ctrl = KinematicOffsetFreeMPC(
        est.model_, residuals=data, integral_gain=0.05, anti_windup="directional", **MPC
    )
    q = ctrl.chains.encode(data[0][3][40])
    q_ref = ctrl.chains.encode(data[0][5][-1])
    e = q_ref - q
    du = np.linalg.pinv(ctrl.gain) @ (ctrl.projection @ e)
    up, down = np.flatnonzero(du > 0), np.flatnonzero(du < 0)
    assert up.size and down.size
    u = np.zeros(arm.n_inputs)
    u[up[0]] = -1.0  # on its lower bound, the step raises it: stays free
    u[down[0]] = -1.0  # on its lower bound, the step lowers it further: frozen
    m = arm.n_inputs
    ctrl.inner.last_target = SteadyTarget(
        z=None, u=u, u_scaled=u, y=None, reachable=False, residual_m=0.0, status="solved"
    )
    ctrl._integrator_step(q, q_ref)
    free = np.ones(m, dtype=bool)
    free[down[0]] = False
    expected = np.clip(0.05 * (ctrl._projection(free) @ e), -0.5, 0.5)
    np.testing.assert_allclose(ctrl.correction, expected, atol=1e-12)
    assert not np.allclose(ctrl._projection(free), ctrl.projection)
    # plain conditional integration freezes both
    plain = KinematicOffsetFreeMPC(
        est.model_, residuals=data, integral_gain=0.05, anti_windup=True, **MPC
    )
    plain.inner.last_target = ctrl.inner.last_target
    plain._integrator_step(q, q_ref)
    both = np.ones(m, dtype=bool)
    both[[up[0], down[0]]] = False
    np.testing.assert_allclose(
        plain.correction, np.clip(0.05 * (plain._projection(both) @ e), -0.5, 0.5), atol=1e-12
    )
    with pytest.raises(ValueError, match="anti_windup"):
        KinematicOffsetFreeMPC(est.model_, anti_windup="one_sided", **MPC)


def test_metric_weights_of_chosen_points_with_regularisation(fitted):
    est, data = fitted
    km = est.model_
    ref = data[0][4][-1]
    tip = np.zeros(km.chains.n_points)
    tip[-1] = 1.0
    W = KinematicOffsetFreeMPC.metric_weights(km, ref, tip, 1e-3)
    _, J = km.chains.decode(km.chains.encode(ref), jacobian=True)
    JS = (J * km.q_scaler.half_range[None, :]) / km.y_scaler.half_range[:, None]
    np.testing.assert_allclose(W, JS[-3:].T @ JS[-3:] + 1e-3 * np.eye(JS.shape[1]), atol=1e-12)
    with pytest.raises(ValueError, match="point_weights"):
        KinematicOffsetFreeMPC.metric_weights(km, ref, -tip)
    with pytest.raises(ValueError, match="regularisation"):
        KinematicOffsetFreeMPC.metric_weights(km, ref, tip, -1.0)


def test_noise_window_raises_the_filter_noise_to_the_measured_one(arm, fitted):
    est, data = fitted
    u_star = np.random.default_rng(3).uniform(-0.2, 0.2, arm.n_inputs)
    target = arm.simulate(np.repeat(u_star[None], 300, axis=0)).y[-1]
    ctrl = KinematicOffsetFreeMPC(est.model_, residuals=data, noise_window=50, **MPC)
    V0 = ctrl.inner.estimator.V.copy()
    L0 = ctrl.inner.estimator.gain.copy()
    rng = np.random.default_rng(0)
    sim = arm.simulator()
    sim.reset()
    y = np.asarray(sim.y)
    for _ in range(120):
        y_noisy = y + 1e-3 * rng.standard_normal(y.shape)
        y = np.asarray(sim.step_sample(ctrl.control(y_noisy, target)))
    kf = ctrl.inner.estimator
    assert ctrl.noise_updates >= 1
    # never below the residuals' V, raised where the 1 mm noise is larger, a smaller gain
    assert np.all(np.diag(kf.V) >= np.diag(V0) - 1e-15)
    assert np.diag(kf.V).max() > 10 * np.diag(V0).max()
    assert np.linalg.norm(kf.gain) < np.linalg.norm(L0)
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.inner.estimator.V, V0)
    np.testing.assert_allclose(ctrl.inner.estimator.gain, L0, rtol=1e-10, atol=1e-14)


def test_encoded_noise_covariance_matches_sampled_encodings(arm, fitted):
    """J_κ Σ_y J_κᵀ against the sample covariance of κ(y + v) − κ(y), v white: full, with the
    correlation κ makes between neighbouring segments."""
    est, data = fitted
    km = est.model_
    ctrl = KinematicOffsetFreeMPC(
        km, residuals=data, noise_window=50, noise_model="positions", **MPC
    )
    y = data[0][4][-1]
    q = km.chains.encode(y)
    sigma = np.full(y.size, 1e-3)
    sigma[:3] = 0.0  # the clamped base does not move
    V = ctrl.encoded_noise_covariance(q, sigma)
    rng = np.random.default_rng(1)
    E = np.stack(
        [km.chains.encode(y + sigma * rng.standard_normal(y.size)) - q for _ in range(4000)]
    )
    E /= km.q_scaler.half_range
    V_mc = np.cov(E, rowvar=False)
    d = np.sqrt(np.diag(V_mc))
    # relative to the standard deviations: 4000 samples give ~2-3 % sampling error
    np.testing.assert_allclose(V / np.outer(d, d), V_mc / np.outer(d, d), atol=0.06)
    off = V_mc / np.outer(d, d) - np.eye(d.size)
    assert np.abs(off).max() > 0.3  # correlated: a diagonal V would miss this
    with pytest.raises(ValueError, match="noise_model"):
        KinematicOffsetFreeMPC(km, residuals=data, noise_model="angles", **MPC)
    with pytest.raises(ValueError, match="sigma_y"):
        ctrl.encoded_noise_covariance(q, sigma[:-1])


def test_position_noise_model_sets_the_encoded_covariance(arm, fitted):
    est, data = fitted
    u_star = np.random.default_rng(3).uniform(-0.2, 0.2, arm.n_inputs)
    target = arm.simulate(np.repeat(u_star[None], 300, axis=0)).y[-1]
    ctrl = KinematicOffsetFreeMPC(
        est.model_, residuals=data, noise_window=50, noise_model="positions", **MPC
    )
    kf = ctrl.inner.estimator
    V0, L0 = kf.V.copy(), kf.gain.copy()
    rng = np.random.default_rng(0)
    sim = arm.simulator()
    sim.reset()
    y = np.asarray(sim.y)
    moving = np.ptp(np.concatenate(data[0]), axis=0) > 1e-9
    for k in range(250):
        y_noisy = y + 1e-3 * rng.standard_normal(y.shape) * moving
        y = np.asarray(sim.step_sample(ctrl.control(y_noisy, target)))
        if k == 51:  # the first full window (50 second differences) is at sample 52
            assert ctrl.noise_updates == 1 and kf.converging
    assert ctrl.noise_updates >= 2  # the first window holds the motion from rest too
    # V − V0 is the encoding of the estimated σ_y ≈ 1 mm at the measured shape
    V1 = ctrl.encoded_noise_covariance(ctrl.chains.encode(y), 1e-3 * moving)
    dV = kf.V - V0
    ratio = np.diag(dV) / np.diag(V1)
    # a variance from 50 second differences has a relative spread of about sqrt(2/50) per
    # channel (a factor 0.75 .. 2.3 over the channels), and the arm's motion left in the window
    # biases it up; their median is within 50 % of the true noise
    assert 0.75 < np.median(ratio) < 1.5, ratio
    assert np.abs(dV - np.diag(np.diag(dV))).max() > 0.1 * np.diag(dV).max()  # full
    assert np.linalg.norm(kf.gain) < 0.75 * np.linalg.norm(L0)


def test_learnt_target_input_removes_the_least_squares_offset(arm, fitted, held_offset):
    est, _ = fitted
    target, opts, plain = held_offset
    # R = 0.3 on u − u_s keeps the applied input near the learnt target input
    learnt = KinematicOffsetFreeMPC(
        est.model_, steady_gain_learning=dict(rate=0.05), **{**opts, "R": 0.3}
    )
    with_learner = final_error(arm, learnt, target)
    assert plain > 0.01
    assert with_learner < 3e-3 and with_learner < 0.2 * plain
    assert learnt.inner.target.input_override is not None
    np.testing.assert_allclose(learnt.inner.last_target.u, learnt.learner.u_target)
    learnt.learner.qp_failures += 2  # the learner's failed Newton steps count with the MPC's
    assert learnt.qp_failures == learnt.inner.qp_failures + 2
    learnt.reset()
    assert learnt.inner.target.input_override is None and learnt.learner.u_target is None
    with pytest.raises(ValueError, match="exclusive"):
        KinematicOffsetFreeMPC(est.model_, integral_gain=0.01, steady_gain_learning=True, **opts)
    with pytest.raises(TypeError, match="steady_gain_learning"):
        KinematicOffsetFreeMPC(est.model_, steady_gain_learning=0.05, **opts)


def _outer_loop_fixed_point(ctrl, q_plant, q_ref, z_hat, n_iter):
    """Iterate the integrator against a static plant ``q_plant(u)`` (physical q), assuming
    the inner MPC settles on each target: target → its input → the plant's q → one
    integrator step. Returns the last target input."""
    u = np.zeros(ctrl.n_inputs)
    for _ in range(n_iter):
        tgt = ctrl.inner.target(q_ref + ctrl.correction, None, u, z_hat)
        u = tgt.u
        ctrl.inner.last_target = tgt
        ctrl._integrator_step(q_plant(u), q_ref)
    return u


def _fixed_point_options(data, r):
    """The controller options of the fixed-point tests: the directional integrator, the metric
    weights at ``r``, a correction bound far away."""
    return dict(
        residuals=data,
        integral_gain=0.2,
        anti_windup="directional",
        Q="metric",
        metric_reference=r,
        metric_regularisation=1e-3,
        max_correction=10.0,  # the fixed point, not the correction's bound
        **MPC,
    )


def test_target_weighted_projection_converges_to_the_bounded_least_squares(arm, fitted):
    """projection="target": for a shape that needs two inputs beyond their bounds, on a plant
    whose input gains differ from the model's (the same range per input), the integrator's
    fixed point holds those inputs on their bound and redistributes the free ones to the
    bounded least-squares optimum of the target-weighted error through the plant's gain
    (scipy.optimize.lsq_linear); the orthogonal projector's fixed point is another one."""
    from scipy.optimize import lsq_linear

    est, data = fitted
    m = arm.n_inputs
    r = data[0][5][-1]
    opts = _fixed_point_options(data, r)
    weighted = KinematicOffsetFreeMPC(est.model_, projection="target", **opts)
    plain = KinematicOffsetFreeMPC(est.model_, **opts)
    weighted.control(r, r)  # start the filter: the invariant coordinates' estimate
    z_hat = weighted.inner.estimator.z_hat
    q_zero = weighted.inner.target.at_input(np.zeros(m), weighted.chains.encode(r), None, z_hat).y
    G = weighted.gain * np.linspace(0.7, 1.3, m)  # the plant's gain: per-input errors
    u_far = np.random.default_rng(3).uniform(-0.3, 0.3, m)
    u_far[[0, 2]] = [-1.15, 1.1]  # the shape needs these beyond their bounds

    def q_plant(u):
        return q_zero + G @ u

    q_ref = q_plant(u_far)
    u_w = _outer_loop_fixed_point(weighted, q_plant, q_ref, z_hat, 300)
    u_o = _outer_loop_fixed_point(plain, q_plant, q_ref, z_hat, 300)

    h = est.model_.q_scaler.half_range
    ev, V = np.linalg.eigh(weighted.inner.target.Q / np.outer(h, h))  # W, physical q
    Wh = (V * np.sqrt(np.clip(ev, 0.0, None))) @ V.T

    def cost(u):
        return float(np.sum((Wh @ (q_ref - q_plant(u))) ** 2))

    best = lsq_linear(Wh @ G, Wh @ (q_ref - q_zero), bounds=(-1.0, 1.0), tol=1e-12)
    assert best.x[0] == pytest.approx(-1.0) and best.x[2] == pytest.approx(1.0)
    np.testing.assert_allclose(u_w, best.x, atol=2e-3)
    assert cost(u_w) <= cost(best.x) * (1 + 1e-3)
    # the free inputs are redistributed: holding the others at u_far is far worse
    assert cost(np.clip(u_far, -1.0, 1.0)) > 100 * cost(best.x)
    assert cost(u_o) > 2 * cost(best.x)
    with pytest.raises(ValueError, match="projection"):
        KinematicOffsetFreeMPC(est.model_, projection="metric", **MPC)


def _ramped_run(arm, ctrl, target, ramp: int, n_steps: int):
    """Closed loop from rest with the reference ramped to ``target`` over ``ramp`` samples;
    returns the largest point distance [m] per sample and the filter's d̂ after each call."""
    sim = arm.simulator()
    sim.reset()
    y, rest = np.asarray(sim.y), np.asarray(sim.y).copy()
    err, d_hat = [], []
    for k in range(n_steps):
        r = rest + min(1.0, (k + 1) / ramp) * (target - rest)
        y = np.asarray(sim.step_sample(ctrl.control(y, r)))
        d_hat.append(ctrl.inner.estimator.d_hat)
        err.append(np.linalg.norm((y - target).reshape(-1, 3), axis=1).max())
    return np.array(err), np.array(d_hat)


def test_restart_on_hold_restarts_the_filter_from_the_lifted_history(arm, fitted, held_offset):
    """On the first held sample the estimate restarts from the lift of the measured history:
    d̂ = 0 then (before that sample's correction), once per hold, and not without the option."""
    est, data = fitted
    target, opts, _ = held_offset
    ramp = 30
    plain = KinematicOffsetFreeMPC(est.model_, integral_gain=0.05, **opts)
    restart = KinematicOffsetFreeMPC(est.model_, integral_gain=0.05, restart_on_hold=True, **opts)
    _, d_plain = _ramped_run(arm, plain, target, ramp, 60)
    _, d_restart = _ramped_run(arm, restart, target, ramp, 60)
    assert plain.restarts == 0 and restart.restarts == 1
    # identical until the reference is held (sample ramp: the first repeated reference)
    np.testing.assert_allclose(d_restart[: ramp - 1], d_plain[: ramp - 1], atol=1e-12)
    # the ramp's transient left d̂ large; after the restart only one correction is in it
    k = ramp  # the call at which _held == 1
    assert np.linalg.norm(d_plain[k]) > 2 * np.linalg.norm(d_restart[k])
    restart.reset()
    assert restart.restarts == 0 and restart._history == []
    with pytest.raises(ValueError, match="restart_on_hold"):
        KinematicOffsetFreeMPC(est.model_, restart_on_hold="yes", **MPC)


def _input_bias_run(arm, ctrl, target, n_steps=400, k_step=200, bias=0.05):
    """Largest point distance [m] per sample holding ``target`` from rest, +``bias`` on every
    input from sample ``k_step``."""
    sim = arm.simulator()
    sim.reset()
    y, err = np.asarray(sim.y), []
    for k in range(n_steps):
        u = ctrl.control(y, target)
        y = np.asarray(sim.step_sample(u + (bias if k >= k_step else 0.0)))
        err.append(np.linalg.norm((y - target).reshape(-1, 3), axis=1).max())
    return np.array(err)


def test_target_error_integrator_leaves_the_step_transient_to_the_disturbance_estimate(
    arm, fitted, held_offset
):
    """integrator_error="target" integrates q_ref − q_s of the last target, not the measured
    error: after an input-bias step the shape comes back faster (the transient is not
    integrated and unwound), and it is still offset-free."""
    est, _ = fitted
    target, opts, _ = held_offset
    errs = {}
    for mode in ("measured", "target"):
        ctrl = KinematicOffsetFreeMPC(est.model_, integral_gain=0.05, integrator_error=mode, **opts)
        errs[mode] = _input_bias_run(arm, ctrl, target)
    after = slice(230, 350)  # 0.3–1.5 s after the step
    assert errs["target"][after].mean() < 0.5 * errs["measured"][after].mean()
    assert errs["target"][-1] < 3e-3  # the bias is removed
    # the update: gain · P (q_ref − q_s) of the last target, nothing before the first target
    ctrl = KinematicOffsetFreeMPC(est.model_, integral_gain=0.05, integrator_error="target", **opts)
    y = np.asarray(arm.simulator().y)
    q_ref = ctrl.chains.encode(target)
    ctrl.control(y, target)
    assert not ctrl.correction.any()  # the first call has no target to integrate yet
    q_s = ctrl.last_target.y
    ctrl.control(y, target)
    expected = np.clip(0.05 * ctrl.projection @ (q_ref - q_s), -0.5, 0.5)
    np.testing.assert_allclose(ctrl.correction, expected, atol=1e-12)
    with pytest.raises(ValueError, match="integrator_error"):
        KinematicOffsetFreeMPC(est.model_, integral_gain=0.05, integrator_error="plant", **MPC)


def test_metric_weights_in_metres_count_every_point_and_axis_alike(fitted):
    est, data = fitted
    km = est.model_
    ref = data[0][4][-1]
    W_s = KinematicOffsetFreeMPC.metric_weights(km, ref)
    W_m = KinematicOffsetFreeMPC.metric_weights(km, ref, units="metres")
    # finite differences of the positions in metres with respect to the scaled coordinates
    q0 = km.chains.encode(ref)
    hq = km.q_scaler.half_range
    n = q0.size
    J = np.empty((ref.size, n))
    for i in range(n):
        dq = np.zeros(n)
        dq[i] = 1e-6 * hq[i]
        J[:, i] = (km.chains.decode(q0 + dq) - km.chains.decode(q0 - dq)) / 2e-6
    G = J.T @ J
    c = np.trace(W_s) / np.trace(G)  # the scaled metric's overall size
    np.testing.assert_allclose(W_m, c * G, rtol=1e-6, atol=1e-8 * np.abs(W_m).max())
    np.testing.assert_allclose(np.trace(W_m), np.trace(W_s), rtol=1e-12)
    assert not np.allclose(W_m, W_s, rtol=1e-2)  # the y scaler's half ranges differ per channel
    kin = KinematicOffsetFreeMPC(km, Q="metric", metric_reference=ref, metric_units="metres", **MPC)
    np.testing.assert_allclose(kin.inner._base.Q, W_m, rtol=1e-12, atol=1e-14)
    with pytest.raises(ValueError, match="units"):
        KinematicOffsetFreeMPC.metric_weights(km, ref, units="mm")
    with pytest.raises(ValueError, match="units"):
        KinematicOffsetFreeMPC(km, Q="metric", metric_reference=ref, metric_units="m", **MPC)
    # explicit Q weights have their own units: metric_units would be ignored, so it raises
    with pytest.raises(ValueError, match="metric_units.*Q='metric'"):
        KinematicOffsetFreeMPC(km, Q=1.0, metric_units="metres", **MPC)
    # no weighted point: the metres weights would be 0/0
    zero = np.zeros(km.chains.n_points)
    with pytest.raises(ValueError, match="point_weights"):
        KinematicOffsetFreeMPC.metric_weights(km, ref, zero, units="metres")


def test_position_projection_through_a_given_gain_converges_to_the_positions_optimum(arm, fitted):
    """projection="positions" with ``projection_gain`` the plant's (a full, not per-input,
    error on the model's): the integrator's fixed point is the bounded least squares of the
    position error W = Jᵀ J at the reference through that gain (scipy.optimize.lsq_linear),
    with the two inputs the shape needs beyond their bounds held; the same projection through
    the model's gain ends at a costlier point, the target-weighted one at a far costlier
    one."""
    from scipy.optimize import lsq_linear

    est, data = fitted
    m = arm.n_inputs
    r = data[0][5][-1]
    opts = _fixed_point_options(data, r)
    model_gain = KinematicOffsetFreeMPC(est.model_, projection="positions", **opts)
    rng = np.random.default_rng(5)
    G = model_gain.gain @ (np.eye(m) + 0.2 * rng.normal(size=(m, m)))  # the plant's gain
    given = KinematicOffsetFreeMPC(est.model_, projection="positions", projection_gain=G, **opts)
    target_w = KinematicOffsetFreeMPC(est.model_, projection="target", **opts)
    target_w.set_projection_gain(G)
    given.control(r, r)  # start the filter: the invariant coordinates' estimate
    z_hat = given.inner.estimator.z_hat
    q_zero = given.inner.target.at_input(np.zeros(m), given.chains.encode(r), None, z_hat).y
    u_far = rng.uniform(-0.3, 0.3, m)
    u_far[[0, 2]] = [-1.4, 1.4]  # the shape needs these beyond their bounds

    def q_plant(u):
        return q_zero + G @ u

    q_ref = q_plant(u_far)
    _, J = given.chains.decode(given.chains.encode(r), jacobian=True)

    def cost(u):
        return float(np.sum((J @ (q_ref - q_plant(u))) ** 2))

    best = lsq_linear(J @ G, J @ (q_ref - q_zero), bounds=(-1.0, 1.0), tol=1e-12)
    assert best.x[0] == pytest.approx(-1.0, abs=1e-4) and best.x[2] == pytest.approx(1.0, abs=1e-4)
    u_g = _outer_loop_fixed_point(given, q_plant, q_ref, z_hat, 300)
    np.testing.assert_allclose(u_g, best.x, atol=2e-3)
    assert cost(u_g) <= cost(best.x) * (1 + 1e-3)
    u_m = _outer_loop_fixed_point(model_gain, q_plant, q_ref, z_hat, 300)
    u_t = _outer_loop_fixed_point(target_w, q_plant, q_ref, z_hat, 300)
    # through the model's gain the point is close but not the optimum; in the target's
    # weights (the y scaler's per-channel scales) the position error is far larger
    assert cost(u_m) > 1.01 * cost(best.x)
    assert cost(u_t) > 10 * cost(best.x)


def test_projection_gain_and_positions_bad_input(fitted):
    est, data = fitted
    n_q, m = est.model_.chains.n_coordinates, est.model_.inner.B.shape[1]
    r = data[0][5][-1]
    with pytest.raises(ValueError, match="metric_reference"):
        KinematicOffsetFreeMPC(est.model_, integral_gain=0.1, projection="positions", **MPC)
    with pytest.raises(ValueError, match="projection_gain"):
        KinematicOffsetFreeMPC(est.model_, projection_gain=np.zeros((n_q, m)), **MPC)
    with pytest.raises(ValueError, match="projection_gain"):
        KinematicOffsetFreeMPC(
            est.model_, integral_gain=0.1, projection_gain=np.zeros((n_q, m + 1)), **MPC
        )
    bad = np.zeros((n_q, m))
    bad[0, 0] = np.nan
    ctrl = KinematicOffsetFreeMPC(
        est.model_, integral_gain=0.1, projection="positions", metric_reference=r, **MPC
    )
    with pytest.raises(ValueError, match="projection_gain"):
        ctrl.set_projection_gain(bad)
