"""EDMD with control and delays, batch (:class:`EDMD`) and online (:class:`OnlineEDMD`).

Formulation: docs/theory/koopman.md §1–§4, thesis ch. 2 (eq. 2.11-2.14). Outputs and
inputs are scaled to [-1, 1]; the delay state is ``zeta_k = [y_k..y_{k-d}, u_{k-1}..u_{k-d}]``
(Bruder ordering) and the dictionary ``psi = [zeta; monomials of degree 2..P; RBFs; 1]``. The
regression ``min ||psi_{k+1} - A psi_k - B u_k||^2 + alpha ||[A B]||^2`` is accumulated in C++
trajectory by trajectory (memory independent of the number of samples) and solved by Cholesky
on the normal equations, or by a rank-revealing SuiteSparseQR path. The result is a
:class:`~softkoop.linear_model.LinearModel` whose ``lift`` rebuilds ``psi`` from measured
output/input histories, so MPC code uses it directly.

>>> import numpy as np, softkoop
>>> rng = np.random.default_rng(0)
>>> U = rng.uniform(-1, 1, (200, 1)); Y = np.zeros((200, 1))
>>> for k in range(199): Y[k + 1] = 0.9 * Y[k] + 0.1 * U[k]
>>> est = softkoop.EDMD(delays=0).fit([Y], [U])
>>> bool(est.score([Y], [U]) < 1e-10)
True
"""

from __future__ import annotations

import inspect
import warnings

import numpy as np

from softkoop._validation import as_array, positive_float
from softkoop.linear_model import AffineScaler, DictionaryLift, LinearModel
from softkoop.trajectory_layout import simulation_inputs

__all__ = ["EDMD", "OnlineEDMD", "prediction_error", "ConditioningWarning"]


class ConditioningWarning(UserWarning):
    """The regression is rank deficient / ill-conditioned or a channel is constant."""


def prediction_error(Y_pred, Y_ref, length: float = 1.0) -> np.ndarray:
    """Thesis eq. 2.14: ``(1/L) sqrt(mean_j (y_j(t) - y_ref_j(t))^2)`` for every time t.

    Parameters
    ----------
    Y_pred, Y_ref : (T, p) arrays in physical units (metres for the arm)
    length : float
        Normalising length L (1 m for the thesis arm).

    Returns
    -------
    (T,) error per time step; its mean over time is the figure the thesis reports.
    """
    a = as_array(Y_pred, "Y_pred", ndim=2)
    b = as_array(Y_ref, "Y_ref", shape=a.shape)
    L = positive_float(length, "length")
    return np.sqrt(np.mean((a - b) ** 2, axis=1)) / L


def _trajectory_list(X, name: str, width: int | None = None) -> list[np.ndarray]:
    """A list of C-contiguous float64 (T_i, w) arrays; a single 2-D array is one trajectory."""
    if isinstance(X, np.ndarray):
        if X.ndim == 3:
            items = list(X)
        elif X.ndim == 2:
            items = [X]
        else:
            raise ValueError(
                f"{name}: expected one (T, n) array, a (n_traj, T, n) array or a list "
                f"of (T_i, n) arrays, got shape {X.shape}"
            )
    elif isinstance(X, (list, tuple)):
        items = list(X)
    else:
        raise TypeError(
            f"{name}: expected a list of (T_i, n) arrays or one 2-D array, got {type(X).__name__}"
        )
    if not items:
        raise ValueError(f"{name}: at least one trajectory is needed")
    out = []
    for i, x in enumerate(items):
        a = as_array(x, f"{name}[{i}]", ndim=2)
        if width is not None and a.shape[1] != width:
            raise ValueError(f"{name}[{i}]: expected {width} columns, got shape {a.shape}")
        if width is None:
            width = a.shape[1]
        out.append(a)
    return out


def _check_pairs(Ys, Us, delays: int) -> list:
    """Validate trajectory pairs; returns the input list aligned with the outputs.

    U[i] may have T_i - 1 rows or T_i rows (the rule of :mod:`softkoop.trajectory_layout`,
    docs/trajectory_data.md). Internally U[i][k] sits at the instant of Y[i][k]: the inputs in
    the simulation layout get a last row that repeats the one before, which no snapshot pair
    uses and which leaves the input scaling unchanged.
    """
    if len(Ys) != len(Us):
        raise ValueError(
            f"Y, U: expected the same number of trajectories, got {len(Ys)} and {len(Us)}"
        )
    aligned = []
    for i, (y, u) in enumerate(zip(Ys, Us)):
        u = simulation_inputs(y, u, f"Y[{i}]", f"U[{i}]")
        if y.shape[0] < delays + 2:
            raise ValueError(
                f"Y[{i}]: has {y.shape[0]} samples; with delays={delays} at least "
                f"{delays + 2} are needed to form one snapshot pair"
            )
        aligned.append(np.ascontiguousarray(np.concatenate([u, u[-1:]])))
    return aligned


class _EDMDBase:
    """Parameters, scaling, dictionary construction and evaluation shared by both estimators."""

    def get_params(self, deep: bool = True) -> dict:
        """Constructor parameters (scikit-learn protocol)."""
        names = [p for p in inspect.signature(type(self).__init__).parameters if p != "self"]
        return {n: getattr(self, n) for n in names}

    def set_params(self, **params):
        """Set constructor parameters (scikit-learn protocol); refit afterwards."""
        valid = self.get_params()
        for k, v in params.items():
            if k not in valid:
                raise ValueError(f"set_params: unknown parameter {k!r}; valid: {sorted(valid)}")
            setattr(self, k, v)
        self._validate_params()
        return self

    def _validate_params(self) -> None:
        for name in ("delays", "degree"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)):
                raise TypeError(f"{name}: expected an integer, got {type(v).__name__}")
        if self.delays < 0:
            raise ValueError(f"delays: must be >= 0, got {self.delays}")
        if self.degree < 1:
            raise ValueError(f"degree: must be >= 1, got {self.degree}")
        if self.rbf not in (None, "thin_plate", "gaussian"):
            raise ValueError(f"rbf: expected None, 'thin_plate' or 'gaussian', got {self.rbf!r}")
        if self.rbf is not None:
            if (
                isinstance(self.n_rbf, bool)
                or not isinstance(self.n_rbf, (int, np.integer))
                or self.n_rbf < 1
            ):
                raise ValueError(f"n_rbf: expected a positive integer, got {self.n_rbf!r}")
            positive_float(self.rbf_shape, "rbf_shape")
        positive_float(self.alpha, "alpha", allow_zero=True)
        if not isinstance(self.structured, (bool, np.bool_)):
            raise TypeError(f"structured: expected a bool, got {type(self.structured).__name__}")

    def _prepare(self, Y, U):
        """Validate, fit scalers, build the dictionary; returns scaled trajectory lists."""
        self._validate_params()
        Ys = _trajectory_list(Y, "Y")
        Us = _trajectory_list(U, "U")
        Us = _check_pairs(Ys, Us, self.delays)
        p, m = Ys[0].shape[1], Us[0].shape[1]
        for i, u in enumerate(Us):
            if u.shape[1] != m:
                raise ValueError(f"U[{i}]: expected {m} columns like U[0], got shape {u.shape}")
        for i, y in enumerate(Ys):
            if y.shape[1] != p:
                raise ValueError(f"Y[{i}]: expected {p} columns like Y[0], got shape {y.shape}")
        y_scaler = AffineScaler.fit(np.concatenate(Ys), "Y")
        u_scaler = AffineScaler.fit(np.concatenate(Us), "U") if m else AffineScaler.identity(0)
        for label, sc in (("output", y_scaler), ("input", u_scaler)):
            if sc.constant.any():
                idx = np.flatnonzero(sc.constant).tolist()
                warnings.warn(
                    f"constant {label} channel(s) {idx}: kept with scale 1 (they carry "
                    "no information; expect a rank-deficient regression)",
                    ConditioningWarning,
                    stacklevel=3,
                )
        self.y_scaler_, self.u_scaler_ = y_scaler, u_scaler
        Ysc = [np.ascontiguousarray(y_scaler.transform(y)) for y in Ys]
        Usc = [np.ascontiguousarray(u_scaler.transform(u)) for u in Us]
        self.lift_ = self._make_lift(p, m, Ysc, Usc)
        self.dictionary_ = self.lift_.dictionary
        self.n_features_ = int(self.dictionary_.n_features)
        self.n_outputs_, self.n_inputs_ = p, m
        return Ysc, Usc

    def _make_lift(self, p, m, Ysc, Usc) -> DictionaryLift:
        centres = None
        if self.rbf is not None:
            # Seeded centres drawn from the training delay states (which live in [-1, 1]).
            base = DictionaryLift(p, m, self.delays, 1)
            n_zeta = int(base.dictionary.n_zeta)
            pool = np.concatenate(
                [base.lift_trajectory(y, u)[:, :n_zeta] for y, u in zip(Ysc, Usc)]
            )
            rng = np.random.default_rng(self.seed)
            pick = rng.choice(pool.shape[0], size=self.n_rbf, replace=pool.shape[0] < self.n_rbf)
            centres = pool[pick]
        return DictionaryLift(
            p, m, self.delays, self.degree, self.rbf or "none", centres, float(self.rbf_shape)
        )

    def _scale_new(self, Y, U):
        self._check_fitted()
        Ys = _trajectory_list(Y, "Y", self.n_outputs_)
        Us = _trajectory_list(U, "U", self.n_inputs_)
        Us = _check_pairs(Ys, Us, self.delays)
        return Ys, Us

    def _check_fitted(self):
        if not hasattr(self, "lift_"):
            raise RuntimeError(f"{type(self).__name__} is not fitted yet; call fit(Y, U) first")

    def _model(self, A, B, C, info) -> LinearModel:
        return LinearModel(
            A,
            B,
            C,
            y_scaler=self.y_scaler_,
            u_scaler=self.u_scaler_,
            lift=self.lift_,
            n_delays=self.delays,
            info=info,
        )

    # -- evaluation ----------------------------------------------------------------------
    def predict(self, Y, U):
        """Open-loop multi-step prediction of each trajectory from its first d+1 samples.

        Parameters
        ----------
        Y : list of (T_i, p) physical outputs (only rows 0..d are used, as the history)
        U : list of (T_i - 1, m) or (T_i, m) physical inputs, U[i][k] applied at sample k
            (either layout, docs/trajectory_data.md)

        Returns
        -------
        list of (T_i, p) predicted outputs (a single array if a single 2-D Y was given); rows
        0..d are the given history, rows d+1.. the model's prediction.
        """
        single = isinstance(Y, np.ndarray) and Y.ndim == 2
        Ys, Us = self._scale_new(Y, U)
        model = self.model_
        d = self.delays
        out = []
        for y, u in zip(Ys, Us):
            pred = np.empty_like(y)
            pred[: d + 1] = y[: d + 1]
            z0 = model.lift_history(y[: d + 1], u[:d])
            Yh = model.y_scaler.inverse_transform(
                model.simulate(z0, model.u_scaler.transform(u[d:-1]))
            )
            pred[d + 1 :] = Yh[1:]
            out.append(pred)
        return out[0] if single else out

    def simulate(self, y_hist, u_hist, U) -> np.ndarray:
        """Physical rollout from a history: y_hist (d+1, p), u_hist (d, m), U (T, m) -> (T+1, p)."""
        self._check_fitted()
        return self.model_.predict(y_hist, u_hist, U)

    def score(self, Y, U, *, length: float = 1.0, per_trajectory: bool = False):
        """Eq. 2.14 prediction error, averaged over the predicted samples (lower is better).

        Returns the mean over trajectories, or an array of per-trajectory means with
        ``per_trajectory=True``. Note: unlike scikit-learn regressors this is an error, not R².
        """
        single = isinstance(Y, np.ndarray) and Y.ndim == 2
        Ys, Us = self._scale_new(Y, U)
        preds = self.predict(Ys, Us)
        d = self.delays
        errs = np.array(
            [prediction_error(p[d + 1 :], y[d + 1 :], length).mean() for p, y in zip(preds, Ys)]
        )
        if per_trajectory:
            return errs
        return float(errs.mean()) if not single else float(errs[0])

    @property
    def C_(self) -> np.ndarray:
        return self.model_.C


class EDMD(_EDMDBase):
    """Extended DMD with control and delays (scikit-learn style).

    Parameters
    ----------
    delays : int
        Number of delays d in the Bruder delay state.
    degree : int
        Monomials of total degree 2..degree of the delay state are added (1: linear only).
    rbf : {None, "thin_plate", "gaussian"}
        Optional radial basis functions on the delay state (``n_rbf`` seeded centres drawn
        from the training delay states, ``rbf_shape`` for the Gaussian).
    alpha : float
        Tikhonov weight: ``min ||Psi+ - [A B] V||^2 + alpha ||[A B]||^2`` (pykoop convention).
    structured : bool
        True: shift rows and the constant row exact, only the rows predicting y and the extra
        terms learned (Bruder). False: every row learned ("free" fit).
    solver : {"cholesky", "qr"}
        Normal equations by Cholesky (falls back to the QR path with a ConditioningWarning if
        the Gram matrix is singular or ill-conditioned) or rank-revealing SuiteSparseQR.
    C : {"select", "lstsq"}
        Output map by selection ``[I 0]`` or least squares (eq. 2.11).
    n_rbf, rbf_shape, seed : RBF options.

    Attributes
    ----------
    A_ (N, N), B_ (N, m), C_ (p, N) : identified matrices (scaled coordinates)
    model_ : LinearModel with scalers and the dictionary lift
    fit_info_ : dict (n_pairs, rank, rcond, solver_used, refined, learned_rows, warnings);
        ``refined``: the Cholesky solution of an ill-conditioned (rcond < 1e-7) Gram matrix
        was refined by passes over the data residual, to least-squares accuracy
    y_scaler_, u_scaler_, lift_, dictionary_, n_features_
    """

    def __init__(
        self,
        delays: int = 1,
        degree: int = 1,
        rbf: str | None = None,
        alpha: float = 0.0,
        structured: bool = True,
        solver: str = "cholesky",
        *,
        C: str = "select",
        n_rbf: int = 20,
        rbf_shape: float = 1.0,
        seed: int = 0,
    ):
        self.delays = delays
        self.degree = degree
        self.rbf = rbf
        self.alpha = alpha
        self.structured = structured
        self.solver = solver
        self.C = C
        self.n_rbf = n_rbf
        self.rbf_shape = rbf_shape
        self.seed = seed
        self._validate_params()

    def _validate_params(self) -> None:
        super()._validate_params()
        if self.solver not in ("cholesky", "qr"):
            raise ValueError(f"solver: expected 'cholesky' or 'qr', got {self.solver!r}")
        if self.C not in ("select", "lstsq"):
            raise ValueError(f"C: expected 'select' or 'lstsq', got {self.C!r}")

    def fit(self, Y, U) -> "EDMD":
        """Identify the model from trajectories.

        Parameters
        ----------
        Y : list of (T_i + 1, p) arrays (or one 2-D / a 3-D array) of physical outputs
        U : list of physical input arrays, each (T_i, m) (u_k acts between y_k and y_(k+1), the
            layout of a simulation) or (T_i + 1, m) (u_k at the instant of y_k, the last row
            unused and ignored); the lengths decide (docs/trajectory_data.md). Pairs never
            straddle two trajectories.
        """
        from softkoop import _core

        Ysc, Usc = self._prepare(Y, U)
        res = _core.koopman.fit_edmd(
            self.dictionary_,
            Ysc,
            Usc,
            float(self.alpha),
            bool(self.structured),
            self.solver,
            self.C,
            True,
            1e-12,
        )
        for w in res["warnings"]:
            warnings.warn(w, ConditioningWarning, stacklevel=2)
        self.fit_info_ = {
            k: res[k]
            for k in (
                "n_pairs",
                "n_regressors",
                "rank",
                "rcond",
                "solver_used",
                "refined",
                "learned_rows",
                "warnings",
            )
        }
        self.A_, self.B_ = res["A"], res["B"]
        info = {
            "identifier": "EDMD",
            **self.get_params(),
            **{k: v for k, v in self.fit_info_.items() if k != "learned_rows"},
        }
        self.model_ = self._model(res["A"], res["B"], res["C"], info)
        return self


class OnlineEDMD(_EDMDBase):
    """EDMD that keeps learning: recursive least squares on the learned rows.

    ``fit`` fixes the scalers and dictionary from an initial data set and initialises the
    estimate by the batch fit (or, with a ``window``, from the Tikhonov prior ``P0 = I/alpha``
    by streaming the data, so the window holds real samples); ``partial_fit`` streams more
    trajectories sample by sample (Sherman-Morrison, O((N+m)^2) per sample). With
    ``forgetting=1`` and no window the estimate equals the batch fit on all data seen.

    Parameters
    ----------
    delays, degree, rbf, alpha, structured, n_rbf, rbf_shape, seed : as in :class:`EDMD`
    forgetting : float in (0, 1]
        Exponential forgetting factor rho (weight rho^age on past samples).
    window : int, optional
        Sliding window length in snapshot pairs (requires forgetting=1 and alpha > 0).

    Attributes
    ----------
    A_, B_, C_, model_ : current estimate (``model_`` is rebuilt on access)
    n_updates_ : samples streamed since the (re)initialisation
    """

    def __init__(
        self,
        delays: int = 1,
        degree: int = 1,
        rbf: str | None = None,
        alpha: float = 0.0,
        structured: bool = True,
        forgetting: float = 1.0,
        window: int | None = None,
        *,
        n_rbf: int = 20,
        rbf_shape: float = 1.0,
        seed: int = 0,
    ):
        self.delays = delays
        self.degree = degree
        self.rbf = rbf
        self.alpha = alpha
        self.structured = structured
        self.forgetting = forgetting
        self.window = window
        self.n_rbf = n_rbf
        self.rbf_shape = rbf_shape
        self.seed = seed
        self._validate_params()

    def _validate_params(self) -> None:
        super()._validate_params()
        rho = positive_float(self.forgetting, "forgetting")
        if rho > 1.0:
            raise ValueError(f"forgetting: must be in (0, 1], got {self.forgetting}")
        if self.window is not None:
            if (
                isinstance(self.window, bool)
                or not isinstance(self.window, (int, np.integer))
                or self.window < 1
            ):
                raise ValueError(
                    f"window: expected a positive integer or None, got {self.window!r}"
                )
            if rho != 1.0:
                raise ValueError("window: a sliding window requires forgetting=1.0")
            if self.alpha <= 0:
                raise ValueError(
                    "window: a sliding window starts from the prior P0 = I/alpha; "
                    "set alpha > 0 (e.g. 1e-6)"
                )

    def fit(self, Y, U) -> "OnlineEDMD":
        """Fix scalers/dictionary on (Y, U) and initialise the estimate from them."""
        from softkoop import _core

        Ysc, Usc = self._prepare(Y, U)
        self._online = _core.koopman.OnlineEdmd(
            self.dictionary_,
            bool(self.structured),
            float(self.alpha),
            float(self.forgetting),
            int(self.window or 0),
        )
        if self.window:
            self._online.reset_prior()
            self._online.partial_fit(Ysc, Usc)
        else:
            try:
                self._online.fit(Ysc, Usc)
            except RuntimeError as exc:  # SolverError: singular initial Gram
                raise ValueError(str(exc)) from None
        return self

    def partial_fit(self, Y, U) -> "OnlineEDMD":
        """Stream every snapshot pair of these trajectories (physical units) through RLS."""
        Ys, Us = self._scale_new(Y, U)
        Ysc = [np.ascontiguousarray(self.y_scaler_.transform(y)) for y in Ys]
        Usc = [np.ascontiguousarray(self.u_scaler_.transform(u)) for u in Us]
        self._online.partial_fit(Ysc, Usc)
        return self

    @property
    def A_(self) -> np.ndarray:
        self._check_fitted()
        return self._online.A

    @property
    def B_(self) -> np.ndarray:
        self._check_fitted()
        return self._online.B

    @property
    def n_updates_(self) -> int:
        self._check_fitted()
        return int(self._online.n_updates)

    @property
    def model_(self) -> LinearModel:
        self._check_fitted()
        C = np.zeros((self.n_outputs_, self.n_features_))
        C[:, : self.n_outputs_] = np.eye(self.n_outputs_)
        info = {"identifier": "OnlineEDMD", **self.get_params(), "n_updates": self.n_updates_}
        return self._model(self._online.A, self._online.B, C, info)
