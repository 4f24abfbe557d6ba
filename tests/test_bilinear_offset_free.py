"""Offset-free RTI MPC on a bilinear model: the linear controller's inputs when H = 0 (plain
and in kinematic coordinates), offset-free tracking of a bilinear plant at the bilinear steady
state, the filter's exact prediction, bad input."""

from __future__ import annotations

import numpy as np
import pytest

import softkoop.rod as rod
from helpers.arm_open_loop import kinematic_fit
from softkoop.bilinear import BilinearEDMD, BilinearModel
from softkoop.bilinear_offset_free import BilinearOffsetFreeMPC
from softkoop.kinematic_model import KinematicModel
from softkoop.kinematic_offset_free import KinematicOffsetFreeMPC
from softkoop.offset_free import OffsetFreeMPC

MPC = dict(horizon=10, R=1e-2, R_delta=0.3, u_min=-1.0, u_max=1.0)


def _with_zero_H(lm):
    """The BilinearModel of a LinearModel: the same A, B, C, scalers and lift, H = 0."""
    m, N = lm.n_inputs, lm.n_state
    return BilinearModel(
        lm.A,
        lm.B,
        np.zeros((m, N, N)),
        lm.C,
        y_scaler=lm.y_scaler,
        u_scaler=lm.u_scaler,
        lift=lm.lifter,
        n_delays=lm.n_delays,
    )


@pytest.fixture(scope="module")
def arm():
    return rod.soft_arm(n_elements=6)


@pytest.fixture(scope="module")
def fitted(arm):
    return kinematic_fit(arm)


def _closed_loop(arm, controllers, target, n_steps):
    """Run the first controller on the arm; every controller sees the same measurements.
    Returns the inputs (n_steps, len(controllers), m)."""
    sim = arm.simulator()
    sim.reset()
    y = np.asarray(sim.y)
    out = []
    for _ in range(n_steps):
        us = [c.control(y, target) for c in controllers]
        out.append(us)
        y = np.asarray(sim.step_sample(us[0]))
    return np.array(out)


def test_kinematic_controller_with_zero_H_returns_the_linear_inputs(arm, fitted):
    est, data = fitted
    lin = est.model_
    bil = KinematicModel(
        _with_zero_H(lin.inner), lin.chains, lin.y_scaler, readout=lin.readout, C_lin=lin.C_lin
    )
    u_star = np.random.default_rng(7).uniform(-0.3, 0.3, arm.n_inputs)
    target = arm.simulate(np.repeat(u_star[None], 300, axis=0)).y[-1]
    opts = dict(
        # a well-conditioned target QP: with the default ε = 1e-6 the weak directions of the
        # steady gain amplify the round-off of the two eliminations (LU here, SVD null space
        # in TargetCalculator) to ~1e-7 in u (test_reduced_target_is_the_null_space_target)
        target_epsilon=1e-2,
        residuals=data,
        Q="metric",
        metric_reference=target,
        integral_gain=0.01,
        hold_samples=1,
        residual_scale=0.1,
        estimator=dict(W_d=1e-3),
        **MPC,
    )
    ref = KinematicOffsetFreeMPC(lin, **opts)
    ctrl = KinematicOffsetFreeMPC(bil, target_step=None, **opts)  # the linear target's step
    assert isinstance(ctrl.inner, BilinearOffsetFreeMPC) and isinstance(ref.inner, OffsetFreeMPC)
    U = _closed_loop(arm, [ref, ctrl], target, 80)
    assert np.abs(U[:, 0]).max() > 0.05  # the loop moves the arm
    np.testing.assert_allclose(U[:, 1], U[:, 0], rtol=0, atol=2e-9)
    np.testing.assert_allclose(ctrl.correction, ref.correction, rtol=0, atol=1e-10)
    assert ctrl.qp_failures == 0
    for key in ("estimator", "target", "qp", "total", "encode"):
        assert len(ctrl.timings[key]) == 80
    ctrl.reset()
    assert ctrl.timings["total"] == [] and ctrl.inner.last_target is None


def _bilinear_plant(seed=0):
    """A stable bilinear system y+ = A y + B u + Σ u_j H_j y (p = 3, m = 2) and its data."""
    rng = np.random.default_rng(seed)
    p, m = 3, 2
    A = rng.normal(size=(p, p))
    A *= 0.8 / max(abs(np.linalg.eigvals(A)))
    B = rng.normal(size=(p, m))
    H = 0.15 * rng.normal(size=(m, p, p))

    def step(y, u):
        return A @ y + B @ u + np.einsum("j,jab,b->a", u, H, y)

    Ys, Us = [], []
    for _ in range(6):
        U = rng.uniform(-1, 1, (120, m))
        y = [rng.normal(size=p)]
        for u in U[:-1]:
            y.append(step(y[-1], u))
        Ys.append(np.array(y))
        Us.append(U)
    return step, Ys, Us


def test_tracks_a_bilinear_plant_without_offset_at_its_steady_state():
    step, Ys, Us = _bilinear_plant()
    model = BilinearEDMD(delays=0).fit(Ys, Us).model_
    ctrl = BilinearOffsetFreeMPC(
        model, horizon=15, R=1e-3, u_min=-1.0, u_max=1.0, estimator=dict(W_d=1e-3)
    )
    u_ref = np.array([0.6, -0.5])  # far from u = 0, where H moves the dynamics most
    y_ref = np.zeros(3)
    for _ in range(300):
        y_ref = step(y_ref, u_ref)
    bias = np.array([0.05, -0.03, 0.02])  # a sensor offset the output disturbance absorbs
    y = np.zeros(3)
    for _ in range(250):
        y = step(y, ctrl.control(y + bias, y_ref + bias))
    np.testing.assert_allclose(y, y_ref, atol=1e-6)
    tgt = ctrl.last_target
    assert tgt.status == "solved" and tgt.reachable
    # the target is a steady state of the bilinear model itself, at the applied input
    np.testing.assert_allclose(model.step(tgt.z, tgt.u_scaled), tgt.z, atol=1e-9)
    np.testing.assert_allclose(ctrl.u_prev, tgt.u, atol=1e-6)
    np.testing.assert_allclose(
        ctrl.estimator.d_hat,
        model.y_scaler.transform(bias) - model.y_scaler.transform(np.zeros(3)),
        atol=1e-6,
    )
    assert ctrl.qp_failures == 0


def test_reduced_target_is_the_null_space_target():
    step, Ys, Us = _bilinear_plant()
    model = BilinearEDMD(delays=0).fit(Ys, Us).model_
    ctrl = BilinearOffsetFreeMPC(model, horizon=5, u_min=-0.4, u_max=0.4, target_step=None)
    rng = np.random.default_rng(3)
    ctrl.control(Ys[0][5], Ys[0][9])
    u_max = 0.0
    for _ in range(5):
        z = ctrl.estimator.z_hat + 0.1 * rng.normal(size=model.n_state) * (
            np.arange(model.n_state) != model.n_state - 1
        )
        A, B, c = ctrl._linearised(z, rng.uniform(-0.5, 0.5, model.n_inputs))
        r, d = rng.normal(size=3), 0.1 * rng.normal(size=3)
        a = ctrl._reduced_target(A, B, c, r, d, z, None)
        b = ctrl._null_space_target(A, B, c, r, d, z)
        assert a.status == b.status == "solved"
        np.testing.assert_allclose(a.u, b.u, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.z, b.z, rtol=0, atol=1e-9)
        np.testing.assert_allclose(a.y, b.y, rtol=0, atol=1e-9)
        assert a.residual_m == pytest.approx(b.residual_m, abs=1e-9)
        assert a.reachable == b.reachable
        u_max = max(u_max, np.abs(a.u).max())
    assert u_max == pytest.approx(0.4)  # a bound is active in some of them


def test_residual_noise_of_the_exact_bilinear_model_is_the_floor():
    from softkoop.estimation import noise_from_residuals

    step, Ys, Us = _bilinear_plant()
    model = BilinearEDMD(delays=0).fit(Ys, Us).model_
    W, _ = noise_from_residuals(model, Ys, Us, floor=1e-9)
    assert np.abs(W - 1e-9 * np.eye(model.n_state)).max() < 1e-12
    # the linear part alone leaves the bilinear term in the residuals: the check could fail
    W_lin, _ = noise_from_residuals(model._linear, Ys, Us, floor=1e-9)
    assert np.trace(W_lin) > 1e-3


def test_filter_predicts_with_the_bilinear_step():
    step, Ys, Us = _bilinear_plant()
    model = BilinearEDMD(delays=0).fit(Ys, Us).model_
    ctrl = BilinearOffsetFreeMPC(model, horizon=5, u_min=-1.0, u_max=1.0)
    y = Ys[0][0]
    ctrl.control(y, np.zeros(3))
    z_prev, u = ctrl.estimator.z_hat, ctrl.u_prev
    y = step(y, u)
    ctrl.control(y, np.zeros(3))
    # exact model, measurement = prediction: the innovation is zero and ẑ = f(ẑ, u)
    np.testing.assert_allclose(
        ctrl.estimator.z_hat, model.step(z_prev, model.u_scaler.transform(u)), atol=1e-10
    )
    np.testing.assert_allclose(ctrl.estimator.d_hat, 0.0, atol=1e-10)


def test_bad_input(fitted):
    est, data = fitted
    with pytest.raises(TypeError, match="model: expected a softkoop.bilinear.BilinearModel"):
        BilinearOffsetFreeMPC(est.model_.inner)
    bil = _with_zero_H(est.model_.inner)
    with pytest.raises(ValueError, match="estimator: time_varying"):
        BilinearOffsetFreeMPC(bil, estimator=dict(disturbance="input"))
    kin = KinematicModel(_with_zero_H(est.model_.inner), est.model_.chains, est.model_.y_scaler)
    with pytest.raises(ValueError, match="steady_gain_learning: needs a linear inner model"):
        KinematicOffsetFreeMPC(kin, steady_gain_learning=True, **MPC)
    ctrl = KinematicOffsetFreeMPC(kin, **MPC)
    with pytest.raises(TypeError, match="set_model: replaces a linear inner model"):
        ctrl.set_model(est.model_.inner)
