"""softkoop.free_gain: the steady-state gain regressed from recorded windows."""

import numpy as np
import pytest

from softkoop.free_gain import regress_steady_gain

N_Q, M = 5, 3


def _plant(seed=0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(N_Q, M))


def _lag(G, U, *, a=0.9, q0=None, rng=None, noise=0.0):
    """First-order lag q_{k+1} = a q_k + (1 − a) G u_k (+ white output noise): gain G."""
    q = np.zeros(G.shape[0]) if q0 is None else q0.copy()
    Q = np.empty((len(U), G.shape[0]))
    for k, u in enumerate(U):
        Q[k] = q + (0.0 if rng is None else noise * rng.normal(size=q.shape))
        q = a * q + (1 - a) * G @ u
    return Q


def _held_inputs(rng, T=400, hold=40):
    return np.repeat(rng.uniform(-1, 1, size=(T // hold, M)), hold, axis=0)


def test_recovers_a_known_gain_from_held_inputs_with_offsets_per_window():
    G = _plant()
    rng = np.random.default_rng(1)
    Qs, Us = [], []
    for _ in range(4):
        U = _held_inputs(rng)
        Qs.append(_lag(G, U, q0=rng.normal(size=N_Q)) + rng.normal(size=N_Q))  # own offset
        Us.append(U)
    est = regress_steady_gain(Qs, Us, lowpass_samples=10, skip_samples=10, lags=4)
    raw = regress_steady_gain(Qs, Us)
    err = np.linalg.norm(est.gain - G) / np.linalg.norm(G)
    assert err < 0.1
    # the transient is what the filter removes: without it the error is larger
    assert np.linalg.norm(raw.gain - G) / np.linalg.norm(G) > 1.5 * err
    assert est.gain.shape == (N_Q, M) and est.input_std.shape == (M,)
    assert est.residual_rms.shape == (N_Q,) and np.isfinite(est.residual_rms).all()


def test_instruments_remove_the_feedback_bias_that_least_squares_keeps():
    """Closed loop u = −K q + d with a coloured output disturbance (AR(1), pole 0.95): the
    inputs are correlated with it through the feedback, the dither d is not."""
    G = _plant()
    rng = np.random.default_rng(2)
    K = 0.5 * np.linalg.pinv(G)
    Qs, Us, Ds = [], [], []
    for _ in range(6):
        T = 600
        D = np.repeat(rng.uniform(-1, 1, size=(T // 30, M)), 30, axis=0)
        e = 0.2 * rng.normal(size=(T, N_Q))
        walk = np.zeros((T, N_Q))  # the output disturbance
        for k in range(1, T):
            walk[k] = 0.95 * walk[k - 1] + e[k]
        x = np.zeros(N_Q)
        Q, U = np.empty((T, N_Q)), np.empty((T, M))
        for k in range(T):
            Q[k] = x + walk[k]
            U[k] = -K @ Q[k] + D[k]
            x = 0.9 * x + 0.1 * G @ U[k]
        Qs.append(Q), Us.append(U), Ds.append(D)
    ls = regress_steady_gain(Qs, Us, lowpass_samples=5, lags=4)
    iv = regress_steady_gain(Qs, Us, lowpass_samples=5, lags=4, instruments=Ds)
    e_ls = np.linalg.norm(ls.gain - G) / np.linalg.norm(G)
    e_iv = np.linalg.norm(iv.gain - G) / np.linalg.norm(G)
    assert e_iv < 0.15
    assert e_ls > 2 * e_iv


def test_an_unexcited_input_keeps_the_prior_column_and_without_a_prior_raises():
    G = _plant()
    rng = np.random.default_rng(3)
    U = _held_inputs(rng, T=800)
    U[:, 2] = 0.3  # never moves
    Q = _lag(G, U)
    prior = G + 0.2 * rng.normal(size=G.shape)
    est = regress_steady_gain(
        Q, U, lowpass_samples=10, skip_samples=10, lags=4, prior=prior, prior_weight=1e-3
    )
    assert np.allclose(est.gain[:, 2], prior[:, 2])
    assert np.linalg.norm(est.gain[:, :2] - G[:, :2]) < 0.1 * np.linalg.norm(G[:, :2])
    assert est.input_std[2] < 1e-12
    with pytest.raises(ValueError, match="do not excite every direction"):
        regress_steady_gain(Q, U, lowpass_samples=10, lags=4)


def test_bad_input_raises_naming_the_argument():
    rng = np.random.default_rng(4)
    U = _held_inputs(rng)
    Q = _lag(_plant(), U)
    with pytest.raises(ValueError, match="Q, U: window 0"):
        regress_steady_gain(Q[:-1], U)
    with pytest.raises(ValueError, match="2 output windows but 1"):
        regress_steady_gain([Q, Q], [U])
    bad = Q.copy()
    bad[5, 1] = np.nan
    with pytest.raises(ValueError, match=r"Q\[0\]"):
        regress_steady_gain(bad, U)
    with pytest.raises(ValueError, match="no window is longer"):
        regress_steady_gain(Q, U, lowpass_samples=300, skip_samples=200)
    with pytest.raises(ValueError, match="prior_weight"):
        regress_steady_gain(Q, U, prior_weight=-1.0)
    with pytest.raises(ValueError, match="prior"):
        regress_steady_gain(Q, U, prior=np.zeros((2, 2)), prior_weight=1.0)
    with pytest.raises(ValueError, match="instruments: 1 per sample"):
        regress_steady_gain(Q, U, instruments=U[:, :1])
    with pytest.raises(ValueError, match="lowpass_samples"):
        regress_steady_gain(Q, U, lowpass_samples=0)
