"""Closed-loop recorder and shape-control metrics (softkoop.closed_loop)."""

import numpy as np
import pytest

from softkoop import closed_loop as cl

from helpers import standins


class ConstantController:
    """Applies fixed inputs and records what it was shown."""

    def __init__(self, u):
        self.u = np.asarray(u, dtype=float)
        self.seen = []

    def control(self, y_history, u_history, reference):
        self.seen.append((y_history.copy(), u_history.copy(), reference.copy()))
        return self.u


def test_closed_loop_records_and_feeds_histories(rng):
    arm = standins.ToyArm()
    u_star = rng.uniform(-0.5, 0.5, 10)
    ref = arm.steady(u_star)[0].ravel()
    ctrl = ConstantController(u_star)
    res = cl.run_closed_loop(arm, ctrl, ref, n_steps=60, n_delays=2)
    assert res.y.shape == (61, 18) and res.u.shape == (60, 10) and res.t.shape == (61,)
    np.testing.assert_allclose(res.t[1] - res.t[0], 0.01)
    # histories: oldest first, initial output repeated, zero inputs before the run
    y0, u0, r0 = ctrl.seen[0]
    assert y0.shape == (3, 18) and u0.shape == (2, 10)
    np.testing.assert_array_equal(y0, np.repeat(res.y[:1], 3, axis=0))
    np.testing.assert_array_equal(u0, 0.0)
    y5, u5, _ = ctrl.seen[5]
    np.testing.assert_array_equal(y5, res.y[3:6])
    np.testing.assert_array_equal(u5, res.u[3:5])
    np.testing.assert_array_equal(r0, ref)
    # the lag plant converges to the steady state of the held input: (1 - 0.3)^60 ≈ 5e-10
    rmse = cl.tracking_rmse(res.y, ref, window=1)
    assert rmse.shape == (6, 3)
    assert cl.worst_rmse(rmse) < 1e-8
    assert res.points().shape == (61, 6, 3)
    assert np.all(res.solve_s >= 0) and np.all(res.plant_s >= 0)


def test_closed_loop_rejects_bad_reference_and_nonfinite_control():
    arm = standins.ToyArm()
    with pytest.raises(ValueError, match="reference"):
        cl.run_closed_loop(arm, ConstantController(np.zeros(10)), np.zeros(17), n_steps=3)
    bad = ConstantController(np.full(10, np.nan))
    with pytest.raises(RuntimeError, match="non-finite inputs at step 0"):
        cl.run_closed_loop(arm, bad, np.zeros(18), n_steps=3)


def test_tracking_rmse_by_hand():
    ref = np.zeros((2, 3))
    y = np.zeros((4, 2, 3))
    y[-2:, 1, 0] = [0.003, 0.004]  # point 1, x: errors 3 mm and 4 mm over the last 2 samples
    y[-1, 0, 2] = 0.001
    r = cl.tracking_rmse(y, ref, window=2)
    assert r[1, 0] == pytest.approx(np.sqrt((0.003**2 + 0.004**2) / 2))
    assert r[0, 2] == pytest.approx(np.sqrt(0.001**2 / 2))
    assert cl.worst_rmse(r) == pytest.approx(r[1, 0])
    assert cl.tracking_rmse(y.reshape(4, 6), ref.ravel())[1, 0] == pytest.approx(0.004)
    with pytest.raises(ValueError, match="window"):
        cl.tracking_rmse(y, ref, window=5)
    with pytest.raises(ValueError, match="reference"):
        cl.tracking_rmse(y, np.zeros((3, 3)))


def test_time_to_within_requires_staying_in_the_band():
    t = np.arange(6) * 0.1
    d = np.array([0.1, 0.005, 0.02, 0.008, 0.009, 0.002])
    assert cl.time_to_within(t, d, 0.01) == pytest.approx(0.3)  # the dip at 0.1 s does not count
    assert cl.time_to_within(t, np.full(6, 0.001), 0.01) == 0.0
    assert cl.time_to_within(t, np.full(6, 0.1), 0.01) is None


def test_point_distance_and_grid_percent():
    y = np.zeros((3, 2, 3))
    y[:, -1] = [0.1, 0.2, 0.3]
    y[-1, -1] = [0.1, 0.2, 0.33]
    d = cl.point_distance(y, [0.1, 0.2, 0.3])
    np.testing.assert_allclose(d, [0.0, 0.0, 0.03])
    ref = np.zeros((2, 3))
    ref[-1] = [0.1, 0.2, 0.3]
    # one of two points 0.03 m off: RMSE = 0.03/sqrt(2); edge 0.25 m
    assert cl.grid_rmse_percent(y, ref, 0.25) == pytest.approx(100 * 0.03 / np.sqrt(2) / 0.25)


class BiasedController:
    """Knows the plant's steady map only up to a gain error: applies 0.8·u*(r) (a stand-in for a
    Koopman model's steady-state gain error), so it settles off the reference."""

    def __init__(self, arm, u_of_ref):
        self.arm, self.u_of_ref, self.n_inputs = arm, u_of_ref, 10

    def control(self, y_history, u_history, reference):
        return 0.8 * self.u_of_ref(reference)


def test_integral_action_removes_a_steady_offset(rng):
    arm = standins.ToyArm()
    u_star = rng.uniform(-0.4, 0.4, 10)
    ref = arm.steady(u_star)[0].ravel()
    # the inner controller inverts the plant's steady map locally (linearised at u*)
    from softkoop import shapes

    def u_of_ref(r):
        res = shapes.shoot(arm.steady, r.reshape(6, 3), n_inputs=10, u0=u_star, max_iterations=3)
        return res.u

    plain = cl.run_closed_loop(arm, BiasedController(arm, u_of_ref), ref, n_steps=40)
    offset = cl.worst_rmse(cl.tracking_rmse(plain.y, ref))
    assert offset > 1e-3
    w = np.r_[np.zeros(3), np.ones(15)]
    ia = cl.IntegralAction(BiasedController(arm, u_of_ref), gain=0.3, weights=w)
    fixed = cl.run_closed_loop(arm, ia, ref, n_steps=40)
    assert cl.worst_rmse(cl.tracking_rmse(fixed.y, ref)) < 0.1 * offset
    with pytest.raises(ValueError, match="gain"):
        cl.IntegralAction(ia, gain=1.5)


def test_ramp_reference_and_per_sample_references():
    R = cl.ramp_reference(np.zeros(3), np.array([1.0, 2.0, 3.0]), n_steps=6, n_ramp=4)
    np.testing.assert_allclose(R[:, 0], [0.25, 0.5, 0.75, 1.0, 1.0, 1.0])
    np.testing.assert_allclose(R[-1], [1.0, 2.0, 3.0])
    np.testing.assert_allclose(cl.ramp_reference(np.zeros(2), np.ones(2), 3, 0), np.ones((3, 2)))
    arm = standins.ToyArm()
    ctrl = ConstantController(np.zeros(10))
    refs = np.arange(5 * 18, dtype=float).reshape(5, 18)
    res = cl.run_closed_loop(arm, ctrl, refs, n_steps=5)
    for k in range(5):
        np.testing.assert_array_equal(
            ctrl.seen[k][2], refs[k]
        )  # the controller saw sample k's reference
    np.testing.assert_array_equal(res.reference, refs[-1])
    with pytest.raises(ValueError, match=r"reference: expected shape \(18,\) or \(5, 18\)"):
        cl.run_closed_loop(arm, ctrl, refs[:4], n_steps=5)


def _static_model(G, rng):
    """A LinearModel whose steady-state gain is G (p, m): z+ = 0.5 z + B u, y = C z."""
    from softkoop.linear_model import AffineScaler, LinearModel

    p, m = G.shape
    A = 0.5 * np.eye(p)
    B = 0.5 * G  # steady gain C (I - A)^{-1} B = G
    return LinearModel(
        A,
        B,
        np.eye(p),
        y_scaler=AffineScaler(np.zeros(p), np.full(p, 2.0)),
        u_scaler=AffineScaler(np.zeros(m), np.full(m, 0.5)),
    )


def test_steady_gain_projection_is_the_projector_onto_the_gain_range(rng):
    G = rng.normal(size=(6, 2))
    P = cl.steady_gain_projection(_static_model(G, rng), n_samples=200)
    np.testing.assert_allclose(P, P.T, atol=1e-12)
    np.testing.assert_allclose(P @ P, P, atol=1e-12)
    assert np.trace(P) == pytest.approx(2.0)
    # the range of the physical gain (scalers undone: dy/du = D_y C S B D_u^-1 = 4 G here)
    Q, _ = np.linalg.qr(G)
    np.testing.assert_allclose(P, Q @ Q.T, atol=1e-9)
    # zero-weight channels are left out of the range
    w = np.r_[0.0, np.ones(5)]
    Pw = cl.steady_gain_projection(_static_model(G, rng), w, n_samples=200)
    np.testing.assert_allclose(Pw[0], 0.0, atol=1e-12)


def test_projected_integral_action_does_not_wind_up_unreachable_errors(rng):
    G = rng.normal(size=(4, 1))
    P = cl.steady_gain_projection(_static_model(G, rng), n_samples=200)
    inner = ConstantController([0.0])
    ia = cl.IntegralAction(inner, 0.5, max_correction=10.0, projection=P)
    e = rng.normal(size=4)
    e_unreachable = e - P @ e  # no input can remove this part at steady state
    for _ in range(50):
        ia.control(np.zeros((1, 4)), np.zeros((0, 1)), e_unreachable)
    np.testing.assert_allclose(ia.correction, 0.0, atol=1e-12)
    plain = cl.IntegralAction(ConstantController([0.0]), 0.5, max_correction=10.0)
    for _ in range(50):
        plain.control(np.zeros((1, 4)), np.zeros((0, 1)), e_unreachable)
    assert np.abs(plain.correction).max() > 1.0  # the unprojected integrator winds up
    with pytest.raises(ValueError, match="projection"):
        cl.IntegralAction(inner, 0.5, projection=np.eye(3)[:2])


class RecordingController:
    """Returns fixed inputs and records the references it was asked for."""

    def __init__(self, u):
        self.u = np.asarray(u, dtype=float)
        self.refs = []

    def control(self, y_history, u_history, reference):
        self.refs.append(np.array(reference, copy=True))
        return self.u.copy()


def test_feedforward_tracker_open_loop_then_previewed_corrected_reference(rng):
    T, m, p, nh = 10, 2, 6, 3
    u_ff = rng.uniform(-1, 1, (T, m))
    y_ff = rng.standard_normal((T + 1, p))
    final = rng.standard_normal(p)
    bias = rng.standard_normal((T, nh, p))
    inner = RecordingController(np.full(m, 0.5))
    tr = cl.FeedforwardTracker(
        inner,
        u_ff,
        y_ff,
        final,
        horizon=nh,
        bias=bias,
        open_loop_steps=2,
        integral_gain=0.2,
        weights=np.r_[0.0, np.ones(p - 1)],
    )
    # the open-loop phase applies the feedforward itself and never asks the controller
    for k in range(2):
        np.testing.assert_array_equal(tr.control(y_ff[k : k + 1], None), u_ff[k])
    assert inner.refs == []
    # then: reference rows y_ff[k+1 : k+1+nh] minus bias[k], plus the integral of the deviation
    y_meas = y_ff[2] + 0.1
    np.testing.assert_array_equal(tr.control(y_meas[None], None), 0.5)
    corr = 0.2 * np.r_[0.0, np.full(p - 1, -0.1)]
    np.testing.assert_allclose(inner.refs[-1], y_ff[3:6] - bias[2] + corr[None], atol=1e-15)
    # on the recorded trajectory the integrator stays put; beyond its end the final reference
    for k in range(3, T):
        tr.control(y_ff[k][None], None)
    np.testing.assert_allclose(tr.correction, corr, atol=1e-15)
    np.testing.assert_allclose(
        inner.refs[-1], np.vstack([y_ff[10], final, final]) - bias[9] + corr[None], atol=1e-15
    )
    tr.reset()
    assert tr.k == 0 and not tr.correction.any()
    with pytest.raises(ValueError, match="y_ff"):
        cl.FeedforwardTracker(inner, u_ff, y_ff[:-1], final, horizon=nh)
    with pytest.raises(ValueError, match="bias"):
        cl.FeedforwardTracker(inner, u_ff, y_ff, final, horizon=nh, bias=bias[:, :2])
    with pytest.raises(ValueError, match="integral_gain"):
        cl.FeedforwardTracker(inner, u_ff, y_ff, final, horizon=nh, integral_gain=2.0)


def _exact_linear_model(rng, n=6, m=2):
    from softkoop.linear_model import AffineScaler, LinearModel

    A = np.diag(rng.uniform(0.5, 0.9, n))
    B = rng.standard_normal((n, m)) * 0.1
    lm = LinearModel(
        A,
        B,
        np.eye(n),
        y_scaler=AffineScaler(np.zeros(n), np.full(n, 2.0)),
        u_scaler=AffineScaler.identity(m),
        lift=lambda y, u: y[-1],
        n_delays=0,
    )
    return lm, A, B


def test_model_prediction_bias_vanishes_for_the_exact_model_and_measures_a_mismatch(rng):
    lm, A, B = _exact_linear_model(rng)
    T, nh = 15, 4
    u_ff = rng.uniform(-1, 1, (T, 2))
    z = np.zeros(6)
    Y = [2.0 * z]
    for k in range(T):
        z = A @ z + B @ u_ff[k]
        Y.append(2.0 * z)
    Y = np.array(Y)
    bias = cl.model_prediction_bias(lm, Y, u_ff, nh)
    assert bias.shape == (T, nh, 6)
    inside = (np.arange(T)[:, None] + 1 + np.arange(nh)[None]) <= T  # beyond the record the last
    assert np.abs(bias[inside]).max() < 1e-13  # output is held, not simulated
    # a plant whose response is the model's plus 1 cm from sample 5 on: the bias is that offset
    # on every predicted sample from 5 on, as long as the prediction starts before it
    Y2 = Y.copy()
    Y2[5:] += 0.01
    b2 = cl.model_prediction_bias(lm, Y2, u_ff, nh)
    np.testing.assert_allclose(b2[1, 3], 0.01, atol=1e-12)  # y[5] predicted from sample 1
    np.testing.assert_allclose(b2[0, :], 0.0, atol=1e-12)  # y[1..4] predicted from sample 0
    with pytest.raises(ValueError, match="y_ff"):
        cl.model_prediction_bias(lm, Y[:-1], u_ff, nh)


def test_feedforward_tracked_by_mpc_keeps_an_exact_feedforward_on_a_mismatched_model(rng):
    """A DenseMPC on a model with a wrong steady gain drifts off a reference it is simply given,
    but along the recorded response of a feedforward, with the model's prediction error removed,
    its optimum is the feedforward itself and the plant follows the recorded trajectory."""
    control = pytest.importorskip("softkoop.control")
    from softkoop.linear_model import LinearModel

    lm, A, B = _exact_linear_model(rng)
    wrong = LinearModel(
        A,
        1.3 * B,
        np.eye(6),
        y_scaler=lm.y_scaler,
        u_scaler=lm.u_scaler,
        lift=lambda y, u: y[-1],
        n_delays=0,
    )

    class Plant:
        n_inputs, sample_dt = 2, 0.01

        def reset(self):
            self.z = np.zeros(6)
            self.y = np.zeros(6)

        def step_sample(self, u):
            self.z = A @ self.z + B @ u
            self.y = 2.0 * self.z
            return self.y

    T, nh = 60, 10
    u_star = np.array([0.6, -0.4])
    u_ff = np.repeat(u_star[None], T, axis=0)
    plant = Plant()
    plant.reset()
    y_ff = np.vstack([plant.y] + [plant.step_sample(u).copy() for u in u_ff])
    ref = y_ff[-1]
    mpc = control.DenseMPC(wrong, horizon=nh, Q=1.0, R=1e-8, u_min=-1, u_max=1)
    plain = cl.run_closed_loop(Plant(), mpc, ref, n_steps=T)
    assert np.abs(plain.y[-1] - ref).max() > 1e-3  # the mismatch shows without the feedforward
    mpc.reset()
    tr = cl.FeedforwardTracker(
        mpc, u_ff, y_ff, ref, horizon=nh, bias=cl.model_prediction_bias(wrong, y_ff, u_ff, nh)
    )
    res = cl.run_closed_loop(Plant(), tr, ref, n_steps=T)
    np.testing.assert_allclose(res.u, u_ff, atol=1e-5)
    np.testing.assert_allclose(res.y, y_ff, atol=1e-6)
