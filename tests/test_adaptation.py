"""Online adaptation: RLS updates from the loop's own data move the model to the plant."""

import numpy as np
import pytest

from softkoop import OnlineEDMD
from softkoop.adaptation import OnlineAdaptation
from softkoop.offset_free import OffsetFreeMPC


def _data(A, B, rng, n_traj=10, T=200):
    Ys, Us = [], []
    for _ in range(n_traj):
        y, Y, U = np.zeros(A.shape[0]), [], []
        for _ in range(T):
            u = rng.uniform(-1, 1, B.shape[1])
            Y.append(y)
            U.append(u)
            y = A @ y + B @ u
        Ys.append(np.array(Y))
        Us.append(np.array(U))
    return Ys, Us


@pytest.mark.parametrize("enabled", [True, False])
def test_rls_in_the_loop_moves_the_model_to_the_plant(enabled):
    rng = np.random.default_rng(0)
    A = np.array([[0.9, 0.1], [0.0, 0.8]])
    B_data, B_plant = np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([[0.6, 0.2], [-0.1, 0.7]])
    Ys, Us = _data(A, B_data, rng)
    oe = OnlineEDMD(delays=0, degree=1, forgetting=0.98).fit(Ys, Us)
    mpc = OffsetFreeMPC(
        oe.model_, horizon=8, R=1e-3, disturbance="output", estimator=dict(W=1e-6, V=1e-6, W_d=1e-3)
    )
    ctrl = OnlineAdaptation(mpc, oe, every=20, enabled=enabled)
    B0 = np.array(oe.model_.B)
    y = np.zeros(2)
    for k in range(300):
        r = np.array([0.3, -0.2]) if (k // 50) % 2 else np.array([-0.2, 0.3])  # keeps it excited
        u = ctrl.control(y, r) + 0.3 * rng.normal(size=2)  # exploration noise enters the data too
        ctrl._U[-1] = u
        y = A @ y + B_plant @ u
    lm = oe.model_
    # Physical-input gain of the state block of the model vs the plant's.
    G = lm.y_scaler.half_range[:, None] * np.asarray(lm.B)[:2] / lm.u_scaler.half_range[None, :]
    G0 = lm.y_scaler.half_range[:, None] * B0[:2] / lm.u_scaler.half_range[None, :]
    if enabled:
        assert ctrl.n_updates >= 10 and len(mpc.model_updates) == ctrl.n_updates
        assert np.abs(G - B_plant).max() < 0.3 * np.abs(G0 - B_plant).max()  # error cut by > 3x
        assert min(ctrl.adapt_timings["rls"]) > 0 and min(ctrl.adapt_timings["rebuild"]) > 0
    else:
        assert ctrl.n_updates == 0
        np.testing.assert_array_equal(np.asarray(lm.B), B0)
    assert ctrl.qp_failures == 0  # forwarded to the wrapped controller


def test_bad_input():
    with pytest.raises(TypeError, match=r"no control\(\) method"):
        OnlineAdaptation(object(), None)
