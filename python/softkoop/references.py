"""Reachable references on the physics: steady states, steady-state gains, shooting, force fits.

A target shape (a letter, a tip point, a grid surface) is in general no equilibrium of the
plant. The functions here turn it into one the controller can track: constant inputs whose
steady state on the physics is as close to the target as the inputs allow, and that steady
state as the reference, with its residual to the target reported, never hidden
(docs/shape_control.md, "Reference shapes").

* Rods and arms (:func:`shoot_on_physics`): Gauss–Newton shooting on the physics steady state
  (:func:`softkoop.shapes.shoot`), optionally warm-started on an identified model
  (:func:`model_steady`), then a long hold on the plant itself.
* Grids (:func:`shoot_grid`): the steady state under constant per-rod forces is close to linear
  in the forces for deflections small next to the rod length, so one central-difference
  Jacobian ``G`` of the steady state (2·m + 1 holds shared by every shape,
  :func:`steady_state_gain`) turns the fit into a bounded ridge least-squares problem
  (:func:`fit_forces`); quasi-Newton corrections with the same ``G`` then remove what the
  linearisation missed, one hold per shape each. The ridge term stops the fit from buying
  millimetres with antagonistic full-scale forces on neighbouring rods; fitting inside a box
  below the controller's bound leaves the controller headroom to reject the model's error.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from softkoop._validation import as_array, positive_float, positive_int

__all__ = [
    "SteadyStateGain",
    "steady_state_gain",
    "fit_forces",
    "shoot_grid",
    "model_steady",
    "shoot_on_physics",
]


def model_steady(lm, rest_y: np.ndarray, n_samples: int) -> Callable[[np.ndarray], np.ndarray]:
    """``steady(U)`` on a LinearModel: hold each constant input for ``n_samples`` from the lift
    of the rest outputs (cheap: no physics), e.g. a warm start for :func:`shoot_on_physics`.

    Parameters
    ----------
    lm : LinearModel
    rest_y : (p,) array_like
        Physical outputs at rest [m], repeated as the delay history of the lift.
    n_samples : int
        Samples each constant input is held.

    Returns
    -------
    callable
        ``steady(U)``: (B, m) physical constant inputs -> (B, p / 3, 3) physical outputs [m].
    """
    d = int(lm.n_delays)
    z = lm.lift_history(np.repeat(rest_y.reshape(1, -1), d + 1, axis=0), np.zeros((d, lm.n_inputs)))
    # z_n = A^n z0 + (sum_{k<n} A^k) B u for a held u: precompute both once, then each
    # evaluation is one small product.
    S = np.zeros_like(lm.B)
    M = lm.B.copy()
    for _ in range(n_samples):
        S += M
        M = lm.A @ M
        z = lm.A @ z
    CS, Cz = lm.C @ S, lm.C @ z

    def steady(U):
        Us = lm.u_scaler.transform(np.atleast_2d(U))
        Y = lm.y_scaler.inverse_transform(Cz[None] + Us @ CS.T)
        return Y.reshape(Us.shape[0], -1, 3)

    return steady


def shoot_on_physics(
    steady,
    target,
    weights,
    *,
    bounds,
    tolerance_m: float,
    max_iterations: int,
    final_settle_s: float,
    threads: int = 1,
    warm_steady=None,
    warm_bounds=None,
    warm_iterations: int = 40,
    good_enough_m: float | None = None,
    progress: Callable[[int, float], None] | None = None,
):
    """A reachable reference for ``target``: constant inputs found by shooting on the physics,
    the reference the plant's own steady state under them.

    Three steps: an optional warm start by shooting on a cheap model (``warm_steady``, e.g.
    :func:`model_steady`), Gauss–Newton shooting on ``steady`` (:func:`softkoop.shapes.shoot`),
    then a long hold of the found inputs on ``steady.model`` with its own damping (the search may
    run on a strongly damped copy, which moves equilibria not at all but settles faster). The
    residuals reported are those of that final hold, never of the search.

    Parameters
    ----------
    steady : softkoop.shapes.RodSteadyState
        Steady states of the physics used by the search.
    target : (n_points, 3) array_like
        Target positions [m].
    weights : (n_points,) array_like
        Per-point weights of the fit (0: not fitted, e.g. the clamped base).
    bounds : (low, high)
        Input box of the physics search.
    tolerance_m : float
        Weighted RMS residual below which the target counts as reachable [m].
    max_iterations : int
        Gauss–Newton iterations on the physics.
    final_settle_s : float
        Hold time of the final steady state that becomes the reference [s].
    threads : int
        Threads of the final hold.
    warm_steady : callable, optional
        ``steady(U)`` of a cheap model for the warm start (none: start from zero inputs).
    warm_bounds : (low, high), optional
        Input box of the warm-start search (default ``bounds``).
    warm_iterations : int
        Iterations of the warm-start search.
    good_enough_m : float, optional
        Skip the physics search when the warm start is already this close [m].
    progress : callable, optional
        ``progress(n_evaluations, residual)`` during the physics search.

    Returns
    -------
    softkoop.shapes.ShootingResult
        ``info`` adds ``model_residual_rmse_m`` and ``warm_start_physics_residual_rmse_m`` (with a
        warm start), ``search_drift_m``, ``reference_drift_m`` and ``search_vs_final_m``.
    """
    from softkoop import shapes

    n_in = steady.n_inputs
    weights = np.asarray(weights, dtype=np.float64)
    u0 = None
    info = {}
    if warm_steady is not None:
        warm = shapes.shoot(
            warm_steady,
            target,
            n_inputs=n_in,
            weights=weights,
            tolerance_m=tolerance_m,
            max_iterations=warm_iterations,
            bounds=bounds if warm_bounds is None else warm_bounds,
        )
        u0 = warm.u
        info["model_residual_rmse_m"] = warm.residual_rmse_m
    res = shapes.shoot(
        steady,
        target,
        n_inputs=n_in,
        weights=weights,
        u0=u0,
        tolerance_m=tolerance_m,
        max_iterations=max_iterations,
        bounds=bounds,
        good_enough_m=good_enough_m,
        progress=progress,
    )
    if u0 is not None:
        start = steady(u0[None])[0]
        dist = np.linalg.norm(start - target, axis=1)
        info["warm_start_physics_residual_rmse_m"] = float(
            np.sqrt(np.sum(weights * dist**2) / np.sum(weights))
        )
    final = shapes.RodSteadyState(
        steady.model, damping_constant=None, settle_s=final_settle_s, threads=threads
    )
    ref = final(res.u[None])[0]
    info.update(
        search_drift_m=steady.drift_m,
        reference_drift_m=final.drift_m,
        search_vs_final_m=float(np.abs(ref - res.reference).max()),
    )
    res.reference = ref
    dist = np.linalg.norm(ref - target, axis=1)
    res.residual_rmse_m = float(np.sqrt(np.sum(weights * dist**2) / np.sum(weights)))
    res.max_residual_m = float(dist[weights > 0].max())
    res.reachable = res.residual_rmse_m <= res.tolerance_m
    res.info.update(info)
    return res


@dataclass
class SteadyStateGain:
    """Linearisation of the steady state P(u) ≈ rest + G u around u = 0.

    Attributes
    ----------
    rest : (n_points, 3) ndarray
        Steady tracking points without input [m].
    G : (3·n_points, m) ndarray
        dP/du [m per input unit], rows point-major (x0, y0, z0, x1, ...).
    step : float
        Central-difference step (input units).
    n_evaluations : int
        Steady-state holds spent (2·m + 1).
    """

    rest: np.ndarray
    G: np.ndarray
    step: float
    n_evaluations: int

    @property
    def n_inputs(self) -> int:
        return int(self.G.shape[1])

    def predict(self, u) -> np.ndarray:
        """Linearised steady state (n_points, 3) [m] for constant inputs ``u`` (m,)."""
        u = as_array(u, "u", shape=(self.n_inputs,))
        return self.rest + (self.G @ u).reshape(-1, 3)


def steady_state_gain(
    steady: Callable[[np.ndarray], np.ndarray], n_inputs: int, *, step: float = 0.5
) -> SteadyStateGain:
    """Central-difference Jacobian of ``steady(U)`` at u = 0, in one batch of 2·m + 1 holds.

    Parameters
    ----------
    steady : callable
        ``steady(U)``: (B, m) constant inputs → (B, n_points, 3) steady positions [m], e.g.
        :class:`softkoop.shapes.RodSteadyState` (which runs the batch on threads).
    n_inputs : int
    step : float
        Difference step in input units. A central difference cancels the even (quadratic) part
        of the response, so a large step (0.5 of the unit box) is accurate and far above the
        settling noise of the holds.
    """
    m = positive_int(n_inputs, "n_inputs")
    h = positive_float(step, "step")
    U = np.vstack([np.zeros(m), h * np.eye(m), -h * np.eye(m)])
    P = np.asarray(steady(U), dtype=np.float64)
    if P.ndim != 3 or P.shape[0] != 2 * m + 1 or P.shape[2] != 3:
        raise ValueError(f"steady: expected output shape ({2 * m + 1}, n_points, 3), got {P.shape}")
    n = P.shape[1]
    G = ((P[1 : m + 1] - P[m + 1 :]) / (2.0 * h)).reshape(m, 3 * n).T
    return SteadyStateGain(rest=P[0].copy(), G=G, step=h, n_evaluations=2 * m + 1)


def _ridge_lambda(G: np.ndarray, ridge: float) -> float:
    # Relative to the mean squared column norm of G: ridge is scale free (1e-3 = a thousandth
    # of a typical input's own effect).
    return float(ridge) * float(np.mean(np.sum(G * G, axis=0)))


def fit_forces(
    gain: SteadyStateGain,
    target,
    *,
    bounds=(-1.0, 1.0),
    ridge: float = 1e-3,
    u_start=None,
    residual=None,
) -> np.ndarray:
    """Constant inputs minimising ``|G δ − r|² + λ|u₀ + δ|²`` in the box; returns u₀ + δ (m,).

    Without ``u_start``/``residual`` this is the linear fit from rest: u₀ = 0 and r = target − rest.
    With them it is one quasi-Newton correction of the same regularised problem from ``u_start``,
    whose measured steady-state residual is ``residual`` = target − P(u_start).

    Parameters
    ----------
    gain : SteadyStateGain
    target : (n_points, 3) array_like [m]
    bounds : (low, high)
        Input box.
    ridge : float
        λ relative to the mean squared column norm of G (0 = plain least squares).
    """
    from scipy.optimize import lsq_linear

    G = gain.G
    m = gain.n_inputs
    tgt = as_array(target, "target", shape=gain.rest.shape)
    lo, hi = float(bounds[0]), float(bounds[1])
    if not lo < hi:
        raise ValueError(f"bounds: expected low < high, got {bounds}")
    if ridge < 0 or not np.isfinite(ridge):
        raise ValueError(f"ridge: must be a finite number >= 0, got {ridge}")
    u0 = np.zeros(m) if u_start is None else as_array(u_start, "u_start", shape=(m,))
    r = (
        (tgt - gain.rest).ravel()
        if residual is None
        else as_array(residual, "residual", shape=tgt.shape).ravel()
    )
    lam = _ridge_lambda(G, ridge)
    # Stack the ridge rows: min |[G; √λ I] δ − [r; −√λ u₀]|², with u₀ + δ in the box.
    A = np.vstack([G, np.sqrt(lam) * np.eye(m)]) if lam > 0 else G
    b = np.concatenate([r, -np.sqrt(lam) * u0]) if lam > 0 else r
    sol = lsq_linear(A, b, bounds=(lo - u0, hi - u0), method="bvls", lsmr_tol="auto")
    return np.clip(u0 + sol.x, lo, hi)


def shoot_grid(
    steady,
    gain: SteadyStateGain,
    targets: Mapping[str, np.ndarray],
    *,
    bounds=(-0.8, 0.8),
    ridge: float = 1e-3,
    iterations: int = 2,
    tolerance_m: float = 0.01,
    progress: Callable[[int, int], None] | None = None,
) -> dict:
    """Per-rod forces for every target surface, fitted by ridge least squares and refined on
    the physics; returns ``{name: ShootingResult}`` whose ``reference`` is the steady state.

    Iteration 0 is the linear fit (:func:`fit_forces`); each of ``iterations`` corrections
    evaluates the steady state of every shape in one ``steady`` batch and re-fits the residual
    with the same G. The best iterate of the regularised objective is kept; ``reference`` is
    always a *measured* steady state, never the linear prediction.

    Parameters
    ----------
    steady : callable ``steady(U) -> (B, n_points, 3)`` (see :func:`steady_state_gain`)
    gain : SteadyStateGain
    targets : mapping name → (n_points, 3) target positions [m]
    bounds, ridge : as in :func:`fit_forces`
    iterations : int
        Physics corrections (≥ 0); the final steady state is always evaluated.
    tolerance_m : float
        RMS residual to the target below which it counts as reachable [m].
    progress : callable, optional
        ``progress(i, iterations + 1)`` after each batch of holds.
    """
    from softkoop.shapes import ShootingResult

    names = list(targets)
    if not names:
        raise ValueError("targets: give at least one target surface")
    iterations = positive_int(iterations, "iterations", minimum=0)
    tolerance_m = positive_float(tolerance_m, "tolerance_m")
    tg = {k: as_array(v, f"targets[{k!r}]", shape=gain.rest.shape) for k, v in targets.items()}
    lam = _ridge_lambda(gain.G, ridge)
    u = {k: fit_forces(gain, tg[k], bounds=bounds, ridge=ridge) for k in names}
    best: dict[str, tuple] = {}
    n_eval = 0
    for it in range(iterations + 1):
        P = np.asarray(steady(np.stack([u[k] for k in names])), dtype=np.float64)
        n_eval += len(names)
        for k, p in zip(names, P):
            res = tg[k] - p
            cost = float(np.sum(res**2) + lam * np.sum(u[k] ** 2))
            if k not in best or cost < best[k][0]:
                best[k] = (cost, u[k].copy(), p.copy(), it)
            if it < iterations:
                u[k] = fit_forces(
                    gain, tg[k], bounds=bounds, ridge=ridge, u_start=u[k], residual=res
                )
        if progress is not None:
            progress(it + 1, iterations + 1)
    out = {}
    for k in names:
        _, uk, pk, it = best[k]
        dist = np.linalg.norm(pk - tg[k], axis=1)
        rmse = float(np.sqrt(np.mean(dist**2)))
        lin = np.linalg.norm(gain.predict(uk) - pk, axis=1)
        out[k] = ShootingResult(
            u=uk,
            reference=pk,
            target=tg[k],
            weights=np.ones(len(dist)),
            residual_rmse_m=rmse,
            max_residual_m=float(dist.max()),
            reachable=rmse <= tolerance_m,
            tolerance_m=tolerance_m,
            n_evaluations=n_eval + gain.n_evaluations,
            info={
                "best_iteration": it,
                "active_bounds": int(np.sum(np.isclose(uk, bounds[0]) | np.isclose(uk, bounds[1]))),
                "max_abs_input": float(np.abs(uk).max()),
                "linearisation_error_rmse_m": float(np.sqrt(np.mean(lin**2))),
            },
        )
    return out
