"""A refit of a model that is pulled towards a previous model's coefficients, not towards zero.

Closed-loop data of a held shape excite the inputs mostly along the feedback, ``u ≈ K ψ``:
only the small exploration dither moves ``u`` off that plane, so the regression
``ψ_{k+1} ≈ A ψ_k + B u_k`` sees the combination ``A + B K`` well and ``A`` and ``B`` apart
poorly. A ridge towards zero fills those poorly excited directions with zeros, and the refitted
model can lose the unstable mode that the model which collected the data used to hold the shape.
A prior centred on that model's coefficients fills them with the previous values instead (the
maximum a posteriori estimate under an isotropic Gaussian prior around the previous model, as in
Bayesian / recursive least squares):

    Θ = argmin ||T − X Θ||² + ||Λ^½ (Θ − Θ₀)||²  =  (XᵀX + Λ)⁻¹ (XᵀT + Λ Θ₀),

with X the regressors [ψ_k, u_k] (rows are snapshot pairs), T the targets, Θ₀ the previous
model's rows and Λ diagonal. :func:`prior_centred_refit` scales Λ by each regressor's variance
over the new data (a ridge on standardised regressors): a direction of the regressors whose
variance is a small fraction of the variances of the regressors it combines (a collinearity,
such as u along the feedback) keeps the previous model, the others follow the new data, whatever
the scale of the data against the model's scalers.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from softkoop._validation import as_array, positive_float

__all__ = ["in_coordinates", "prior_centred_lstsq", "prior_centred_refit"]


def prior_centred_lstsq(X, T, prior, weight) -> np.ndarray:
    """``argmin_Θ ||T − X Θ||² + Σ_j weight_j ||Θ_j − prior_j||²`` (Θ_j: row j).

    Parameters
    ----------
    X : (n, r) regressors, one snapshot pair per row
    T : (n, s) targets
    prior : (r, s) the coefficients the estimate is pulled towards (zeros: plain ridge)
    weight : float > 0 or (r,) positive array, the prior's precision per regressor (in the
        units of XᵀX)

    Returns
    -------
    Θ : (r, s)
    """
    X = as_array(X, "X", ndim=2)
    T = as_array(T, "T", ndim=2, shape=(X.shape[0], None))
    theta0 = as_array(prior, "prior", shape=(X.shape[1], T.shape[1]))
    if np.ndim(weight) == 0:
        lam = np.full(X.shape[1], positive_float(weight, "weight"))
    else:
        lam = as_array(weight, "weight", shape=(X.shape[1],))
        if not np.all(lam > 0):
            raise ValueError("weight: every regressor's prior precision must be > 0")
    G = X.T @ X
    G[np.diag_indices_from(G)] += lam
    return scipy.linalg.cho_solve(scipy.linalg.cho_factor(G), X.T @ T + lam[:, None] * theta0)


def prior_centred_refit(prior, Y, U, *, weight: float):
    """Refit a kinematic EDMD model on new data, centred on ``prior`` instead of on zero.

    The refit is in the coordinates of a plain fit of the new data (its scalers of q, u and y,
    fitted on them, and its read-out), so that it differs from that fit only by the prior; the
    prior is carried into them exactly (:func:`in_coordinates`). Only the rows predicting the
    current coordinates q_{k+1} are refitted (the delay-shift rows and the constant stay exact,
    the structure of :class:`softkoop.edmd.EDMD` with ``structured=True``).

    Parameters
    ----------
    prior : softkoop.kinematic_model.KinematicModel
        A model with a linear inner model over q and a degree-1 dictionary without RBFs (the
        learned rows are then the first ``n_q`` rows of A and B).
    Y, U : lists of (T_i + 1, p) outputs [m] and (T_i + 1, m) or (T_i, m) inputs
        The new data (e.g. the local windows of closed-loop runs).
    weight : float > 0
        The prior's precision relative to the data's: regressor j's coefficients are pulled
        towards the prior's with ``weight · n_pairs · var_j`` (var_j its variance over the
        pairs; its mean square for a constant regressor, 1 for a zero one), so that a direction
        whose variance is far below ``weight`` times that of the regressors it combines keeps
        the prior's coefficients (module docstring).

    Returns
    -------
    KinematicModel, with ``info["identifier"] == "prior_centred_refit"``.
    """
    from softkoop.edmd import _trajectory_list
    from softkoop.kinematic_model import KinematicEDMD, KinematicModel
    from softkoop.linear_model import DictionaryLift, LinearModel

    inner = getattr(prior, "inner", None)
    lift = getattr(inner, "lifter", None)
    if not isinstance(inner, LinearModel) or not isinstance(lift, DictionaryLift):
        raise TypeError(
            "prior: expected a KinematicModel over a LinearModel with a DictionaryLift (a "
            f"KinematicEDMD fit with form='linear'), got {type(prior).__name__}"
        )
    spec = lift.spec()
    if spec["degree"] != 1 or spec["rbf"] != "none":
        raise ValueError(
            "prior: its dictionary must be linear (degree 1, no RBFs) for the refit of the "
            f"state rows alone, got degree {spec['degree']}, rbf {spec['rbf']!r}"
        )
    weight = positive_float(weight, "weight")
    Ys = _trajectory_list(Y, "Y", prior.n_outputs)
    Us = _trajectory_list(U, "U", prior.n_inputs)
    if len(Ys) != len(Us):
        raise ValueError(f"U: {len(Us)} trajectories for {len(Ys)} in Y")
    d, nq = inner.n_delays, inner.n_outputs
    pairs = []
    for i, (y, u) in enumerate(zip(Ys, Us)):
        if u.shape[0] == y.shape[0] - 1:
            u = np.vstack([u, u[-1:]])
        if u.shape[0] != y.shape[0]:
            raise ValueError(
                f"U[{i}]: expected {y.shape[0]} or {y.shape[0] - 1} rows for Y[{i}], got "
                f"{u.shape[0]}"
            )
        if y.shape[0] >= d + 2:  # at least one snapshot pair
            pairs.append((y, u))
    if not pairs:
        raise ValueError(f"Y: no trajectory has the {d + 2} samples of one snapshot pair")
    # the new data's coordinates: the scalers (and the read-out) of their plain fit
    plain = KinematicEDMD(prior.chains, delays=d, degree=1, alpha=1e-9).fit(*zip(*pairs)).model_
    new = plain.inner
    carried = in_coordinates(inner, new.y_scaler, new.u_scaler)
    X, T = [], []
    for y, u in pairs:
        Z = new.lift_trajectory(prior.chains.encode(y), u)  # z_k, k = d .. T - 1
        X.append(np.hstack([Z[:-1], new.u_scaler.transform(u[d:-1])]))
        T.append(Z[1:, :nq])  # the first block of ψ_{k+1} is the scaled q_{k+1}
    X, T = np.vstack(X), np.vstack(T)
    A, B = np.array(new.A), np.array(new.B)
    theta0 = np.hstack([carried.A[:nq], carried.B[:nq]]).T
    theta = prior_centred_lstsq(X, T, theta0, weight * X.shape[0] * _regressor_scale(X))
    A[:nq], B[:nq] = theta[: A.shape[1]].T, theta[A.shape[1] :].T
    new_inner = LinearModel(
        A,
        B,
        new.C,
        y_scaler=new.y_scaler,
        u_scaler=new.u_scaler,
        lift=new.lifter,
        n_delays=d,
        info={"identifier": "prior_centred_refit", "weight": weight, "n_pairs": X.shape[0]},
    )
    return KinematicModel(
        new_inner,
        prior.chains,
        plain.y_scaler,
        readout=prior.readout,
        C_lin=plain.C_lin,
        info={**prior.info, "identifier": "prior_centred_refit", "weight": weight},
    )


def in_coordinates(model, y_scaler, u_scaler):
    """The same linear model in other scalers: a LinearModel whose rollouts in physical units
    equal ``model``'s.

    ``model`` is a :class:`~softkoop.linear_model.LinearModel` with a degree-1
    :class:`~softkoop.linear_model.DictionaryLift` (ψ = [y_k, …, y_{k−d}, u_{k−1}, …, u_{k−d}, 1]
    scaled); ``y_scaler`` and ``u_scaler`` are the new
    :class:`~softkoop.linear_model.AffineScaler` of its outputs and inputs. With ψ' = Tψ (T
    channel-wise affine, its offsets on the constant feature) and u = g u' + f in the old
    scaling: A' = T A T⁻¹ + T B f e_1ᵀ (e_1 the constant feature), B' = T B diag(g).
    """
    from softkoop.linear_model import LinearModel

    d, p, m = model.n_delays, model.n_outputs, model.n_inputs
    oy, ou = model.y_scaler, model.u_scaler
    if y_scaler.size != p or u_scaler.size != m:
        raise ValueError(
            f"y_scaler, u_scaler: expected sizes {p} and {m}, got {y_scaler.size} and "
            f"{u_scaler.size}"
        )
    sy, fy = (
        oy.half_range / y_scaler.half_range,
        (oy.centre - y_scaler.centre) / y_scaler.half_range,
    )
    su, fu = (
        ou.half_range / u_scaler.half_range,
        (ou.centre - u_scaler.centre) / u_scaler.half_range,
    )
    s = np.concatenate([np.tile(sy, d + 1), np.tile(su, d), [1.0]])
    off = np.concatenate([np.tile(fy, d + 1), np.tile(fu, d), [0.0]])
    if s.size != model.n_state:
        raise ValueError(
            f"model: its state has {model.n_state} features, a degree-1 dictionary of "
            f"{d} delays has {s.size}"
        )
    T = np.diag(s)
    T[:, -1] += off
    T_inv = np.diag(1.0 / s)
    T_inv[:, -1] -= off / s
    g = u_scaler.half_range / ou.half_range  # u_old = g u_new + f
    f = (u_scaler.centre - ou.centre) / ou.half_range
    A = T @ model.A @ T_inv
    A[:, -1] += T @ (model.B @ f)
    B = (T @ model.B) * g[None, :]
    C = np.zeros((p, model.n_state))
    C[:, :p] = np.eye(p)  # the selection read-out of the structured fit
    if not np.allclose(model.C, C):
        raise ValueError("model: expected the selection read-out C = [I 0]")
    return LinearModel(
        A, B, C, y_scaler=y_scaler, u_scaler=u_scaler, lift=model.lifter, n_delays=d,
        info=dict(model.info),
    )  # fmt: skip


def _regressor_scale(X) -> np.ndarray:
    """Each column's variance (r,); a constant column's mean square, 1 for a zero column."""
    scale = X.var(axis=0)
    flat = scale <= 1e-12 * max(1.0, float(scale.max()))
    mean_square = (X[:, flat] ** 2).mean(axis=0)
    scale[flat] = np.where(mean_square > 0, mean_square, 1.0)
    return scale
