"""A plant's steady-state input gain regressed from its own closed-loop records.

A model identified for its transient (a lifted EDMD model over short closed-loop windows) can
hold the plant's steady states poorly: its gain ``G = C Σ A^k B`` extrapolates the fitted
dynamics to zero frequency. Where a controller's fixed point is taken through that gain (the
integrator's projection of :class:`softkoop.kinematic_offset_free.KinematicOffsetFreeMPC`,
``projection_gain``), the gain error sets the offset that is left once inputs sit on a bound.

:func:`regress_steady_gain` estimates the gain ∂q/∂u directly from the low-frequency content
of recorded windows (docs/estimation.md, "The plant's gain from closed-loop records"): each
window's outputs and inputs are averaged over L = ``lowpass_samples`` samples (a moving
average: it passes the gain at zero frequency and attenuates the noise), centred per window
(each window's own operating point and constant disturbance drop out), and the outputs are
regressed on the current low-passed input and the changes of the ``lags`` past blocks,

    q̄_k ≈ G ū_k + Σ_{j=1..lags} H_j (ū_{k−jL} − ū_k) ,

a finite impulse response over lags·L samples written so that the coefficient of ū_k is the
whole steady-state gain (Σ_j G_j ū_{k−jL} with G = Σ_j G_j): the transient is fitted, not
extrapolated, and a static regression (lags = 0) is the special case for settled data. The
fit is the ridge least squares

    min  Σ_k ‖Δq̄_k − G Δū_k − Σ_j H_j Δx_{jk}‖²  +  λ n σ̄² (‖G − G₀‖²_F + Σ_j ‖H_j‖²_F) ,

with G₀ a prior gain (e.g. the model's), σ̄² the mean variance of the centred low-passed
inputs, n the samples and λ = ``prior_weight``: an input the records excite far less than
λ σ̄² keeps the prior's column, a well-excited one follows the data. The regressor may be replaced by instruments Z
(e.g. the controller's own exploration dither): ``G = (Σ Δq̄ Z̄ᵀ)(Σ Δū Z̄ᵀ)⁻¹``, consistent
when the feedback correlates the inputs with the output's disturbances but not with the
dither (Söderström & Stoica 1989, ch. 8).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softkoop._validation import as_array, positive_int

__all__ = ["SteadyGainEstimate", "regress_steady_gain"]


@dataclass(frozen=True)
class SteadyGainEstimate:
    """A regressed steady-state gain.

    gain : (n_q, m) ∂q/∂u in the records' units; n_samples : low-passed samples used;
    input_std : (m,) standard deviation of the centred low-passed inputs (how much each input
    was excited); residual_rms : (n_q,) RMS of the regression's residual per output.
    """

    gain: np.ndarray
    n_samples: int
    input_std: np.ndarray
    residual_rms: np.ndarray


def _lowpassed(x: np.ndarray, n: int) -> np.ndarray:
    """Moving average over n samples of x (T, d), only where the window is full (T − n + 1)."""
    c = np.cumsum(np.vstack([np.zeros((1, x.shape[1])), x]), axis=0)
    return (c[n:] - c[:-n]) / n


def _lag_blocks(xb: np.ndarray, L: int, lags: int) -> np.ndarray:
    """The regressors [x̄_k, x̄_{k−L} − x̄_k, …, x̄_{k−lags·L} − x̄_k] of the low-passed x̄
    (T', d), for k from lags·L on: their first block's coefficient is the whole gain."""
    T = xb.shape[0] - lags * L
    now = xb[lags * L :]
    return np.hstack(
        [now] + [xb[lags * L - j * L : lags * L - j * L + T] - now for j in range(1, lags + 1)]
    )


def _windows(X, name: str, width: int | None):
    """A list of 2-D windows (T_i, width) from an array or a list of arrays."""
    Xs = [X] if isinstance(X, np.ndarray) and X.ndim == 2 else list(X)
    if not Xs:
        raise ValueError(f"{name}: no windows; pass at least one (T, d) array")
    return [as_array(x, f"{name}[{i}]", shape=(None, width)) for i, x in enumerate(Xs)]


def regress_steady_gain(
    Q,
    U,
    *,
    lowpass_samples: int = 1,
    skip_samples: int = 0,
    prior=None,
    prior_weight: float = 0.0,
    instruments=None,
    lags: int = 0,
) -> SteadyGainEstimate:
    """The steady-state gain ∂q/∂u (n_q, m) regressed from recorded windows (module docstring).

    Parameters
    ----------
    Q, U : (T, n_q) and (T, m) arrays, or lists of them (one per window, same lengths pairwise)
        Outputs and inputs per sample (any units; the gain is in output per input units).
    lowpass_samples : int
        Length of the moving average applied to each window (1: none).
    skip_samples : int
        Samples dropped at each window's start (its transient from the previous window).
    prior : (n_q, m) array, optional
        The gain the regression is pulled towards (default zeros when ``prior_weight`` > 0).
    prior_weight : float
        λ of the ridge towards ``prior`` (per sample, relative to the inputs' mean variance; 0:
        plain least squares).
    instruments : (T, k) arrays or list, optional
        Instruments per sample (k ≥ m, e.g. the exploration dither); low-passed and centred
        like the inputs. Default: the inputs themselves (least squares).
    lags : int
        Past low-passed input blocks in the regression (module docstring): 0 a static
        regression; ``lags`` ≥ 1 covers a transient of about ``lags · lowpass_samples`` samples.

    Raises ValueError when a window is too short for the filter, when the inputs are not
    excited enough for the gain to be determined (without a prior), or on non-finite data.
    """
    L = positive_int(lowpass_samples, "lowpass_samples")
    skip = positive_int(skip_samples, "skip_samples", minimum=0)
    Qs = _windows(Q, "Q", None)
    Us = _windows(U, "U", None)
    if len(Qs) != len(Us):
        raise ValueError(f"Q, U: {len(Qs)} output windows but {len(Us)} input windows")
    n_q, m = Qs[0].shape[1], Us[0].shape[1]
    Zs = Us if instruments is None else _windows(instruments, "instruments", None)
    if len(Zs) != len(Us):
        raise ValueError(f"instruments: {len(Zs)} windows, expected {len(Us)} (one per window)")
    k = Zs[0].shape[1]
    lags = positive_int(lags, "lags", minimum=0)
    if k < m:
        raise ValueError(f"instruments: {k} per sample, need at least the {m} inputs")
    first = skip + L - 1 + lags * L  # the first sample with its full low-passed past
    rows_q, rows_x, rows_z = [], [], []
    for i, (q, u, z) in enumerate(zip(Qs, Us, Zs)):
        if q.shape[1] != n_q or u.shape[1] != m or z.shape[1] != k:
            raise ValueError(
                f"Q, U, instruments: window {i} has widths {q.shape[1]}, {u.shape[1]}, "
                f"{z.shape[1]}; expected {n_q}, {m}, {k} as in window 0"
            )
        if not q.shape[0] == u.shape[0] == z.shape[0]:
            raise ValueError(
                f"Q, U: window {i} has {q.shape[0]} outputs, {u.shape[0]} inputs and "
                f"{z.shape[0]} instruments; they must be as long"
            )
        if q.shape[0] < first + 2:
            continue  # too short for two low-passed samples with their past: no information
        qb, ub, zb = (_lowpassed(x[skip:], L) for x in (q, u, z))
        rows_q.append(qb[lags * L :])
        rows_x.append(_lag_blocks(ub, L, lags))
        rows_z.append(_lag_blocks(zb, L, lags))
    if not rows_q:
        raise ValueError(
            f"Q, U: no window is longer than skip_samples + (lags + 1)·lowpass_samples = "
            f"{first + 1}; pass longer windows, a shorter filter or fewer lags"
        )
    # each window centred: its operating point and constant disturbance drop out
    dQ, dX, dZ = (
        np.vstack([r - r.mean(axis=0) for r in rows]) for rows in (rows_q, rows_x, rows_z)
    )
    n = dQ.shape[0]
    lam = float(prior_weight)
    if not np.isfinite(lam) or lam < 0:
        raise ValueError(f"prior_weight: expected a number >= 0, got {prior_weight!r}")
    G0 = np.zeros((n_q, m)) if prior is None else as_array(prior, "prior", shape=(n_q, m))
    theta0 = np.vstack([G0.T, np.zeros((lags * m, n_q))])  # the prior: no transient terms
    std = dX[:, :m].std(axis=0)
    # the normal equations (Σ Z Xᵀ + λ n S²) θ = Σ Z Δqᵀ + λ n S² θ₀ (Z = X: the ridge)
    Rzx, Rzq = dZ.T @ dX, dZ.T @ dQ
    if dZ.shape[1] > dX.shape[1]:  # more instruments than regressors: two-stage least squares
        W = np.linalg.pinv(dZ.T @ dZ)
        Rzx, Rzq = Rzx.T @ W @ Rzx, Rzx.T @ W @ Rzq
    S2 = lam * n * np.mean(std**2) * np.eye(dX.shape[1])
    M_ = Rzx + S2
    cond = np.linalg.cond(M_)
    if not np.isfinite(cond) or cond > 1e12:
        raise ValueError(
            "U: the inputs do not excite every direction (the regression's matrix has "
            f"condition {cond:.3g}); pass a prior with prior_weight > 0, or richer data"
        )
    theta = np.linalg.solve(M_, Rzq + S2 @ theta0)
    if not np.isfinite(theta).all():
        raise ValueError("Q, U: the regressed gain is not finite; check the records")
    G = theta[:m].T
    res = dQ - dX @ theta
    return SteadyGainEstimate(
        gain=G,
        n_samples=int(n),
        input_std=std,
        residual_rms=np.sqrt((res**2).mean(axis=0)),
    )
