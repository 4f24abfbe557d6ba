"""Bilinear Koopman models and their identification (bilinear EDMD).

    ψ_{k+1} = A ψ_k + B u_k + Σ_j u_{k,j} H_j ψ_k,    y_k = C ψ_k

in scaled coordinates (Bruder, Fu & Vasudevan, "Advantages of bilinear Koopman realizations
for the modeling and control of systems with unknown dynamics", RA-L 6(3), 2021, eq. 5). The
bilinear term lets the input change the lifted dynamics, which a linear model cannot: a
shape whose foreshortening is even in u needs it. ψ is any dictionary with the EDMD layout
(:class:`~softkoop.linear_model.DictionaryLift`, delay state first, the constant last).

:class:`BilinearEDMD` fits [A B H_1 … H_m] by least squares of ψ_{k+1} on
[ψ_k; u_k; u_k ⊗ ψ_k] with Tikhonov regularisation, from the Gram matrix accumulated
trajectory by trajectory (Cholesky) or from the stacked regressors (rank-revealing SuiteSparseQR,
:func:`softkoop.linalg.lstsq`). With ``structured=True`` the delay-shift rows, the u_k row and
the constant row are set exactly and only the rows predicting y_{k+1} and the extra dictionary
terms are learned, as in :class:`~softkoop.edmd.EDMD`.

The linearisation along (ψ̄_k, ū_k) (:meth:`BilinearModel.linearize`) is
A_k = A + Σ_j ū_{k,j} H_j, B_k = B + [H_1 ψ̄_k … H_m ψ̄_k], c_k = -Σ_j ū_{k,j} H_j ψ̄_k.
"""

from __future__ import annotations

import io
import warnings

import numpy as np

from softkoop._validation import as_array
from softkoop.edmd import EDMD, ConditioningWarning
from softkoop.linear_model import LinearModel, _npz_target, model_arrays, read_model_arrays
from softkoop.model_protocol import Linearization, check_linearize_args

__all__ = ["BilinearModel", "BilinearEDMD"]


class BilinearModel:
    """z+ = A z + B u + Σ_j u_j H_j z, y = C z (scaled coordinates), with scalers and a lift.

    Parameters
    ----------
    A : (N, N), B : (N, m), H : (m, N, N), C : (p, N)
    y_scaler, u_scaler : AffineScaler, optional (identity if omitted)
    lift : callable ``lift(y_hist, u_hist) -> z`` on *scaled* histories, optional
        (kept as ``lifter``; see :class:`~softkoop.linear_model.LinearModel`).
    n_delays : int
    info : dict, optional

    Implements the model protocol (:mod:`softkoop.model_protocol`).
    """

    def __init__(
        self,
        A,
        B,
        H,
        C,
        *,
        y_scaler=None,
        u_scaler=None,
        lift=None,
        n_delays: int = 0,
        info: dict | None = None,
    ):
        # The linear part is a LinearModel: its validation, scalers, lift and persistence.
        self._linear = LinearModel(
            A, B, C, y_scaler=y_scaler, u_scaler=u_scaler, lift=lift, n_delays=n_delays, info=info
        )
        N, m = self.n_state, self.n_inputs
        H = as_array(H, "H", ndim=3)
        if H.shape != (m, N, N):
            raise ValueError(
                f"H: expected shape ({m}, {N}, {N}) (one N x N matrix per input), got {H.shape}"
            )
        self.H = H
        self.H.setflags(write=False)
        self._rollout = None  # C++ BilinearRollout, built on first use

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_rollout"] = None  # rebuilt on demand after unpickling
        return state

    def _core_rollout(self, states: bool = False):
        """The C++ rollout (outputs C z, or the states with ``states=True``), built once."""
        if self._rollout is None:
            from softkoop import _core

            N, m = self.n_state, self.n_inputs
            H = np.ascontiguousarray(self.H.reshape(m * N, N))
            self._rollout = {
                False: _core.koopman.BilinearRollout(
                    self._linear._A, self._linear._B, H, self._linear._C
                ),
                True: _core.koopman.BilinearRollout(self._linear._A, self._linear._B, H, np.eye(N)),
            }
        return self._rollout[states]

    # -- attributes of the protocol ------------------------------------------------------
    A = property(lambda self: self._linear.A)
    B = property(lambda self: self._linear.B)
    C = property(lambda self: self._linear.C)
    n_state = property(lambda self: self._linear.n_state)
    n_inputs = property(lambda self: self._linear.n_inputs)
    n_outputs = property(lambda self: self._linear.n_outputs)
    n_delays = property(lambda self: self._linear.n_delays)
    y_scaler = property(lambda self: self._linear.y_scaler)
    u_scaler = property(lambda self: self._linear.u_scaler)
    lifter = property(lambda self: self._linear.lifter)
    info = property(lambda self: self._linear.info)

    def lift(self, y_hist, u_hist) -> np.ndarray:
        """Lifted state (N,) from *physical* histories (see LinearModel.lift_history)."""
        return self._linear.lift_history(y_hist, u_hist)

    lift_history = lift

    def lift_trajectory(self, Y, U) -> np.ndarray:
        """Lifted states of a physical trajectory (see LinearModel.lift_trajectory)."""
        return self._linear.lift_trajectory(Y, U)

    # -- dynamics ------------------------------------------------------------------------
    def step(self, z, u) -> np.ndarray:
        """z_next (N,) = A z + B u + Σ_j u_j H_j z for z (N,), scaled u (m,) (C++)."""
        zz = as_array(z, "z", shape=(self.n_state,))
        uu = as_array(u, "u", shape=(self.n_inputs,))
        return self._core_rollout().step(zz, uu)

    def output(self, z) -> np.ndarray:
        """Scaled output C z (p,)."""
        return self._linear.output(z)

    def output_jacobian(self, z=None) -> np.ndarray:
        """d output / d z = C (p, N)."""
        return self._linear.output_jacobian(z)

    def simulate_states(self, Z0, U) -> np.ndarray:
        """Lifted states of batched rollouts: Z0 (S, N), scaled U (S, T, m) -> (S, T+1, N)."""
        z = as_array(Z0, "Z0", ndim=2, shape=(None, self.n_state))
        u = as_array(U, "U", ndim=3, shape=(z.shape[0], None, self.n_inputs))
        return self._core_rollout(states=True).simulate_batch(z, u, 1)

    def simulate(self, z0, U) -> np.ndarray:
        """Scaled outputs (T+1, p) of a rollout from z0 (N,) under scaled inputs U (T, m).

        Runs in C++; a non-finite state raises softkoop.SimulationDiverged.
        """
        z = as_array(z0, "z0", shape=(self.n_state,))
        u = as_array(U, "U", ndim=2, shape=(None, self.n_inputs))
        return self._core_rollout().simulate_batch(z[None], u[None], 1)[0]

    def simulate_batch(self, Z0, U, *, threads: int = 1) -> np.ndarray:
        """Scaled outputs (S, T+1, p) of rollouts from Z0 (S, N) under U (S, T, m) (C++;
        ``threads`` > 1 splits the batch, identical results for any count)."""
        if isinstance(threads, bool) or not isinstance(threads, (int, np.integer)):
            raise TypeError(f"threads: expected an integer, got {type(threads).__name__}")
        z = as_array(Z0, "Z0", ndim=2, shape=(None, self.n_state))
        u = as_array(U, "U", ndim=3, shape=(z.shape[0], None, self.n_inputs))
        return self._core_rollout().simulate_batch(z, u, int(threads))

    def predict(self, y_hist, u_hist, U) -> np.ndarray:
        """Physical rollout (T+1, p) from physical histories and physical inputs U (T, m)."""
        z0 = self.lift(y_hist, u_hist)
        u = as_array(U, "U", ndim=2, shape=(None, self.n_inputs))
        return self.y_scaler.inverse_transform(self.simulate(z0, self.u_scaler.transform(u)))

    def linearize(self, z_traj, u_traj) -> Linearization:
        """The affine model along z_traj (T+1, N), u_traj (T, m) (module docstring)."""
        z, u = check_linearize_args(self, z_traj, u_traj)
        T, N, m = u.shape[0], self.n_state, self.n_inputs
        A = self._linear._A[None] + np.einsum("tj,jab->tab", u, self.H)
        Hz = np.einsum("jab,tb->taj", self.H, z[:T])  # column j: H_j z̄_k
        B = self._linear._B[None] + Hz
        c = -np.einsum("taj,tj->ta", Hz, u)
        C = np.broadcast_to(self._linear._C, (T + 1, self.n_outputs, N)).copy()
        return Linearization(A, B, c, C, np.zeros((T + 1, self.n_outputs)))

    # -- persistence ---------------------------------------------------------------------
    def save(self, path) -> None:
        """Write the model to ``path`` (.npz): A, B, H, C, scalers, n_delays, info, lift spec."""
        arrays = model_arrays(self._linear, "softkoop.BilinearModel/1")
        arrays["H"] = self.H
        np.savez(_npz_target(path), **arrays)

    @classmethod
    def load(cls, path) -> "BilinearModel":
        """Read a model written by :meth:`save`."""
        with np.load(_npz_target(path), allow_pickle=False) as f:
            kw = read_model_arrays(f, "softkoop.BilinearModel/", path)
            return cls(kw.pop("A"), kw.pop("B"), f["H"], kw.pop("C"), **kw)

    def to_bytes(self) -> bytes:
        buf = io.BytesIO()
        self.save(buf)
        return buf.getvalue()

    def __repr__(self) -> str:
        return (
            f"BilinearModel(n_state={self.n_state}, n_inputs={self.n_inputs}, "
            f"n_outputs={self.n_outputs}, n_delays={self.n_delays})"
        )


def _structural(p: int, m: int, d: int, N: int, n_zeta: int):
    """The exact rows of [A B] for the EDMD layout: delay shifts, u_k, the constant."""
    A, B = np.zeros((N, N)), np.zeros((N, m))
    for i in range(1, d + 1):
        A[i * p : (i + 1) * p, (i - 1) * p : i * p] = np.eye(p)
    uo = p * (d + 1)
    if d >= 1:
        B[uo : uo + m] = np.eye(m)
        for i in range(1, d):
            A[uo + i * m : uo + (i + 1) * m, uo + (i - 1) * m : uo + i * m] = np.eye(m)
    A[N - 1, N - 1] = 1.0
    learned = list(range(p)) + list(range(n_zeta, N - 1))
    return A, B, learned


class BilinearEDMD(EDMD):
    """Bilinear EDMD (module docstring), scikit-learn style.

    Parameters
    ----------
    delays, degree, rbf, n_rbf, rbf_shape, seed : the dictionary, as in :class:`~softkoop.edmd.EDMD`
    alpha : float
        Tikhonov weight on [A B H] (pykoop convention, as EDMD).
    structured : bool
        True: delay shifts, u_k and the constant exact; False: every row learned.
    solver : {"cholesky", "qr"}
        Normal equations by Cholesky (with a ConditioningWarning and the QR path when the Gram
        matrix is singular or ill-conditioned), or rank-revealing SuiteSparseQR directly.
        Fewer snapshot pairs than regressors always take the QR path (with a warning).
    C : {"select", "lstsq"}
        Output map by selection [I 0] or by least squares of y_k on ψ_k.
    rcond_min : float
        Smallest reciprocal condition number of the (regularised) Gram matrix accepted on the
        Cholesky path.
    bilinear_terms : {"all", "current"}
        The features the inputs multiply: every dictionary term but the constant (u ⊗ ψ), or
        the current outputs only (u ⊗ y_k, the first p terms of ψ: m p instead of m (N − 1)
        bilinear regressors per row; H_j is zero on the other columns).

    Attributes
    ----------
    A_, B_, H_, C_ : identified matrices; model_ : :class:`BilinearModel`; fit_info_ : dict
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
        rcond_min: float = 1e-13,
        bilinear_terms: str = "all",
    ):
        if bilinear_terms not in ("all", "current"):
            raise ValueError(f"bilinear_terms: expected 'all' or 'current', got {bilinear_terms!r}")
        self.rcond_min = rcond_min
        self.bilinear_terms = bilinear_terms
        super().__init__(
            delays,
            degree,
            rbf,
            alpha,
            structured,
            solver,
            C=C,
            n_rbf=n_rbf,
            rbf_shape=rbf_shape,
            seed=seed,
        )

    def _bilinear_columns(self) -> np.ndarray:
        """The columns of ψ that the inputs multiply (``bilinear_terms``)."""
        n = self.n_outputs_ if self.bilinear_terms == "current" else self.n_features_ - 1
        return np.arange(n)

    def _pairs(self, Ysc, Usc):
        """Per trajectory: regressors V = [ψ_k; u_k; u_k ⊗ ψ_k] and targets ψ_{k+1}."""
        cols = self._bilinear_columns()
        for y, u in zip(Ysc, Usc):
            Psi = self.lift_.lift_trajectory(y, u)  # rows k = d .. T-1
            P0, P1 = Psi[:-1], Psi[1:]
            uk = u[self.delays : self.delays + P0.shape[0]]
            # u ⊗ (ψ without the constant): u ⊗ 1 would repeat the u columns (H_j's last
            # column is B's j-th column in disguise), so H_j ψ excludes the constant term.
            uz = (uk[:, :, None] * P0[:, None, cols]).reshape(P0.shape[0], -1)
            yield np.hstack([P0, uk, uz]), P1, P0, y[self.delays : self.delays + P0.shape[0]]

    def fit(self, Y, U) -> "BilinearEDMD":
        """Identify the model from trajectories (layout as :meth:`softkoop.edmd.EDMD.fit`)."""
        import scipy.linalg as sla

        from softkoop.linalg import lstsq

        Ysc, Usc = self._prepare(Y, U)
        p, m, d = self.n_outputs_, self.n_inputs_, self.delays
        N = self.n_features_
        n_zeta = int(self.dictionary_.n_zeta)
        A0, B0, learned = _structural(p, m, d, N, n_zeta)
        if not self.structured:
            A0, B0, learned = np.zeros((N, N)), np.zeros((N, m)), list(range(N))
        cols = self._bilinear_columns()
        n_reg = N + m + m * cols.size
        G = np.zeros((n_reg, n_reg))
        R = np.zeros((n_reg, len(learned)))
        n_pairs = 0
        for V, P1, _, _ in self._pairs(Ysc, Usc):
            G += V.T @ V
            R += V.T @ P1[:, learned]
            n_pairs += V.shape[0]
        warn = []
        alpha = float(self.alpha)
        use_qr = self.solver == "qr"
        if n_pairs < n_reg:
            warn.append(
                f"Y: {n_pairs} snapshot pairs for {n_reg} regressors per row (N = {N} "
                f"terms, m = {m} inputs, {m * cols.size} bilinear terms): under-determined, "
                "took the rank-revealing QR path (add data, lower degree/delays or set "
                "alpha > 0)"
            )
            use_qr = True
        rcond = float("nan")
        X = None
        if not use_qr:
            Gs = G + alpha * np.eye(n_reg)
            zero = np.flatnonzero(np.diag(G) == 0.0)
            if alpha == 0.0:
                Gs[zero, zero] = 1.0  # identically zero regressors (constant channels): weight 0
            try:
                cf = sla.cho_factor(Gs, lower=True, check_finite=False)
                anorm = np.abs(Gs).sum(axis=0).max()
                rcond, _ = sla.lapack.dpocon(cf[0], anorm, uplo="L")
            except np.linalg.LinAlgError:
                rcond = 0.0
            if rcond >= self.rcond_min:
                X = sla.cho_solve(cf, R, check_finite=False)
                if zero.size:
                    warn.append(
                        f"{zero.size} regressor column(s) are identically zero (constant "
                        f"channels, first at index {zero[0]}); their coefficients are 0"
                    )
            else:
                warn.append(
                    f"the regression is ill-conditioned (Cholesky rcond = {rcond:.3g} < "
                    f"{self.rcond_min:g}); took the rank-revealing QR path"
                )
                use_qr = True
        rank = n_reg
        if use_qr:
            blocks = [np.hstack([V, P1[:, learned]]) for V, P1, _, _ in self._pairs(Ysc, Usc)]
            S = np.concatenate(blocks)
            Vs, T = S[:, :n_reg], S[:, n_reg:]
            if alpha > 0:
                Vs = np.vstack([Vs, np.sqrt(alpha) * np.eye(n_reg)])
                T = np.vstack([T, np.zeros((n_reg, T.shape[1]))])
            res = lstsq(Vs, T)
            X, rank = res.x, res.rank
            if rank < n_reg:
                warn.append(
                    f"rank deficient regression: numerical rank {rank} of {n_reg} "
                    "regressors; dependent columns get zero weight"
                )
        if not np.all(np.isfinite(X)):
            raise FloatingPointError("fit produced non-finite coefficients; check the data")
        W = X.T  # (len(learned), n_reg)
        A, B = A0.copy(), B0.copy()
        H = np.zeros((m, N, N))
        A[learned] = W[:, :N]
        B[learned] = W[:, N : N + m]
        H[np.ix_(range(m), learned, cols)] = (
            W[:, N + m :].reshape(len(learned), m, cols.size).transpose(1, 0, 2)
        )
        if self.C == "select":
            C = np.zeros((p, N))
            C[:, :p] = np.eye(p)
        else:
            Gy = np.zeros((N, N))
            Ry = np.zeros((N, p))
            for _, _, P0, yk in self._pairs(Ysc, Usc):
                Gy += P0.T @ P0
                Ry += P0.T @ yk
            C = np.linalg.lstsq(Gy + 1e-12 * np.trace(Gy) / N * np.eye(N), Ry, rcond=None)[0].T
        for w in warn:
            warnings.warn(w, ConditioningWarning, stacklevel=2)
        self.fit_info_ = {
            "n_pairs": n_pairs,
            "n_regressors": n_reg,
            "rank": int(rank),
            "rcond": rcond,
            "solver_used": "qr" if use_qr else "cholesky",
            "learned_rows": learned,
            "warnings": warn,
        }
        self.A_, self.B_, self.H_ = A, B, H
        info = {
            "identifier": "BilinearEDMD",
            **self.get_params(),
            **{k: v for k, v in self.fit_info_.items() if k != "learned_rows"},
        }
        self.model_ = BilinearModel(
            A,
            B,
            H,
            C,
            y_scaler=self.y_scaler_,
            u_scaler=self.u_scaler_,
            lift=self.lift_,
            n_delays=d,
            info=info,
        )
        return self
