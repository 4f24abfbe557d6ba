"""Model predictive control and LQR on a :class:`~softkoop.linear_model.LinearModel`.

Formulation: docs/theory/control.md §1–§3 (thesis §4.3.1, §4.4.3). The C++ core
(``softkoop._core.control``) does the numerical work:

* :class:`DenseMPC` — condensed (dense-form) MPC. ``H = 2(ΓᵀQ̄Γ + R̄ + DᵀR̄_ΔD)`` and its
  Cholesky factor are built once from the output Markov blocks ``C Aⁱ`` and ``C A^{i-1} B``;
  each step only forms ``f = M₁z₀ + M₂r + M₃u_prev`` and the bounds, and solves the QP with our
  dual active-set solver (:class:`DenseQP`), warm-started from the previous working set shifted
  by one stage. The unconstrained minimiser ``−H⁻¹f`` is its fast path.
* :class:`SparseMPC` — the same problem without condensing (states kept as variables), solved
  by a primal–dual interior point on CHOLMOD LDLᵀ with active-set polishing; same answers, wins
  for long horizons and large lifted states.
* :func:`lqr` — discrete algebraic Riccati equation by structure-preserving doubling, with a
  PBH stabilisability check; :class:`LQRTracker` adds a steady-state target for a reference.

Units and coordinates
---------------------
A ``LinearModel`` lives in *scaled* coordinates (outputs and inputs mapped to [-1, 1] by its
``y_scaler`` / ``u_scaler``). The controllers take references, ``u_min``/``u_max`` and ``du_max``
in **physical** units and convert them with the scalers; ``solve`` and ``control`` return
**physical** inputs. The lifted state ``z0`` and the weights ``Q``, ``Q_terminal``, ``R``,
``R_delta`` and polyhedral ``constraints`` act on the model's scaled coordinates (the space the
cost is written in), exactly as the QP sees them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from softkoop import _core
from softkoop._core import SolverError
from softkoop._validation import as_array, as_square, check_symmetric, positive_float, positive_int

__all__ = [
    "QPSolution",
    "DenseQP",
    "solve_qp",
    "MPCSolution",
    "DenseMPC",
    "SparseMPC",
    "lqr",
    "is_stabilizable",
    "LQRTracker",
]

_c = _core.control
_STATUS = {
    _c.QPStatus.solved: "solved",
    _c.QPStatus.infeasible: "infeasible",
    _c.QPStatus.iteration_limit: "iteration_limit",
}


# --------------------------------------------------------------------------- dense QP
@dataclass
class QPSolution:
    """Result of a QP solve.

    Attributes
    ----------
    x : (n,) ndarray
        Minimiser (the last iterate if ``status != "solved"``).
    multipliers : (n_c,) ndarray
        Signed multipliers: > 0 for a row at its upper bound, < 0 at its lower bound,
        so that ``H x + f + Gᵀ multipliers = 0``.
    status : {"solved", "infeasible", "iteration_limit"}
    iterations : int
        Working-set changes of the dual method (0 on the unconstrained fast path), plus the
        linear solves of the primal-dual method when it was used.
    kkt : dict
        Infinity-norm KKT residuals: ``stationarity``, ``primal``, ``dual``, ``complementarity``.
    active : list of (row, side)
        Final working set; pass it as ``warm_start`` to the next solve.
    objective : float
        ``½ xᵀHx + fᵀx``.
    fallback : bool
        The primal-dual method gave up (cycling, a dependent working set or its iteration
        limit) and the dual method solved the QP from the warm start.
    """

    x: np.ndarray
    multipliers: np.ndarray
    status: str
    iterations: int
    kkt: dict
    active: list
    objective: float
    fallback: bool = False

    @property
    def solved(self) -> bool:
        return self.status == "solved"

    @classmethod
    def _from_core(cls, r) -> "QPSolution":
        return cls(
            np.asarray(r.x),
            np.asarray(r.multipliers),
            _STATUS[r.status],
            int(r.iterations),
            dict(r.kkt),
            list(r.active),
            float(r.objective),
            bool(r.fallback),
        )


def _passes_by_cholesky(a: np.ndarray, shift: float) -> bool:
    try:
        np.linalg.cholesky(a - shift * np.eye(a.shape[0]))
    except np.linalg.LinAlgError:
        return False
    return True


def _check_spd(a: np.ndarray, name: str, *, definite: bool) -> None:
    check_symmetric(a, name)
    # A Cholesky factor of a shifted matrix decides the common case in a fraction of an
    # eigendecomposition's time (this runs on every rebuild of a condensed Hessian). The shift
    # bounds the eigenvalue test below from the safe side (Frobenius norm ≥ largest |eigenvalue|
    # ≥ largest |diagonal entry|), so a pass here is a pass there; anything else takes the
    # eigenvalues for the exact decision and the message.
    if a.shape[0] == 0:
        return
    if definite:
        if _passes_by_cholesky(a, 1e-12 * max(1.0, float(np.linalg.norm(a)))):
            return
    elif _passes_by_cholesky(a, -1e-10 * max(1.0, float(np.max(np.abs(np.diag(a)))))):
        return
    ev = np.linalg.eigvalsh(a)
    scale = max(1.0, float(np.max(np.abs(ev))))
    if definite and not ev[0] > 1e-12 * scale:
        raise ValueError(
            f"{name}: matrix must be positive definite (smallest eigenvalue {ev[0]:.3g})"
        )
    if not definite and ev[0] < -1e-10 * scale:
        raise ValueError(
            f"{name}: matrix must be positive semidefinite (smallest eigenvalue {ev[0]:.3g})"
        )


class DenseQP:
    """Strictly convex QP ``min ½xᵀHx + fᵀx  s.t.  lower ≤ G x ≤ upper`` with fixed H and G.

    The Cholesky factor of H, ``H⁻¹Gᵀ`` and ``G H⁻¹ Gᵀ`` are computed once; :meth:`solve`
    takes a new ``f`` and new bounds (``±inf`` allowed) and runs an active-set method,
    optionally warm-started from a previous working set:

    * ``"dual_active_set"``: one working-set change per iteration (Goldfarb–Idnani family);
      cheapest when the warm start is nearly right;
    * ``"primal_dual"``: the primal-dual active-set strategy (Hintermüller, Ito & Kunisch 2002),
      which changes every wrongly signed and every violated row at once and solves a reduced
      system per iteration (the working rows' ``G H⁻¹ Gᵀ`` block, or the free variables' block
      of H when the working rows are bounds on single variables); a few solves when many rows
      change between calls. It falls back to the dual method if it cycles
      (``QPSolution.fallback``). Both return the same minimiser to the tolerances.

    Parameters
    ----------
    H : (n, n) array_like, symmetric positive definite
    G : (n_c, n) array_like, optional (no constraints if omitted)
    max_iter : int
        Limit on working-set changes per solve.
    primal_tol : float
        Accepted violation of a row, relative to the row's 2-norm.
    method : {"dual_active_set", "primal_dual"}
        The active-set method (see above).
    """

    METHODS = ("dual_active_set", "primal_dual")

    def __init__(
        self,
        H,
        G=None,
        *,
        max_iter: int = 2000,
        primal_tol: float = 1e-10,
        method: str = "dual_active_set",
    ):
        h = as_square(H, "H")
        _check_spd(h, "H", definite=True)
        n = h.shape[0]
        g = np.zeros((0, n)) if G is None else as_array(G, "G", ndim=2)
        if g.shape[1] != n:
            raise ValueError(f"G: expected {n} columns to match H {h.shape}, got shape {g.shape}")
        if method not in self.METHODS:
            raise ValueError(f"method: expected one of {self.METHODS}, got {method!r}")
        self.n, self.n_constraints, self.method = n, g.shape[0], method
        self._qp = _c.DenseQP(
            h,
            g,
            positive_int(max_iter, "max_iter"),
            positive_float(primal_tol, "primal_tol"),
            getattr(_c.QPMethod, method),
        )

    def _bounds(self, lower, upper):
        nc = self.n_constraints
        lo = (
            np.full(nc, -np.inf)
            if lower is None
            else as_array(lower, "lower", shape=(nc,), finite=False)
        )
        up = (
            np.full(nc, np.inf)
            if upper is None
            else as_array(upper, "upper", shape=(nc,), finite=False)
        )
        if np.isnan(lo).any() or np.isnan(up).any():
            raise ValueError(
                "lower/upper: NaN bounds are not allowed (use ±inf for a missing bound)"
            )
        return lo, up

    def solve(self, f, lower=None, upper=None, warm_start=None) -> QPSolution:
        """Solve for linear term ``f`` (n,) and bounds (n_c,); returns a :class:`QPSolution`.

        ``lower > upper`` in some row gives ``status == "infeasible"`` (no exception).
        """
        fv = as_array(f, "f", shape=(self.n,))
        lo, up = self._bounds(lower, upper)
        ws = [] if warm_start is None else [(int(r), int(s)) for r, s in warm_start]
        return QPSolution._from_core(self._qp.solve(fv, lo, up, ws))

    def unconstrained(self, f) -> np.ndarray:
        """``−H⁻¹ f`` with the cached factor."""
        return np.asarray(self._qp.unconstrained(as_array(f, "f", shape=(self.n,))))


def solve_qp(H, f, G=None, lower=None, upper=None, **kwargs) -> QPSolution:
    """One-off dense QP solve (see :class:`DenseQP`)."""
    return DenseQP(H, G, **kwargs).solve(f, lower, upper)


# --------------------------------------------------------------------------- MPC
@dataclass
class MPCSolution:
    """One MPC step: physical input sequence ``U`` (horizon, m) and solver diagnostics."""

    U: np.ndarray
    status: str
    iterations: int
    kkt: dict = field(default_factory=dict)
    U_scaled: np.ndarray | None = None

    @property
    def solved(self) -> bool:
        return self.status == "solved"


def _weight(W, n: int, name: str, *, definite: bool) -> np.ndarray:
    """Scalar → W·I, (n,) → diag, (n, n) → checked symmetric PSD (PD if ``definite``)."""
    if np.ndim(W) == 0:  # as_array would promote a scalar to shape (1,)
        w = as_array([W], name, ndim=1)[0] * np.eye(n)
    else:
        w = as_array(W, name, ndim=(1, 2))
    if w.ndim == 1:
        if w.shape != (n,):
            raise ValueError(f"{name}: expected {n} diagonal weights, got shape {w.shape}")
        w = np.diag(w)
    elif w.shape != (n, n):
        raise ValueError(f"{name}: expected shape ({n}, {n}), got {w.shape}")
    _check_spd(w, name, definite=definite)
    return np.ascontiguousarray(w)


def _check_model(model):
    for attr in ("A", "B", "C", "y_scaler", "u_scaler"):
        if not hasattr(model, attr):
            raise TypeError(
                f"model: expected a softkoop LinearModel, got {type(model).__name__} "
                f"(missing .{attr})"
            )
    return model


class _MPCBase:
    """Argument handling shared by the dense and sparse forms (physical ↔ scaled)."""

    def __init__(
        self,
        model,
        horizon=25,
        Q=1.0,
        R=1e-3,
        Q_terminal=None,
        u_min=None,
        u_max=None,
        du_max=None,
        constraints=None,
        R_delta=None,
    ):
        self.model = _check_model(model)
        self.horizon = positive_int(horizon, "horizon")
        N, m, p = model.A.shape[0], model.B.shape[1], model.C.shape[0]
        self.n_state, self.n_inputs, self.n_outputs = N, m, p
        self.Q = _weight(Q, p, "Q", definite=False)
        self.Q_terminal = (
            self.Q if Q_terminal is None else _weight(Q_terminal, p, "Q_terminal", definite=False)
        )
        self.R = _weight(R, m, "R", definite=True)
        self.R_delta = None if R_delta is None else _weight(R_delta, m, "R_delta", definite=False)
        us = model.u_scaler
        self.u_min = self._phys_bound(u_min, "u_min", -np.inf)
        self.u_max = self._phys_bound(u_max, "u_max", np.inf)
        bad = np.flatnonzero(self.u_min > self.u_max)
        if bad.size:
            k = int(bad[0])
            raise ValueError(
                f"u_min/u_max: u_min[{k}] = {self.u_min[k]} > u_max[{k}] = {self.u_max[k]}; "
                "swap or widen the bounds"
            )
        self._has_box = u_min is not None or u_max is not None
        # Affine scaling with a positive half-range keeps the bound order.
        self._u_min_s = us.transform(self.u_min) if self._has_box else None
        self._u_max_s = us.transform(self.u_max) if self._has_box else None
        self.du_max = None
        self._du_max_s = None
        if du_max is not None:
            d = self._phys_bound(du_max, "du_max", np.inf)
            if np.isnan(d).any() or (d < 0).any():
                raise ValueError(f"du_max: entries must be >= 0 (got {d})")
            self.du_max = d
            self._du_max_s = np.abs(us.transform_delta(d))
        self._E = self._F = self._b = None
        if constraints is not None:
            self._E, self._F, self._b = self._polyhedral(constraints)
        self._last_u = None  # physical input applied last (from control())

    # -- argument normalisation
    def _phys_bound(self, v, name, default):
        m = self.n_inputs
        if v is None:
            return np.full(m, default)
        scalar = np.ndim(v) == 0
        a = as_array([v] if scalar else v, name, ndim=1, finite=False)
        if np.isnan(a).any():
            raise ValueError(f"{name}: contains NaN; use ±inf for a missing bound")
        a = np.full(m, float(a[0])) if scalar else a
        if a.shape != (m,):
            raise ValueError(f"{name}: expected a scalar or shape ({m},), got {a.shape}")
        return a.astype(np.float64)

    def _polyhedral(self, constraints):
        if isinstance(constraints, dict):
            try:
                E, F, b = constraints["E"], constraints["F"], constraints["b"]
            except KeyError as exc:
                raise ValueError(f"constraints: missing key {exc}; expected E, F, b") from None
        else:
            try:
                E, F, b = constraints
            except (TypeError, ValueError):
                raise TypeError(
                    "constraints: expected (E, F, b) or a dict with keys E, F, b"
                ) from None
        b = as_array(b, "constraints.b", ndim=1)
        c = b.shape[0]
        E = as_array(E, "constraints.E", shape=(c, self.n_state))
        F = as_array(F, "constraints.F", shape=(c, self.n_inputs))
        return E, F, b

    def _z0(self, z0):
        return as_array(z0, "z0", shape=(self.n_state,))

    def _reference(self, reference):
        """Physical (p,) or (horizon, p) → scaled stacked (p·horizon,)."""
        p, Nh = self.n_outputs, self.horizon
        r = as_array(reference, "reference", ndim=(1, 2))
        if r.ndim == 1:
            if r.shape != (p,):
                raise ValueError(f"reference: expected shape ({p},) or ({Nh}, {p}), got {r.shape}")
            r = np.broadcast_to(r, (Nh, p))
        elif r.shape != (Nh, p):
            raise ValueError(f"reference: expected shape ({p},) or ({Nh}, {p}), got {r.shape}")
        return np.ascontiguousarray(self.model.y_scaler.transform(r).reshape(-1))

    def _u_prev(self, u_prev):
        """(scaled u_prev, known?) — explicit argument, else the last applied input."""
        if u_prev is None:
            u_prev = self._last_u
        if u_prev is None:
            return np.zeros(self.n_inputs), False
        u = as_array(u_prev, "u_prev", shape=(self.n_inputs,))
        return np.ascontiguousarray(self.model.u_scaler.transform(u)), True

    def _to_physical(self, U_scaled):
        U = np.asarray(U_scaled).reshape(self.horizon, self.n_inputs)
        return self.model.u_scaler.inverse_transform(U)

    # -- public API shared by both forms
    def solve(self, z0, reference, u_prev=None) -> np.ndarray:
        """Optimal physical input sequence ``U`` (horizon, m) from lifted state ``z0``.

        Parameters
        ----------
        z0 : (N,) lifted state in the model's scaled coordinates.
        reference : (p,) or (horizon, p) physical output reference (metres).
        u_prev : (m,) physical input applied at the previous step, optional.
            Used by the Δu cost and by the first Δu constraint row. Defaults to the input last
            returned by :meth:`control`; if none is known the first Δu row is not constrained
            and its cost is taken against the input-scaler centre.

        Raises
        ------
        SolverError
            If the QP is infeasible or hits the iteration limit (use :meth:`solve_full` to get
            the status without an exception).
        """
        sol = self.solve_full(z0, reference, u_prev)
        if not sol.solved:
            raise SolverError(
                f"MPC QP not solved: status {sol.status!r} after {sol.iterations} iterations"
            )
        return sol.U

    def control(self, y_history, u_history, reference, fallback=None) -> np.ndarray:
        """Receding-horizon step from measured physical histories; returns physical ``u0`` (m,).

        Parameters
        ----------
        y_history : (n_delays + 1, p) physical outputs, oldest first ((p,) if n_delays = 0).
        u_history : (n_delays, m) physical past inputs, oldest first (None if n_delays = 0).
            Its last row is the input already applied (the Δu reference).
        reference : (p,) or (horizon, p) physical reference.
        fallback : {None, "hold", "clip"}
            What to return when the QP is not solved: None raises :class:`SolverError`;
            "hold" repeats the previous input; "clip" clips the unconstrained optimum to
            [u_min, u_max]. The status is always available as ``last_solution.status``.
        """
        if fallback not in (None, "hold", "clip"):
            raise ValueError(f"fallback: expected None, 'hold' or 'clip', got {fallback!r}")
        model = self.model
        d = int(getattr(model, "n_delays", 0))
        y = as_array(y_history, "y_history", ndim=(1, 2))
        if y.ndim == 1:
            y = y.reshape(1, -1)
        u = (
            np.zeros((0, self.n_inputs))
            if u_history is None
            else as_array(u_history, "u_history", ndim=(1, 2))
        )
        if u.ndim == 1:
            u = u.reshape(1, -1) if u.size else np.zeros((0, self.n_inputs))
        if y.shape != (d + 1, self.n_outputs):
            raise ValueError(
                f"y_history: expected shape ({d + 1}, {self.n_outputs}), got {y.shape}"
            )
        if u.shape != (d, self.n_inputs):
            raise ValueError(f"u_history: expected shape ({d}, {self.n_inputs}), got {u.shape}")
        z0 = model.lift_history(y, u)
        u_prev = u[-1] if d > 0 else self._last_u
        sol = self.solve_full(z0, reference, u_prev)
        if sol.solved:
            u0 = sol.U[0]
        elif fallback is None:
            raise SolverError(
                f"MPC QP not solved: status {sol.status!r}; pass fallback='hold' or 'clip' "
                "to apply a safe input instead"
            )
        elif fallback == "hold":
            if u_prev is None:
                raise SolverError(
                    f"MPC QP not solved ({sol.status!r}) and no previous input to hold"
                )
            u0 = np.asarray(u_prev, dtype=np.float64)
        else:
            u0 = np.clip(self._unconstrained_first(z0, reference, u_prev), self.u_min, self.u_max)
        self._last_u = np.array(u0, dtype=np.float64)
        return self._last_u.copy()

    def reset(self) -> None:
        """Forget the previous input and warm start."""
        self._last_u = None


class DenseMPC(_MPCBase):
    """Dense-form (condensed) MPC on a LinearModel with our dual active-set QP solver.

    Parameters
    ----------
    model : LinearModel
        ``z⁺ = A z + B u, y = C z`` in scaled coordinates, with ``y_scaler``/``u_scaler``.
    horizon : int
        Prediction horizon N_h (thesis: 25 = 0.25 s at Ts = 0.01 s).
    Q, Q_terminal : float, (p,) or (p, p)
        Output tracking weights (scaled outputs), symmetric PSD; Q_terminal defaults to Q.
    R : float, (m,) or (m, m)
        Input weight (scaled inputs), symmetric PD.
    u_min, u_max : float or (m,), optional
        Physical input box (±inf allowed).
    du_max : float or (m,), optional
        Physical bound on |u_i − u_{i−1}| (the first row against the input already applied).
    constraints : (E, F, b) or dict, optional
        Polyhedral constraints ``E z_i + F u_i ≤ b`` (i = 0..N_h−1, scaled coordinates,
        thesis eq. 4.5d), mapped to rows in U.
    R_delta : float, (m,) or (m, m), optional
        Weight on Δu (scaled inputs), symmetric PSD.
    max_iter : int
        Active-set iteration limit per step.

    Examples
    --------
    >>> mpc = DenseMPC(model, horizon=25, Q=1.0, R=1e-3, u_min=-1, u_max=1)   # doctest: +SKIP
    >>> u0 = mpc.control(y_hist, u_hist, reference)                          # doctest: +SKIP
    """

    def __init__(
        self,
        model,
        horizon=25,
        Q=1.0,
        R=1e-3,
        Q_terminal=None,
        u_min=None,
        u_max=None,
        du_max=None,
        constraints=None,
        R_delta=None,
        *,
        max_iter: int = 2000,
    ):
        super().__init__(
            model, horizon, Q, R, Q_terminal, u_min, u_max, du_max, constraints, R_delta
        )
        m = self.model
        A = as_array(m.A, "model.A", ndim=2)
        B = as_array(m.B, "model.B", ndim=2)
        C = as_array(m.C, "model.C", ndim=2)
        self._problem = _c.condense(
            A,
            B,
            C,
            self.Q,
            self.Q_terminal,
            self.R,
            self.R_delta,
            self._u_min_s,
            self._u_max_s,
            self._du_max_s,
            self._E,
            self._F,
            self._b,
            self.horizon,
        )
        try:
            self._mpc = _c.MPCController(self._problem, positive_int(max_iter, "max_iter"))
        except _core.NotPositiveDefiniteError:
            raise _core.NotPositiveDefiniteError(self._blow_up_message(A)) from None
        self._qp_view = None
        self.last_solution: MPCSolution | None = None

    def _blow_up_message(self, A: np.ndarray) -> str:
        """Why the condensed Hessian lost definiteness: the prediction A^k over the horizon."""
        rho = float(np.max(np.abs(np.linalg.eigvals(A)))) if A.size else 0.0
        growth = (
            f"grows like {rho:.4g}^k, about {rho**self.horizon:.3g} at k = {self.horizon}"
            if rho > 1
            else f"has spectral radius {rho:.4g}"
        )
        return (
            f"horizon: the condensed QP Hessian is not positive definite (Cholesky failed) because the prediction "
            f"over horizon {self.horizon} blows up: model.A {growth}, so the cost terms swamp R in floating point. "
            "Use a shorter horizon or a stable model (spectral radius of A below 1), or increase R"
        )

    def solve_full(self, z0, reference, u_prev=None, warm_start: bool = True) -> MPCSolution:
        """Like :meth:`solve` but returns an :class:`MPCSolution` and never raises on status."""
        z = self._z0(z0)
        r = self._reference(reference)
        up, known = self._u_prev(u_prev)
        res = self._mpc.solve(z, r, up, known, bool(warm_start))
        sol = MPCSolution(
            self._to_physical(res.x),
            _STATUS[res.status],
            int(res.iterations),
            dict(res.kkt),
            np.asarray(res.x),
        )
        self.last_solution = sol
        return sol

    def qp_matrices(self, z0=None, reference=None, u_prev=None):
        """``(H, f)`` of the condensed QP ``½UᵀHU + fᵀU`` in scaled inputs (stage-major U).

        Without arguments: f of the last solved step. With ``z0`` and ``reference``: f for that
        step (``u_prev`` as in :meth:`solve`).
        """
        H = np.array(self._problem.H)
        if z0 is None and reference is None:
            return H, np.array(self._mpc.f)
        if z0 is None or reference is None:
            raise ValueError("z0/reference: pass both (or neither for the last step)")
        up, _ = self._u_prev(u_prev)
        return H, np.asarray(
            self._problem.linear_term(self._z0(z0), self._reference(reference), up)
        )

    def qp_constraints(self, z0=None, u_prev=None):
        """``(G, lower, upper)`` of the condensed QP (rows stage-major: box, Δu, polyhedral)."""
        G = np.array(self._problem.G)
        if z0 is None:
            return G, np.array(self._mpc.lower), np.array(self._mpc.upper)
        up, known = self._u_prev(u_prev)
        lo, hi = self._problem.bounds(self._z0(z0), up, known)
        return G, np.asarray(lo), np.asarray(hi)

    @property
    def rows_per_stage(self) -> int:
        return int(self._problem.rows_per_stage)

    def _unconstrained_first(self, z0, reference, u_prev):
        H, f = self.qp_matrices(z0, reference, u_prev)
        U = -np.linalg.solve(H, f)
        return self._to_physical(U)[0]

    def run_receding_horizon(
        self, z0, references, steps: int, u_prev=None, A_plant=None, B_plant=None, disturbance=None
    ) -> dict:
        """Closed loop entirely in C++ on a linear plant (default: the model itself).

        ``references``: (steps, horizon, p) or (steps, p) physical references. Returns the C++
        log: ``u`` (steps, m) physical inputs, per-step QP data ``f``/``lower``/``upper``
        (scaled, one column per step), ``solve_seconds``, ``step_seconds``, ``status``,
        ``iterations``.
        """
        steps = positive_int(steps, "steps")
        refs = as_array(references, "references", ndim=(2, 3))
        if refs.ndim == 2:
            refs = np.repeat(refs[:, None, :], self.horizon, axis=1)
        if refs.shape != (steps, self.horizon, self.n_outputs):
            raise ValueError(
                f"references: expected ({steps}, {self.horizon}, {self.n_outputs}) or "
                f"({steps}, {self.n_outputs}), got {refs.shape}"
            )
        R = self.model.y_scaler.transform(refs).reshape(steps, -1).T.copy()
        A = as_array(
            self.model.A if A_plant is None else A_plant,
            "A_plant",
            shape=(self.n_state, self.n_state),
        )
        B = as_array(
            self.model.B if B_plant is None else B_plant,
            "B_plant",
            shape=(self.n_state, self.n_inputs),
        )
        up, known = self._u_prev(u_prev)
        dist = (
            None
            if disturbance is None
            else as_array(disturbance, "disturbance", shape=(steps, self.n_state)).T.copy()
        )
        log = self._mpc.run_receding_horizon(A, B, self._z0(z0), R, up, known, steps, dist)
        log = dict(log)
        log["u"] = self.model.u_scaler.inverse_transform(np.asarray(log["u"]).T)
        log["status"] = [_STATUS[_c.QPStatus(s)] for s in log["status"]]
        return log


class SparseMPC(_MPCBase):
    """Sparse (non-condensed) MPC: same problem and API as :class:`DenseMPC`.

    States are kept as decision variables with the dynamics as equality constraints; each
    solve runs a primal–dual interior point on the CHOLMOD LDLᵀ factor of the KKT matrix and
    polishes the identified active set to the exact minimiser. No condensing, so building is
    cheap for long horizons and large lifted states; per-step cost is higher than the warm
    dense active set for small problems (see benchmarks/results/mpc.md).

    Parameters are those of :class:`DenseMPC` plus ``tol`` (interior-point tolerance) and
    ``max_iter`` (interior-point iterations).
    """

    def __init__(
        self,
        model,
        horizon=25,
        Q=1.0,
        R=1e-3,
        Q_terminal=None,
        u_min=None,
        u_max=None,
        du_max=None,
        constraints=None,
        R_delta=None,
        *,
        tol: float = 1e-10,
        max_iter: int = 100,
    ):
        super().__init__(
            model, horizon, Q, R, Q_terminal, u_min, u_max, du_max, constraints, R_delta
        )
        m = self.model
        self._sp = _c.SparseMPC(
            as_array(m.A, "model.A", ndim=2),
            as_array(m.B, "model.B", ndim=2),
            as_array(m.C, "model.C", ndim=2),
            self.Q,
            self.Q_terminal,
            self.R,
            self.R_delta,
            self._u_min_s,
            self._u_max_s,
            self._du_max_s,
            self._E,
            self._F,
            self._b,
            self.horizon,
            positive_float(tol, "tol"),
            positive_int(max_iter, "max_iter"),
        )
        self.last_solution: MPCSolution | None = None

    def solve_full(self, z0, reference, u_prev=None) -> MPCSolution:
        """Like :meth:`solve` but returns an :class:`MPCSolution` and never raises on status."""
        z = self._z0(z0)
        r = self._reference(reference)
        up, known = self._u_prev(u_prev)
        res = self._sp.solve(z, r, up, known)
        kkt = {
            "primal": res["primal_residual"],
            "dual": res["dual_residual"],
            "gap": res["gap"],
            "polished": res["polished"],
        }
        sol = MPCSolution(
            self._to_physical(res["U"]),
            _STATUS[res["status"]],
            int(res["iterations"]),
            kkt,
            np.asarray(res["U"]),
        )
        self.last_solution = sol
        return sol

    @property
    def kkt_size(self) -> int:
        """Dimension of the sparse KKT system (horizon·(2N + m))."""
        return int(self._sp.kkt_size)

    def _unconstrained_first(self, z0, reference, u_prev):
        free = SparseMPC(
            self.model, self.horizon, self.Q, self.R, self.Q_terminal, R_delta=self.R_delta
        )
        return free.solve(z0, reference, u_prev)[0]


# --------------------------------------------------------------------------- LQR
def _lqr_args(A, B, Q, R):
    a = as_square(A, "A")
    n = a.shape[0]
    b = as_array(B, "B", ndim=2)
    if b.shape[0] != n:
        raise ValueError(f"B: expected {n} rows to match A {a.shape}, got shape {b.shape}")
    q = _weight(Q, n, "Q", definite=False)
    r = _weight(R, b.shape[1], "R", definite=True)
    return a, b, q, r


def lqr(A, B, Q, R, *, check_stabilizable: bool = True, return_info: bool = False):
    """Discrete-time LQR: ``(K, P)`` with ``u = −K z`` and P the stabilising DARE solution.

    Solves ``P = AᵀPA − AᵀPB(R + BᵀPB)⁻¹BᵀPA + Q`` in C++ by the structure-preserving doubling
    algorithm (quadratic convergence, ≈15 N³ flops per doubling step).

    Parameters
    ----------
    A : (N, N), B : (N, m)
    Q : float, (N,) or (N, N) symmetric PSD state weight
    R : float, (m,) or (m, m) symmetric PD input weight
    check_stabilizable : bool
        Run the PBH test on the eigenvalues of A with |λ| ≥ 1 first (an O(N³)
        eigen-decomposition); ValueError if (A, B) is not stabilisable.
    return_info : bool
        Also return a dict with ``iterations``, ``residual`` (relative DARE residual) and
        ``closed_loop_radius`` (spectral radius of A − BK).

    The returned gain always stabilises the closed loop (its spectral radius is checked). When
    an unstable mode of A carries no weight in Q ((A, Q^{1/2}) not detectable), the doubling
    result is refined by Hewer's Newton iteration from a stabilising gain, which converges to the
    stabilising solution (the one ``scipy.linalg.solve_discrete_are`` returns).

    Raises
    ------
    ValueError
        Bad shapes, non-symmetric or indefinite Q/R, (A, B) not stabilisable, or an eigenvalue
        of A on the unit circle without weight in Q (then no stabilising solution exists).
    SolverError
        The iteration did not converge, or the result does not stabilise the closed loop.
    """
    a, b, q, r = _lqr_args(A, B, Q, R)
    P, K, it, res, rad = _c.solve_dare(a, b, q, r, bool(check_stabilizable), bool(return_info))
    K, P = np.asarray(K), np.asarray(P)
    if return_info:
        return (
            K,
            P,
            {"iterations": int(it), "residual": float(res), "closed_loop_radius": float(rad)},
        )
    return K, P


def is_stabilizable(A, B, tol: float = 1e-9) -> bool:
    """PBH test: every eigenvalue of A with |λ| ≥ 1 is controllable through B.

    Tests σ_min([(A − λI)/‖A‖, B/‖B‖]) > tol, each block scaled by its own Frobenius norm,
    so the answer does not depend on the scale of A or B.
    """
    a = as_square(A, "A")
    b = as_array(B, "B", shape=(a.shape[0], None))
    return bool(_c.is_stabilizable(a, b, positive_float(tol, "tol")))


class LQRTracker:
    """LQR tracking of an output reference on a LinearModel (thesis §4.4.3 grid shape control).

    The steady-state target ``(z*, u*)`` solves ``[A − I, B; C, 0] [z*; u*] = [0; r]`` in
    regularised least squares (exact when the reference is reachable), and
    ``u = u* − K (z − z*)`` with K from :func:`lqr` on the state weight ``Cᵀ Q C (+ Q_state)``.

    Parameters
    ----------
    model : LinearModel (scaled coordinates)
    Q : float, (p,) or (p, p)
        Output weight (scaled outputs), symmetric PSD.
    R : float, (m,) or (m, m)
        Input weight (scaled inputs), symmetric PD.
    Q_state : float, (N,) or (N, N), optional
        Extra state weight (e.g. a small multiple of I when CᵀQC leaves unstable modes
        unobservable).
    regularization : float
        Tikhonov weight of the steady-state least-squares problem (relative to ‖M‖²).
    u_min, u_max : float or (m,), optional
        Physical saturation applied to the returned input.
    """

    def __init__(
        self,
        model,
        Q=1.0,
        R=1e-3,
        *,
        Q_state=None,
        regularization: float = 1e-10,
        u_min=None,
        u_max=None,
        check_stabilizable: bool = True,
    ):
        import scipy.linalg as sla

        self.model = _check_model(model)
        A = as_array(model.A, "model.A", ndim=2)
        B = as_array(model.B, "model.B", ndim=2)
        C = as_array(model.C, "model.C", ndim=2)
        N, m, p = A.shape[0], B.shape[1], C.shape[0]
        self.n_state, self.n_inputs, self.n_outputs = N, m, p
        Qy = _weight(Q, p, "Q", definite=False)
        Qz = C.T @ Qy @ C
        if Q_state is not None:
            Qz = Qz + _weight(Q_state, N, "Q_state", definite=False)
        Qz = 0.5 * (Qz + Qz.T)
        self.K, self.P, self.info = lqr(
            A, B, Qz, R, check_stabilizable=check_stabilizable, return_info=True
        )
        M = np.block([[A - np.eye(N), B], [C, np.zeros((p, m))]])
        eps = positive_float(regularization, "regularization", allow_zero=True) * max(
            1.0, np.linalg.norm(M, 2) ** 2
        )
        self._M = M
        self._chol = sla.cho_factor(M.T @ M + eps * np.eye(N + m))
        self.u_min = (
            None
            if u_min is None
            else np.broadcast_to(as_array(np.atleast_1d(u_min), "u_min", ndim=1), (m,)).copy()
        )
        self.u_max = (
            None
            if u_max is None
            else np.broadcast_to(as_array(np.atleast_1d(u_max), "u_max", ndim=1), (m,)).copy()
        )
        if self.u_min is not None and self.u_max is not None and (self.u_min > self.u_max).any():
            raise ValueError("u_min/u_max: u_min must be <= u_max")

    def target(self, reference):
        """Steady state ``(z*, u*)`` in scaled coordinates for a physical reference (p,)."""
        import scipy.linalg as sla

        r = as_array(reference, "reference", shape=(self.n_outputs,))
        rhs = np.concatenate([np.zeros(self.n_state), self.model.y_scaler.transform(r)])
        x = sla.cho_solve(self._chol, self._M.T @ rhs)
        return x[: self.n_state], x[self.n_state :]

    def feedback(self, z, reference) -> np.ndarray:
        """Physical input ``u = u* − K (z − z*)`` for lifted state z (scaled coordinates)."""
        zv = as_array(z, "z", shape=(self.n_state,))
        zs, us = self.target(reference)
        u = self.model.u_scaler.inverse_transform(us - self.K @ (zv - zs))
        if self.u_min is not None:
            u = np.maximum(u, self.u_min)
        if self.u_max is not None:
            u = np.minimum(u, self.u_max)
        return u

    def control(self, y_history, u_history, reference) -> np.ndarray:
        """Physical input from measured physical histories (see ``LinearModel.lift_history``)."""
        return self.feedback(self.model.lift_history(y_history, u_history), reference)
