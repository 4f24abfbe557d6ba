"""Closed loop on the physics plant, and the shape-control metrics (docs/theory/control.md §4).

A *plant* is anything with ``reset()``, ``step_sample(u) -> y`` (apply the physical inputs
``u`` (m,) for one sample period with a zero-order hold, return the measured outputs (p,)) and
``y`` (the current outputs): ``softkoop.rod`` simulators are plants. A *controller* is anything
with ``control(y_history, u_history, reference) -> u`` on physical histories, oldest first:
``y_history`` (n_delays + 1, p), ``u_history`` (n_delays, m); ``DenseMPC`` and the LQR tracker
are controllers. Nothing here knows the model that produced the controller.

Outputs are tracking-point positions, point-major: y = [x_0, y_0, z_0, x_1, ...] [m], so
``y.reshape(n_points, 3)`` are the points.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from softkoop._validation import as_array, positive_float, positive_int

__all__ = [
    "ClosedLoopResult",
    "IntegralAction",
    "FeedforwardTracker",
    "model_prediction_bias",
    "steady_gain",
    "gain_range_projection",
    "steady_gain_projection",
    "ramp_reference",
    "run_closed_loop",
    "tracking_rmse",
    "worst_rmse",
    "point_distance",
    "time_to_within",
    "grid_rmse_percent",
]


@dataclass
class ClosedLoopResult:
    """Everything recorded in a closed-loop run.

    Attributes
    ----------
    t : (T+1,) ndarray [s]
    y : (T+1, p) ndarray [m] measured outputs, y[0] before the first input.
    u : (T, m) ndarray, inputs applied over [t_k, t_{k+1}).
    reference : (p,) ndarray [m]
    solve_s : (T,) ndarray [s] wall time of each controller call.
    plant_s : (T,) ndarray [s] wall time of each plant sample.
    """

    t: np.ndarray
    y: np.ndarray
    u: np.ndarray
    reference: np.ndarray
    solve_s: np.ndarray
    plant_s: np.ndarray
    info: dict = field(default_factory=dict)

    def points(self) -> np.ndarray:
        """Tracking points over time, (T+1, n_points, 3) [m]."""
        return self.y.reshape(self.y.shape[0], -1, 3)


class IntegralAction:
    """Offset-free tracking around any controller: integrate the measured tracking error into a
    reference correction, ``c_{k+1} = c_k + gain·w·(r − y_k)``, and ask the inner controller
    for ``r + c``.

    A Koopman model of a nonlinear rod has a steady-state gain error, so a pure model-based
    controller settles off the reference; the integrator removes that offset on the physics
    plant (the outer loop of offset-free MPC). ``max_correction`` [m] bounds |c| per channel
    (anti-windup).

    With more tracked channels than inputs, an error component the inputs cannot remove at
    steady state would wind the integrator up to ``max_correction`` and bias the inner
    controller; ``projection`` (p, p), e.g. :func:`steady_gain_projection`, keeps only the
    error component in the range of the plant's steady-state gain.

    Parameters
    ----------
    controller : object with ``control(y_history, u_history, reference)``
    gain : float
        Integrator gain per sample (0 < gain ≤ 1; 0.1 closes ~10 % of the error per sample).
    weights : (p,) array_like, optional
        Channels to integrate (non-zero) — e.g. 0 on the clamped base point; default all.
    max_correction : float
        Bound on each channel's correction [m].
    projection : (p, p) array_like, optional
        Applied to the weighted error before integrating (default: none).
    """

    def __init__(
        self, controller, gain: float, weights=None, max_correction: float = 0.1, projection=None
    ):
        self.controller = controller
        self.gain = positive_float(gain, "gain")
        if self.gain > 1.0:
            raise ValueError(f"gain: must be in (0, 1], got {gain}")
        self.weights = (
            None if weights is None else (as_array(weights, "weights", ndim=1) != 0).astype(float)
        )
        self.max_correction = positive_float(max_correction, "max_correction")
        self.projection = None if projection is None else as_array(projection, "projection", ndim=2)
        if self.projection is not None and self.projection.shape[0] != self.projection.shape[1]:
            raise ValueError(
                f"projection: expected a square (p, p) matrix, got {self.projection.shape}"
            )
        self.correction = None
        for attr in ("model", "n_inputs"):
            if hasattr(controller, attr):
                setattr(self, attr, getattr(controller, attr))

    def reset(self) -> None:
        self.correction = None

    def control(self, y_history, u_history, reference):
        r = np.asarray(reference, dtype=np.float64)
        y = np.asarray(y_history, dtype=np.float64).reshape(-1, r.shape[0])[-1]
        if self.correction is None:
            self.correction = np.zeros_like(r)
        w = np.ones_like(r) if self.weights is None else self.weights
        e = w * (r - y)
        if self.projection is not None:
            if self.projection.shape[0] != r.shape[0]:
                raise ValueError(
                    f"projection: shape {self.projection.shape} does not match {r.shape[0]} outputs"
                )
            e = self.projection @ e
        self.correction = np.clip(
            self.correction + self.gain * e, -self.max_correction, self.max_correction
        )
        return self.controller.control(y_history, u_history, r + self.correction)


class FeedforwardTracker:
    """Track a known feedforward: its inputs open loop first, then a controller along its
    recorded plant response, corrected for the model's own prediction error along it.

    ``u_ff`` (T, m) is an input sequence whose response on the plant, ``y_ff`` (T+1, p), was
    recorded from the same initial state (e.g. the shot tip inputs held from rest: that hold
    already reaches the set point, faster than an MPC on an approximate model that is asked
    for a ramp or a step). For the first ``open_loop_steps`` samples the tracker applies
    ``u_ff`` as is; afterwards it asks the inner controller (a DenseMPC) for the previewed
    reference ``y_ff[k+1 : k+1+horizon]`` (the final ``reference`` beyond the end) minus
    ``bias[k]`` (:func:`model_prediction_bias`): the plant's response minus what the model
    predicts along the same trajectory, so that on the feedforward trajectory the inner
    controller's optimum is the feedforward itself (up to its input weights) and it only
    corrects deviations from it. An integrator (as in :class:`IntegralAction`) of the measured
    deviation from the recorded trajectory, ``y_ff[k] − y_k`` (the final reference beyond its
    end), removes what remains, from the switch on; integrating the distance to the final set
    point instead would wind up during the approach.

    Parameters
    ----------
    controller : object with ``control(y_history, u_history, reference)`` taking a
        (horizon, p) reference.
    u_ff : (T, m) array_like
        Feedforward inputs, applied over [t_k, t_{k+1}).
    y_ff : (T+1, p) array_like [m]
        The plant's outputs under ``u_ff`` from the run's initial state, y_ff[0] the initial.
    reference : (p,) array_like [m]
        The final set point (previewed beyond the end of ``y_ff``; the integrator's target).
    horizon : int
        Rows of the previewed reference the controller takes.
    bias : (T, horizon, p) array_like, optional
        Subtracted from the previewed reference at each sample (default: none).
    open_loop_steps : int
        Samples during which ``u_ff`` is applied without feedback.
    integral_gain : float
        Integrator gain per sample after the switch (0 = none).
    weights : (p,) array_like, optional
        Channels the integrator acts on (non-zero), default all.
    max_correction : float
        Anti-windup bound of the integral correction per channel [m].
    """

    def __init__(
        self,
        controller,
        u_ff,
        y_ff,
        reference,
        *,
        horizon: int,
        bias=None,
        open_loop_steps: int = 0,
        integral_gain: float = 0.0,
        weights=None,
        max_correction: float = 0.3,
    ):
        self.controller = controller
        self.u_ff = as_array(u_ff, "u_ff", ndim=2)
        T, m = self.u_ff.shape
        self.y_ff = as_array(y_ff, "y_ff", ndim=2)
        if self.y_ff.shape[0] != T + 1:
            raise ValueError(
                f"y_ff: expected {T + 1} rows (one more than u_ff), got {self.y_ff.shape[0]}"
            )
        p = self.y_ff.shape[1]
        self.reference = as_array(reference, "reference", shape=(p,))
        self.horizon = positive_int(horizon, "horizon")
        self.bias = None if bias is None else as_array(bias, "bias", shape=(T, self.horizon, p))
        self.open_loop_steps = positive_int(open_loop_steps, "open_loop_steps", minimum=0)
        self.integral_gain = float(integral_gain)
        if not 0.0 <= self.integral_gain <= 1.0:
            raise ValueError(f"integral_gain: must be in [0, 1], got {integral_gain}")
        self.weights = (
            np.ones(p)
            if weights is None
            else (as_array(weights, "weights", shape=(p,)) != 0).astype(float)
        )
        self.max_correction = positive_float(max_correction, "max_correction")
        self.n_inputs = m
        if hasattr(controller, "model"):
            self.model = controller.model
        self.reset()

    def reset(self) -> None:
        self.k = 0
        self.correction = np.zeros_like(self.reference)

    def previewed_reference(self, k: int) -> np.ndarray:
        """The (horizon, p) reference handed to the controller at sample ``k`` (before the
        integral correction)."""
        T = self.u_ff.shape[0]
        rows = np.arange(k + 1, k + 1 + self.horizon)
        R = np.where((rows <= T)[:, None], self.y_ff[np.minimum(rows, T)], self.reference[None])
        if self.bias is not None:
            R = R - self.bias[min(k, T - 1)]
        return R

    def control(self, y_history, u_history, reference=None):
        k = self.k
        self.k += 1
        if k < self.open_loop_steps:
            return self.u_ff[min(k, self.u_ff.shape[0] - 1)].copy()
        y = np.asarray(y_history, dtype=np.float64).reshape(-1, self.reference.shape[0])[-1]
        if self.integral_gain > 0:
            here = self.y_ff[k] if k <= self.u_ff.shape[0] else self.reference
            self.correction = np.clip(
                self.correction + self.integral_gain * self.weights * (here - y),
                -self.max_correction,
                self.max_correction,
            )
        return self.controller.control(
            y_history, u_history, self.previewed_reference(k) + self.correction[None]
        )


def model_prediction_bias(lm, y_ff, u_ff, horizon: int) -> np.ndarray:
    """How far a LinearModel's predictions along a recorded trajectory miss it: (T, horizon, p).

    ``bias[k, j] = y_ff[k+1+j] − ŷ_{k+1+j|k}``, where ŷ is ``lm`` lifted from the recorded
    history at sample k (before the run: y_ff[0] repeated and zero inputs, as
    :func:`run_closed_loop` starts) and rolled out under ``u_ff[k:]``; beyond the end the last
    input and output are held. See :class:`FeedforwardTracker`.
    """
    u_ff = as_array(u_ff, "u_ff", ndim=2)
    T, m = u_ff.shape
    y_ff = as_array(y_ff, "y_ff", shape=(T + 1, None))
    horizon = positive_int(horizon, "horizon")
    d = int(lm.n_delays)
    u_pad = np.vstack([np.zeros((d, m)), u_ff, np.repeat(u_ff[-1:], horizon, axis=0)])
    y_pad = np.vstack([np.repeat(y_ff[:1], d, axis=0), y_ff, np.repeat(y_ff[-1:], horizon, axis=0)])
    out = np.empty((T, horizon, y_ff.shape[1]))
    for k in range(T):
        z = lm.lift_history(y_pad[k : k + d + 1], u_pad[k : k + d])
        pred = lm.y_scaler.inverse_transform(
            lm.simulate(z, lm.u_scaler.transform(u_pad[k + d : k + d + horizon]))
        )
        out[k] = y_pad[k + d + 1 : k + d + 1 + horizon] - pred[1:]
    return out


def steady_gain(lm, *, n_samples: int = 300) -> np.ndarray:
    """Steady-state input gain (p, m) of a LinearModel in physical units: the output change of
    holding an input for ``n_samples`` samples, ``G = D_y C Σ_{k<n} A^k B D_u⁻¹`` (D: the
    scalers' half ranges)."""
    n_samples = positive_int(n_samples, "n_samples")
    A, B, C = np.asarray(lm.A), np.asarray(lm.B), np.asarray(lm.C)
    S = np.zeros_like(B)
    M = B.copy()
    for _ in range(n_samples):
        S += M
        M = A @ M
    return lm.y_scaler.half_range[:, None] * (C @ S) / lm.u_scaler.half_range[None, :]


def gain_range_projection(G, *, rtol: float = 1e-3) -> np.ndarray:
    """Orthogonal projector (p, p) onto the range of a gain G (p, m); singular values below
    ``rtol·σ_max`` are dropped (an empty G or a zero G gives the zero projector)."""
    G = np.asarray(G, dtype=np.float64)
    if G.size == 0:
        return np.zeros((G.shape[0], G.shape[0]))
    U, sv, _ = np.linalg.svd(G, full_matrices=False)
    keep = sv > rtol * (sv.max() if sv.max() > 0 else 1.0)
    Uk = U[:, keep]
    return Uk @ Uk.T


def steady_gain_projection(
    lm, weights=None, *, n_samples: int = 300, rtol: float = 1e-3
) -> np.ndarray:
    """Orthogonal projector (p, p) onto the range of a LinearModel's steady-state input gain.

    The gain of :func:`steady_gain`, restricted to the channels with non-zero ``weights``;
    singular values below ``rtol·σ_max`` are dropped. Used with :class:`IntegralAction` when
    there are more tracked outputs than inputs.
    """
    G = steady_gain(lm, n_samples=n_samples)
    p = G.shape[0]
    w = (
        np.ones(p)
        if weights is None
        else (as_array(weights, "weights", shape=(p,)) != 0).astype(float)
    )
    return gain_range_projection(w[:, None] * G, rtol=rtol)


def run_closed_loop(
    plant,
    controller,
    reference,
    *,
    n_steps: int,
    n_delays: int = 0,
    u_init=None,
    reset: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> ClosedLoopResult:
    """Run ``controller`` against ``plant`` for ``n_steps`` samples, recording everything.

    At every sample the controller sees the last ``n_delays + 1`` measured outputs and the
    last ``n_delays`` applied inputs (before the run, the plant's initial output repeated and
    ``u_init``, default zeros: the arm at rest), returns u_k, and the plant holds it for one
    sample period.

    Parameters
    ----------
    plant, controller : see the module docstring.
    reference : (p,) or (n_steps, p) array_like [m]
        A fixed reference, or one per sample (e.g. a ramp from the rest shape, see
        :func:`ramp_reference`); ``result.reference`` is the last one.
    n_steps : int
    n_delays : int
        Past samples the controller's lift needs (``LinearModel.n_delays``).
    u_init : (m,) array_like, optional
        Input assumed applied before the run.
    reset : bool
        Call ``plant.reset()`` first.
    progress : callable, optional
        ``progress(k, n_steps)`` after each sample.
    """
    n_steps = positive_int(n_steps, "n_steps")
    n_delays = positive_int(n_delays, "n_delays", minimum=0)
    if reset:
        plant.reset()
    y0 = np.array(plant.y, dtype=np.float64, copy=True)
    p = y0.shape[0]
    ref_in = as_array(reference, "reference", ndim=(1, 2))
    if ref_in.shape not in ((p,), (n_steps, p)):
        raise ValueError(
            f"reference: expected shape ({p},) or ({n_steps}, {p}), got {ref_in.shape}"
        )
    refs = np.broadcast_to(ref_in, (n_steps, p))
    ref = refs[-1]
    m = _n_inputs(plant, controller, u_init)
    u_prev = np.zeros(m) if u_init is None else as_array(u_init, "u_init", shape=(m,))
    y_hist = [y0.copy() for _ in range(n_delays + 1)]
    u_hist = [u_prev.copy() for _ in range(n_delays)]
    Y = np.empty((n_steps + 1, p))
    U = np.empty((n_steps, m))
    solve_s = np.empty(n_steps)
    plant_s = np.empty(n_steps)
    Y[0] = y0
    t0 = float(getattr(plant, "t", 0.0))
    dt = float(getattr(plant, "sample_dt", getattr(plant, "dt_sample", 0.01)))
    for k in range(n_steps):
        tic = time.perf_counter()
        u = np.asarray(
            controller.control(
                np.array(y_hist), np.array(u_hist).reshape(n_delays, m), refs[k].copy()
            ),
            dtype=np.float64,
        ).reshape(m)
        solve_s[k] = time.perf_counter() - tic
        if not np.all(np.isfinite(u)):
            raise RuntimeError(
                f"controller returned non-finite inputs at step {k} (t = {t0 + k * dt:.3f} s)"
            )
        tic = time.perf_counter()
        y = np.array(plant.step_sample(u), dtype=np.float64, copy=True).reshape(p)
        plant_s[k] = time.perf_counter() - tic
        U[k] = u
        Y[k + 1] = y
        y_hist = y_hist[1:] + [y]
        if n_delays:
            u_hist = u_hist[1:] + [u.copy()]
        if progress is not None:
            progress(k + 1, n_steps)
    t = t0 + dt * np.arange(n_steps + 1)
    return ClosedLoopResult(t=t, y=Y, u=U, reference=ref.copy(), solve_s=solve_s, plant_s=plant_s)


def ramp_reference(start, reference, n_steps: int, n_ramp: int) -> np.ndarray:
    """Per-sample references moving linearly from ``start`` to ``reference`` over ``n_ramp``
    samples, then holding it: (n_steps, p).

    Asking a Koopman-model controller for a far shape at once drives the plant through states
    where the model is poor; a ramp keeps it near the trajectory of steady states.
    """
    a = as_array(start, "start", ndim=1)
    b = as_array(reference, "reference", shape=a.shape)
    n_steps = positive_int(n_steps, "n_steps")
    n_ramp = positive_int(n_ramp, "n_ramp", minimum=0)
    s = np.minimum(1.0, np.arange(1, n_steps + 1) / max(n_ramp, 1)) if n_ramp else np.ones(n_steps)
    return a[None] + s[:, None] * (b - a)[None]


def _n_inputs(plant, controller, u_init) -> int:
    for obj, attr in ((plant, "n_inputs"), (controller, "n_inputs")):
        n = getattr(obj, attr, None)
        if n is not None:
            return int(n)
    model = getattr(controller, "model", None)
    if model is not None and getattr(model, "n_inputs", None) is not None:
        return int(model.n_inputs)
    if u_init is not None:
        return int(np.asarray(u_init).size)
    raise ValueError(
        "cannot tell the number of inputs: give the plant an n_inputs attribute or pass u_init"
    )


# --------------------------------------------------------------------------------------------
# Metrics
# --------------------------------------------------------------------------------------------


def _points(y, name: str) -> np.ndarray:
    a = as_array(y, name, ndim=(2, 3))
    if a.ndim == 2:
        if a.shape[1] % 3:
            raise ValueError(f"{name}: expected (T, 3·n_points) or (T, n_points, 3), got {a.shape}")
        a = a.reshape(a.shape[0], -1, 3)
    elif a.shape[2] != 3:
        raise ValueError(f"{name}: expected (T, n_points, 3), got {a.shape}")
    return a


def tracking_rmse(y, reference, *, window: int = 1) -> np.ndarray:
    """Per-tracking-point, per-axis RMSE [m] over the final ``window`` samples (tables 4.1/4.2).

    Parameters
    ----------
    y : (T, p) or (T, n_points, 3) array_like [m]
    reference : (p,) or (n_points, 3) array_like [m]
    window : int
        Number of final samples averaged; 1 = the final position only.

    Returns
    -------
    (n_points, 3) ndarray: RMSE in x, y, z for each tracking point.
    """
    P = _points(y, "y")
    R = as_array(reference, "reference").reshape(-1, 3)
    if R.shape[0] != P.shape[1]:
        raise ValueError(f"reference: {R.shape[0]} points but y has {P.shape[1]}")
    window = positive_int(window, "window")
    if window > P.shape[0]:
        raise ValueError(f"window: {window} samples requested but y has only {P.shape[0]}")
    err = P[-window:] - R[None]
    return np.sqrt(np.mean(err**2, axis=0))


def worst_rmse(rmse) -> float:
    """Largest per-axis RMSE over all tracking points [m] (thesis worst: 8.4 mm, C, TP6 y)."""
    return float(np.max(as_array(rmse, "rmse")))


def point_distance(y, target, *, index: int = -1) -> np.ndarray:
    """Euclidean distance [m] of tracking point ``index`` (default the tip) from ``target`` (3,)."""
    P = _points(y, "y")
    tgt = as_array(target, "target", shape=(3,))
    return np.linalg.norm(P[:, index] - tgt, axis=1)


def time_to_within(t, distance, tol: float = 0.01) -> float | None:
    """First time [s] after which ``distance`` stays ≤ ``tol`` until the end; None if never.

    Measured from t[0]. "Stays" is stricter than a first crossing: an overshoot that leaves
    the band again does not count.
    """
    t = as_array(t, "t", ndim=1)
    d = as_array(distance, "distance", shape=(t.shape[0],))
    tol = positive_float(tol, "tol")
    outside = np.nonzero(d > tol)[0]
    if outside.size == 0:
        return 0.0
    k = int(outside[-1]) + 1
    if k >= t.shape[0]:
        return None
    return float(t[k] - t[0])


def grid_rmse_percent(y, reference, edge_length: float, *, window: int = 1) -> float:
    """Grid steady-state RMSE over all tracking points as a percentage of the edge length.

    RMSE = sqrt(mean over final samples and points of |p − p_ref|²) (Euclidean per point).
    """
    P = _points(y, "y")
    R = as_array(reference, "reference").reshape(-1, 3)
    window = positive_int(window, "window")
    edge_length = positive_float(edge_length, "edge_length")
    err = P[-window:] - R[None]
    return float(100.0 * np.sqrt(np.mean(np.sum(err**2, axis=2))) / edge_length)
