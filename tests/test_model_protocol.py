"""The model protocol: check_model's errors, LinearModel's exact linearisation and jacobian."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from softkoop.linear_model import AffineScaler, LinearModel
from softkoop.model_protocol import KoopmanModel, Linearization, check_model


@pytest.fixture
def model():
    rng = np.random.default_rng(3)
    N, m, p = 6, 2, 3
    A = rng.normal(size=(N, N))
    A *= 0.9 / max(abs(np.linalg.eigvals(A)))
    ys = AffineScaler(rng.normal(size=p), rng.uniform(0.5, 2.0, p))
    us = AffineScaler(rng.normal(size=m), rng.uniform(0.5, 2.0, m))
    lift = _PadLift(N)
    return LinearModel(
        A,
        rng.normal(size=(N, m)),
        rng.normal(size=(p, N)),
        y_scaler=ys,
        u_scaler=us,
        lift=lift,
        n_delays=1,
    )


class _PadLift:
    """A picklable scaled-history lift: [y_k; u_{k-1}; zeros]."""

    def __init__(self, n):
        self.n = n

    def __call__(self, y, u):
        z = np.zeros(self.n)
        v = np.concatenate([y[-1], u[-1]])
        z[: v.size] = v
        return z


def test_linear_model_satisfies_protocol(model):
    assert isinstance(model, KoopmanModel)
    assert check_model(model) is model


def test_check_model_names_the_missing_method(model):
    class Partial:
        n_state = n_inputs = n_outputs = n_delays = 1
        y_scaler = u_scaler = None

        def lift(self, y, u): ...
        def step(self, z, u): ...
        def simulate(self, z0, U): ...

        output = 3  # present but not callable

    with pytest.raises(TypeError, match=r"'output_jacobian'.*'simulate_batch'.*'linearize'"):
        check_model(Partial())
    with pytest.raises(TypeError, match=r"'output' not callable"):
        check_model(Partial(), need=("output",))
    check_model(Partial(), need=("lift", "step", "simulate"))  # a consumer needing only these
    with pytest.raises(TypeError, match="controller_model"):
        check_model(object(), name="controller_model")
    with pytest.raises(ValueError, match="need"):
        check_model(model, need=("solve",))


def test_lift_is_lift_history_on_physical_histories(model):
    rng = np.random.default_rng(4)
    y_hist, u_hist = rng.normal(size=(2, 3)), rng.normal(size=(1, 2))
    z = model.lift(y_hist, u_hist)
    np.testing.assert_array_equal(z, model.lift_history(y_hist, u_hist))
    np.testing.assert_allclose(z[:3], model.y_scaler.transform(y_hist[-1]), rtol=1e-14)
    np.testing.assert_allclose(z[3:5], model.u_scaler.transform(u_hist[-1]), rtol=1e-14)
    # assigning model.lift sets the scaled-history lifter, as the constructor argument does
    model.lift = lambda y, u: np.full(model.n_state, 7.0)
    np.testing.assert_array_equal(model.lift(y_hist, u_hist), np.full(6, 7.0))


def test_linearize_is_exact_for_a_linear_model(model):
    rng = np.random.default_rng(5)
    T = 12
    U = rng.uniform(-1, 1, (T, model.n_inputs))
    z = [rng.normal(size=model.n_state)]
    for u in U:
        z.append(model.step(z[-1], u))
    Z = np.array(z)
    lin = model.linearize(Z, U)
    assert isinstance(lin, Linearization)
    assert lin.A.shape == (T, 6, 6) and lin.B.shape == (T, 6, 2) and lin.c.shape == (T, 6)
    assert lin.C.shape == (T + 1, 3, 6) and lin.y0.shape == (T + 1, 3)
    for k in range(T):
        np.testing.assert_array_equal(lin.A[k], model.A)
        np.testing.assert_array_equal(lin.B[k], model.B)
        np.testing.assert_allclose(
            lin.A[k] @ Z[k] + lin.B[k] @ U[k] + lin.c[k], Z[k + 1], rtol=1e-13, atol=1e-13
        )
    assert not lin.c.any() and not lin.y0.any()
    Y = model.simulate(Z[0], U)
    for k in range(T + 1):
        np.testing.assert_allclose(lin.C[k] @ Z[k] + lin.y0[k], Y[k], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(model.output(Z[k]), Y[k], rtol=1e-12, atol=1e-12)


def test_output_jacobian_matches_finite_differences(model):
    z = np.random.default_rng(6).normal(size=model.n_state)
    J = model.output_jacobian(z)
    h = 1e-6
    fd = np.column_stack(
        [
            (model.output(z + h * e) - model.output(z - h * e)) / (2 * h)
            for e in np.eye(model.n_state)
        ]
    )
    np.testing.assert_allclose(J, fd, rtol=1e-8, atol=1e-9)


def test_linearize_rejects_mismatched_lengths(model):
    Z = np.zeros((5, model.n_state))
    with pytest.raises(ValueError, match="z_traj: expected 4 rows"):
        model.linearize(Z, np.zeros((3, model.n_inputs)))
    with pytest.raises(ValueError, match="u_traj"):
        model.linearize(Z, np.zeros((4, model.n_inputs + 1)))
    with pytest.raises(ValueError, match="z_traj.*NaN"):
        model.linearize(np.full((5, model.n_state), np.nan), np.zeros((4, model.n_inputs)))


def test_protocol_survives_pickle(model):
    m2 = pickle.loads(pickle.dumps(model))
    check_model(m2)
    y_hist, u_hist = np.ones((2, 3)), np.ones((1, 2))
    np.testing.assert_array_equal(m2.lift(y_hist, u_hist), model.lift(y_hist, u_hist))
