"""Real-time iteration MPC: LTV condensing vs rollouts, equality with DenseMPC on a linear model,
a nonlinear protocol model, bad input."""

import numpy as np
import pytest

from softkoop.control import DenseMPC
from softkoop.linear_model import AffineScaler, LinearModel
from softkoop.model_protocol import Linearization
from softkoop.rti import RTIMPC, condense_ltv


def _linear(seed=0, N=6, m=2, p=3):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(N, N))
    A *= 0.95 / np.max(np.abs(np.linalg.eigvals(A)))
    ys = AffineScaler(rng.normal(size=p), rng.uniform(0.5, 2, p))
    us = AffineScaler(rng.normal(scale=0.1, size=m), rng.uniform(0.5, 2, m))
    Cp = None
    C = rng.normal(size=(p, N))
    Cp = np.linalg.pinv(C)
    return LinearModel(
        A, rng.normal(size=(N, m)), C, y_scaler=ys, u_scaler=us, lift=lambda yh, uh: Cp @ yh[-1]
    ), rng


def test_condense_ltv_matches_rollout():
    rng = np.random.default_rng(1)
    T, N, m, p = 7, 5, 2, 3
    A = rng.normal(scale=0.4, size=(T, N, N))
    B = rng.normal(size=(T, N, m))
    c = rng.normal(size=(T, N))
    C = rng.normal(size=(T + 1, p, N))
    y0 = rng.normal(size=(T + 1, p))
    z0 = rng.normal(size=N)
    U = rng.normal(size=(T, m))
    Gam, free = condense_ltv(A, B, c, C, y0, z0)
    z, Y = z0.copy(), []
    for k in range(T):
        z = A[k] @ z + B[k] @ U[k] + c[k]
        Y.append(C[k + 1] @ z + y0[k + 1])
    np.testing.assert_allclose(Gam @ U.ravel() + free, np.concatenate(Y), rtol=1e-12, atol=1e-12)
    assert np.all(Gam[:p, m:] == 0)  # causality: y_1 does not depend on u_1 ...


@pytest.mark.parametrize("constrained", [False, True])
def test_linear_model_reduces_to_dense_mpc(constrained):
    model, rng = _linear(2)
    kw = dict(horizon=12, Q=np.array([1.0, 2.0, 0.5]), R=1e-2, R_delta=0.1)
    if constrained:
        kw.update(u_min=-0.3, u_max=0.4, du_max=0.2)
    dense = DenseMPC(model, **kw)
    rti = RTIMPC(model, **kw)
    u_prev = None
    for step in range(15):
        z0 = rng.normal(size=6)
        r = model.y_scaler.inverse_transform(rng.normal(scale=2.0, size=3))
        U_dense = dense.solve_full(z0, r, u_prev).U
        U_rti, status = rti.solve_full(z0, r, u_prev)
        assert status == "solved"
        np.testing.assert_allclose(U_rti, U_dense, rtol=1e-9, atol=1e-10)
        u_prev = U_dense[0]
    if constrained:
        assert np.any(np.isclose(U_dense, 0.4)) or np.any(np.isclose(U_dense, -0.3))


class _Pendulumish:
    """A small nonlinear protocol model: z⁺ = A z + B u + 0.2 sin(z), y = C z (scaled = physical)."""

    def __init__(self, A, B, C):
        self.A, self.B, self.C = A, B, C
        self.n_state, self.n_inputs, self.n_outputs, self.n_delays = (
            A.shape[0],
            B.shape[1],
            C.shape[0],
            0,
        )
        self.y_scaler = AffineScaler.identity(C.shape[0])
        self.u_scaler = AffineScaler.identity(B.shape[1])

    def lift(self, y_hist, u_hist):
        return np.linalg.pinv(self.C) @ y_hist[-1]

    def step(self, z, u):
        return self.A @ z + self.B @ u + 0.2 * np.sin(z)

    def output(self, z):
        return self.C @ z

    def output_jacobian(self, z):
        return self.C.copy()

    def simulate(self, z0, U):
        Y, z = [self.C @ z0], z0
        for u in U:
            z = self.step(z, u)
            Y.append(self.C @ z)
        return np.array(Y)

    def simulate_batch(self, Z0, U, *, threads=1):
        return np.array([self.simulate(z, u) for z, u in zip(Z0, U)])

    def linearize(self, z_traj, u_traj):
        T = u_traj.shape[0]
        A = np.array([self.A + 0.2 * np.diag(np.cos(z)) for z in z_traj[:-1]])
        B = np.repeat(self.B[None], T, axis=0)
        c = np.array(
            [self.step(z, u) - Ak @ z - self.B @ u for z, u, Ak in zip(z_traj[:-1], u_traj, A)]
        )
        C = np.repeat(self.C[None], T + 1, axis=0)
        return Linearization(A, B, c, C, np.zeros((T + 1, self.C.shape[0])))


def test_nonlinear_model_is_tracked():
    rng = np.random.default_rng(3)
    N = m = p = 3
    A = 0.5 * np.eye(N) + 0.1 * rng.normal(size=(N, N))
    plant = _Pendulumish(A, np.eye(N) + 0.1 * rng.normal(size=(N, m)), np.eye(N))
    ctrl = RTIMPC(plant, horizon=10, Q=1.0, R=1e-4, R_delta=1e-3, u_min=-3, u_max=3)
    r = np.array([0.5, -0.4, 0.3])
    z = np.zeros(N)
    for _ in range(60):
        u = ctrl.control(plant.output(z), r)
        z = plant.step(z, u)
    np.testing.assert_allclose(plant.output(z), r, atol=2e-3)  # R > 0 leaves a small offset
    assert ctrl.qp_failures == 0
    assert len(ctrl.timings["condense"]) == 60


def test_input_target_is_the_optimum_without_output_weight():
    model, rng = _linear(5)
    z0 = rng.normal(size=model.n_state)
    u_t = np.array([0.3, -0.2])
    ctrl = RTIMPC(model, horizon=6, Q=0.0, R=1.0, R_delta=0.5, u_min=-1, u_max=1)
    U, status = ctrl.solve_full(z0, np.zeros(3), u_prev=u_t, u_target=u_t)
    assert status == "solved"
    np.testing.assert_allclose(U, np.tile(u_t, (6, 1)), atol=1e-10)  # R on u − u_target
    ctrl.reset()
    # R on (scaled) u: the plan moves towards the scaler's centre
    U0, _ = ctrl.solve_full(z0, np.zeros(3), u_prev=u_t)
    c = model.u_scaler.centre
    assert np.abs(U0[-1] - c).max() < 0.5 * np.abs(u_t - c).max()
    with pytest.raises(ValueError, match="u_target"):
        ctrl.solve_full(z0, np.zeros(3), u_target=np.zeros(3))


def test_bad_input():
    model, _ = _linear(4)

    class _NoLinearize:
        n_state, n_inputs, n_outputs, n_delays = 6, 2, 3, 0
        y_scaler, u_scaler = model.y_scaler, model.u_scaler
        lift, step, output, output_jacobian = (
            model.lift,
            model.step,
            model.output,
            model.output_jacobian,
        )
        simulate, simulate_batch = model.simulate, model.simulate_batch

    with pytest.raises(TypeError, match="'linearize'"):
        RTIMPC(_NoLinearize())
    rti = RTIMPC(model, horizon=5)
    with pytest.raises(ValueError, match="reference: expected shape"):
        rti.solve_full(np.zeros(6), np.zeros(4))
    with pytest.raises(ValueError, match="u_min/u_max"):
        RTIMPC(model, u_min=1.0, u_max=0.0)
    with pytest.raises(ValueError, match="R: matrix must be positive definite"):
        RTIMPC(model, R=0.0)
