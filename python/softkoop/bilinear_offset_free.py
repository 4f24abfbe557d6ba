"""Offset-free MPC on a bilinear model, by real-time iteration (docs/estimation.md, "Bilinear
offset-free MPC").

The bilinear model ``z⁺ = A z + B u + Σ_j u_j H_j z`` (:class:`softkoop.bilinear.BilinearModel`,
scaled coordinates) lets the input's effect depend on the state, as a follower load's does. The
controller keeps the structure of :class:`softkoop.offset_free.OffsetFreeMPC` (filter with an
output disturbance, steady-state target, MPC that steers to the target) and replaces each
linear-model step by the model linearised where it is used (the linearisation of
:meth:`~softkoop.bilinear.BilinearModel.linearize`, ``A(ū) = A + Σ_j ū_j H_j``,
``B(z̄) = B + [H_1 z̄ … H_m z̄]``, ``c = −Σ_j ū_j H_j z̄``):

1. **Filter**: a time-varying Kalman filter (:class:`~softkoop.estimation.KalmanFilter` with
   ``time_varying=True``) on the model linearised at the current estimate: from ``(ẑ_{k−1},
   u_{k−1})`` its prediction ``A(u) ẑ + B(ẑ) u + c`` is the bilinear step f(ẑ, u) itself, and
   the covariance is propagated with the local ``A(u)``. Disturbance: an output bias d on
   every output (``C_d = I``, ``B_d = 0``). The filter starts from the filtered covariance of
   the steady-state (DARE) filter of the linear part, so for H = 0 its gain is that filter's
   gain at every step.
2. **Target**: the target QP of :class:`~softkoop.target.TargetCalculator` on the
   steady-state equations linearised once per sample, at the previous target ``(z̄_s, ū_s)``
   (at the first sample: the current estimate and the input in use):
   ``z_s = A(ū) z_s + B(z̄) u_s + c``, with ``C z_s + d̂`` closest to the reference within the
   input bounds (``‖·‖²_Q + ε ‖u_s − u_prev‖²``; the invariant coordinates pinned). With
   ``I − A(ū)`` invertible on the estimated coordinates, ``z_s = G u_s + z_0`` by one LU
   solve and the QP has the m inputs as its only variables (no SVD on the control path);
   otherwise the TargetCalculator's null-space form is built for that sample, c entering it
   as a known disturbance column. That is one Newton step per sample on the bilinear
   steady-state equations ``z = A z + B u + Σ_j u_j H_j z``: the linearised equations hold
   exactly at their linearisation point, so with a held reference the targets converge to a
   steady state of the bilinear model itself.
3. **MPC**: :class:`softkoop.rti.RTIMPC` on the bilinear model from ẑ: one QP per sample on the
   model linearised along the shifted previous plan, the reference ``C z_s`` on every stage,
   R on ``u − u_s`` (``u_target``) and R_Δ on Δu, as the deviation form of OffsetFreeMPC.

For H = 0 every step is the linear :class:`~softkoop.offset_free.OffsetFreeMPC`'s (same filter
gain, target and QP), so both return the same inputs to round-off (tests).
"""

from __future__ import annotations

import time

import numpy as np

from softkoop._validation import as_array, positive_float, positive_int

__all__ = ["BilinearOffsetFreeMPC"]


class BilinearOffsetFreeMPC:
    """Model-only offset-free RTI MPC on a bilinear model: ``control(y_measured, reference) ->
    u`` (module docstring).

    Parameters
    ----------
    model : softkoop.bilinear.BilinearModel
        Scaled-coordinate bilinear model with scalers and a lift (``lift_history``).
    horizon : int
        Prediction horizon (samples).
    Q, Q_terminal, R, R_delta : weights as in :class:`softkoop.DenseMPC` (scaled coordinates);
        R acts on ``u − u_s``.
    u_min, u_max, du_max : float or (m,), optional
        Physical input box and rate bound.
    estimator : dict, optional
        Extra keyword arguments of :class:`~softkoop.estimation.KalmanFilter` (W, V, W_d,
        residuals). ``residuals`` give W from the bilinear one-step residuals.
    target_epsilon : float
        ε of the target calculator (scaled inputs).
    target_step : float, optional
        Trust region of the target's Newton step: ``|u_s − ū_s| ≤ target_step`` per input
        and sample (scaled inputs; module docstring). None: no trust region.
    u_init : (m,) physical input assumed applied before the first call (default zeros).
    max_iter : int
        Active-set iteration limit per QP.

    Attributes
    ----------
    estimator : KalmanFilter (time-varying); mpc : RTIMPC; target : the TargetCalculator of
        the last sample that needed the null-space form (else None; :meth:`_target`).
    qp_failures : int
        The MPC's failed QPs plus the targets whose QP did not solve.
    timings : dict of lists [s]
        Per call: ``estimator``, ``target``, ``qp`` (the whole RTI step: linearisation,
        condensing and QP) and ``total``.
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
        estimator=None,
        target_epsilon: float = 1e-6,
        target_step: float | None = 0.1,
        u_init=None,
        max_iter: int = 2000,
    ):
        from softkoop.control import _weight
        from softkoop.estimation import KalmanFilter
        from softkoop.rti import RTIMPC

        H = getattr(model, "H", None)
        if H is None or np.ndim(H) != 3:
            raise TypeError(
                "model: expected a softkoop.bilinear.BilinearModel (with H of shape (m, N, N)), "
                f"got {type(model).__name__}"
            )
        est = dict(estimator or {})
        if "time_varying" in est or "disturbance" in est or "P0" in est:
            raise ValueError(
                "estimator: time_varying, disturbance and P0 are set by the controller (a "
                "time-varying filter with an output disturbance); pass W, V, W_d or residuals"
            )
        self.model = model
        self.mpc = RTIMPC(
            model,
            horizon,
            Q,
            R,
            Q_terminal,
            R_delta,
            u_min=u_min,
            u_max=u_max,
            du_max=du_max,
            max_iter=max_iter,
        )
        self.horizon = self.mpc.horizon
        self.n_state, self.n_inputs, self.n_outputs = (
            self.mpc.n_state,
            self.mpc.n_inputs,
            self.mpc.n_outputs,
        )
        self.u_min, self.u_max = self.mpc.u_min, self.mpc.u_max
        self.estimator = KalmanFilter(model, disturbance="output", time_varying=True, **est)
        kf = self.estimator
        # the steady-state filter's filtered covariance: the fixed point of the time-varying
        # recursion on the linear part
        P = kf.P - kf.L @ (kf.C_a @ kf.P)
        self._P_start = 0.5 * (P + P.T)
        self._Q = _weight(Q, self.n_outputs, "Q", definite=False)
        self._target_options = dict(
            Q=self._Q,
            epsilon=positive_float(target_epsilon, "target_epsilon"),
            u_min=u_min,
            u_max=u_max,
        )
        self.target = None
        self.target_step = (
            None if target_step is None else positive_float(target_step, "target_step")
        )
        self._tracked = np.diag(self._Q) > 0  # the channels the target's residual counts
        self._u_lo = model.u_scaler.transform(self.u_min)
        self._u_hi = model.u_scaler.transform(self.u_max)
        m = self.n_inputs
        self._u_init = np.zeros(m) if u_init is None else as_array(u_init, "u_init", shape=(m,))
        self.max_iter = positive_int(max_iter, "max_iter")
        self.reset()

    def reset(self) -> None:
        """Forget the estimate, the plan, the input history, the targets and the counters."""
        d = int(self.model.n_delays)
        self.mpc.reset()
        self._u_hist = [self._u_init.copy() for _ in range(d)]
        self._u_prev = self._u_init.copy()
        self._started = False
        self._target_failures = 0
        self.last_target = None
        self.last_status = None
        self.timings = {"estimator": [], "target": [], "qp": [], "total": []}

    @property
    def u_prev(self) -> np.ndarray:
        """The physical input returned by the last call (``u_init`` before the first)."""
        return self._u_prev.copy()

    @property
    def qp_failures(self) -> int:
        return self.mpc.qp_failures + self._target_failures

    def _linearised(self, z, u_scaled):
        """``(A(u), B(z), c)`` of the model linearised at ``z`` (N,), scaled ``u`` (m,)."""
        lin = self.model.linearize(np.stack([z, z]), u_scaled[None])
        return lin.A[0], lin.B[0], lin.c[0]

    def _target(self, r, d_hat, z_hat):
        """The steady-state target of the equations linearised at the previous target."""
        md = self.model
        if self.last_target is None:
            z_bar, u_bar = z_hat, md.u_scaler.transform(self._u_prev)
        else:
            z_bar, u_bar = self.last_target.z, self.last_target.u_scaled
        A, B, c = self._linearised(z_bar, u_bar)
        try:
            tgt = self._reduced_target(A, B, c, r, d_hat, z_hat, u_bar)
        except np.linalg.LinAlgError:
            tgt = self._null_space_target(A, B, c, r, d_hat, z_hat)
        if tgt.status != "solved":
            self._target_failures += 1
        return tgt

    def _reduced_target(self, A, B, c, r, d_hat, z_hat, u_bar):
        """The target QP in u_s alone: with I − A(ū) invertible on the estimated (free)
        coordinates, the steady state is ``z_s = G u_s + z_0`` (one LU solve), which leaves
        m variables and the box (an integrating mode raises LinAlgError: the null-space
        form is used instead)."""
        from softkoop.control import DenseQP
        from softkoop.target import REACHABLE_TOL_M, SteadyTarget

        kf, md = self.estimator, self.model
        f, fx, m = kf.free, kf.fixed, self.n_inputs
        zc = z_hat[fx]
        rhs = np.column_stack([B[f], A[np.ix_(f, fx)] @ zc + c[f] + kf.B_d[f] @ d_hat])
        X = np.linalg.solve(np.eye(f.size) - A[np.ix_(f, f)], rhs)
        if not np.all(np.isfinite(X)):
            raise np.linalg.LinAlgError("I - A(u) is singular on the free coordinates")
        C = md.C
        K = C[:, f] @ X[:, :m]  # d y_s / d u_s (scaled)
        rs = md.y_scaler.transform(r)
        y0 = C[:, f] @ X[:, m] + C[:, fx] @ zc + kf.C_d @ d_hat
        eps = self._target_options["epsilon"]
        up = md.u_scaler.transform(self._u_prev)
        QK = self._Q @ K
        H = 2.0 * (K.T @ QK + eps * np.eye(m))
        H = 0.5 * (H + H.T)
        # near an eigenvalue 1 of A(ū) the steady gain K is large along one direction: a
        # floor on the smallest eigenvalue (relative, as TargetCalculator's) keeps H
        # numerically definite; it is added only when needed
        ev = np.linalg.eigvalsh(H)
        if ev[0] < 1e-10 * ev[-1]:
            H = H + (1e-10 * ev[-1] - ev[0]) * np.eye(m)
        g = 2.0 * (QK.T @ (y0 - rs) - eps * up)
        lo, hi = self._u_lo, self._u_hi
        if self.target_step is not None:
            lo = np.maximum(lo, np.minimum(u_bar - self.target_step, hi))
            hi = np.minimum(hi, np.maximum(u_bar + self.target_step, lo))
        sol = DenseQP(H, np.eye(m)).solve(g, lo, hi)
        us = sol.x
        z = np.empty(self.n_state)
        z[f] = X[:, :m] @ us + X[:, m]
        z[fx] = zc
        y = md.y_scaler.inverse_transform(K @ us + y0)
        err = np.abs(y - r)[self._tracked]
        residual = float(err.max()) if err.size else 0.0
        return SteadyTarget(
            z=z,
            u=md.u_scaler.inverse_transform(us),
            u_scaled=us,
            y=y,
            reachable=bool(sol.solved and residual <= REACHABLE_TOL_M),
            residual_m=residual,
            status=sol.status,
        )

    def _null_space_target(self, A, B, c, r, d_hat, z_hat):
        """The target by :class:`~softkoop.target.TargetCalculator` (SVD null space of the
        linearised equations), c as a known disturbance column."""
        from softkoop.linear_model import LinearModel
        from softkoop.target import TargetCalculator

        md, kf = self.model, self.estimator
        local = LinearModel(A, B, md.C, y_scaler=md.y_scaler, u_scaler=md.u_scaler)
        self.target = TargetCalculator(
            local,
            np.hstack([kf.B_d, c[:, None]]),
            np.hstack([kf.C_d, np.zeros((self.n_outputs, 1))]),
            **self._target_options,
        )
        return self.target(r, np.append(d_hat, 1.0), self._u_prev, z_hat)

    def control(self, y_measured, reference) -> np.ndarray:
        """Physical input u_k (m,) from the measured physical outputs y_k (p,) and a physical
        reference (p,). The controller keeps its own input history."""
        t0 = time.perf_counter()
        p, m = self.n_outputs, self.n_inputs
        md, kf = self.model, self.estimator
        y = as_array(y_measured, "y_measured", shape=(p,))
        r = as_array(reference, "reference", shape=(p,))
        d = int(md.n_delays)
        if not self._started:
            z0 = md.lift_history(
                np.repeat(y[None], d + 1, axis=0), np.array(self._u_hist).reshape(d, m)
            )
            kf.reset(z0, P0=self._P_start)
            self._started = True
        else:
            A, B, c = self._linearised(kf.z_hat, md.u_scaler.transform(self._u_prev))
            kf.update(y, self._u_prev, A=A, B=B, c=c)
        z_hat, d_hat = kf.z_hat, kf.d_hat
        t1 = time.perf_counter()
        tgt = self._target(r, d_hat, z_hat)
        self.last_target = tgt
        t2 = time.perf_counter()
        # the target's model output on every stage: the deviation cost of OffsetFreeMPC
        r_stage = md.y_scaler.inverse_transform(md.C @ tgt.z)
        U, status = self.mpc.solve_full(z_hat, r_stage, self._u_prev, u_target=tgt.u)
        self.last_status = status
        t3 = time.perf_counter()
        u = np.clip(U[0], self.u_min, self.u_max)  # round-off of the scaling only
        self._u_prev = u
        if d:
            self._u_hist = self._u_hist[1:] + [u.copy()]
        tm = self.timings
        tm["estimator"].append(t1 - t0)
        tm["target"].append(t2 - t1)
        tm["qp"].append(t3 - t2)
        tm["total"].append(time.perf_counter() - t0)
        return u.copy()
