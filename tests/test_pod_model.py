"""softkoop.pod_model: the POD linear model of a rod network's moving outputs and the output
disturbance on its modes."""

import warnings

import numpy as np
import pytest

from helpers.linear_network import linear_network as _linear_network
from softkoop.estimation import KalmanFilter, OffsetFreeWarning, augmented_detectable
from softkoop.pod_model import PODLift, fit_pod_model, mode_output_disturbance, moving_channels


def test_fit_recovers_a_linear_network_and_drops_clamped_channels():
    Ys, Us, A, _, Phi, rest = _linear_network()
    lm = fit_pod_model(Ys, Us, n_modes=3, ridge=0.0)
    assert lm.n_state == 3 and lm.n_outputs == 12 and lm.n_inputs == 2
    np.testing.assert_array_equal(lm.y_scaler.constant, [True] + [False] * 4 + [True] + [False] * 6)
    assert not np.any(lm.C[[0, 5]]), "clamped outputs must have zero rows in C"
    np.testing.assert_allclose(lm.lift_history(rest[None], np.zeros((0, 2))), 0.0, atol=1e-12)
    # the mode coordinates are a change of basis of x: same eigenvalues
    np.testing.assert_allclose(
        np.sort(np.linalg.eigvals(lm.A).real), np.sort(np.linalg.eigvals(A).real), atol=1e-8
    )
    assert lm.info["captured_energy"] > 1 - 1e-12
    assert lm.info["fit_rmse_m"] < 1e-10
    # a rollout from rest under a run's inputs reproduces its outputs
    Y = lm.predict(Ys[0][:1], np.zeros((0, 2)), Us[0][:-1])
    np.testing.assert_allclose(Y, Ys[0], atol=1e-9)


def test_lift_trajectory_matches_the_lift_of_each_history():
    Ys, Us, *_ = _linear_network(seed=1)
    lm = fit_pod_model(Ys, Us, n_modes=2, delays=2)
    assert isinstance(lm.lifter, PODLift) and lm.n_state == 3 * 2 + 2 * 2
    Z = lm.lift_trajectory(Ys[0], Us[0])
    for k in (2, 10, 50):
        z = lm.lift_history(Ys[0][k - 2 : k + 1], Us[0][k - 2 : k])
        np.testing.assert_allclose(Z[k - 2], z, atol=1e-12)
    # C reads the current block only
    np.testing.assert_allclose(lm.C[:, 2:], 0.0)


def test_mode_disturbance_is_detectable_and_estimates_an_output_offset_in_the_modes():
    Ys, Us, *_ = _linear_network(seed=2)
    lm = fit_pod_model(Ys, Us, n_modes=3, delays=1)
    N = lm.n_state
    Bd, Cd = mode_output_disturbance(lm)
    assert Bd.shape == (N, 3) and Cd.shape == (12, 3) and not Bd.any()
    ok, why = augmented_detectable(lm.A, lm.C, Bd, Cd)
    assert ok, why
    M = np.block([[np.eye(N) - lm.A, -Bd], [lm.C, Cd]])
    assert np.linalg.matrix_rank(M) == N + 3
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OffsetFreeWarning)
        kf = KalmanFilter(lm, disturbance=(Bd, Cd), W=1e-6, V=1e-6, W_d=1e-3)
    # the rest output shifted along the first mode under u = 0: at the filter's fixed point
    # the model state is back at rest (z = 0) and the shift is the disturbance, d = 0.02 e_1
    y = lm.y_scaler.inverse_transform(0.02 * Cd[:, 0])
    kf.reset_from_history(np.repeat(lm.y_scaler.centre[None], 2, axis=0), np.zeros((1, 2)))
    for _ in range(400):
        z, d = kf.update(y, np.zeros(2))
    np.testing.assert_allclose(d, [0.02, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(z, 0.0, atol=1e-6)


def test_mode_disturbance_refuses_a_model_with_a_unit_eigenvalue_and_other_models():
    from softkoop.linear_model import LinearModel

    Ys, Us, *_ = _linear_network(seed=3)
    lm = fit_pod_model(Ys, Us, n_modes=3)
    integ = LinearModel(
        np.eye(3), lm.B, lm.C, y_scaler=lm.y_scaler, u_scaler=lm.u_scaler, lift=lm.lifter
    )
    with pytest.raises(ValueError, match="eigenvalue"):
        mode_output_disturbance(integ)
    with pytest.raises(ValueError, match="POD model"):
        mode_output_disturbance(LinearModel(lm.A, lm.B, lm.C))


def test_bad_input_names_the_argument():
    Ys, Us, *_ = _linear_network(seed=4)
    with pytest.raises(ValueError, match="n_modes"):
        fit_pod_model(Ys, Us, n_modes=0)
    with pytest.raises(ValueError, match="n_modes"):
        fit_pod_model(Ys, Us, n_modes=11)  # 10 moving channels
    with pytest.raises(ValueError, match="Us"):
        fit_pod_model(Ys, Us[:-1])
    with pytest.raises(ValueError, match="Us\\[0\\]"):
        fit_pod_model(Ys, [u[:-1] for u in Us])
    with pytest.raises(ValueError, match="rest"):
        fit_pod_model(Ys, Us, rest=np.zeros(3))
    with pytest.raises(ValueError, match="no output channel moves"):
        fit_pod_model([np.ones((10, 4))], [np.zeros((10, 2))])
    with pytest.raises(ValueError, match="delays"):
        fit_pod_model(Ys, Us, delays=-1)
    with pytest.raises(TypeError, match="n_modes"):
        fit_pod_model(Ys, Us, n_modes=2.5)
    with pytest.raises(ValueError, match="moving_tol_m"):
        fit_pod_model(Ys, Us, moving_tol_m=0.0)
    with pytest.raises(ValueError, match="Ys\\[1\\]"):
        fit_pod_model([Ys[0], Ys[1][:, :-1]], Us)


def test_moving_channels_and_saving_a_pod_model(tmp_path):
    Ys, Us, *_ = _linear_network(seed=5)
    moving = moving_channels(np.concatenate(Ys))
    np.testing.assert_array_equal(moving, [False] + [True] * 4 + [False] + [True] * 6)
    assert not moving_channels(np.concatenate(Ys), tol_m=1e3).any()
    with pytest.raises(ValueError, match="tol_m"):
        moving_channels(Ys[0], tol_m=-1.0)
    lm = fit_pod_model(Ys, Us, n_modes=2)
    with pytest.raises(ValueError, match="PODLift model cannot be saved"):
        lm.save(tmp_path / "pod.npz")


def test_offset_free_mpc_on_the_grid2_rejects_an_input_bias():
    """grid(2) physics: a POD model of random open-loop data, OffsetFreeMPC with the mode
    disturbance, a reachable reference (the plant's hold of random inputs |u| ≤ 0.5); under a
    +0.1 bias on every input from sample 30 the RMSE rises and comes back down."""
    import softkoop.rod as rod
    from softkoop.data.schedules import piecewise_constant
    from softkoop.offset_free import OffsetFreeMPC
    from softkoop.output_weights import metric_output_weights

    g = rod.grid(2, n_elements=4)
    rng = np.random.default_rng(0)
    U = np.stack([piecewise_constant(60, g.n_inputs, rng, hold_steps=10) for _ in range(6)])
    Y = np.asarray(rod.simulate_batch(g, U, threads=1, progress=False).y)
    Us = [np.vstack([u, u[-1:]]) for u in U]
    lm = fit_pod_model(list(Y), Us, n_modes=12, delays=1)
    u_ref = rng.uniform(-0.5, 0.5, g.n_inputs)
    ref = g.simulate(np.tile(u_ref, (60, 1))).y[-1]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OffsetFreeWarning)
        ctrl = OffsetFreeMPC(
            lm,
            horizon=8,
            Q=metric_output_weights(lm),
            R=1e-4,
            u_min=-1.0,
            u_max=1.0,
            disturbance=mode_output_disturbance(lm),
            estimator=dict(residuals=(list(Y), Us), W_d=1e-2),
        )
    sim = g.simulator()
    sim.reset()
    y = np.asarray(sim.y)
    rest = y.copy()
    err = []
    for k in range(120):
        u = ctrl.control(y, ref)
        y = np.asarray(sim.step_sample(u + (0.1 if k >= 30 else 0.0)))
        err.append(np.sqrt(np.mean(np.sum((y - ref).reshape(-1, 3) ** 2, axis=1))))
    initial = np.sqrt(np.mean(np.sum((rest - ref).reshape(-1, 3) ** 2, axis=1)))
    assert initial > 1e-3, "the reference must be a real move"
    assert err[29] < 0.03 * initial, f"before the bias: RMSE {err[29]:.2e} m from {initial:.2e} m"
    peak = max(err[30:60])
    assert peak > 3 * err[29], "the bias must disturb the loop before it is rejected"
    assert err[-1] < 0.25 * peak, f"bias not rejected: RMSE {err[-1]:.2e} m, peak {peak:.2e} m"
    assert err[-1] < 0.05 * initial, f"final RMSE {err[-1]:.2e} m from {initial:.2e} m"
    assert ctrl.qp_failures == 0
