"""Offset-free MPC: a Kalman filter with disturbance states, a steady-state target and a dense
MPC on the deviations from it (Pannocchia & Rawlings 2003; Maeder, Borrelli & Morari 2009).

At every sample, from the measured outputs and the controller's own inputs only:

1. :class:`~softkoop.estimation.KalmanFilter` updates ``(ẑ, d̂)`` from y_k and u_{k−1};
2. :class:`~softkoop.target.TargetCalculator` finds ``(z_s, u_s)`` with
   ``z_s = A z_s + B u_s + B_d d̂`` and ``C z_s + C_d d̂`` closest to the reference;
3. the condensed MPC of :mod:`softkoop.control` (same H, M₁, M₃ and constraint rows as
   :class:`~softkoop.control.DenseMPC`) is solved on the deviations ``δz = ẑ − z_s``,
   ``δu = u − u_s``: since the target absorbs ``B_d d̂``, ``δz⁺ = A δz + B δu`` and
   ``δy = C δz`` with reference 0, so ``f = M₁ δz₀ + M₃ δu_prev`` and the box rows become
   ``u_min − u_s ≤ δu_i ≤ u_max − u_s``; Δu rows are unchanged. The QP is warm-started from the
   previous working set shifted by one stage (``qp_method``: the dual or the primal-dual
   active-set method of :class:`~softkoop.control.DenseQP`; the latter when measurement noise
   moves many rows into and out of the working set every sample).

The input cost ``‖δu‖²_R`` penalises the distance to the target input, not to zero, so at a
reachable target the closed loop has no offset whatever R is (ibid., Theorem 1).

QP failures (status other than "solved") are counted in ``qp_failures`` and the fallback input
is applied: the unconstrained deviation optimum ``−H⁻¹f`` clipped to the box and to the Δu
bound (see docs/estimation.md).
"""

from __future__ import annotations

import time

import numpy as np

from softkoop._validation import as_array, positive_float, positive_int

__all__ = ["OffsetFreeMPC"]


class OffsetFreeMPC:
    """Model-only offset-free MPC: ``control(y_measured, reference) -> u``.

    Parameters
    ----------
    model : LinearModel
        Scaled-coordinate model with scalers and a lift (``lift_history``) to start the filter.
    horizon : int
        Prediction horizon (samples).
    Q, Q_terminal, R, R_delta : weights as in :class:`softkoop.DenseMPC` (scaled coordinates);
        R acts on ``u − u_s``.
    u_min, u_max, du_max : float or (m,), optional
        Physical input box and rate bound.
    disturbance : {"input", "output"} or (B_d, C_d)
        Disturbance model of the estimator (:mod:`softkoop.estimation`).
    estimator : dict, optional
        Extra keyword arguments of :class:`~softkoop.estimation.KalmanFilter` (W, V, W_d,
        residuals, time_varying).
    target_epsilon : float
        ε of the target calculator (scaled inputs).
    u_init : (m,) physical input assumed applied before the first call (default zeros).
    max_iter : int
        Active-set iteration limit per QP.
    qp_method : {"dual_active_set", "primal_dual"}
        The QP's active-set method (:class:`~softkoop.control.DenseQP`); both give the same
        input to the solver's tolerance. "primal_dual" pays when many inputs reach or leave
        their bounds between samples (noisy outputs, a small R).

    Attributes
    ----------
    qp_failures : int
        QP solves that did not return "solved" (the fallback was applied).
    timings : dict of lists [s]
        Per call: ``estimator``, ``target``, ``qp`` and ``total``.
    last_target : SteadyTarget
    """

    def __init__(
        self,
        model,
        horizon: int = 25,
        Q=1.0,
        R=1e-2,
        Q_terminal=None,
        R_delta=None,
        *,
        u_min=None,
        u_max=None,
        du_max=None,
        disturbance="output",
        estimator=None,
        target_epsilon: float = 1e-6,
        u_init=None,
        max_iter: int = 2000,
        qp_method: str = "dual_active_set",
    ):
        self._options = dict(
            horizon=horizon,
            Q=Q,
            R=R,
            Q_terminal=Q_terminal,
            R_delta=R_delta,
            u_min=u_min,
            u_max=u_max,
            du_max=du_max,
            disturbance=disturbance,
            estimator=dict(estimator or {}),
            target_epsilon=positive_float(target_epsilon, "target_epsilon"),
            max_iter=positive_int(max_iter, "max_iter"),
            qp_method=qp_method,
        )
        self._build(model)
        m = self.n_inputs
        self._u_init = np.zeros(m) if u_init is None else as_array(u_init, "u_init", shape=(m,))
        self.model_updates: list = []
        self.reset()

    def _build(self, model, estimator=None) -> None:
        """Condensed problem, QP, estimator and target calculator for ``model`` (``estimator``:
        an existing KalmanFilter already moved to ``model``, kept instead of a new one)."""
        from softkoop import _core
        from softkoop.control import DenseQP, _check_model, _MPCBase
        from softkoop.estimation import KalmanFilter
        from softkoop.target import TargetCalculator

        o = self._options
        self.model = _check_model(model)
        # _MPCBase normalises weights and physical bounds exactly as DenseMPC does.
        base = _MPCBase(
            model,
            o["horizon"],
            o["Q"],
            o["R"],
            o["Q_terminal"],
            o["u_min"],
            o["u_max"],
            o["du_max"],
            None,
            o["R_delta"],
        )
        self._base = base
        self.horizon = base.horizon
        self.n_state, self.n_inputs, self.n_outputs = base.n_state, base.n_inputs, base.n_outputs
        self.u_min, self.u_max = base.u_min, base.u_max
        A, B, C = (
            np.ascontiguousarray(model.A),
            np.ascontiguousarray(model.B),
            np.ascontiguousarray(model.C),
        )
        self._problem = _core.control.condense(
            A,
            B,
            C,
            base.Q,
            base.Q_terminal,
            base.R,
            base.R_delta,
            base._u_min_s,
            base._u_max_s,
            base._du_max_s,
            None,
            None,
            None,
            self.horizon,
        )
        pb = self._problem
        self._M1, self._M3 = np.asarray(pb.M1), np.asarray(pb.M3)
        self._rps = int(pb.rows_per_stage)
        self._n_box = self.n_inputs if base._has_box else 0
        G = np.asarray(pb.G)
        self._qp = DenseQP(
            np.asarray(pb.H),
            G if G.shape[0] else None,
            max_iter=o["max_iter"],
            method=o["qp_method"],
        )
        self.estimator = (
            KalmanFilter(model, disturbance=o["disturbance"], **o["estimator"])
            if estimator is None
            else estimator
        )
        self.target = TargetCalculator(
            model,
            self.estimator.B_d,
            self.estimator.C_d,
            Q=base.Q,
            epsilon=o["target_epsilon"],
            u_min=o["u_min"],
            u_max=o["u_max"],
        )

    def set_model(self, model, *, filter_gain: str = "dare") -> float:
        """Replace the model between samples (online adaptation); returns the rebuild time [s].

        The new model must have the same lifted state (same lift, N, m, p): the estimate
        ``(ẑ, d̂)`` is kept and the filter gain, the condensed matrices and the target
        calculator are rebuilt. ``filter_gain="dare"`` builds a new filter (its gain by the
        DARE, at once); ``"recursion"`` keeps the filter and moves its gain to the new model
        by the Riccati recursion, one covariance step per sample
        (:meth:`softkoop.estimation.KalmanFilter.set_model_matrices`: no DARE on the control
        path; the model must keep C). The warm start is dropped. Rebuild times are appended
        to ``model_updates``.
        """
        if filter_gain not in ("dare", "recursion"):
            raise ValueError(f"filter_gain: expected 'dare' or 'recursion', got {filter_gain!r}")
        tic = time.perf_counter()
        shapes = (np.shape(model.A), np.shape(model.B), np.shape(model.C))
        if shapes != (
            (self.n_state,) * 2,
            (self.n_state, self.n_inputs),
            (self.n_outputs, self.n_state),
        ):
            raise ValueError(
                f"model: expected A, B, C of shapes ({self.n_state}, {self.n_state}), "
                f"({self.n_state}, {self.n_inputs}), ({self.n_outputs}, {self.n_state}); "
                f"got {shapes}"
            )
        old = self.estimator
        # Keep the noise covariances (re-estimating them from data would dominate the rebuild).
        est = {k: v for k, v in self._options["estimator"].items() if k != "residuals"}
        self._options["estimator"] = {**est, "W": old.W, "V": old.V}
        if filter_gain == "recursion":
            old.set_model_matrices(model)
            self._build(model, estimator=old)
        else:
            self._build(model)
            if self._started:
                self.estimator.reset(old.z_hat, old.d_hat)
        self._warm = []
        dt = time.perf_counter() - tic
        self.model_updates.append(dt)
        return dt

    def reset(self) -> None:
        """Forget the estimate, the input history, the warm start and the counters."""
        d = int(getattr(self.model, "n_delays", 0))
        self._y_hist: list = []
        self._u_hist = [self._u_init.copy() for _ in range(d)]
        self._u_prev = self._u_init.copy()
        self._started = False
        self._warm: list = []
        self.qp_failures = 0
        self.last_target = None
        self.last_status = None
        self.timings = {"estimator": [], "target": [], "qp": [], "total": []}

    @property
    def u_prev(self) -> np.ndarray:
        """The physical input returned by the last call (``u_init`` before the first)."""
        return self._u_prev.copy()

    def _shift_warm(self, active):
        rps, out = self._rps, []
        for row, side in active:
            if row >= rps:
                out.append((row - rps, side))
        return out

    def control(self, y_measured, reference) -> np.ndarray:
        """Physical input u_k (m,) from the measured physical outputs y_k (p,) and a physical
        reference (p,) [m]. The controller keeps its own input history."""
        t0 = time.perf_counter()
        p, m = self.n_outputs, self.n_inputs
        y = as_array(y_measured, "y_measured", shape=(p,))
        r = as_array(reference, "reference", shape=(p,))
        kf = self.estimator
        if not self._started:
            d = int(getattr(self.model, "n_delays", 0))
            kf.reset_from_history(
                np.repeat(y[None], d + 1, axis=0), np.array(self._u_hist).reshape(d, m)
            )
            z_hat, d_hat = kf.z_hat, kf.d_hat
            self._started = True
        else:
            z_hat, d_hat = kf.update(y, self._u_prev)
        t1 = time.perf_counter()
        tgt = self.target(r, d_hat, self._u_prev, z_hat)
        self.last_target = tgt
        t2 = time.perf_counter()
        u_prev_s = self.model.u_scaler.transform(self._u_prev)
        dz = z_hat - tgt.z
        du_prev = u_prev_s - tgt.u_scaled
        f = self._M1 @ dz + self._M3 @ du_prev
        lo, hi = self._problem.bounds(dz, du_prev, True)
        lo, hi = np.array(lo), np.array(hi)
        if self._n_box:
            for i in range(self.horizon):
                s = slice(i * self._rps, i * self._rps + m)
                lo[s] -= tgt.u_scaled
                hi[s] -= tgt.u_scaled
        if lo.size:
            sol = self._qp.solve(f, lo, hi, warm_start=self._warm)
            self.last_status = sol.status
            if sol.solved:
                du0 = sol.x[:m]
                self._warm = self._shift_warm(sol.active)
            else:
                self.qp_failures += 1
                self._warm = []
                du0 = self._fallback(f, du_prev, tgt.u_scaled)
        else:
            du0 = self._qp.unconstrained(f)[:m]
            self.last_status = "solved"
        t3 = time.perf_counter()
        u = self.model.u_scaler.inverse_transform(tgt.u_scaled + du0)
        u = np.clip(u, self.u_min, self.u_max)  # round-off of the scaling only
        self._u_prev = u
        d = int(getattr(self.model, "n_delays", 0))
        if d:
            self._u_hist = self._u_hist[1:] + [u.copy()]
        tm = self.timings
        tm["estimator"].append(t1 - t0)
        tm["target"].append(t2 - t1)
        tm["qp"].append(t3 - t2)
        tm["total"].append(time.perf_counter() - t0)
        return u.copy()

    def _fallback(self, f, du_prev, u_s):
        """Unconstrained deviation optimum, clipped to the box and the Δu bound (scaled)."""
        du0 = self._qp.unconstrained(f)[: self.n_inputs]
        base = self._base
        if base._du_max_s is not None:
            du0 = np.clip(du0, du_prev - base._du_max_s, du_prev + base._du_max_s)
        if base._has_box:
            du0 = np.clip(du0, base._u_min_s - u_s, base._u_max_s - u_s)
        return du0
