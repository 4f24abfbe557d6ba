"""The refit centred on a previous model: closed-loop data of an unstable system, the kinematic
EDMD refit's limits (the plain fit, the prior), bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import softkoop.rod as rod
from helpers.arm_open_loop import piecewise_data
from softkoop.kinematic_model import KinematicEDMD
from softkoop.prior_centred_fit import prior_centred_lstsq, prior_centred_refit

A_TRUE = np.array([[1.08, 0.1], [0.0, 0.9]])  # open-loop unstable: eigenvalue 1.08 per sample
B_TRUE = np.array([[0.0], [1.0]])
K = np.array([[3.0, 1.0]])  # u = -K x + dither: closed-loop eigenvalues 0.71, 0.27


def closed_loop_pairs(n, dither, seed):
    """Regressors [x_k, u_k] (n, 3) and targets x_{k+1} (n, 2) of the system under feedback,
    process noise σ = 0.01, Gaussian dither σ = ``dither`` on the input."""
    rng = np.random.default_rng(seed)
    x, X, T = np.zeros(2), [], []
    for _ in range(n):
        u = -K @ x + dither * rng.standard_normal(1)
        x_next = A_TRUE @ x + B_TRUE @ u + 0.01 * rng.standard_normal(2)
        X.append(np.r_[x, u])
        T.append(x_next)
        x = x_next
    return np.array(X), np.array(T)


def spectral_radius(theta):
    return float(np.abs(np.linalg.eigvals(theta[:2].T)).max())


def closed_loop_matrix(theta):
    return theta[:2].T - theta[2:].T @ K


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_closed_loop_data_keep_the_prior_where_only_the_dither_excites(seed):
    truth = np.hstack([A_TRUE, B_TRUE]).T
    # the model that collected the data: right to within 0.03 per coefficient
    prior = truth + 0.03 * np.array([[1.0, -1.0], [-1.0, 1.0], [1.0, 1.0]])
    n = 2000
    X, T = closed_loop_pairs(n, dither=1e-3, seed=seed)
    # the dither excites [x; u] off the feedback plane u = -K x at mean square ~1e-6, the
    # states at ~1e-3: a weight between the two keeps the prior in the first direction only
    weight = 1e-5 * n
    centred = prior_centred_lstsq(X, T, prior, weight)
    zero = prior_centred_lstsq(X, T, np.zeros_like(prior), weight)
    plain = np.linalg.lstsq(X, T, rcond=None)[0]
    err = {k: np.abs(v - truth).max() for k, v in (("c", centred), ("z", zero), ("p", prior))}
    # the ridge towards zero drops the unstable mode; the centred refit keeps it
    assert spectral_radius(zero) < 1.0 < spectral_radius(centred), (zero, centred)
    assert err["c"] < 0.1 * err["z"], err
    assert err["c"] < 2.0 * err["p"], err  # no worse than the prior where the data are blind
    # and it follows the data where they see: the closed-loop matrix A - B K
    cl_true = closed_loop_matrix(truth)
    assert (
        np.abs(closed_loop_matrix(centred) - cl_true).max()
        < 0.5 * np.abs(closed_loop_matrix(prior) - cl_true).max()
    )
    # the plain least-squares fit of so weakly excited data is far off (its noise)
    assert np.abs(plain - truth).max() > 3.0 * err["c"]


def test_a_weight_towards_zero_is_the_least_squares_fit():
    X, T = closed_loop_pairs(300, dither=0.3, seed=4)  # well excited
    theta = prior_centred_lstsq(X, T, np.full((3, 2), 5.0), 1e-12)
    np.testing.assert_allclose(theta, np.linalg.lstsq(X, T, rcond=None)[0], atol=1e-8)


@pytest.fixture(scope="module")
def arm_model():
    arm = rod.soft_arm(n_elements=6)
    Y, U = piecewise_data(arm, n_runs=8, n_levels=6, hold=25, amplitude=0.15, seed=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the clamped base: constant channels
        model = KinematicEDMD(arm, delays=1, degree=1, alpha=1e-9).fit(Y, U).model_
    return arm, Y, U, model


def test_refit_limits_are_the_plain_fit_and_the_prior(arm_model):
    arm, Y, U, model = arm_model
    # a vanishing weight on the prior's own data: the structured least-squares fit again
    again = prior_centred_refit(model, Y, U, weight=1e-14)
    scale = np.abs(model.inner.A).max()
    assert np.abs(again.inner.A - model.inner.A).max() < 1e-4 * scale
    np.testing.assert_allclose(
        again.inner.B, model.inner.B, atol=1e-4 * np.abs(model.inner.B).max()
    )
    # the delay-shift rows are exact, and an overwhelming weight returns the prior
    nq = model.inner.n_outputs
    np.testing.assert_array_equal(again.inner.A[nq:], model.inner.A[nq:])
    # an overwhelming weight on other data returns the prior, in the new data's scalers
    heavy = prior_centred_refit(model, Y[:3], U[:3], weight=1e8)
    assert heavy.info["identifier"] == "prior_centred_refit"
    assert np.abs(heavy.inner.y_scaler.centre - model.inner.y_scaler.centre).max() > 1e-5
    y_hist, u_hist, u_run = Y[0][:2], U[0][:1], U[0][1:60]
    np.testing.assert_allclose(
        heavy.predict(y_hist, u_hist, u_run), model.predict(y_hist, u_hist, u_run), atol=1e-6
    )


def test_in_coordinates_is_the_same_model_in_other_scalers(arm_model):
    from softkoop.linear_model import AffineScaler
    from softkoop.prior_centred_fit import in_coordinates

    arm, Y, U, model = arm_model
    inner = model.inner
    rng = np.random.default_rng(3)
    ys = AffineScaler(
        inner.y_scaler.centre + rng.normal(0, 0.1, inner.n_outputs),
        inner.y_scaler.half_range * rng.uniform(0.2, 3.0, inner.n_outputs),
    )
    us = AffineScaler(rng.normal(0, 0.1, inner.n_inputs), rng.uniform(0.1, 2.0, inner.n_inputs))
    moved = in_coordinates(inner, ys, us)
    assert np.abs(moved.A - inner.A).max() > 1e-2  # other coordinates, other matrices
    q = model.chains.encode(Y[1])
    args = (q[:2], U[1][:1], U[1][1:80])
    np.testing.assert_allclose(moved.predict(*args), inner.predict(*args), atol=1e-9)
    with pytest.raises(ValueError, match="y_scaler"):
        in_coordinates(inner, us, ys)


def test_bad_input_names_the_argument(arm_model):
    arm, Y, U, model = arm_model
    with pytest.raises(ValueError, match="weight"):
        prior_centred_refit(model, Y, U, weight=0.0)
    with pytest.raises(TypeError, match="prior"):
        prior_centred_refit(model.inner, Y, U, weight=1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        quad = KinematicEDMD(arm, delays=1, degree=2, alpha=1e-6).fit(Y[:2], U[:2]).model_
    with pytest.raises(ValueError, match="degree 1"):
        prior_centred_refit(quad, Y, U, weight=1e-3)
    with pytest.raises(ValueError, match="U"):
        prior_centred_refit(model, Y, U[:-1], weight=1e-3)
    with pytest.raises(ValueError, match="snapshot pair"):
        prior_centred_refit(model, [Y[0][:2]], [U[0][:2]], weight=1e-3)
    with pytest.raises(ValueError, match="prior"):
        prior_centred_lstsq(np.ones((4, 3)), np.ones((4, 2)), np.ones((2, 2)), 1.0)
