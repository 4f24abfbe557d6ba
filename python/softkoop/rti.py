"""Real-time iteration MPC for any model of the model protocol (Diehl, Bock & Schlöder 2005).

One dense QP per sample on the model linearised along the shifted previous prediction:

1. ``ū`` = the previous optimal input sequence shifted by one stage (last stage repeated);
   ``z̄_0 = z_0`` and ``z̄_{k+1} = f(z̄_k, ū_k)`` (``model.step``);
2. ``model.linearize(z̄, ū)`` gives ``z_{k+1} ≈ A_k z_k + B_k u_k + c_k``,
   ``y_k ≈ C_k z_k + y0_k`` (exact on the trajectory, :mod:`softkoop.model_protocol`);
3. LTV condensing in C++ (``softkoop._core.control.condense_ltv``, Markov blocks per stage): with ``S_{k+1} = A_k S_k + [0 … B_k … 0]``,
   ``S_0 = 0`` and the free response ``s_{k+1} = A_k s_k + c_k``, ``s_0 = z_0``, the outputs are
   ``y_k = C_k S_k U + C_k s_k + y0_k``; the cost of :class:`softkoop.DenseMPC`
   (``Σ (y_i − r_i)ᵀ Q_i (y_i − r_i) + Σ u_iᵀ R u_i + Σ Δu_iᵀ R_Δ Δu_i``) then condenses to
   ``½ Uᵀ H U + fᵀ U`` with ``H = 2 (ΓᵀQ̄Γ + R̄ + DᵀR̄_ΔD)`` and
   ``f = 2 ΓᵀQ̄ (s̄ − r̄) − 2 DᵀR̄_Δ E₀ u_prev``;
4. the QP (box and Δu rows, stage-major as in the dense form) is solved by the dual active-set
   solver, warm-started from the previous working set shifted by one stage.

For a linear model the linearisation is the model itself and every step's QP is exactly the
one :class:`softkoop.DenseMPC` solves, so both return the same inputs to round-off.
Coordinates and units as in :mod:`softkoop.control`: weights and the lifted state are scaled,
references, bounds and returned inputs physical.

QP failures are counted (``qp_failures``) and the fallback is applied: the previous plan's
next input (shifted), clipped to the bounds; see docs/estimation.md.
"""

from __future__ import annotations

import time

import numpy as np

from softkoop._validation import as_array, positive_int

__all__ = ["RTIMPC", "condense_ltv"]


def condense_ltv(A, B, c, C, y0, z0):
    """Stacked output prediction of an affine time-varying model over T stages (C++).

    Parameters
    ----------
    A : (T, N, N), B : (T, N, m), c : (T, N), C : (T+1, p, N), y0 : (T+1, p)
        The linearisation (:class:`softkoop.model_protocol.Linearization`).
    z0 : (N,) initial state.

    Returns
    -------
    Gamma : (p·T, m·T)
        ``∂[y_1; …; y_T] / ∂[u_0; …; u_{T−1}]`` (block lower triangular).
    free : (p·T,)
        ``[y_1; …; y_T]`` for U = 0.
    """
    from softkoop import _core

    A = as_array(A, "A", ndim=3)
    T, N = A.shape[0], A.shape[1]
    B = as_array(B, "B", ndim=3, shape=(T, N, None))
    c = as_array(c, "c", shape=(T, N))
    C = as_array(C, "C", ndim=3, shape=(T + 1, None, N))
    y0 = as_array(y0, "y0", shape=(T + 1, C.shape[1]))
    z = as_array(z0, "z0", shape=(N,))
    Gamma, free = _core.control.condense_ltv(
        A.reshape(T * N, N),
        B.reshape(T * N, -1),
        np.ascontiguousarray(c.T),
        C.reshape(-1, N),
        np.ascontiguousarray(y0.T),
        z,
    )
    return np.asarray(Gamma), np.asarray(free)


class RTIMPC:
    """Real-time iteration MPC on a model of the model protocol.

    Parameters
    ----------
    model : object implementing :class:`softkoop.model_protocol.KoopmanModel`
    horizon, Q, R, Q_terminal, R_delta, u_min, u_max, du_max :
        As in :class:`softkoop.DenseMPC` (weights in scaled coordinates, bounds physical).
    max_iter : int
        Active-set iteration limit per QP.

    Attributes
    ----------
    qp_failures : int
    timings : dict of lists [s] per step: ``linearize``, ``condense``, ``qp``, ``total``.
    """

    def __init__(
        self,
        model,
        horizon: int = 25,
        Q=1.0,
        R=1e-3,
        Q_terminal=None,
        R_delta=None,
        *,
        u_min=None,
        u_max=None,
        du_max=None,
        max_iter: int = 2000,
    ):
        from softkoop.control import _weight
        from softkoop.model_protocol import check_model

        self.model = check_model(model)
        self.horizon = Nh = positive_int(horizon, "horizon")
        N, m, p = int(model.n_state), int(model.n_inputs), int(model.n_outputs)
        self.n_state, self.n_inputs, self.n_outputs = N, m, p
        Qy = _weight(Q, p, "Q", definite=False)
        Qt = Qy if Q_terminal is None else _weight(Q_terminal, p, "Q_terminal", definite=False)
        Rm = _weight(R, m, "R", definite=True)
        Rd = None if R_delta is None else _weight(R_delta, m, "R_delta", definite=False)
        self._Qk = np.repeat(Qy[None], Nh, axis=0)  # Q̄ is block diagonal: keep its blocks
        self._Qk[-1] = Qt
        D = np.eye(m * Nh) - np.eye(m * Nh, k=-m)  # ΔU = D U − E₀ u_prev
        self._H_input = np.kron(np.eye(Nh), Rm)
        self._Rbar = self._H_input.copy()  # the f term of an input target (solve_full)
        self._D, self._Rd = D, Rd
        if Rd is not None:
            Rdbar = np.kron(np.eye(Nh), Rd)
            self._H_input = self._H_input + D.T @ Rdbar @ D
            self._M3 = -2.0 * (D.T @ Rdbar)[:, :m]  # f term of u_prev
        else:
            self._M3 = None
        us = model.u_scaler
        self.u_min = self._bound(u_min, "u_min", -np.inf)
        self.u_max = self._bound(u_max, "u_max", np.inf)
        bad = np.flatnonzero(self.u_min > self.u_max)
        if bad.size:
            k = int(bad[0])
            raise ValueError(
                f"u_min/u_max: u_min[{k}] = {self.u_min[k]} > u_max[{k}] = {self.u_max[k]}"
            )
        self._lo_s, self._hi_s = us.transform(self.u_min), us.transform(self.u_max)
        self._du_s = None
        if du_max is not None:
            d = self._bound(du_max, "du_max", np.inf)
            if (d < 0).any():
                raise ValueError(f"du_max: entries must be >= 0 (got {d})")
            self._du_s = np.abs(us.transform_delta(d))
        rows = []  # stage-major: [box m | Δu m] per stage, as in the dense form
        for i in range(Nh):
            E = np.zeros((m, m * Nh))
            E[:, i * m : (i + 1) * m] = np.eye(m)
            rows.append(E)
            if self._du_s is not None:
                rows.append(D[i * m : (i + 1) * m])
        self._G = np.vstack(rows)
        self._rps = m * (2 if self._du_s is not None else 1)
        self.max_iter = positive_int(max_iter, "max_iter")
        self.reset()

    def _bound(self, v, name, default):
        """A physical bound: scalar or (m,), NaN rejected (the dense form's own rule)."""
        from softkoop.control import _MPCBase

        return _MPCBase._phys_bound(self, v, name, default)

    def reset(self) -> None:
        """Forget the plan, the histories, the warm start and the counters."""
        self._U = None
        self._warm: list = []
        self._y_hist: list | None = None
        self._u_hist: list = []
        self._u_prev = None
        self.qp_failures = 0
        self.last_status = None
        self.timings = {"linearize": [], "condense": [], "qp": [], "total": []}

    def _reference(self, reference):
        p, Nh = self.n_outputs, self.horizon
        r = as_array(reference, "reference", ndim=(1, 2))
        if r.shape not in ((p,), (Nh, p)):
            raise ValueError(f"reference: expected shape ({p},) or ({Nh}, {p}), got {r.shape}")
        return self.model.y_scaler.transform(np.broadcast_to(r, (Nh, p))).reshape(-1)

    def solve_full(self, z0, reference, u_prev=None, u_target=None):
        """One RTI step from lifted state ``z0`` (N,); returns the physical plan (horizon, m)
        and the QP status. ``u_prev`` (m,) physical: the input applied last (Δu rows/cost).
        ``u_target`` (m,) physical, optional: R then weighs ``u − u_target`` instead of u (the
        steady-state input of offset-free MPC: ``f −= 2 R̄ Ū_target``)."""
        from softkoop.control import DenseQP

        t0 = time.perf_counter()
        m, Nh = self.n_inputs, self.horizon
        z0 = as_array(z0, "z0", shape=(self.n_state,))
        r = self._reference(reference)
        known = u_prev is not None
        ups = (
            self.model.u_scaler.transform(as_array(u_prev, "u_prev", shape=(m,)))
            if known
            else np.zeros(m)
        )
        if self._U is None:
            Ubar = np.repeat(ups[None], Nh, axis=0)
        else:
            Ubar = np.vstack([self._U[1:], self._U[-1:]])
        Z = np.empty((Nh + 1, self.n_state))
        Z[0] = z0
        for k in range(Nh):
            Z[k + 1] = self.model.step(Z[k], Ubar[k])
        lin = self.model.linearize(Z, Ubar)
        t1 = time.perf_counter()
        Gam, free = condense_ltv(lin.A, lin.B, lin.c, lin.C, lin.y0, z0)
        p = self.n_outputs
        QG = np.einsum("kij,kjl->kil", self._Qk, Gam.reshape(Nh, p, -1)).reshape(Nh * p, -1)
        H = 2.0 * (Gam.T @ QG + self._H_input)
        f = 2.0 * QG.T @ (free - r)
        if self._M3 is not None and known:
            f = f + self._M3 @ ups
        if u_target is not None:
            ut = self.model.u_scaler.transform(as_array(u_target, "u_target", shape=(m,)))
            f = f - 2.0 * self._Rbar @ np.tile(ut, Nh)
        t2 = time.perf_counter()
        lo = np.empty(self._G.shape[0])
        hi = np.empty_like(lo)
        for i in range(Nh):
            b = i * self._rps
            lo[b : b + m], hi[b : b + m] = self._lo_s, self._hi_s
            if self._du_s is not None:
                if i == 0 and not known:
                    lo[b + m : b + 2 * m], hi[b + m : b + 2 * m] = -np.inf, np.inf
                else:
                    shift = ups if i == 0 else 0.0
                    lo[b + m : b + 2 * m] = shift - self._du_s
                    hi[b + m : b + 2 * m] = shift + self._du_s
        qp = DenseQP(0.5 * (H + H.T), self._G, max_iter=self.max_iter)
        sol = qp.solve(f, lo, hi, warm_start=self._warm)
        self.last_status = sol.status
        if sol.solved:
            U = sol.x.reshape(Nh, m)
            self._warm = [(row - self._rps, side) for row, side in sol.active if row >= self._rps]
        else:
            self.qp_failures += 1
            self._warm = []
            U = np.clip(Ubar, self._lo_s, self._hi_s)  # the shifted previous plan
        self._U = U
        t3 = time.perf_counter()
        tm = self.timings
        tm["linearize"].append(t1 - t0)
        tm["condense"].append(t2 - t1)
        tm["qp"].append(t3 - t2)
        tm["total"].append(t3 - t0)
        return self.model.u_scaler.inverse_transform(U), sol.status

    def control(self, y_measured, reference) -> np.ndarray:
        """Physical input u_k (m,) from the measured physical output y_k (p,); the controller
        keeps its own output and input histories for the model's lift."""
        p, m = self.n_outputs, self.n_inputs
        d = int(self.model.n_delays)
        y = as_array(y_measured, "y_measured", shape=(p,))
        if self._y_hist is None:
            self._y_hist = [y.copy() for _ in range(d + 1)]
            self._u_hist = [np.zeros(m) for _ in range(d)]
        else:
            self._y_hist = self._y_hist[1:] + [y.copy()]
        z0 = self.model.lift(np.array(self._y_hist), np.array(self._u_hist).reshape(d, m))
        U, _ = self.solve_full(z0, reference, self._u_prev)
        u = np.clip(U[0], self.u_min, self.u_max)
        self._u_prev = u
        if d:
            self._u_hist = self._u_hist[1:] + [u.copy()]
        return u.copy()
