"""State and disturbance estimation on a lifted linear model: the Kalman filter of offset-free MPC.

The model ``z⁺ = A z + B u, y = C z`` (a :class:`~softkoop.linear_model.LinearModel`, scaled
coordinates) is augmented with constant disturbance states d (Pannocchia & Rawlings 2003, eq. 3;
Maeder, Borrelli & Morari 2009, eq. 6)::

    z⁺ = A z + B u + B_d d,    d⁺ = d,    y = C z + C_d d

* ``disturbance="input"``:  B_d = B, C_d = 0 (a bias on every input, n_d = m);
* ``disturbance="output"``: B_d = 0, C_d = I (a bias on every output, n_d = p);
* ``(B_d, C_d)``: any other choice; ``None``: no disturbance states (a plain Kalman filter).

The augmented pair must be detectable, which for the constant disturbance modes is the rank
condition ``rank [I − A, −B_d; C, C_d] = N + n_d`` (Pannocchia & Rawlings 2003, Lemma 1): an
undetectable pair raises ValueError. Offset-free tracking of every output needs n_d = p
(ibid., Corollary 1); with n_d < p a :class:`OffsetFreeWarning` says which outputs may keep an
offset.

Noise covariances (scaled coordinates): process noise W (N, N) on z, measurement noise V (p, p)
and the disturbance random walk W_d (n_d, n_d). :func:`noise_from_residuals` estimates W and V
from the one-step residuals of the lifted model on identification data; every one can be
overridden.

The filter runs in *filter form* (measurement update with the current sample): at each call
``update(y_k, u_{k-1})`` predicts ``x⁻ = A_a x̂_{k−1} + B_a u_{k−1}`` and corrects
``x̂ = x⁻ + L (y_k − C_a x⁻)``. The steady-state gain comes from the dual discrete algebraic
Riccati equation ``P = A_a P A_aᵀ − A_a P C_aᵀ (C_a P C_aᵀ + V)⁻¹ C_a P A_aᵀ + W_a``, solved by
the project's own :func:`softkoop.lqr` on ``(A_aᵀ, C_aᵀ)``; ``L = P C_aᵀ (C_a P C_aᵀ + V)⁻¹``.
The time-varying filter propagates P every sample (Joseph form) and accepts per-step model
matrices (a model linearised along a trajectory). When V changes during a run (an online noise
estimate), the steady-state filter reaches its new gain through the Riccati recursion, one
covariance step per sample from the old P, instead of re-solving the DARE on the control path;
the recursion is deterministic and converges to the same gain (docs/estimation.md).

Invariant coordinates of the model (``A[i] = e_iᵀ``, zero rows in B and B_d: the constant
feature of an EDMD lift) are not estimated: their value comes from the lift and they enter the
filter as known affine terms. As states they would make the output-bias model undetectable
(a change of the "constant" is indistinguishable from an output bias). ``A_a``, ``C_a``, ``P``
and the gain refer to the estimated part ``[z[free]; d]``. See docs/estimation.md.
"""

from __future__ import annotations

import warnings

import numpy as np

from softkoop._validation import as_array, positive_float

__all__ = [
    "EstimatorDiverged",
    "OffsetFreeWarning",
    "disturbance_model",
    "augmented_detectable",
    "noise_from_residuals",
    "KalmanFilter",
]

# The keys of KalmanFilter's step_detection dict: InnovationStepDetector's options and the
# filter's own inflation of the reset variance.
_STEP_DETECTION_KEYS = ("window", "baseline", "threshold", "hold", "channels", "inflation")


class EstimatorDiverged(FloatingPointError):
    """The estimate or its covariance became non-finite (the message names the step)."""


class OffsetFreeWarning(UserWarning):
    """The disturbance model cannot remove an offset in every output (n_d < p)."""


def _psd(a, n: int, name: str, *, definite: bool) -> np.ndarray:
    """Scalar → a·I, (n,) → diag, (n, n) → checked symmetric PSD (PD if ``definite``)."""
    from softkoop.control import _weight

    return _weight(a, n, name, definite=definite)


def disturbance_model(model, disturbance) -> tuple[np.ndarray, np.ndarray]:
    """``(B_d, C_d)`` for ``disturbance`` in {"input", "output", None} or a ``(B_d, C_d)`` pair.

    Shapes: B_d (N, n_d), C_d (p, n_d), scaled coordinates.
    """
    A, B, C = np.asarray(model.A), np.asarray(model.B), np.asarray(model.C)
    N, m, p = A.shape[0], B.shape[1], C.shape[0]
    if disturbance is None:
        return np.zeros((N, 0)), np.zeros((p, 0))
    if isinstance(disturbance, str):
        if disturbance == "input":
            return B.copy(), np.zeros((p, m))
        if disturbance == "output":
            return np.zeros((N, p)), np.eye(p)
        raise ValueError(
            f"disturbance: expected 'input', 'output', None or a (B_d, C_d) pair, "
            f"got {disturbance!r}"
        )
    try:
        Bd, Cd = disturbance
    except (TypeError, ValueError):
        raise TypeError(
            "disturbance: expected 'input', 'output', None or a (B_d, C_d) pair"
        ) from None
    Bd = as_array(Bd, "disturbance B_d", ndim=2, shape=(N, None))
    Cd = as_array(Cd, "disturbance C_d", ndim=2, shape=(p, Bd.shape[1]))
    return Bd, Cd


def augmented_detectable(A, C, Bd, Cd, *, tol: float = 1e-9) -> tuple[bool, str]:
    """Detectability of the disturbance-augmented pair; returns ``(ok, reason)``.

    Checks (i) that (C, A) is detectable (PBH on |λ| ≥ 1, via :func:`softkoop.is_stabilizable`
    on the dual) and (ii) the rank condition ``rank [I − A, −B_d; C, C_d] = N + n_d`` for the
    integrating disturbance modes (Pannocchia & Rawlings 2003, Lemma 1).
    """
    from softkoop.control import is_stabilizable

    A, C = np.asarray(A, float), np.asarray(C, float)
    N, n_d = A.shape[0], Bd.shape[1]
    if not is_stabilizable(A.T, C.T, tol=tol):
        return (
            False,
            "(C, A) is not detectable: an unstable or marginal mode of A is invisible in y",
        )
    if n_d == 0:
        return True, ""
    M = np.block([[np.eye(N) - A, -Bd], [C, Cd]])
    if n_d > C.shape[0]:
        return (
            False,
            f"n_d = {n_d} disturbances but only p = {C.shape[0]} outputs (n_d must be ≤ p)",
        )
    sv = np.linalg.svd(M, compute_uv=False)
    rank = int(np.sum(sv > tol * max(1.0, sv[0]) * max(M.shape)))
    if rank < N + n_d:
        return False, (
            f"rank [I − A, −B_d; C, C_d] = {rank} < N + n_d = {N + n_d}: "
            "a disturbance is indistinguishable from a steady state of the model"
        )
    return True, ""


def _trajectories(X) -> list:
    """One trajectory (a 2-D array) or a list of them, of any lengths, as a list."""
    if isinstance(X, np.ndarray):
        return [X] if X.ndim == 2 else list(X)
    X = list(X)
    return [np.asarray(X)] if X and np.ndim(X[0]) == 1 else X


def noise_from_residuals(model, Y, U, *, floor: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Process and measurement noise covariances ``(W, V)`` from one-step residuals.

    ``W = cov(z_{k+1} − A z_k − B u_k)`` (a bilinear model: minus ``Σ_j u_{k,j} H_j z_k`` as
    well) and ``V = cov(y_k − C z_k)`` over the lifted
    trajectories of the *physical* data (Y, U): lists of (T, p) / (T, m) arrays or single
    arrays, as for ``EDMD.fit``. ``floor`` (scaled units²) is added on the diagonals so that
    both are usable in a Riccati equation (V must be positive definite: for an EDMD model
    whose state contains y, y − C z is exactly zero).

    Returns
    -------
    W : (N, N), V : (p, p) symmetric positive (semi)definite, scaled coordinates.
    """
    floor = positive_float(floor, "floor")
    Ys, Us = _trajectories(Y), _trajectories(U)
    if len(Ys) != len(Us):
        raise ValueError(f"Y/U: {len(Ys)} output trajectories but {len(Us)} input trajectories")
    A, B, C = np.asarray(model.A), np.asarray(model.B), np.asarray(model.C)
    d = int(model.n_delays)
    ew, ev = [], []
    for i, (y, u) in enumerate(zip(Ys, Us)):
        y = as_array(y, f"Y[{i}]", ndim=2, shape=(None, model.n_outputs))
        u = as_array(u, f"U[{i}]", ndim=2, shape=(y.shape[0], model.n_inputs))
        Z = model.lift_trajectory(y, u)  # z_k for k = d .. T-1
        us = model.u_scaler.transform(u[d:])
        pred = Z[:-1] @ A.T + us[:-1] @ B.T
        H = getattr(model, "H", None)
        if H is not None:  # a bilinear model (softkoop.bilinear): its own one-step prediction
            pred += np.einsum("tj,jab,tb->ta", us[:-1], H, Z[:-1])
        ew.append(Z[1:] - pred)
        ev.append(model.y_scaler.transform(y[d:]) - Z @ C.T)
    Ew, Ev = np.concatenate(ew), np.concatenate(ev)
    if Ew.shape[0] < 2:
        raise ValueError("Y/U: need at least two one-step residuals to estimate covariances")
    W = np.atleast_2d(np.cov(Ew, rowvar=False)) + floor * np.eye(A.shape[0])
    V = np.atleast_2d(np.cov(Ev, rowvar=False)) + floor * np.eye(C.shape[0])
    return 0.5 * (W + W.T), 0.5 * (V + V.T)


class KalmanFilter:
    """Kalman filter on a lifted linear model, with optional constant disturbance states.

    Parameters
    ----------
    model : LinearModel
        ``A`` (N, N), ``B`` (N, m), ``C`` (p, N) in scaled coordinates, with ``y_scaler``,
        ``u_scaler`` (and ``lift_history`` for :meth:`reset_from_history`).
    disturbance : {"input", "output", None} or (B_d, C_d)
        The disturbance model (module docstring).
    W : float, (N,) or (N, N), optional
        Process noise covariance on z (scaled², PSD). Default: from ``residuals`` if given,
        else ``1e-6·I``.
    V : float, (p,) or (p, p), optional
        Measurement noise covariance (scaled², positive definite). Default: from ``residuals``
        if given, else ``1e-6·I``. :meth:`measurement_variance` converts a physical σ [m].
    W_d : float, (n_d,) or (n_d, n_d)
        Disturbance random-walk covariance per sample (scaled², PSD): larger tracks a changing
        bias faster and noisier.
    residuals : (Y, U), optional
        Physical identification data for :func:`noise_from_residuals`.
    time_varying : bool
        Propagate the covariance every sample instead of using the steady-state gain; needed
        for per-step model matrices in :meth:`update`.
    P0 : float or (n, n), optional
        Initial covariance of the time-varying filter (default: the steady-state P).
    step_detection : bool or dict, optional
        Detect steps in the innovations and reset the disturbance states' covariance when one
        is seen (:class:`softkoop.step_detection.InnovationStepDetector`; True, or a dict of
        its ``window``, ``baseline``, ``threshold``, ``hold``, ``channels`` (a (p,) boolean
        mask of the outputs the test watches, default all) and of ``inflation``, the factor
        on the reset variance, default 1; :meth:`reset_disturbance_covariance`). Needs
        disturbance states. Default off.

    Attributes
    ----------
    riccati_rtol : float
        Relative change of the gain per step below which the Riccati recursion after a change
        of V ends (:meth:`set_measurement_noise`), default 1e-10. The gain left is within
        about ``riccati_rtol / (1 − ρ)`` of the DARE's, ρ the recursion's contraction per
        step.
    recursion_steps : int
        Covariance steps of the latest recursion.
    innovation : (p,) ndarray or None
        The latest innovation ``y_k − ŷ_k⁻`` (scaled), None before the first update.
    step_detector : InnovationStepDetector or None
        The step test of ``step_detection``; its ``detections`` list the samples it fired at.
    """

    def __init__(
        self,
        model,
        *,
        disturbance="input",
        W=None,
        V=None,
        W_d=1e-4,
        residuals=None,
        time_varying: bool = False,
        P0=None,
        step_detection=None,
    ):
        from softkoop.target import invariant_coordinates, model_matrices

        A, B, C, N, m, p = model_matrices(model)
        self.model = model
        self.n_state, self.n_inputs, self.n_outputs = N, m, p
        Bd, Cd = disturbance_model(model, disturbance)
        self.B_d, self.C_d = Bd, Cd
        n_d = self.n_disturbances = Bd.shape[1]
        # Invariant coordinates (an EDMD lift's constant feature) are known from the lift and
        # never change: they are not estimated (as states they would be indistinguishable from
        # an output bias) and enter the filter as known affine terms.
        self.fixed = invariant_coordinates(A, B, Bd)
        self.free = np.setdiff1d(np.arange(N), self.fixed)
        f, c = self.free, self.fixed
        Af, Bf, Cf = A[np.ix_(f, f)], B[f], C[:, f]
        self._A_fc, self._C_c = A[np.ix_(f, c)], C[:, c]
        ok, why = augmented_detectable(Af, Cf, Bd[f], Cd)
        if not ok:
            raise ValueError(
                f"disturbance: the augmented model is not detectable: {why}; "
                "use fewer disturbance states (n_d ≤ p) or another B_d/C_d"
            )
        if 0 < n_d < p:
            warnings.warn(
                f"disturbance: n_d = {n_d} < p = {p} outputs: offset-free tracking is "
                f"guaranteed only in {n_d} output directions (use disturbance='output' "
                "for n_d = p)",
                OffsetFreeWarning,
                stacklevel=2,
            )
        if residuals is not None:
            try:
                Yr, Ur = residuals
            except (TypeError, ValueError):
                raise TypeError("residuals: expected a (Y, U) pair of physical data") from None
            W_res, V_res = noise_from_residuals(model, Yr, Ur)
        else:
            W_res, V_res = 1e-6 * np.eye(N), 1e-6 * np.eye(p)
        self.W = W_res if W is None else _psd(W, N, "W", definite=False)
        self.V = V_res if V is None else _psd(V, p, "V", definite=True)
        self.W_d = _psd(W_d, n_d, "W_d", definite=False) if n_d else np.zeros((0, 0))
        nf = f.size
        self.A_a = np.block([[Af, Bd[f]], [np.zeros((n_d, nf)), np.eye(n_d)]])
        self.B_a = np.vstack([Bf, np.zeros((n_d, m))])
        self.C_a = np.hstack([Cf, Cd])
        Wf = self.W[np.ix_(f, f)]
        self.W_a = np.block([[Wf, np.zeros((nf, n_d))], [np.zeros((n_d, nf)), self.W_d]])
        self.P, self.L = self._steady_gain()
        self._converging = False
        self.recursion_steps = 0
        self._riccati_rtol = 1e-10
        self.time_varying = bool(time_varying)
        n = nf + n_d
        self._P0 = self.P.copy() if P0 is None else _psd(P0, n, "P0", definite=False)
        self.x = None
        self.Pk = None
        self.k = 0
        self.innovation = None
        self.step_detector, self._inflation = None, 1.0
        if step_detection is not None and step_detection is not False:
            self._make_step_detector(step_detection)

    def _make_step_detector(self, options) -> None:
        """The innovation step test and the map of a steady innovation to the disturbance
        that explains it (:meth:`reset_disturbance_covariance`)."""
        from softkoop.step_detection import InnovationStepDetector

        if self.n_disturbances == 0:
            raise ValueError(
                "step_detection: resets the disturbance states' covariance, and this filter "
                "has none (disturbance=None); pass disturbance='output', 'input' or (B_d, C_d)"
            )
        if options is True:
            options = {}
        if not isinstance(options, dict):
            raise TypeError(f"step_detection: expected True or a dict of options, got {options!r}")
        unknown = sorted(set(options) - set(_STEP_DETECTION_KEYS))
        if unknown:
            raise TypeError(
                f"step_detection: unknown option(s) {unknown}; allowed: "
                + ", ".join(_STEP_DETECTION_KEYS)
            )
        options = dict(options)
        self._inflation = positive_float(options.pop("inflation", 1.0), "inflation")
        self.step_detector = InnovationStepDetector(self.n_outputs, **options)
        # The disturbance d that explains a constant innovation e at steady state: the d-part
        # of the least-squares solution of [I − A, −B_d; C, C_d] [z; d] = [0; e] (full column
        # rank: the detectability condition checked above).
        nf = self.free.size
        Af, Bdf = self.A_a[:nf, :nf], self.A_a[:nf, nf:]
        M = np.block([[np.eye(nf) - Af, -Bdf], [self.C_a[:, :nf], self.C_a[:, nf:]]])
        self._step_map = np.linalg.pinv(M)[nf:, nf:]  # (n_d, p)

    # -- gain ----------------------------------------------------------------------------
    def _steady_gain(self):
        """Predicted covariance P of the dual DARE and the filter gain ``P Cᵀ (C P Cᵀ + V)⁻¹``."""
        from softkoop.control import lqr

        # The dual LQR problem (Aᵀ, Cᵀ, W, V) has the same Riccati equation; detectability was
        # checked above, so the stabilisability test in lqr is skipped.
        _, P = lqr(self.A_a.T, self.C_a.T, self.W_a, self.V, check_stabilizable=False)
        P = 0.5 * (P + P.T)
        S = self.C_a @ P @ self.C_a.T + self.V
        L = np.linalg.solve(S, self.C_a @ P).T
        return P, L

    @property
    def riccati_rtol(self) -> float:
        """Stopping tolerance of the Riccati recursion after a change of V (class docstring)."""
        return self._riccati_rtol

    @riccati_rtol.setter
    def riccati_rtol(self, value: float) -> None:
        # a tolerance <= 0 would never be met: the recursion would run until the loop's end
        self._riccati_rtol = positive_float(value, "riccati_rtol")

    @property
    def gain(self) -> np.ndarray:
        """Filter gain L (n_free + n_d, p) in use (steady-state, or the latest time-varying)."""
        return self.L

    def error_eigenvalues(self) -> np.ndarray:
        """Eigenvalues (n_free + n_d,) of the estimate's error dynamics with the gain in use,
        ``(I − L C_a) A_a`` (filter form), largest modulus first: how fast a wrong estimate,
        e.g. a wrong split between the lifted state and d̂, is shed per sample. With an output
        disturbance on every output the slowest is never much faster than the model's own
        slowest mode (docs/estimation.md, "Restarting the estimate")."""
        n = self.A_a.shape[0]
        ev = np.linalg.eigvals((np.eye(n) - self.L @ self.C_a) @ self.A_a)
        return ev[np.argsort(-np.abs(ev), kind="stable")]

    def set_measurement_noise(self, V, *, resolve: str = "recursion") -> None:
        """Replace V (scaled², (p,) or (p, p), positive definite), e.g. from an online noise
        estimate.

        The time-varying filter uses it from the next step. The steady-state filter needs a
        new gain: ``resolve="recursion"`` (default) moves it there through the Riccati
        recursion, one covariance step per :meth:`update` (O(n³), no DARE on the control
        path), from the current P until P settles (:attr:`converging`); ``"dare"`` re-solves
        the dual DARE at once (O(n³) with a large constant: for offline use).
        """
        self.V = _psd(V, self.n_outputs, "V", definite=True)
        if resolve not in ("recursion", "dare"):
            raise ValueError(f"resolve: expected 'recursion' or 'dare', got {resolve!r}")
        if self.time_varying:
            return
        if resolve == "dare":
            self.P, self.L = self._steady_gain()
            self._converging = False
        else:
            self._converging = True
            self.recursion_steps = 0

    def set_model_matrices(self, model) -> None:
        """Replace A and B by ``model``'s between two updates (online adaptation), keeping
        the estimate, C, the disturbance model and the noise covariances.

        ``model`` must have the same shapes, C and invariant coordinates. The steady-state
        filter moves its gain to the new model by the Riccati recursion from the current P,
        one covariance step per :meth:`update` (as :meth:`set_measurement_noise`): no DARE on
        the control path. The time-varying filter uses the new matrices from the next step.
        """
        from softkoop.target import invariant_coordinates, model_matrices

        A, B, C, N, m, p = model_matrices(model)
        if (N, m, p) != (self.n_state, self.n_inputs, self.n_outputs):
            raise ValueError(
                f"model: expected N, m, p = {self.n_state}, {self.n_inputs}, {self.n_outputs}; "
                f"got {N}, {m}, {p}"
            )
        f, c = self.free, self.fixed
        if not np.array_equal(invariant_coordinates(A, B, self.B_d), c) or not np.array_equal(
            C[:, f], self.C_a[:, : f.size]
        ):
            raise ValueError(
                "model: its C or its invariant coordinates differ from the filter's; "
                "build a new KalmanFilter for it"
            )
        nf = f.size
        self.model = model
        self.A_a = self.A_a.copy()
        self.A_a[:nf, :nf] = A[np.ix_(f, f)]
        self.B_a = np.vstack([B[f], np.zeros((self.n_disturbances, m))])
        self._A_fc = A[np.ix_(f, c)]
        if self.x is not None:
            self._a_c = self._A_fc @ self._z_fixed
        if not self.time_varying:
            self._converging = True
            self.recursion_steps = 0

    @property
    def converging(self) -> bool:
        """True while the steady-state filter is moving its gain to a new V by the Riccati
        recursion (:meth:`set_measurement_noise`)."""
        return self._converging

    def _riccati_step(self, Aa, Ca) -> np.ndarray:
        """One step of the predicted-covariance recursion from ``self.P``; returns the gain of
        this step. ``P⁺ = A (P − L C P) Aᵀ + W`` with ``L = P Cᵀ (C P Cᵀ + V)⁻¹`` converges to
        the stabilising DARE solution (the pair is detectable); the recursion ends when the
        gain changes by less than ``riccati_rtol`` (relative, Frobenius) in one step, and that
        gain is kept."""
        P = self.P
        S = Ca @ P @ Ca.T + self.V
        L = np.linalg.solve(S, Ca @ P).T
        P_new = Aa @ (P - L @ (Ca @ P)) @ Aa.T + self.W_a
        P_new = 0.5 * (P_new + P_new.T)
        self.recursion_steps += 1
        if self.recursion_steps > 1 and np.linalg.norm(L - self.L) <= self.riccati_rtol * (
            np.linalg.norm(L)
        ):
            self._converging = False
        self.L = L
        self.P = P_new
        return L

    def measurement_variance(self, sigma) -> np.ndarray:
        """Scaled measurement covariance (p, p) for a physical noise σ [m] (scalar or (p,))."""
        s = np.broadcast_to(np.asarray(sigma, dtype=float), (self.n_outputs,))
        return np.diag((s / self.model.y_scaler.half_range) ** 2)

    # -- state ---------------------------------------------------------------------------
    def reset(self, z0, d0=None, P0=None) -> None:
        """Start from lifted state ``z0`` (N,) (scaled) and disturbance ``d0`` (n_d,), default 0.

        The invariant coordinates (``fixed``) keep their values in ``z0`` for the whole run.
        P0 is the covariance of the estimated part (free states and disturbances).
        """
        z = as_array(z0, "z0", shape=(self.n_state,))
        d = (
            np.zeros(self.n_disturbances)
            if d0 is None
            else as_array(d0, "d0", shape=(self.n_disturbances,))
        )
        self._z_fixed = z[self.fixed].copy()
        self._a_c = self._A_fc @ self._z_fixed
        self._y_c = self._C_c @ self._z_fixed
        self.x = np.concatenate([z[self.free], d])
        n = self.x.shape[0]
        self.Pk = self._P0.copy() if P0 is None else _psd(P0, n, "P0", definite=False)
        self.k = 0
        self.innovation = None
        if self.step_detector is not None:
            self.step_detector.reset()

    def reset_from_history(self, y_history, u_history, d0=None) -> None:
        """Start from the lift of physical histories (see ``LinearModel.lift_history``)."""
        self.reset(self.model.lift_history(y_history, u_history), d0)

    @property
    def z_hat(self) -> np.ndarray:
        """Current lifted-state estimate (N,), scaled."""
        self._check_started()
        return self._full_z()

    @property
    def d_hat(self) -> np.ndarray:
        """Current disturbance estimate (n_d,), scaled."""
        self._check_started()
        return self.x[self.free.size :].copy()

    def _full_z(self) -> np.ndarray:
        z = np.empty(self.n_state)
        z[self.free] = self.x[: self.free.size]
        z[self.fixed] = self._z_fixed
        return z

    def _check_started(self):
        if self.x is None:
            raise RuntimeError(
                "KalmanFilter: no estimate yet; call reset(z0) or reset_from_history first"
            )

    # -- update --------------------------------------------------------------------------
    def update(self, y, u, *, A=None, B=None, C=None, c=None):
        """One predict–correct step: ``y`` (p,) measured at k, ``u`` (m,) applied over [k−1, k).

        Both physical. Returns ``(z_hat, d_hat)`` (scaled). The keyword matrices replace the
        model's A (N, N), B (N, m), C (p, N) for this step and ``c`` (N,) adds an affine term
        to the prediction (a model linearised along a trajectory); they need
        ``time_varying=True``.

        Raises
        ------
        EstimatorDiverged
            The estimate or covariance is no longer finite (names the step).
        """
        self._check_started()
        yv = as_array(y, "y", shape=(self.n_outputs,))
        uv = as_array(u, "u", shape=(self.n_inputs,))
        ys = self.model.y_scaler.transform(yv)
        us = self.model.u_scaler.transform(uv)
        Aa, Ba, Ca = self.A_a, self.B_a, self.C_a
        a_c, y_c = self._a_c, self._y_c
        if any(v is not None for v in (A, B, C, c)):
            if not self.time_varying:
                raise ValueError(
                    "A/B/C/c: per-step model matrices need KalmanFilter(time_varying=True)"
                )
            Aa, Ba, Ca, a_c, y_c = self._step_matrices(A, B, C)
        nf = self.free.size
        try:
            with np.errstate(all="ignore"):  # non-finite results are detected below, by step
                x = self._predict_correct(Aa, Ba, Ca, a_c, y_c, c, ys, us, nf)
        except np.linalg.LinAlgError as exc:  # a singular innovation covariance
            raise EstimatorDiverged(
                f"KalmanFilter: covariance update failed at step {self.k} ({exc})"
            ) from None
        finite_P = self.Pk is None or np.all(np.isfinite(self.Pk))
        if self._converging or self.recursion_steps:  # the recursion's covariance as well
            finite_P = finite_P and np.all(np.isfinite(self.P))
        if not (np.all(np.isfinite(x)) and finite_P):
            raise EstimatorDiverged(
                f"KalmanFilter: estimate became non-finite at step {self.k} "
                "(check the measurements, the inputs and the model's stability)"
            )
        self.x = x
        self.k += 1
        return self._full_z(), x[nf:].copy()

    def _predict_correct(self, Aa, Ba, Ca, a_c, y_c, c, ys, us, nf):
        x_pred = Aa @ self.x + Ba @ us
        x_pred[:nf] += a_c
        if c is not None:
            x_pred[:nf] += as_array(c, "c", shape=(self.n_state,))[self.free]
        e = ys - y_c - Ca @ x_pred
        self.innovation = e
        step = self.step_detector is not None and self.step_detector.update(e)
        if step and not self.time_varying:
            self.reset_disturbance_covariance(self._step_variance())
        if self.time_varying:
            P_pred = Aa @ self.Pk @ Aa.T + self.W_a
            if step:
                P_pred = P_pred + self._dd_block(self._step_variance())
            S = Ca @ P_pred @ Ca.T + self.V
            L = np.linalg.solve(S, Ca @ P_pred).T
            IKC = np.eye(L.shape[0]) - L @ Ca
            self.Pk = IKC @ P_pred @ IKC.T + L @ self.V @ L.T  # Joseph form keeps P PSD
            self.L = L
        elif self._converging:
            L = self._riccati_step(Aa, Ca)
        else:
            L = self.L
        return x_pred + L @ e

    def _step_variance(self) -> np.ndarray:
        """(n_d,) reset variance after a detected step: ``inflation`` times the square of the
        disturbance that explains the detector's window mean innovation at steady state."""
        return self._inflation * (self._step_map @ self.step_detector.last_mean) ** 2

    def _dd_block(self, variance) -> np.ndarray:
        n_d, nf = self.n_disturbances, self.free.size
        v = as_array(variance, "variance", shape=(n_d,), finite=True)
        if np.any(v < 0):
            raise ValueError("variance: expected variances >= 0 (scaled²)")
        D = np.zeros((nf + n_d, nf + n_d))
        D[nf:, nf:] = np.diag(v)
        return D

    def reset_disturbance_covariance(self, variance) -> None:
        """Add ``variance`` (n_d,) (scaled², ≥ 0) to the disturbance states' covariance
        (covariance resetting, :mod:`softkoop.step_detection`): the next updates weigh the
        innovations into the disturbance estimate with a large gain, a least-squares fit of a
        new offset.

        The steady-state filter adds it to its predicted covariance P and returns to the
        steady-state gain by the Riccati recursion, one covariance step per :meth:`update`
        (:attr:`converging`; no DARE on the control path); the time-varying filter adds it to
        its covariance.
        """
        D = self._dd_block(variance)
        if self.time_varying:
            self._check_started()
            self.Pk = self.Pk + D
            return
        self.P = self.P + D
        self._converging = True
        self.recursion_steps = 0

    def _step_matrices(self, A, B, C):
        N, m, p = self.n_state, self.n_inputs, self.n_outputs
        f, c, nf = self.free, self.fixed, self.free.size
        Aa, Ba, Ca = self.A_a.copy(), self.B_a.copy(), self.C_a.copy()
        a_c, y_c = self._a_c, self._y_c
        if A is not None:
            Af = as_array(A, "A", shape=(N, N))
            Aa[:nf, :nf] = Af[np.ix_(f, f)]
            a_c = Af[np.ix_(f, c)] @ self._z_fixed
        if B is not None:
            Ba[:nf] = as_array(B, "B", shape=(N, m))[f]
        if C is not None:
            Cf = as_array(C, "C", shape=(p, N))
            Ca[:, :nf] = Cf[:, f]
            y_c = Cf[:, c] @ self._z_fixed
        return Aa, Ba, Ca, a_c, y_c
