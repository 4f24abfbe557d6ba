"""The plant's steady-state input map learnt online, and the target input it gives.

An identified linear model with more coordinates than inputs meets a reference only in the
least-squares sense on its own steady states, so every error of its steady-state gain becomes
an offset (or a slow integrator) of the offset-free MPC built on it (docs/estimation.md,
"Learnt steady-state gain"). :class:`SteadyGainLearner` takes the target *input* away from the
model's steady-state map:

* a Newton integrator on the measured error drives the target input,
  ``u_s ← u_s + α δ*``, ``δ* = argmin_{u_min ≤ u_s + δ ≤ u_max} ‖e − Ĝ δ‖²_Q + λ ‖δ‖²``
  with ``e = q_ref − q_k`` the error in the controlled coordinates and Ĝ the current estimate
  of the plant's steady-state gain ∂q_s/∂u (scaled coordinates); at a steady state of the loop
  the weighted error has no component the inputs can correct, whatever the model's gain;
* a secant (Broyden) update refines Ĝ from the loop's own settled operating points
  (Broyden 1965, "good" update): between two settled points (ū_a, q̄_a), (ū_b, q̄_b),
  ``Ĝ ← Ĝ + (Δq − Ĝ Δu) Δuᵀ / ‖Δu‖²``. A secant whose error ‖Δq − Ĝ Δu‖ exceeds
  ``max_secant_error · ‖Ĝ Δu‖`` is rejected: the operating point's map moved (a disturbance
  changed the offset, not the gain), and the new settled point becomes the base.

The model keeps predicting the transient: the MPC steers the model to its steady state at
``u_s`` (:meth:`softkoop.target.TargetCalculator.at_input`), and the filter's disturbance
estimate absorbs the model's steady-state error instead of moving the target.
"""

from __future__ import annotations

import numpy as np

from softkoop._validation import as_array, positive_float, positive_int

__all__ = ["SteadyGainLearner"]


def _bound(value, m: int, name: str) -> np.ndarray:
    """An input bound: a scalar, (1,) or (m,) of finite values, as (m,)."""
    b = as_array(value, name, ndim=(0, 1))
    if b.ndim == 1 and b.size not in (1, m):
        raise ValueError(f"{name}: expected a scalar or shape ({m},), got shape {b.shape}")
    return np.broadcast_to(b, (m,)).copy()


class SteadyGainLearner:
    """Newton integrator on the target input with a secant-learnt steady-state gain.

    Parameters
    ----------
    gain : (n_q, m) array
        Initial steady-state gain ∂q_s/∂u in physical units (e.g. the model's,
        :func:`softkoop.closed_loop.steady_gain`).
    q_half_range, u_half_range : (n_q,), (m,) arrays
        Scales of the coordinates and the inputs; the step and the gain work on scaled values.
    weights : float, (n_q,) or (n_q, n_q) array
        Q of the weighted error on the scaled coordinates (symmetric PSD).
    u_min, u_max : float or (m,) array
        Physical input bounds of the target input.
    rate : float
        α, the fraction of the Newton step taken per sample (0 < α ≤ 1).
    regularisation : float
        λ relative to the mean diagonal of ĜᵀQĜ: damps steps in the gain's weak directions.
    settle_samples : int
        Length of the window over which the loop must be settled for a secant point.
    settle_tol : float
        A window is settled when the means of every scaled coordinate and input moved less
        than this since the previous window.
    min_step : float
        Smallest ‖Δu‖ (scaled) between settled points for a secant update.
    max_secant_error : float
        Rejection threshold of a secant (module docstring).

    Attributes
    ----------
    gain : (n_q, m) physical gain in use; ``u_target`` the current target input (physical, or
    None before :meth:`start`); ``secant_updates`` / ``secant_rejections`` counters;
    ``qp_failures`` the Newton steps whose QP failed (the target input was kept).
    """

    def __init__(
        self,
        gain,
        q_half_range,
        u_half_range,
        *,
        weights=1.0,
        u_min=-1.0,
        u_max=1.0,
        rate: float = 0.05,
        regularisation: float = 1e-3,
        settle_samples: int = 20,
        settle_tol: float = 2e-3,
        min_step: float = 2e-3,
        max_secant_error: float = 0.5,
    ):
        from softkoop.control import _weight

        G = as_array(gain, "gain", ndim=2)
        n_q, m = G.shape
        self.n_coordinates, self.n_inputs = n_q, m
        self._hq = as_array(q_half_range, "q_half_range", shape=(n_q,))
        self._hu = as_array(u_half_range, "u_half_range", shape=(m,))
        if (self._hq <= 0).any() or (self._hu <= 0).any():
            raise ValueError("q_half_range/u_half_range: scales must be > 0")
        self._G0 = G / self._hq[:, None] * self._hu[None, :]  # scaled gain
        self.Q = _weight(weights, n_q, "weights", definite=False)
        self._lo = _bound(u_min, m, "u_min") / self._hu
        self._hi = _bound(u_max, m, "u_max") / self._hu
        if not (self._lo <= self._hi).all():
            raise ValueError("u_min/u_max: need u_min <= u_max")
        self.rate = positive_float(rate, "rate")
        if self.rate > 1.0:
            raise ValueError(f"rate: must be in (0, 1], got {rate}")
        lam = float(regularisation)
        if not lam >= 0:
            raise ValueError(f"regularisation: expected a number >= 0, got {regularisation!r}")
        self.regularisation = lam
        self.settle_samples = positive_int(settle_samples, "settle_samples")
        self.settle_tol = positive_float(settle_tol, "settle_tol")
        self.min_step = positive_float(min_step, "min_step")
        self.max_secant_error = positive_float(max_secant_error, "max_secant_error")
        self._Gs = self._G0.copy()
        self._factor()
        self.reset()

    @property
    def gain(self) -> np.ndarray:
        """The current steady-state gain estimate (n_q, m), physical units."""
        return self._Gs * self._hq[:, None] / self._hu[None, :]

    @property
    def u_target(self):
        return None if self._us is None else self._us * self._hu

    def _factor(self) -> None:
        """The Newton step's QP for the current gain (rebuilt only after a secant update)."""
        from softkoop.control import DenseQP

        m = self.n_inputs
        H = self._Gs.T @ self.Q @ self._Gs
        lam = self.regularisation * max(np.trace(H) / m, 1e-12)
        H = 0.5 * (H + H.T) + lam * np.eye(m)
        self._qp = DenseQP(H, np.eye(m))
        self._warm: list = []

    def reset(self) -> None:
        """Forget the target input, the settled points and the counters; the gain returns to
        its initial value."""
        if not np.array_equal(self._Gs, self._G0):
            self._Gs = self._G0.copy()
            self._factor()
        self._us = None
        self._window_q: list = []
        self._window_u: list = []
        self._settled = None  # (ū, q̄) of the last settled window, scaled
        self._last_mean = None  # (ū, q̄) of the previous window
        self.secant_updates = 0
        self.secant_rejections = 0
        self.qp_failures = 0

    def start(self, u_target) -> None:
        """Begin at the physical target input ``u_target`` (m,) (e.g. the model's own)."""
        u = as_array(u_target, "u_target", shape=(self.n_inputs,)) / self._hu
        self._us = np.clip(u, self._lo, self._hi)

    def step(self, q, q_ref, u_applied) -> np.ndarray:
        """One sample: learn from the measured coordinates ``q`` (n_q,) and the input applied
        before them ``u_applied`` (m,), and return the new physical target input (m,)."""
        if self._us is None:
            raise RuntimeError("SteadyGainLearner.step: call start(u_target) first")
        n_q, m = self.n_coordinates, self.n_inputs
        qs = as_array(q, "q", shape=(n_q,)) / self._hq
        es = as_array(q_ref, "q_ref", shape=(n_q,)) / self._hq - qs
        self._secant(qs, as_array(u_applied, "u_applied", shape=(m,)) / self._hu)
        f = -(self._Gs.T @ (self.Q @ es))
        sol = self._qp.solve(f, self._lo - self._us, self._hi - self._us, warm_start=self._warm)
        if sol.solved:
            self._warm = sol.active
            self._us = np.clip(self._us + self.rate * sol.x, self._lo, self._hi)
        else:  # keep the target input; the next sample retries from a cold start
            self._warm = []
            self.qp_failures += 1
        return self._us * self._hu

    def _secant(self, qs, us) -> None:
        """Collect the window; on a settled window, a Broyden update against the last one."""
        self._window_q.append(qs)
        self._window_u.append(us)
        if len(self._window_q) < self.settle_samples:
            return
        qm = np.mean(self._window_q, axis=0)
        um = np.mean(self._window_u, axis=0)
        self._window_q, self._window_u = [], []
        previous, self._last_mean = self._last_mean, (um, qm)
        # settled: the window means moved less than settle_tol since the previous window (the
        # mean over a window averages the arm's ringing, which a spread test would not)
        if previous is None or (
            np.abs(qm - previous[1]).max() > self.settle_tol
            or np.abs(um - previous[0]).max() > self.settle_tol
        ):
            return
        if self._settled is None:
            self._settled = (um, qm)
            return
        du, dq = um - self._settled[0], qm - self._settled[1]
        if np.linalg.norm(du) < self.min_step:
            return
        pred = self._Gs @ du
        miss = dq - pred
        self._settled = (um, qm)
        if np.linalg.norm(miss) > self.max_secant_error * np.linalg.norm(pred):
            self.secant_rejections += 1
            return
        self._Gs = self._Gs + np.outer(miss, du) / (du @ du)
        self.secant_updates += 1
        self._factor()
