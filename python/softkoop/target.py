"""Steady-state target calculation for offset-free MPC (Muske & Badgwell 2002; Pannocchia &
Rawlings 2003, eq. 9; Maeder, Borrelli & Morari 2009, eq. 10).

Given the disturbance estimate d̂ (see :mod:`softkoop.estimation`), the target ``(z_s, u_s)``
solves, in the model's scaled coordinates::

    min  ‖C z_s + C_d d̂ − r‖²_Q + ε ‖u_s − u_prev‖²
    s.t. z_s = A z_s + B u_s + B_d d̂,    u_min ≤ u_s ≤ u_max,
         z_s[i] = ẑ[i] for every invariant coordinate i

An *invariant coordinate* is a state with ``A[i] = e_iᵀ`` and zero rows in B and B_d (the
constant feature of an EDMD lift): its value is fixed by the lift (1), not by the steady state,
so it is pinned to the current estimate instead of becoming a free direction of the target.

The equality constraints are eliminated once with an SVD null-space basis ``Z``
(``x = x_p + Z θ``, ``x = [z_s; u_s]``), leaving a small strictly convex QP in θ with the box
as its only constraints, solved by the project's dense active-set solver
(:class:`softkoop.control.DenseQP`). A reference that no admissible steady state reaches gives
the least-squares closest target, flagged ``reachable = False`` with its residual.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softkoop._validation import as_array, positive_float

__all__ = ["REACHABLE_TOL_M", "SteadyTarget", "TargetCalculator", "invariant_coordinates"]

REACHABLE_TOL_M = 1e-4  # default reachability tolerance per weighted output channel [m]


def model_matrices(model):
    """``(A, B, C, N, m, p)`` of a LinearModel-like object, checked and as float64 arrays."""
    from softkoop.control import _check_model

    _check_model(model)
    A = as_array(model.A, "model.A", ndim=2)
    B = as_array(model.B, "model.B", ndim=2)
    C = as_array(model.C, "model.C", ndim=2)
    return A, B, C, A.shape[0], B.shape[1], C.shape[0]


@dataclass
class SteadyTarget:
    """A steady-state target.

    Attributes
    ----------
    z : (N,) ndarray
        Target lifted state (scaled).
    u : (m,) ndarray
        Target input, physical.
    u_scaled : (m,) ndarray
        Target input, scaled.
    y : (p,) ndarray
        Predicted steady output ``C z + C_d d̂``, physical [m].
    reachable : bool
        Whether the predicted steady output meets the reference (to ``tol`` per channel).
    residual_m : float
        Largest |y − r| over the weighted channels [m] (physical).
    status : str
        Status of the QP ("solved", "infeasible", "iteration_limit").
    """

    z: np.ndarray
    u: np.ndarray
    u_scaled: np.ndarray
    y: np.ndarray
    reachable: bool
    residual_m: float
    status: str


def invariant_coordinates(A, B, Bd=None, *, tol: float = 1e-12) -> np.ndarray:
    """Indices i with ``A[i] = e_iᵀ`` and zero rows ``B[i]`` (and ``Bd[i]``): states that never
    change (e.g. an EDMD lift's constant feature)."""
    A, B = np.asarray(A, float), np.asarray(B, float)
    N = A.shape[0]
    rows = np.abs(A - np.eye(N)).max(axis=1) <= tol
    rows &= np.abs(B).max(axis=1, initial=0.0) <= tol
    if Bd is not None and np.size(Bd):
        rows &= np.abs(np.asarray(Bd, float)).max(axis=1) <= tol
    return np.flatnonzero(rows)


class TargetCalculator:
    """Steady-state targets ``(z_s, u_s)`` for a reference and a disturbance estimate.

    Parameters
    ----------
    model : LinearModel
        ``A, B, C`` and the scalers (scaled coordinates).
    B_d, C_d : (N, n_d), (p, n_d) arrays, optional
        Disturbance model (default: none, n_d = 0).
    Q : float, (p,) or (p, p)
        Output weight (scaled outputs), symmetric PSD; zero channels are not tracked.
    epsilon : float
        Weight of ‖u_s − u_prev‖² (scaled inputs): selects among equally good targets and
        keeps the target near the input in use.
    u_min, u_max : float or (m,), optional
        Physical input box.
    tol : float
        Reachability tolerance on each weighted output channel [m].
    """

    def __init__(
        self,
        model,
        B_d=None,
        C_d=None,
        *,
        Q=1.0,
        epsilon: float = 1e-6,
        u_min=None,
        u_max=None,
        tol: float = REACHABLE_TOL_M,
    ):
        from softkoop.control import DenseQP, _weight

        A, B, C, N, m, p = model_matrices(model)
        self.model = model
        self.n_state, self.n_inputs, self.n_outputs = N, m, p
        self.B_d = (
            np.zeros((N, 0)) if B_d is None else as_array(B_d, "B_d", ndim=2, shape=(N, None))
        )
        n_d = self.B_d.shape[1]
        self.C_d = np.zeros((p, n_d)) if C_d is None else as_array(C_d, "C_d", shape=(p, n_d))
        self.Q = _weight(Q, p, "Q", definite=False)
        self.epsilon = positive_float(epsilon, "epsilon")
        self.tol = positive_float(tol, "tol")
        self._tracked = np.diag(self.Q) > 0
        us = model.u_scaler
        lo = -np.inf if u_min is None else u_min
        hi = np.inf if u_max is None else u_max
        self.u_min = np.broadcast_to(
            as_array(np.atleast_1d(lo), "u_min", ndim=1, finite=False), (m,)
        ).copy()
        self.u_max = np.broadcast_to(
            as_array(np.atleast_1d(hi), "u_max", ndim=1, finite=False), (m,)
        ).copy()
        if (
            np.isnan(self.u_min).any()
            or np.isnan(self.u_max).any()
            or (self.u_min > self.u_max).any()
        ):
            raise ValueError(
                f"u_min/u_max: need u_min <= u_max without NaN (got {self.u_min}, {self.u_max})"
            )
        self._u_lo, self._u_hi = us.transform(self.u_min), us.transform(self.u_max)

        # Equalities E x = e, x = [z_s; u_s]: steady state, then the pinned invariant coordinates.
        self.fixed = invariant_coordinates(A, B, self.B_d)
        S = np.zeros((self.fixed.size, N + m))
        S[np.arange(self.fixed.size), self.fixed] = 1.0
        E = np.vstack([np.hstack([np.eye(N) - A, -B]), S])
        U_, sv, Vt = np.linalg.svd(E)
        rank = int(np.sum(sv > 1e-10 * max(1.0, sv[0]) * max(E.shape)))
        self._E = E
        self._E_pinv = (Vt[:rank].T / sv[:rank]) @ U_[:, :rank].T
        self._Z = Vt[rank:].T  # null-space basis (N + m, k)
        if self._Z.shape[1] == 0:
            raise ValueError(
                "model: the steady-state equations leave no free target (null space is empty)"
            )
        Cx = np.hstack([C, np.zeros((p, m))])
        Su = np.hstack([np.zeros((m, N)), np.eye(m)])
        self._Cx, self._Su = Cx, Su
        CZ, UZ = Cx @ self._Z, Su @ self._Z
        H = 2.0 * (CZ.T @ self.Q @ CZ + self.epsilon * UZ.T @ UZ)
        # Directions of the null space that move neither y nor u (none for a model whose steady
        # state is fixed by its input) get a tiny weight so that the QP stays strictly convex.
        H = 0.5 * (H + H.T) + 1e-12 * max(1.0, np.trace(H)) * np.eye(H.shape[0])
        self._H, self._CZ, self._UZ = H, CZ, UZ
        self._CZtQ = CZ.T @ self.Q  # per call only a (k, p) product, not a (p, p) one
        box = np.isfinite(self._u_lo) | np.isfinite(self._u_hi)
        self._box_rows = np.flatnonzero(box)
        self._qp = DenseQP(H, UZ[self._box_rows] if self._box_rows.size else None)
        self._warm = []
        self._UZ_pinv = None
        # a physical input (m,) that replaces the target's own (see at_input); None: off
        self.input_override = None

    def __call__(self, reference, d_hat=None, u_prev=None, z_hat=None) -> SteadyTarget:
        """Target for a physical ``reference`` (p,) [m].

        Parameters
        ----------
        reference : (p,) physical output reference [m].
        d_hat : (n_d,) disturbance estimate (scaled), default zeros.
        u_prev : (m,) physical input in use, optional (default: the input-scaler centre).
        z_hat : (N,) current state estimate (scaled); needed when the model has invariant
            coordinates (their values are taken from it).
        """
        if self.input_override is not None:
            return self.at_input(self.input_override, reference, d_hat, z_hat)
        p, m = self.n_outputs, self.n_inputs
        r = self.model.y_scaler.transform(as_array(reference, "reference", shape=(p,)))
        d, xp = self._particular(d_hat, z_hat)
        up = (
            np.zeros(m)
            if u_prev is None
            else self.model.u_scaler.transform(as_array(u_prev, "u_prev", shape=(m,)))
        )
        y_off = self._Cx @ xp + self.C_d @ d - r
        f = 2.0 * (self._CZtQ @ y_off + self.epsilon * self._UZ.T @ (self._Su @ xp - up))
        if self._box_rows.size:
            base = (self._Su @ xp)[self._box_rows]
            sol = self._qp.solve(
                f,
                self._u_lo[self._box_rows] - base,
                self._u_hi[self._box_rows] - base,
                warm_start=self._warm,
            )
            theta, status = sol.x, sol.status
            self._warm = sol.active if sol.solved else []
        else:
            theta, status = self._qp.unconstrained(f), "solved"
        return self._result(xp + self._Z @ theta, d, r, status)

    def _particular(self, d_hat, z_hat):
        """The scaled disturbance d (n_d,) and a particular solution x_p of the equalities."""
        n_d = self.B_d.shape[1]
        d = np.zeros(n_d) if d_hat is None else as_array(d_hat, "d_hat", shape=(n_d,))
        if self.fixed.size:
            if z_hat is None:
                raise ValueError(
                    f"z_hat: the model has invariant coordinates {self.fixed.tolist()} "
                    "whose target values come from the state estimate; pass z_hat"
                )
            pinned = as_array(z_hat, "z_hat", shape=(self.n_state,))[self.fixed]
        else:
            pinned = np.zeros(0)
        e = np.concatenate([self.B_d @ d, pinned])
        xp = self._E_pinv @ e
        if np.linalg.norm(self._E @ xp - e) > 1e-8 * max(1.0, np.linalg.norm(e)):
            raise ValueError(
                "d_hat: no steady state is consistent with this disturbance estimate "
                "(B_d d̂ outside the range of [I − A, −B])"
            )
        return d, xp

    def _result(self, x, d, r, status) -> SteadyTarget:
        zs, us_scaled = x[: self.n_state], x[self.n_state :]
        y = self.model.y_scaler.inverse_transform(self._Cx @ x + self.C_d @ d)
        r_phys = self.model.y_scaler.inverse_transform(r)
        err = np.abs(y - r_phys)[self._tracked]
        residual = float(err.max()) if err.size else 0.0
        return SteadyTarget(
            z=zs,
            u=self.model.u_scaler.inverse_transform(us_scaled),
            u_scaled=us_scaled,
            y=y,
            reachable=bool(status == "solved" and residual <= self.tol),
            residual_m=residual,
            status=status,
        )

    def at_input(self, u, reference, d_hat=None, z_hat=None) -> SteadyTarget:
        """The model's steady state at a given physical input ``u`` (m,) under ``d_hat``, as a
        target for ``reference`` (p,) [m] (its residual and ``reachable`` measure the model's
        predicted steady output against it).

        Used when the target input comes from elsewhere than the model's own steady-state
        map (e.g. :class:`softkoop.steady_gain_learning.SteadyGainLearner`). Directions of the
        steady states that the input does not fix take their minimum-norm value.
        """
        p, m = self.n_outputs, self.n_inputs
        r = self.model.y_scaler.transform(as_array(reference, "reference", shape=(p,)))
        u = as_array(u, "u", shape=(m,))
        us = self.model.u_scaler.transform(u)
        outside = (us < self._u_lo - 1e-9) | (us > self._u_hi + 1e-9)
        if outside.any():
            i = np.flatnonzero(outside)
            raise ValueError(
                f"u: the target input must lie inside the input bounds; u[{i.tolist()}] = "
                f"{u[i].tolist()} outside [u_min, u_max] = "
                f"{list(zip(self.u_min[i].tolist(), self.u_max[i].tolist()))}"
            )
        d, xp = self._particular(d_hat, z_hat)
        if self._UZ_pinv is None:
            self._UZ_pinv = np.linalg.pinv(self._UZ)
        x = xp + self._Z @ (self._UZ_pinv @ (us - self._Su @ xp))
        return self._result(x, d, r, "solved")
