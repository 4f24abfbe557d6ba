"""Closed-loop recorder and shape-control metrics (softkoop.closed_loop)."""
import importlib.util
import pathlib

import numpy as np
import pytest

from softkoop import closed_loop as cl

_spec = importlib.util.spec_from_file_location("_standins", pathlib.Path(__file__).with_name("_standins.py"))
standins = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(standins)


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
        np.testing.assert_array_equal(ctrl.seen[k][2], refs[k])  # the controller saw sample k's reference
    np.testing.assert_array_equal(res.reference, refs[-1])
    with pytest.raises(ValueError, match=r"reference: expected shape \(18,\) or \(5, 18\)"):
        cl.run_closed_loop(arm, ctrl, refs[:4], n_steps=5)


def _static_model(G, rng):
    """A LinearModel whose steady-state gain is G (p, m): z+ = 0.5 z + B u, y = C z."""
    from softkoop.linear_model import AffineScaler, LinearModel

    p, m = G.shape
    A = 0.5 * np.eye(p)
    B = 0.5 * G  # steady gain C (I - A)^{-1} B = G
    return LinearModel(A, B, np.eye(p), y_scaler=AffineScaler(np.zeros(p), np.full(p, 2.0)),
                       u_scaler=AffineScaler(np.zeros(m), np.full(m, 0.5)))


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
