"""A local model of the transient, re-identified online in velocity form from the loop's own
samples.

A global linear model fitted on task-agnostic data holds the arm's dynamics on average over its
data; where the arm is tracked its transient (the ringing of the muscle-driven rod) differs.
This module re-identifies the lifted model ``z⁺ = A z + B u`` (scaled coordinates) where it is
used, from the controller's own measurements and inputs, in *velocity form*:

    Δz_{k+1} = A Δz_k + B Δu_k,   Δz_k = z_k − z_{k−1},  Δu_k = u_k − u_{k−1}.

Differencing removes every constant: the lift's constant feature, a clamped output, an
output or input bias, the offset of the global model's steady states. What is left to learn is
the dynamics (the free block of A and B), and no unmodelled offset can masquerade as dynamics.

The estimate is a regularised least-squares problem with exponential forgetting and a prior
that is *not* forgotten (so that it never starts from nothing and never winds up where the
loop's data are not exciting):

    θ = argmin Σ_i λ^{n−i} ‖t_i − θᵀ φ_i‖² + ‖θ − θ₀‖²_{R₀}

with φ_i = [Δz_i; Δu_i] over the free features, t_i = Δz_{i+1}, θ₀ the global model's rows
and R₀ the global identification data's information matrix Σ φφᵀ scaled to ``prior_samples``
samples (the prior is strong in the directions the global data excited, weak elsewhere). The
solution is ``θ = (R₀ + R_n)⁻¹ (R₀ θ₀ + b_n)``, with ``R_n = Σ λ^{n−i} φ_i φ_iᵀ`` and
``b_n = Σ λ^{n−i} φ_i t_iᵀ`` kept in information form (no covariance windup).

``steady_state="global"`` keeps the global model's steady states and re-identifies only how
they are approached. The velocity form does not constrain the steady-state gain
``(I − A)⁻¹ B``, and near a slow eigenvalue a change of A far below the one-step error moves it
a lot (and with it the target calculator's steady states). With ``X₀ = (I − A₀_ff)⁻¹ B₀_f``
the global model's steady-state map of the free features, the parameterisation
``B_f = (I − A_ff) X₀`` keeps ``z_s = X₀ u_s`` for every A_ff, and the regression stays linear:

    Δz_{k+1} − X₀ Δu_k = A_ff (Δz_k − X₀ Δu_k).

The constant features' columns are mapped the same way (their steady-state offset kept).
``steady_state="free"`` re-identifies A_ff and B_f both.

A step disturbance (an input bias, a load) that the controller's inputs do not carry
corrupts exactly one velocity pair: the one across the step; after it the differences are
again those of the undisturbed dynamics. Pairs whose one-step error under the model in use
exceeds ``outlier_factor`` times the window's median are therefore dropped before they enter
(or test) anything.

Samples arrive in windows. A window whose inputs barely move (RMS of ‖Δu_k‖ in scaled units
below ``min_excitation``) carries no information about B and is skipped entirely: nothing is
forgotten either, so a held steady state keeps the last model. An exciting window first
*tests* the pending candidate — the model fitted on all earlier windows — against the model in
use, on this window (data the candidate has not seen): the candidate is accepted only if its
one-step output prediction error is not larger, and if it is not unstable where the global
model is stable (spectral radius of the free block below 1; where the global model is itself
unstable, not above the global model's). Then the window enters the information and the next
candidate is solved.
"""

from __future__ import annotations

import numpy as np

from softkoop._validation import as_array, positive_float, positive_int

__all__ = ["LocalVelocityModel", "velocity_pairs"]


def velocity_pairs(Z, U) -> tuple[np.ndarray, np.ndarray]:
    """Velocity-form regression pairs of one trajectory.

    Parameters
    ----------
    Z : (T, N) scaled lifted states z_k; U : (T, m) scaled inputs u_k (applied at z_k).

    Returns
    -------
    dz : (T − 2, N) Δz_k = z_k − z_{k−1} and du : (T − 2, m) Δu_k, for k = 1 .. T − 2, with
    targets : (T − 2, N) Δz_{k+1}. Returned as ``(regressors (T − 2, N + m), targets)``.
    """
    Z = as_array(Z, "Z", ndim=2)
    U = as_array(U, "U", ndim=2, shape=(Z.shape[0], None))
    if Z.shape[0] < 3:
        raise ValueError(f"Z: velocity pairs need at least 3 samples, got {Z.shape[0]}")
    dZ, dU = np.diff(Z, axis=0), np.diff(U, axis=0)
    return np.hstack([dZ[:-1], dU[:-1]]), dZ[1:]


class LocalVelocityModel:
    """Online velocity-form re-identification of a lifted linear model (module docstring).

    Parameters
    ----------
    model : softkoop.LinearModel
        The global model (scaled coordinates); its rows are the prior θ₀ and the model used
        until a candidate is accepted.
    Z, U : lists of (T_i, N) scaled lifted states and (T_i, m) scaled inputs
        The global model's identification data (lifted), for the prior's information matrix
        and to find the features that never move (a constant, a clamped output: their rows
        and columns are kept from the global model).
    prior_samples : float
        Weight of the prior, in samples of the identification data's average information
        (larger: the local model moves more slowly away from the global one).
    forgetting : float
        λ per sample, in (0, 1]: the loop's data are forgotten with a time constant of about
        1 / (1 − λ) samples.
    min_excitation : float
        Windows with an RMS per-sample ‖Δu‖ (scaled inputs) below this are skipped.
    ridge : float
        Relative ridge on the prior's information (× its mean diagonal), for the directions the
        identification data never excited; > 0.
    outlier_factor : float or None
        Pairs whose one-step output error (norm) under the model in use exceeds this multiple
        of the window's median are dropped (module docstring); None keeps every pair.
    test_horizon : int
        Samples of the prediction test: 1, the one-step error; h > 1, the error of the
        output predicted h samples ahead in velocity form from each of the window's starts
        (every h samples; the accumulated Δz, as the MPC's prediction accumulates them).
    steady_state : {"global", "free"}
        Keep the global model's steady states and re-identify A only, or re-identify A and B
        (module docstring). "global" needs a global model without an eigenvalue at 1 in its
        free block (a ValueError otherwise).

    Attributes
    ----------
    model : LinearModel in use (the global one until a candidate is accepted)
    free : (N,) bool, the features that move (their rows / columns are re-identified)
    history : list of dicts, one per window: ``accepted``, ``reason`` ("first window", "not
        exciting", "unstable", "no testable start", "prediction test" or "accepted"),
        ``excitation``,
        ``error_candidate``, ``error_current`` (mean squared one-step output error, scaled),
        ``spectral_radius``.
    n_accepted : int
    """

    def __init__(
        self,
        model,
        Z,
        U,
        *,
        prior_samples: float = 200.0,
        forgetting: float = 0.99,
        min_excitation: float = 1e-3,
        ridge: float = 1e-6,
        steady_state: str = "global",
        outlier_factor: float | None = 5.0,
        test_horizon: int = 1,
    ):
        from softkoop.linear_model import LinearModel

        if not isinstance(model, LinearModel):
            raise TypeError(f"model: expected a softkoop.LinearModel, got {type(model).__name__}")
        self.global_model = model
        N, m = model.n_state, model.n_inputs
        Zs = [as_array(z, "Z", ndim=2, shape=(None, N)) for z in _as_list(Z, "Z")]
        Us = [as_array(u, "U", ndim=2, shape=(None, m)) for u in _as_list(U, "U")]
        if len(Zs) != len(Us) or any(z.shape[0] != u.shape[0] for z, u in zip(Zs, Us)):
            raise ValueError("Z, U: expected trajectories of matching lengths, one U per Z")
        self.prior_samples = positive_float(prior_samples, "prior_samples")
        self.forgetting = positive_float(forgetting, "forgetting")
        if self.forgetting > 1.0:
            raise ValueError(f"forgetting: must be in (0, 1], got {forgetting}")
        self.min_excitation = positive_float(min_excitation, "min_excitation", allow_zero=True)
        # a direction the loop never excites must still leave R₀ + R_n invertible
        ridge = positive_float(ridge, "ridge")
        self.test_horizon = positive_int(test_horizon, "test_horizon")
        self.outlier_factor = (
            None if outlier_factor is None else positive_float(outlier_factor, "outlier_factor")
        )

        if steady_state not in ("global", "free"):
            raise ValueError(f"steady_state: expected 'global' or 'free', got {steady_state!r}")
        self.steady_state = steady_state
        Zall = np.concatenate(Zs, axis=0)
        spread = Zall.max(axis=0) - Zall.min(axis=0)
        self.free = spread > 1e-9 * max(1.0, float(spread.max()))
        f = self.free
        self._X0 = self._W0 = None  # only "global" keeps the global steady states
        if steady_state == "global":
            A0 = np.asarray(model.A)
            I_A = np.eye(int(f.sum())) - A0[np.ix_(f, f)]
            # the global steady-state maps of the free features: of u (X₀) and of the constants
            try:
                self._X0 = np.linalg.solve(I_A, np.asarray(model.B)[f])
                self._W0 = np.linalg.solve(I_A, A0[np.ix_(f, ~f)])
            except np.linalg.LinAlgError:
                self._X0 = None
            if self._X0 is None or not (
                np.all(np.isfinite(self._X0)) and np.all(np.isfinite(self._W0))
            ):
                raise ValueError(
                    "model: its free block has an eigenvalue at 1 (an integrator), so it has "
                    'no steady states to keep; use steady_state="free"'
                )
        pairs = [velocity_pairs(z, u) for z, u in zip(Zs, Us) if z.shape[0] >= 3]
        if not pairs:
            raise ValueError("Z: no trajectory has the 3 samples a velocity pair needs")
        Phi = np.concatenate([self._design(*p)[0] for p in pairs], axis=0)
        info = Phi.T @ Phi / Phi.shape[0]
        R0 = self.prior_samples * info
        R0[np.diag_indices_from(R0)] += ridge * max(float(np.trace(R0)) / len(R0), 1e-300)
        self._R0 = R0
        self._theta0 = self._theta_of(model)
        self._R0theta0 = R0 @ self._theta0
        n_phi = int(f.sum()) + (m if steady_state == "free" else 0)
        self._R = np.zeros((n_phi, n_phi))
        self._b = np.zeros((n_phi, int(f.sum())))
        self._Cf = np.asarray(model.C)[:, f]
        self.rho_global = self._spectral_radius(self._theta0)
        self.model = model
        self._theta = self._theta0.copy()
        self._candidate = None
        self.history: list = []
        self.n_accepted = 0

    # -- the parameters ------------------------------------------------------------------------
    def _design(self, phi_full, T_full) -> tuple[np.ndarray, np.ndarray]:
        """The regression ``T ≈ Φ θ`` from the velocity pairs (…, N + m) and targets (…, N):
        "free": Φ = [Δz_f, Δu], T = Δz⁺_f; "global": Φ = Δz_f − X₀ Δu, T = Δz⁺_f − X₀ Δu."""
        N = self.global_model.n_state
        dz, du, t = phi_full[:, :N][:, self.free], phi_full[:, N:], T_full[:, self.free]
        if self.steady_state == "free":
            return np.hstack([dz, du]), t
        xu = du @ self._X0.T
        return dz - xu, t - xu

    def _theta_of(self, model) -> np.ndarray:
        """θ: ``[A_ff, B_f]ᵀ`` (n_free + m, n_free) of ``model`` ("free"), or ``A_ffᵀ``."""
        f = self.free
        A, B = np.asarray(model.A), np.asarray(model.B)
        if self.steady_state == "global":
            return A[np.ix_(f, f)].T.copy()
        return np.hstack([A[np.ix_(f, f)], B[f]]).T.copy()

    def _spectral_radius(self, theta) -> float:
        nf = int(self.free.sum())
        return float(np.max(np.abs(np.linalg.eigvals(theta[:nf].T))))

    def _free_block(self, theta) -> tuple[np.ndarray, np.ndarray]:
        """(A_ff, B_f) of θ."""
        nf = int(self.free.sum())
        A_ff = theta[:nf].T
        if self.steady_state == "free":
            return A_ff, theta[nf:].T
        return A_ff, (np.eye(nf) - A_ff) @ self._X0  # the global steady states

    def _model_of(self, theta):
        """The global model with its free block replaced by θ."""
        from softkoop.linear_model import LinearModel

        g, f = self.global_model, self.free
        nf = int(f.sum())
        A, B = np.array(g.A), np.array(g.B)
        A_ff, B[f] = self._free_block(theta)
        A[np.ix_(f, f)] = A_ff
        if self.steady_state == "global":  # the constants' columns keep their steady offset
            A[np.ix_(f, ~f)] = (np.eye(nf) - A_ff) @ self._W0
        return LinearModel(
            A,
            B,
            g.C,
            y_scaler=g.y_scaler,
            u_scaler=g.u_scaler,
            lift=g.lifter,
            n_delays=g.n_delays,
            info={**g.info, "local_velocity_model": True},
        )

    def prediction_error(self, theta, Phi, T) -> float:
        """Mean squared one-step output error (scaled) of θ on the regression ``Phi`` (n, n_φ),
        ``T`` (n, n_free) of :meth:`_design` (its residual is the one-step error of Δz⁺_f):
        ``mean ‖C_f (t − θᵀ φ)‖²``."""
        E = (T - Phi @ theta) @ self._Cf.T
        return float(np.mean(np.sum(E * E, axis=1)))

    def horizon_error(self, theta, dz, du, targets, keep) -> float:
        """Mean squared output error (scaled) of θ's predictions ``test_horizon`` samples ahead:
        from each start s (every h pairs) Δẑ_{s+j+1} = A_ff Δẑ_{s+j} + B_f Δu_{s+j}, Δẑ_s the
        measured Δz_s, and the output error of the accumulated ``Σ (Δẑ − Δz)``. ``dz`` (n,
        n_free), ``du`` (n, m), ``targets`` (n, n_free): the window's pairs; starts whose span
        holds a dropped pair (``keep`` False) are skipped."""
        A, B = self._free_block(theta)
        h, n = self.test_horizon, dz.shape[0]
        errs = []
        for s0 in range(0, n - h + 1, h):
            if not np.all(keep[s0 : s0 + h]):
                continue
            d, acc = dz[s0], np.zeros(dz.shape[1])
            for j in range(h):
                d = A @ d + B @ du[s0 + j]
                acc += d - targets[s0 + j]
                e = self._Cf @ acc
                errs.append(float(e @ e))
        return float(np.mean(errs)) if errs else np.nan

    def stable_enough(self, rho: float) -> bool:
        """The stability guard: below 1 where the global model is stable, else not above it."""
        return rho < 1.0 if self.rho_global < 1.0 else rho <= self.rho_global * (1.0 + 1e-9)

    # -- the online step -----------------------------------------------------------------------
    def update(self, Z, U, on_accept=None) -> bool:
        """Feed one window of the loop's samples; returns True when the model in use changed.

        Parameters
        ----------
        Z : (T, N) scaled lifted states, U : (T, m) scaled inputs, consecutive samples
            (T ≥ 3); the velocity pairs of k = 1 .. T − 2 enter (callers overlap consecutive
            windows by 2 samples so that every pair enters once).
        on_accept : callable, optional
            Called with the accepted model before it becomes the model in use (a controller's
            ``set_model``); if it raises, the window changes nothing and the error propagates,
            so that the caller and this model never disagree.

        A window on which a test of ``test_horizon`` samples has no clean start (fewer pairs
        than ``test_horizon``, or every span holds a dropped pair) tests nothing: its record's
        reason is "no testable start" and the candidate is not accepted.
        """
        N, m = self.global_model.n_state, self.global_model.n_inputs
        Z = as_array(Z, "Z", ndim=2, shape=(None, N))
        U = as_array(U, "U", ndim=2, shape=(Z.shape[0], m))
        if not (np.all(np.isfinite(Z)) and np.all(np.isfinite(U))):
            raise ValueError("Z, U: the window holds non-finite samples (a diverged loop?)")
        phi_full, T_full = velocity_pairs(Z, U)
        Phi, T = self._design(phi_full, T_full)
        excitation = float(np.sqrt(np.mean(np.sum(phi_full[:, N:] ** 2, axis=1))))
        rec = dict(excitation=excitation, accepted=False, spectral_radius=None)
        if excitation < self.min_excitation:
            self.history.append({**rec, "reason": "not exciting"})
            return False
        keep = np.ones(Phi.shape[0], dtype=bool)
        if self.outlier_factor is not None:
            E = (T - Phi @ self._theta) @ self._Cf.T
            e = np.sqrt(np.sum(E * E, axis=1))
            keep = e <= self.outlier_factor * np.median(e)
            rec["dropped"] = int(np.sum(~keep))
        window = (phi_full[:, :N][:, self.free], phi_full[:, N:], T_full[:, self.free], keep)
        Phi, T = Phi[keep], T[keep]

        def test_error(theta):
            if self.test_horizon == 1:
                return self.prediction_error(theta, Phi, T)
            return self.horizon_error(theta, *window)

        changed = False
        err_cur = test_error(self._theta)
        rec["error_current"] = err_cur
        if self._candidate is not None:
            theta_c, rho = self._candidate
            err_c = test_error(theta_c)
            rec.update(error_candidate=err_c, spectral_radius=rho)
            if not self.stable_enough(rho):
                rec["reason"] = "unstable"
            elif np.isnan(err_c) or np.isnan(err_cur):
                rec["reason"] = "no testable start"
            elif not err_c <= err_cur:
                rec["reason"] = "prediction test"
            else:
                accepted_model = self._model_of(theta_c)
                if on_accept is not None:
                    on_accept(accepted_model)  # raises before anything here is committed
                self._theta, self.model = theta_c, accepted_model
                self.n_accepted += 1
                rec.update(accepted=True, reason="accepted")
                changed = True
        else:
            rec["reason"] = "first window"
        # the window enters the information, each pair forgotten by its age in samples
        n = Phi.shape[0]
        w = self.forgetting ** np.arange(n - 1, -1, -1, dtype=float)
        decay = self.forgetting**n
        self._R = decay * self._R + (Phi * w[:, None]).T @ Phi
        self._b = decay * self._b + (Phi * w[:, None]).T @ T
        theta_c = np.linalg.solve(self._R0 + self._R, self._R0theta0 + self._b)
        self._candidate = (theta_c, self._spectral_radius(theta_c))
        self.history.append(rec)
        return changed

    def reset(self) -> None:
        """Back to the global model; forget the loop's data."""
        self._R[:] = 0.0
        self._b[:] = 0.0
        self._theta = self._theta0.copy()
        self.model = self.global_model
        self._candidate = None
        self.history = []
        self.n_accepted = 0


def _as_list(x, name):
    if isinstance(x, np.ndarray) and x.ndim == 2:
        return [x]
    try:
        return list(x)
    except TypeError as exc:
        raise TypeError(f"{name}: expected a (T, n) array or a list of them") from exc
