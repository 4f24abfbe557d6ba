"""Offset-free MPC on linear plants: bias rejection, model mismatch, constraints, QP failures."""

import numpy as np
import pytest

from softkoop.control import DenseMPC
from softkoop.linear_model import AffineScaler, LinearModel
from softkoop.offset_free import OffsetFreeMPC


def _model(seed=0, N=5, m=2, p=2, scaled=False):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(N, N))
    A *= 0.9 / np.max(np.abs(np.linalg.eigvals(A)))
    B = rng.normal(size=(N, m))
    C = rng.normal(size=(p, N))
    Cp = np.linalg.pinv(C)
    kw = {}
    if scaled:
        kw = dict(
            y_scaler=AffineScaler(rng.normal(size=p), rng.uniform(0.5, 2, p)),
            u_scaler=AffineScaler(rng.normal(scale=0.1, size=m), rng.uniform(0.5, 2, m)),
        )
    return LinearModel(A, B, C, lift=lambda yh, uh: Cp @ yh[-1], **kw)


def _run(ctrl, A, B, C, ys, us, r, steps, bias_u=None, bias_y=None, t_bias=0):
    """Closed loop on the linear plant z⁺ = A z + B(u_s + bias), y = C z (+ bias), physical I/O."""
    z = np.zeros(A.shape[0])
    Y, U = [], []
    for k in range(steps):
        y = ys.inverse_transform(C @ z)
        if bias_y is not None and k >= t_bias:
            y = y + bias_y
        u = ctrl.control(y, r)
        usc = us.transform(u)
        if bias_u is not None and k >= t_bias:
            usc = usc + bias_u
        z = A @ z + B @ usc
        Y.append(y)
        U.append(u)
    return np.array(Y), np.array(U)


@pytest.mark.parametrize("disturbance", ["input", "output"])
def test_constant_input_bias_is_rejected(disturbance):
    model = _model(1, scaled=True)
    A, B, C = np.asarray(model.A), np.asarray(model.B), np.asarray(model.C)
    r = model.y_scaler.inverse_transform(
        C @ np.linalg.solve(np.eye(5) - A, B @ np.array([0.3, -0.2]))
    )
    bias = np.array([0.1, 0.05])  # scaled input bias from sample 50 on
    ctrl = OffsetFreeMPC(
        model,
        horizon=15,
        Q=1.0,
        R=0.1,
        R_delta=0.1,
        u_min=-5,
        u_max=5,
        disturbance=disturbance,
        estimator=dict(W=1e-6, V=1e-6, W_d=1e-3),
    )
    Y, U = _run(ctrl, A, B, C, model.y_scaler, model.u_scaler, r, 400, bias_u=bias, t_bias=50)
    np.testing.assert_allclose(Y[-1], r, atol=1e-6)
    assert ctrl.qp_failures == 0
    # A plain DenseMPC on the same model keeps an offset under the bias.
    plain = DenseMPC(model, horizon=15, Q=1.0, R=0.1, R_delta=0.1, u_min=-5, u_max=5)

    class _Plain:
        def control(self, y, ref):
            return plain.control(y, None, ref)

    Yp, _ = _run(_Plain(), A, B, C, model.y_scaler, model.u_scaler, r, 400, bias_u=bias, t_bias=50)
    assert np.max(np.abs(Yp[-1] - r)) > 100 * np.max(np.abs(Y[-1] - r))


def test_model_mismatch_output_disturbance():
    model = _model(2, N=4, m=2, p=2)
    A, B, C = np.asarray(model.A), np.asarray(model.B), np.asarray(model.C)
    A_plant, B_plant = 0.95 * A, 1.2 * B  # different steady-state gain
    r = np.array([0.4, -0.3])
    ctrl = OffsetFreeMPC(
        model, horizon=20, R=1e-2, disturbance="output", estimator=dict(W=1e-4, V=1e-4, W_d=1e-3)
    )
    Y, _ = _run(ctrl, A_plant, B_plant, C, model.y_scaler, model.u_scaler, r, 600)
    np.testing.assert_allclose(Y[-1], r, atol=1e-6)


def test_constraints_are_respected_and_timed():
    model = _model(3)
    A, B, C = np.asarray(model.A), np.asarray(model.B), np.asarray(model.C)
    ctrl = OffsetFreeMPC(model, horizon=10, R=1e-3, u_min=-0.2, u_max=0.3, du_max=0.05)
    r = np.array([5.0, -5.0])  # far out of reach: saturates
    Y, U = _run(ctrl, A, B, C, model.y_scaler, model.u_scaler, r, 60)
    assert U.min() >= -0.2 - 1e-12 and U.max() <= 0.3 + 1e-12
    assert np.max(np.abs(np.diff(np.vstack([np.zeros(2), U]), axis=0))) <= 0.05 + 1e-9
    assert not ctrl.last_target.reachable
    for key in ("estimator", "target", "qp", "total"):
        assert len(ctrl.timings[key]) == 60 and min(ctrl.timings[key]) >= 0


class Noisy:
    """``ctrl`` fed outputs plus the next row of ``noise``."""

    def __init__(self, ctrl, noise):
        self.ctrl, self.noise = ctrl, iter(noise)

    def control(self, y, r):
        return self.ctrl.control(y + next(self.noise), r)


def test_primal_dual_qp_gives_the_same_inputs():
    # Box and Δu rows (duplicate-like rows) on a saturating, noisy run: both QP methods must
    # give the same input sequence to the solver's tolerance.
    model = _model(4, N=6, m=3, p=3)
    A, B, C = np.asarray(model.A), np.asarray(model.B), np.asarray(model.C)
    rng = np.random.default_rng(2)
    noise = 0.3 * rng.normal(size=(80, 3))
    runs = []
    for method in ("dual_active_set", "primal_dual"):
        ctrl = OffsetFreeMPC(
            model, horizon=12, R=1e-4, u_min=-0.2, u_max=0.3, du_max=0.1, qp_method=method
        )
        runs.append(
            _run(Noisy(ctrl, noise), A, B, C, model.y_scaler, model.u_scaler, np.ones(3), 80)[1]
        )
        assert ctrl.qp_failures == 0
    np.testing.assert_allclose(runs[1], runs[0], atol=1e-8, rtol=0)
    assert np.mean(np.isclose(runs[0], 0.3) | np.isclose(runs[0], -0.2)) > 0.1  # saturates
    with pytest.raises(ValueError, match="method"):
        OffsetFreeMPC(model, horizon=5, qp_method="newton")


def test_qp_failure_is_counted_and_fallback_applied():
    model = _model(4)
    A, B, C = np.asarray(model.A), np.asarray(model.B), np.asarray(model.C)
    ctrl = OffsetFreeMPC(model, horizon=10, R=1e-3, u_min=-0.1, u_max=0.1, max_iter=1)
    Y, U = _run(ctrl, A, B, C, model.y_scaler, model.u_scaler, np.array([3.0, 3.0]), 20)
    assert ctrl.qp_failures > 0 and ctrl.last_status == "iteration_limit"
    assert U.min() >= -0.1 - 1e-12 and U.max() <= 0.1 + 1e-12  # the fallback is clipped


def test_bad_input():
    model = _model(5)
    ctrl = OffsetFreeMPC(model, horizon=5)
    with pytest.raises(ValueError, match="reference: expected shape"):
        ctrl.control(np.zeros(2), np.zeros(3))
    with pytest.raises(ValueError, match="y_measured: contains NaN"):
        ctrl.control(np.array([np.nan, 0.0]), np.zeros(2))
    with pytest.raises(TypeError, match="missing .A"):
        OffsetFreeMPC(object())
    with pytest.raises(ValueError, match="u_min/u_max"):
        OffsetFreeMPC(model, u_min=1.0, u_max=-1.0)
