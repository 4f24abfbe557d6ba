"""The local velocity-form model: it recovers a known system from closed-loop data, its guards
hold, and in the loop it moves a controller's model to the plant."""

import numpy as np
import pytest

from softkoop import EDMD
from softkoop.linear_model import LinearModel
from softkoop.local_adaptation import LocalModelAdaptation
from softkoop.local_velocity_model import LocalVelocityModel, velocity_pairs
from softkoop.offset_free import OffsetFreeMPC


def _augmented(A, B):
    """z = [x; 1]: a constant feature, which the velocity form must leave alone."""
    n, m = B.shape
    Aa = np.zeros((n + 1, n + 1))
    Aa[:n, :n], Aa[n, n] = A, 1.0
    Aa[:n, n] = 0.01  # an affine offset the differences cannot see
    return Aa, np.vstack([B, np.zeros((1, m))])


def _open_loop(A, B, rng, T=300):
    z, Z, U = np.r_[np.zeros(A.shape[0] - 1), 1.0], [], []
    for _ in range(T):
        u = rng.uniform(-1, 1, B.shape[1])
        Z.append(z)
        U.append(u)
        z = A @ z + B @ u
    return np.array(Z), np.array(U)


def _closed_loop(A, B, K, rng, T, sigma=0.3):
    """x⁺ = A x + B u under u = −K x + exploration (a feedback correlates u with x)."""
    z, Z, U = np.r_[0.5 * np.ones(A.shape[0] - 1), 1.0], [], []
    for _ in range(T):
        u = -K @ z[:-1] + sigma * rng.normal(size=B.shape[1])
        Z.append(z)
        U.append(u)
        z = A @ z + B @ u
    return np.array(Z), np.array(U)


A_TRUE = np.array([[0.95, 0.2, 0.0], [-0.3, 0.9, 0.1], [0.0, -0.1, 0.8]])
B_TRUE = np.array([[0.5, 0.0], [0.1, 0.4], [0.0, 0.3]])
K = np.array([[0.4, 0.2, 0.0], [0.0, 0.3, 0.3]])


def _global_and_prior(rng):
    """A deliberately wrong global model (the ringing mode 30 % off, B 40 % off) and its data."""
    A_g = A_TRUE.copy()
    A_g[0, 1], A_g[1, 0] = 0.14, -0.2
    B_g = 0.6 * B_TRUE
    Aa, Ba = _augmented(A_g, B_g)
    Ca = np.hstack([np.eye(3), np.zeros((3, 1))])
    Z, U = _open_loop(Aa, Ba, rng)
    return LinearModel(Aa, Ba, Ca), Z, U


def _windows(local, Z, U, every=25):
    """Feed (Z, U) in windows overlapping by 2 samples (each velocity pair enters once)."""
    changed = 0
    for a in range(0, Z.shape[0] - every - 2, every):
        changed += local.update(Z[a : a + every + 2], U[a : a + every + 2])
    return changed


def test_velocity_pairs_are_differences():
    Z = np.arange(12.0).reshape(4, 3) ** 2
    U = np.arange(8.0).reshape(4, 2) ** 2
    phi, t = velocity_pairs(Z, U)
    np.testing.assert_array_equal(phi[:, :3], Z[1:3] - Z[0:2])
    np.testing.assert_array_equal(phi[:, 3:], U[1:3] - U[0:2])
    np.testing.assert_array_equal(t, Z[2:4] - Z[1:3])


def test_recovers_a_known_system_from_closed_loop_data():
    rng = np.random.default_rng(1)
    model, Zp, Up = _global_and_prior(rng)
    local = LocalVelocityModel(
        model, Zp, Up, prior_samples=50.0, forgetting=1.0, steady_state="free"
    )
    assert local.free.tolist() == [True, True, True, False]  # the constant is not re-identified
    Aa, Ba = _augmented(A_TRUE, B_TRUE)
    Z, U = _closed_loop(Aa, Ba, K, rng, T=4000)
    assert _windows(local, Z, U) >= 5
    A, B = np.asarray(local.model.A), np.asarray(local.model.B)
    err0 = max(
        np.abs(np.asarray(model.A)[:3, :3] - A_TRUE).max(), np.abs(model.B[:3] - B_TRUE).max()
    )
    err = max(np.abs(A[:3, :3] - A_TRUE).max(), np.abs(B[:3] - B_TRUE).max())
    assert err < 0.1 * err0, (err, err0)
    # the constant's row and column are the global model's
    np.testing.assert_array_equal(A[3], np.asarray(model.A)[3])
    np.testing.assert_array_equal(A[:, 3], np.asarray(model.A)[:, 3])


def _steady_map(model):
    """(I − A_ff)⁻¹ [B_f, a_c]: the steady state of the free features per input and offset."""
    A = np.asarray(model.A)
    return np.linalg.solve(np.eye(3) - A[:3, :3], np.hstack([np.asarray(model.B)[:3], A[:3, 3:]]))


def test_keeps_the_global_steady_states_and_recovers_the_transient():
    """The global model has the plant's steady-state map but the wrong ringing mode."""
    rng = np.random.default_rng(7)
    A_g = A_TRUE.copy()
    A_g[0, 1], A_g[1, 0] = 0.1, -0.15
    X = np.linalg.solve(np.eye(3) - A_TRUE, B_TRUE)
    Aa, Ba = _augmented(A_g, (np.eye(3) - A_g) @ X)
    Aa[:3, 3] = (np.eye(3) - A_g) @ np.linalg.solve(np.eye(3) - A_TRUE, np.full(3, 0.01))
    model = LinearModel(Aa, Ba, np.hstack([np.eye(3), np.zeros((3, 1))]))
    Zp, Up = _open_loop(Aa, Ba, rng)
    local = LocalVelocityModel(model, Zp, Up, prior_samples=50.0, forgetting=1.0)
    assert local.steady_state == "global"
    Z, U = _closed_loop(*_augmented(A_TRUE, B_TRUE), K, rng, T=4000)
    assert _windows(local, Z, U) >= 5
    err0 = np.abs(A_g - A_TRUE).max()
    err = np.abs(np.asarray(local.model.A)[:3, :3] - A_TRUE).max()
    assert err < 0.1 * err0, (err, err0)
    np.testing.assert_allclose(_steady_map(local.model), _steady_map(model), atol=1e-10)
    np.testing.assert_allclose(np.asarray(local.model.B)[:3], B_TRUE, atol=0.1 * err0)


def test_accepted_updates_never_worsen_the_prediction_test():
    rng = np.random.default_rng(2)
    model, Zp, Up = _global_and_prior(rng)
    local = LocalVelocityModel(
        model, Zp, Up, prior_samples=20.0, forgetting=0.95, steady_state="free"
    )
    Aa, Ba = _augmented(A_TRUE, B_TRUE)
    Z, U = _closed_loop(Aa, Ba, K, rng, T=1500, sigma=0.1)
    Z[:, :3] += 0.02 * rng.normal(size=(Z.shape[0], 3))  # measurement noise: some updates lose
    _windows(local, Z, U)
    tested = [h for h in local.history if "error_candidate" in h]
    assert tested and local.n_accepted == sum(h["accepted"] for h in local.history)
    for h in tested:
        assert h["accepted"] == (
            h["error_candidate"] <= h["error_current"] and h["reason"] == "accepted"
        )
        if h["accepted"]:
            assert h["error_candidate"] <= h["error_current"]
    assert any(h["reason"] == "prediction test" for h in tested)  # the guard did fire


def test_never_accepts_an_unstable_model_where_the_global_one_is_stable():
    rng = np.random.default_rng(3)
    model, Zp, Up = _global_and_prior(rng)
    assert local_rho(model) < 1.0
    local = LocalVelocityModel(model, Zp, Up, prior_samples=1.0, forgetting=1.0)
    A_unstable = 1.12 * A_TRUE  # the loop's data come from an unstable system
    Aa, Ba = _augmented(A_unstable, B_TRUE)
    Z, U = _closed_loop(Aa, Ba, np.zeros_like(K), rng, T=120, sigma=0.05)
    _windows(local, Z, U, every=20)
    assert any(h["reason"] == "unstable" for h in local.history)
    assert local_rho(local.model) < 1.0


def local_rho(model):
    return np.max(np.abs(np.linalg.eigvals(np.asarray(model.A)[:3, :3])))


def test_windows_without_excitation_change_nothing():
    rng = np.random.default_rng(4)
    model, Zp, Up = _global_and_prior(rng)
    local = LocalVelocityModel(model, Zp, Up, min_excitation=1e-3)
    Z = np.tile(np.r_[0.1, 0.2, 0.3, 1.0], (30, 1)) + 1e-3 * rng.normal(size=(30, 4))
    U = np.full((30, 2), 0.4)  # a held input
    assert not local.update(Z, U) and not local.update(Z, U)
    assert [h["reason"] for h in local.history] == ["not exciting"] * 2
    assert local.model is model and not np.any(local._R)


def test_bad_input():
    rng = np.random.default_rng(5)
    model, Zp, Up = _global_and_prior(rng)
    with pytest.raises(TypeError, match="model: expected a softkoop.LinearModel"):
        LocalVelocityModel(np.eye(4), Zp, Up)
    with pytest.raises(ValueError, match="steady_state: expected"):
        LocalVelocityModel(model, Zp, Up, steady_state="local")
    with pytest.raises(ValueError, match="forgetting: must be in"):
        LocalVelocityModel(model, Zp, Up, forgetting=1.5)
    with pytest.raises(ValueError, match="Z: expected"):
        LocalVelocityModel(model, Zp[:, :3], Up)
    local = LocalVelocityModel(model, Zp, Up)
    bad = Zp[:30].copy()
    bad[5, 0] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        local.update(bad, Up[:30])
    with pytest.raises(ValueError, match="at least 3 samples"):
        local.update(Zp[:2], Up[:2])


LOOP_A = np.array([[0.9, 0.1], [0.0, 0.8]])
LOOP_B_PLANT = np.array([[0.6, 0.2], [-0.1, 0.7]])


def _edmd_loop(rng):
    """OffsetFreeMPC on EDMD (z = [y; 1]) of data with the wrong B, wrapped in the adaptation."""
    A, B_data = LOOP_A, np.eye(2)
    Ys, Us = [], []
    for _ in range(10):
        Z, U = _open_loop(*_augmented(A, B_data), rng, T=200)
        Ys.append(Z[:, :2])
        Us.append(U)
    lm = EDMD(delays=0, degree=1).fit(Ys, Us).model_
    mpc = OffsetFreeMPC(
        lm, horizon=8, R=1e-3, disturbance="output", estimator=dict(W=1e-6, V=1e-6, W_d=1e-3)
    )
    Zd = [lm.lift_trajectory(y, u) for y, u in zip(Ys, Us)]
    Ud = [lm.u_scaler.transform(u) for u in Us]
    local = LocalVelocityModel(lm, Zd, Ud, prior_samples=20.0, steady_state="free")
    return lm, mpc, local, LocalModelAdaptation(mpc, local, every=20)


def _run_loop(ctrl, rng, n=300):
    """The plant (B differs from the data's) under the wrapper plus exploration."""
    y = np.zeros(2)
    for k in range(n):
        r = np.array([0.3, -0.2]) if (k // 50) % 2 else np.array([-0.2, 0.3])
        u = ctrl.control(y, r) + 0.3 * rng.normal(size=2)
        ctrl._U[-1] = u  # the exploration is part of the applied input
        y = LOOP_A @ y + LOOP_B_PLANT @ u


def test_in_the_loop_moves_the_controllers_model_to_the_plant():
    rng = np.random.default_rng(0)
    B_plant = LOOP_B_PLANT
    lm, mpc, local, ctrl = _edmd_loop(rng)
    _run_loop(ctrl, rng)

    def G(m):  # the physical-input gain of the state block
        return m.y_scaler.half_range[:, None] * np.asarray(m.B)[:2] / m.u_scaler.half_range

    assert ctrl.n_updates >= 5 and len(mpc.model_updates) == ctrl.n_updates
    assert mpc.model is local.model
    assert np.abs(G(local.model) - B_plant).max() < 0.3 * np.abs(G(lm) - B_plant).max()
    assert ctrl.qp_failures == 0
    ctrl.reset()
    assert mpc.model is lm and ctrl.n_updates == 0


def test_wrapper_bad_input():
    rng = np.random.default_rng(6)
    model, Zp, Up = _global_and_prior(rng)
    local = LocalVelocityModel(model, Zp, Up)
    with pytest.raises(TypeError, match=r"no control\(\) method"):
        LocalModelAdaptation(object(), local)
    other = OffsetFreeMPC(LinearModel(np.eye(2) * 0.5, np.eye(2), np.eye(2)), horizon=3)
    with pytest.raises(ValueError, match="local: its global model"):
        LocalModelAdaptation(other, local)


def test_a_step_disturbance_corrupts_one_pair_and_it_is_dropped():
    """A hidden input step: only the pair across it is off; the outlier guard drops it."""
    rng = np.random.default_rng(8)
    Aa, Ba = _augmented(A_TRUE, B_TRUE)
    model = LinearModel(Aa, Ba, np.hstack([np.eye(3), np.zeros((3, 1))]))
    Zp, Up = _open_loop(Aa, Ba, rng)
    Z, U = _closed_loop(Aa, Ba, K, rng, T=100, sigma=0.3)
    z = Z[50].copy()
    for k in range(50, 99):  # from k = 50 the plant gets u + 0.5 the controller does not know
        z = Aa @ z + Ba @ (U[k] + 0.5)
        Z[k + 1] = z
    Z[:, :3] += 1e-3 * rng.normal(size=(100, 3))  # measurement noise sets the median error
    kw = dict(steady_state="free", prior_samples=1e-2)  # the window dominates the prior
    guarded = LocalVelocityModel(model, Zp, Up, outlier_factor=5.0, **kw)
    guarded.update(Z, U)
    assert guarded.history[-1]["dropped"] == 1  # the pair across the step, no other
    plain = LocalVelocityModel(model, Zp, Up, outlier_factor=None, **kw)
    plain.update(Z, U)
    truth = np.hstack([A_TRUE, B_TRUE]).T

    def err(m):
        return np.abs(m._candidate[0] - truth).max()

    assert err(guarded) < 0.3 * err(plain), (err(guarded), err(plain))  # the step bends it


def test_horizon_test_is_zero_for_the_true_model_and_guards_updates():
    rng = np.random.default_rng(9)
    Aa, Ba = _augmented(A_TRUE, B_TRUE)
    true = LinearModel(Aa, Ba, np.hstack([np.eye(3), np.zeros((3, 1))]))
    Zp, Up = _open_loop(Aa, Ba, rng)
    Z, U = _closed_loop(Aa, Ba, K, rng, T=60)
    local = LocalVelocityModel(true, Zp, Up, steady_state="free", test_horizon=10)
    phi, t = velocity_pairs(Z, U)
    window = (phi[:, :3], phi[:, 4:], t[:, :3], np.ones(len(phi), dtype=bool))
    assert local.horizon_error(local._theta, *window) < 1e-20
    wrong, _, _ = _global_and_prior(rng)
    assert local.horizon_error(local._theta_of(wrong), *window) > 1e-4
    model, Zp, Up = _global_and_prior(rng)
    guarded = LocalVelocityModel(model, Zp, Up, steady_state="free", test_horizon=10)
    _windows(guarded, *_closed_loop(Aa, Ba, K, rng, T=800))
    tested = [h for h in guarded.history if "error_candidate" in h]
    assert tested and guarded.n_accepted >= 1
    assert all(h["error_candidate"] <= h["error_current"] for h in tested if h["accepted"])
    with pytest.raises(ValueError, match="test_horizon"):
        LocalVelocityModel(model, Zp, Up, test_horizon=0)


def test_a_window_without_a_testable_start_says_so():
    """A test horizon longer than the window's pairs tests nothing: a distinct reason."""
    rng = np.random.default_rng(10)
    model, Zp, Up = _global_and_prior(rng)
    Aa, Ba = _augmented(A_TRUE, B_TRUE)
    local = LocalVelocityModel(model, Zp, Up, steady_state="free", test_horizon=30)
    _windows(local, *_closed_loop(Aa, Ba, K, rng, T=200), every=20)  # 20 pairs < 30
    reasons = [h["reason"] for h in local.history]
    assert reasons[0] == "first window" and len(reasons) > 3
    assert set(reasons[1:]) == {"no testable start"} and local.n_accepted == 0


def test_ridge_must_be_positive_and_an_integrator_needs_free_steady_states():
    rng = np.random.default_rng(11)
    model, Zp, Up = _global_and_prior(rng)
    with pytest.raises(ValueError, match="ridge: must be finite and > 0"):
        LocalVelocityModel(model, Zp, Up, ridge=0.0)
    A = np.asarray(model.A).copy()
    A[:3, :3] = np.diag([1.0, 0.9, 0.8])  # an integrator: no steady state of u
    integrator = LinearModel(A, model.B, model.C)
    with pytest.raises(ValueError, match='model: .*eigenvalue at 1.*steady_state="free"'):
        LocalVelocityModel(integrator, Zp, Up)
    local = LocalVelocityModel(integrator, Zp, Up, steady_state="free")  # X₀, W₀ unused
    assert local.model is integrator


class _RefusingController:
    """A controller whose set_model fails (a rebuild that raises)."""

    def __init__(self, model):
        self.model = model

    def control(self, y_measured, reference):
        return np.zeros(self.model.n_inputs)

    def set_model(self, model, filter_gain="recursion"):
        raise RuntimeError("rebuild failed")

    def reset(self):
        pass


def test_a_failing_set_model_commits_nothing():
    rng = np.random.default_rng(12)
    model, Zp, Up = _global_and_prior(rng)
    Aa, Ba = _augmented(A_TRUE, B_TRUE)
    Z, U = _closed_loop(Aa, Ba, K, rng, T=800)
    probe = LocalVelocityModel(model, Zp, Up, steady_state="free")
    every = 25
    for a in range(0, Z.shape[0] - every - 2, every):  # find the first window it accepts
        if probe.update(Z[a : a + every + 2], U[a : a + every + 2]):
            break
    else:
        pytest.fail("no window was accepted: the test cannot check a failing set_model")
    local = LocalVelocityModel(model, Zp, Up, steady_state="free")
    for b in range(0, a, every):
        local.update(Z[b : b + every + 2], U[b : b + every + 2])
    n_hist, theta = len(local.history), local._theta.copy()

    def refuse(m):
        raise RuntimeError("rebuild failed")

    with pytest.raises(RuntimeError, match="rebuild failed"):
        local.update(Z[a : a + every + 2], U[a : a + every + 2], on_accept=refuse)
    assert local.model is model and local.n_accepted == 0 and len(local.history) == n_hist
    assert np.array_equal(local._theta, theta)
    assert local.update(Z[a : a + every + 2], U[a : a + every + 2])  # same window: accepted


def test_in_the_loop_a_failing_set_model_leaves_both_on_the_old_model(monkeypatch):
    rng = np.random.default_rng(0)
    lm, mpc, local, ctrl = _edmd_loop(rng)
    calls = []

    def refuse(model, filter_gain="recursion"):
        calls.append(model)
        raise RuntimeError("rebuild failed")

    monkeypatch.setattr(mpc, "set_model", refuse)
    with pytest.raises(RuntimeError, match="rebuild failed"):
        _run_loop(ctrl, rng)
    assert len(calls) == 1 and calls[0] is not lm  # an accepted candidate was refused
    assert mpc.model is lm and local.model is lm
    assert local.n_accepted == 0 and ctrl.n_updates == 0 and not ctrl.adapt_timings["rebuild"]


def test_wrapper_checks_the_local_model_and_the_window():
    rng = np.random.default_rng(13)
    model, Zp, Up = _global_and_prior(rng)
    with pytest.raises(TypeError, match="local: expected a softkoop.local_velocity_model"):
        LocalModelAdaptation(_RefusingController(model), object())
    local = LocalVelocityModel(model, Zp, Up, test_horizon=30)
    with pytest.raises(ValueError, match="every, test_horizon: .*every=20.*test_horizon=30"):
        LocalModelAdaptation(_RefusingController(model), local, every=20)
    assert LocalModelAdaptation(_RefusingController(model), local, every=30).every == 30
