"""Reference shapes made reachable by shooting on the physics model (docs/theory/control.md §4).

A target drawn by hand (a letter, a surface) is generally not an equilibrium of the rod. The
controller needs a *reachable* reference, so we search the constant inputs ``u*`` whose steady
state best matches the target in least squares and use the steady-state tracking points under
``u*`` as the reference (thesis 4.4.2: "we use the shooting method with the physics-based model").
What the search could not match is reported as the residual, never hidden.

Everything here is independent of the rod implementation: the physics enters through a
``steady(U) -> P`` callable mapping a batch of constant inputs ``U`` (B, m) to steady-state
tracking-point positions ``P`` (B, n_points, 3) in metres. :func:`rod_steady_state` builds one
from a ``softkoop.rod`` model.

Frames: the arm's base is at the origin, pointing along +z; letters are drawn in the x–z plane
(the base segment vertical). The grid stands in the x–z plane and deflects along y.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from softkoop._validation import as_array, positive_float, positive_int

__all__ = [
    "LETTERS",
    "UnreachableReferenceError",
    "ShootingResult",
    "letter_tangent_angle",
    "letter_curve",
    "shoot",
    "shoot_letter",
    "shoot_point",
    "franke",
    "grid_target",
    "GRID_SHAPES",
    "rod_steady_state",
    "RodSteadyState",
    "ArmPlanarStatics",
    "PlanarFit",
]

LETTERS = ("C", "S", "U")
GRID_SHAPES = ("fold", "bowl", "franke")


class UnreachableReferenceError(ValueError):
    """The best steady state found is farther from the target than the tolerance.

    Attributes
    ----------
    result : ShootingResult
        The best achievable input and residual, so the caller can still inspect them.
    """

    def __init__(self, message: str, result: "ShootingResult"):
        super().__init__(message)
        self.result = result


@dataclass
class ShootingResult:
    """Outcome of a shooting search.

    Attributes
    ----------
    u : (m,) ndarray
        Constant inputs (in the input bounds) whose steady state best matches the target.
    reference : (n_points, 3) ndarray
        Steady-state tracking-point positions under ``u`` [m]: the reachable reference.
    target : (n_points, 3) ndarray
        What was asked for [m].
    weights : (n_points,) ndarray
        Per-point weights used in the fit (0 = ignored, e.g. all but the tip).
    residual_rmse_m : float
        sqrt(weighted mean over points of |reference - target|²) [m].
    max_residual_m : float
        Largest distance |reference - target| over the weighted points [m].
    reachable : bool
        ``residual_rmse_m <= tolerance_m``.
    tolerance_m : float
    n_evaluations : int
        Steady-state evaluations (each one a simulation) spent.
    """

    u: np.ndarray
    reference: np.ndarray
    target: np.ndarray
    weights: np.ndarray
    residual_rmse_m: float
    max_residual_m: float
    reachable: bool
    tolerance_m: float
    n_evaluations: int
    info: dict = field(default_factory=dict)

    def summary(self) -> dict:
        """JSON-ready figures (inputs as a list)."""
        return {
            "u": [float(v) for v in self.u],
            "residual_rmse_m": self.residual_rmse_m,
            "max_residual_m": self.max_residual_m,
            "reachable": bool(self.reachable),
            "tolerance_m": self.tolerance_m,
            "n_evaluations": int(self.n_evaluations),
        }


# --------------------------------------------------------------------------------------------
# Letter curves
# --------------------------------------------------------------------------------------------


def letter_tangent_angle(
    letter: str, s, *, length: float = 1.0, base_fraction: float = 0.2
) -> np.ndarray:
    """Tangent angle θ(s) [rad] of a letter curve, measured from +z towards +x.

    The first ``base_fraction`` of the length is a vertical segment (θ = 0): the rod is clamped
    and its spline torques vanish at the base, so the segment near the ground stays vertical
    (thesis 4.4.2). After it:

    * ``"U"`` (inverted U, an arch): θ rises linearly from 0 to π, the rod bends over and its
      end points down.
    * ``"C"``: θ falls to −π/3 over a fifth of the remaining length (the lower stroke leaves to
      −x), then rises linearly to +2π/3: a single bulge opening towards +x.
    * ``"S"``: the lateral offset follows g(σ) = sin(2πσ)·sin(πσ) (σ = normalised arclength of
      the curved part): a bulge to +x below a bulge to −x, tangent vertical at both ends.
      θ = arcsin(0.9·g'(σ)/max|g'|), so the steepest point leans 64° from vertical.
    """
    letter = _letter(letter)
    length = positive_float(length, "length")
    if not 0.0 <= base_fraction < 1.0:
        raise ValueError(f"base_fraction: must be in [0, 1), got {base_fraction}")
    s = as_array(s, "s", ndim=1)
    b = base_fraction * length
    sig = np.clip((s - b) / (length - b), 0.0, None)  # 0 on the base segment, 1 at the tip
    if letter == "U":
        return np.pi * sig
    if letter == "C":
        down, up = -np.pi / 3.0, 2.0 * np.pi / 3.0
        knee = 0.2
        return np.where(
            sig <= knee, down * sig / knee, down + (up - down) * (sig - knee) / (1.0 - knee)
        )
    return np.arcsin(0.9 * _s_slope(np.minimum(sig, 1.0)) / _S_SLOPE_MAX)


def _s_slope(sig):
    """g'(σ) for g = sin(2πσ)·sin(πσ), the S letter's lateral offset."""
    return 2 * np.pi * np.cos(2 * np.pi * sig) * np.sin(np.pi * sig) + np.pi * np.sin(
        2 * np.pi * sig
    ) * np.cos(np.pi * sig)


_S_SLOPE_MAX = float(np.abs(_s_slope(np.linspace(0.0, 1.0, 100001))).max())


def letter_curve(
    letter: str, s=None, *, length: float = 1.0, base_fraction: float = 0.2, n_fine: int = 2001
) -> np.ndarray:
    """Points of a letter curve at arclengths ``s`` (default: 101 even samples).

    The curve starts at the origin, is parametrised by arclength (an inextensible rod of
    ``length`` metres) and lies in the x–z plane: x = ∫ sin θ ds, z = ∫ cos θ ds.

    Returns
    -------
    (len(s), 3) ndarray [m], columns x, y (= 0), z.
    """
    length = positive_float(length, "length")
    if s is None:
        s = np.linspace(0.0, length, 101)
    s = as_array(s, "s", ndim=1)
    if s.size and (s.min() < 0 or s.max() > length * (1 + 1e-12)):
        raise ValueError(
            f"s: arclengths must lie in [0, length={length}], got [{s.min()}, {s.max()}]"
        )
    fine = np.linspace(0.0, length, positive_int(n_fine, "n_fine", minimum=3))
    th = letter_tangent_angle(letter, fine, length=length, base_fraction=base_fraction)
    ds = np.diff(fine)
    # Trapezoidal integration of the unit tangent (sin θ, 0, cos θ).
    x = np.concatenate([[0.0], np.cumsum(0.5 * (np.sin(th[1:]) + np.sin(th[:-1])) * ds)])
    z = np.concatenate([[0.0], np.cumsum(0.5 * (np.cos(th[1:]) + np.cos(th[:-1])) * ds)])
    out = np.zeros((s.size, 3))
    out[:, 0] = np.interp(s, fine, x)
    out[:, 2] = np.interp(s, fine, z)
    return out


def _letter(letter) -> str:
    if not isinstance(letter, str) or letter.upper() not in LETTERS:
        raise ValueError(f"letter: expected one of {LETTERS}, got {letter!r}")
    return letter.upper()


# --------------------------------------------------------------------------------------------
# Shooting
# --------------------------------------------------------------------------------------------

SteadyFn = Callable[[np.ndarray], np.ndarray]


def shoot(
    steady: SteadyFn,
    target,
    *,
    n_inputs: int,
    weights=None,
    u0=None,
    bounds: tuple[float, float] = (-1.0, 1.0),
    tolerance_m: float = 0.01,
    max_iterations: int = 30,
    fd_step: float = 1e-2,
    strict: bool = False,
    good_enough_m: float | None = None,
    progress: Callable[[int, float], None] | None = None,
) -> ShootingResult:
    """Constant inputs whose steady state best matches ``target`` (bounded Gauss–Newton).

    Minimises Σ_i w_i |P_i(u) − target_i|² over u in the box ``bounds`` with
    :func:`scipy.optimize.least_squares` (trust-region reflective). The Jacobian is a forward
    difference whose m + 1 steady states are evaluated in *one* ``steady`` call, so a batch
    simulator can run them in parallel.

    Parameters
    ----------
    steady : callable
        ``steady(U)`` with ``U`` (B, m) constant inputs → (B, n_points, 3) steady positions [m].
    target : (n_points, 3) array_like [m]
    n_inputs : int
        m, the number of inputs.
    weights : (n_points,) array_like, optional
        Non-negative per-point weights (default 1); e.g. a one-hot tip weight for a set point.
    u0 : (m,) array_like, optional
        Starting inputs (default zeros).
    bounds : (low, high)
        Input box.
    tolerance_m : float
        Weighted RMS residual [m] below which the target counts as reachable.
    max_iterations : int
        Jacobian evaluations allowed.
    fd_step : float
        Finite-difference step in input units.
    strict : bool
        Raise :class:`UnreachableReferenceError` (carrying the result) when unreachable,
        instead of returning it with ``reachable=False``.
    good_enough_m : float, optional
        Skip the search when the weighted RMS residual at ``u0`` is already at most this [m]
        (a warm start from a model search often is; each Jacobian costs m + 1 simulations).
    progress : callable, optional
        ``progress(n_evaluations, residual_rmse_m)`` after every residual evaluation.
    """
    from scipy.optimize import least_squares

    m = positive_int(n_inputs, "n_inputs")
    target = as_array(target, "target", ndim=2)
    if target.shape[1] != 3:
        raise ValueError(f"target: expected shape (n_points, 3), got {target.shape}")
    n_pts = target.shape[0]
    w = np.ones(n_pts) if weights is None else as_array(weights, "weights", shape=(n_pts,))
    if np.any(w < 0) or not np.any(w > 0):
        raise ValueError("weights: must be non-negative with at least one positive entry")
    lo, hi = float(bounds[0]), float(bounds[1])
    if not lo < hi:
        raise ValueError(f"bounds: expected low < high, got {bounds}")
    x0 = np.zeros(m) if u0 is None else as_array(u0, "u0", shape=(m,))
    x0 = np.clip(x0, lo, hi)
    tolerance_m = positive_float(tolerance_m, "tolerance_m")
    max_iterations = positive_int(max_iterations, "max_iterations")
    fd_step = positive_float(fd_step, "fd_step")
    sw = np.sqrt(w / w.sum())[:, None]  # residual r = sw*(P - target): |r|² = weighted mean sq.
    count = [0]
    cache: dict[bytes, np.ndarray] = {}

    def evaluate(U: np.ndarray) -> np.ndarray:
        U = np.atleast_2d(U)
        keys = [u.tobytes() for u in U]
        todo = [i for i, k in enumerate(keys) if k not in cache]
        if todo:
            P = np.asarray(steady(U[todo]), dtype=np.float64)
            if P.shape != (len(todo), n_pts, 3):
                raise ValueError(
                    f"steady: expected output shape {(len(todo), n_pts, 3)}, got {P.shape}"
                )
            if not np.all(np.isfinite(P)):
                raise ValueError(
                    "steady: returned non-finite positions (did the simulation diverge?)"
                )
            count[0] += len(todo)
            for i, p in zip(todo, P):
                cache[keys[i]] = p
        return np.stack([cache[k] for k in keys])

    def residual(u):
        r = (sw * (evaluate(u[None])[0] - target)).ravel()
        if progress is not None:
            progress(count[0], float(np.sqrt(r @ r)))
        return r

    def jacobian(u):
        # Step inwards at the upper bound so every probe stays feasible.
        steps = np.where(u + fd_step <= hi, fd_step, -fd_step)
        U = np.vstack([u, u + np.diag(steps)])
        P = evaluate(U)
        base = (sw * P[0]).ravel()
        return np.stack([((sw * P[j + 1]).ravel() - base) / steps[j] for j in range(m)], axis=1)

    r0 = residual(x0)
    if good_enough_m is not None and float(np.sqrt(r0 @ r0)) <= positive_float(
        good_enough_m, "good_enough_m"
    ):
        u, status, message, active = (
            x0,
            0,
            "good enough at u0",
            int(np.sum((x0 <= lo) | (x0 >= hi))),
        )
    else:
        sol = least_squares(
            residual,
            x0,
            jac=jacobian,
            bounds=(np.full(m, lo), np.full(m, hi)),
            method="trf",
            max_nfev=max_iterations,
            x_scale=1.0,
            xtol=1e-6,
            ftol=1e-8,
        )
        u = np.clip(sol.x, lo, hi)
        status, message, active = (
            int(sol.status),
            str(sol.message),
            int(np.sum(sol.active_mask != 0)),
        )
    ref = evaluate(u[None])[0]
    dist = np.linalg.norm(ref - target, axis=1)
    rmse = float(np.sqrt(np.sum(w * dist**2) / w.sum()))
    result = ShootingResult(
        u=u,
        reference=ref,
        target=target,
        weights=w,
        residual_rmse_m=rmse,
        max_residual_m=float(dist[w > 0].max()),
        reachable=rmse <= tolerance_m,
        tolerance_m=tolerance_m,
        n_evaluations=count[0],
        info={"status": status, "message": message, "active_bounds": active},
    )
    if strict and not result.reachable:
        raise UnreachableReferenceError(
            f"target not reachable: best steady state is {rmse:.4g} m RMS from it "
            f"(max {result.max_residual_m:.4g} m, tolerance {tolerance_m:.4g} m); the best inputs are "
            "in .result.u",
            result,
        )
    return result


def shoot_letter(
    steady: SteadyFn,
    letter: str,
    arclengths,
    *,
    n_inputs: int,
    length: float = 1.0,
    base_fraction: float = 0.2,
    **kwargs,
) -> ShootingResult:
    """Shoot for a letter curve sampled at the tracking points' arclengths ``arclengths`` [m].

    The base point (arclength 0) is clamped, so it gets weight 0. Other keyword arguments go
    to :func:`shoot`.
    """
    s = as_array(arclengths, "arclengths", ndim=1)
    target = letter_curve(letter, s, length=length, base_fraction=base_fraction)
    weights = kwargs.pop("weights", None)
    if weights is None:
        weights = np.where(s > 1e-12, 1.0, 0.0)
    res = shoot(steady, target, n_inputs=n_inputs, weights=weights, **kwargs)
    res.info["letter"] = _letter(letter)
    return res


def shoot_point(
    steady: SteadyFn, point, *, n_points: int, index: int = -1, n_inputs: int, **kwargs
) -> ShootingResult:
    """Shoot for one tracking point (default the tip) reaching ``point`` (3,) [m].

    The returned ``reference`` is the reachable steady state; ``residual_rmse_m`` is the best
    achievable distance of that point from ``point``.
    """
    p = as_array(point, "point", shape=(3,))
    n_points = positive_int(n_points, "n_points")
    w = np.zeros(n_points)
    w[index] = 1.0
    target = np.zeros((n_points, 3))
    target[index] = p
    return shoot(steady, target, n_inputs=n_inputs, weights=w, **kwargs)


# --------------------------------------------------------------------------------------------
# Grid target surfaces (thesis 4.4.3)
# --------------------------------------------------------------------------------------------


def franke(x, y) -> np.ndarray:
    """Franke's test function on [0, 1]² (Franke 1979), values in about [0, 1.22]."""
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    return (
        0.75 * np.exp(-((9 * x - 2) ** 2 + (9 * y - 2) ** 2) / 4.0)
        + 0.75 * np.exp(-((9 * x + 1) ** 2) / 49.0 - (9 * y + 1) / 10.0)
        + 0.5 * np.exp(-((9 * x - 7) ** 2 + (9 * y - 3) ** 2) / 4.0)
        - 0.2 * np.exp(-((9 * x - 4) ** 2) - (9 * y - 7) ** 2)
    )


def grid_target(shape: str, points, *, amplitude: float = 0.1) -> np.ndarray:
    """Target positions for a grid standing in the x–z plane, deflected along y.

    Parameters
    ----------
    shape : {"fold", "bowl", "franke"}
        ``fold``: the top edge row folds out of plane, deflection growing as the square of the
        height (a fold along the top edge, like forcing the edge rods along +y);
        ``bowl``: upside-down bowl, largest in the middle of the upper part;
        ``franke``: Franke's function of the normalised coordinates.
        All vanish at the clamped bottom edge (z = 0).
    points : (n, 3) array_like
        Rest positions of the tracking points [m] (x across, z up, y = 0).
    amplitude : float
        Peak out-of-plane deflection [m].

    Returns
    -------
    (n, 3) ndarray: the rest positions with y replaced by the target deflection.
    """
    p = as_array(points, "points", ndim=2)
    if p.shape[1] != 3:
        raise ValueError(f"points: expected shape (n, 3), got {p.shape}")
    amplitude = positive_float(amplitude, "amplitude")
    if shape not in GRID_SHAPES:
        raise ValueError(f"shape: expected one of {GRID_SHAPES}, got {shape!r}")
    x0, x1 = p[:, 0].min(), p[:, 0].max()
    z0, z1 = p[:, 2].min(), p[:, 2].max()
    xn = (p[:, 0] - x0) / max(x1 - x0, 1e-12)
    zn = (p[:, 2] - z0) / max(z1 - z0, 1e-12)
    if shape == "fold":
        d = zn**2
    elif shape == "bowl":
        d = zn * (1.0 - (2.0 * xn - 1.0) ** 2) * (2.0 - zn)
        d = d / max(d.max(), 1e-12)
    else:
        f = franke(xn, zn) - franke(xn, np.zeros_like(zn))  # zero on the clamped edge
        d = f / max(np.abs(f).max(), 1e-12)
    out = p.copy()
    out[:, 1] = amplitude * d
    return out


# --------------------------------------------------------------------------------------------
# Steady states of a softkoop.rod model
# --------------------------------------------------------------------------------------------


class RodSteadyState:
    """``steady(U)`` for :func:`shoot` on a ``softkoop.rod`` model (or a custom model with
    ``simulate_batch``): hold each constant input of ``U`` (B, m) for ``settle_s`` seconds from
    rest and return the final tracking points (B, n_tracking, 3) [m].

    Damping does not move equilibria, so the holds run on a copy of ``model`` with
    ``damping_constant`` [1/s] (via ``model.with_overrides``; ``None`` keeps the model's own),
    chosen to settle fast. ``drift_m`` records the largest movement of any tracking point over
    the last 0.1 s of any hold so far: how far from settled the returned states can be. With
    ``settle_tol_m`` set, a hold that moved more raises ``RuntimeError``.
    """

    def __init__(
        self,
        model,
        *,
        damping_constant: float | None = 2.5,
        settle_s: float = 2.5,
        threads: int | None = None,
        settle_tol_m: float | None = None,
    ):
        self.settle_s = positive_float(settle_s, "settle_s")
        self.model = (
            model
            if damping_constant is None
            else model.with_overrides(
                damping_constant=positive_float(damping_constant, "damping_constant")
            )
        )
        self.sample_dt = float(getattr(self.model, "sample_dt", 0.01))
        self.n_samples = max(int(round(self.settle_s / self.sample_dt)), 11)
        self.n_tracking = int(self.model.n_tracking)
        self.n_inputs = int(self.model.n_inputs)
        self.threads = threads
        self.settle_tol_m = (
            None if settle_tol_m is None else positive_float(settle_tol_m, "settle_tol_m")
        )
        self.drift_m = 0.0
        self.n_simulations = 0

    def _batch(self, sched):
        kwargs = {} if self.threads is None else {"threads": self.threads}
        if hasattr(
            self.model, "simulate_batch"
        ):  # a custom model (softkoop.data "custom" protocol)
            res = self.model.simulate_batch(sched, **kwargs)
        else:
            import softkoop.rod as rod

            res = rod.simulate_batch(self.model, sched, progress=False, **kwargs)
        return np.asarray(res["y"] if isinstance(res, dict) else res.y)

    def __call__(self, U) -> np.ndarray:
        U = as_array(U, "U", ndim=2)
        if U.shape[1] != self.n_inputs:
            raise ValueError(f"U: expected {self.n_inputs} columns, got shape {U.shape}")
        y = self._batch(np.repeat(U[:, None, :], self.n_samples, axis=1))
        self.n_simulations += U.shape[0]
        drift = float(np.abs(y[:, -1] - y[:, -11]).max())
        self.drift_m = max(self.drift_m, drift)
        if self.settle_tol_m is not None and drift > self.settle_tol_m:
            raise RuntimeError(
                f"steady state not reached after {self.settle_s} s (tracking points still moved "
                f"{drift:.3g} m over the last 0.1 s); increase settle_s or adjust damping_constant"
            )
        return y[:, -1].reshape(U.shape[0], self.n_tracking, 3)


def rod_steady_state(model, **kwargs) -> RodSteadyState:
    """Shorthand for :class:`RodSteadyState` (same keyword arguments)."""
    return RodSteadyState(model, **kwargs)


# --------------------------------------------------------------------------------------------
# Closed-form planar statics of the spline-muscle arm (warm start for shooting)
# --------------------------------------------------------------------------------------------


@dataclass
class PlanarFit:
    """Control values of one spline muscle whose planar equilibrium best matches a target.

    Attributes
    ----------
    values : (n_control_points,) ndarray
        Muscle control values (inputs before ``torque_scale``), in the bound.
    nodes : (n_elements + 1, 2) ndarray
        Equilibrium node positions (lateral, axial) [m] under ``values``.
    residual_rmse_m : float
        RMS over the fitted nodes of |node − target| [m].
    n_starts : int
        Multi-start local searches run.
    """

    values: np.ndarray
    nodes: np.ndarray
    residual_rmse_m: float
    n_starts: int


class ArmPlanarStatics:
    """Exact static equilibrium of the soft arm bent by one spline muscle in one plane.

    At rest with no external force the internal force vanishes everywhere (free tip, force
    balance), so the rod is unstretched and unsheared (σ = 0) and the moment balance of element
    k (PyElastica's ``Δ^h(Bκ) + C^ext = 0``, the κ×Bκ term vanishing for a planar bend) makes
    the bending couple at Voronoi node i the sum of the distal element couples:
    ``B κ_i = Σ_{k>i} τ_k``. With κ_i = Δθ_i / l̂ this integrates in closed form. The couples
    are the RL-style spline muscle's (docs/theory/rod.md §8): ``τ_k = α·spline(s_k)``, a not-a-knot
    cubic through (0, 0), (j L/(N+1), Y_j), (L, 0), evaluated at the distal element ends
    ``s_k = (k+1) L/n``. A positive binormal (d2) value bends the +z arm towards +x; by the
    round cross-section (B11 = B22) a bend in any vertical plane is this one rotated about z.

    This is a warm start for :func:`shoot` (it agrees with the C++ physics to ~1e-10 m on
    single-muscle inputs), not a replacement: references are still steady states of the plant.

    Parameters
    ----------
    config : dict
        A ``soft_arm`` model's ``config`` (n_elements, length, radius, youngs_modulus,
        n_control_points, torque_scale).
    """

    def __init__(self, config: dict):
        from scipy.interpolate import make_interp_spline

        self._spline = make_interp_spline
        self.n = positive_int(config["n_elements"], "n_elements", minimum=2)
        self.length = positive_float(config["length"], "length")
        r = positive_float(config["radius"], "radius")
        E = positive_float(config["youngs_modulus"], "youngs_modulus")
        self.bend_stiffness = E * np.pi * r**4 / 4.0  # B = E·I, I = A²/(4π) [N·m²]
        self.n_control_points = positive_int(
            config["n_control_points"], "n_control_points", minimum=2
        )
        self.torque_scale = float(config["torque_scale"])
        self.abscissae = np.linspace(0.0, self.length, self.n_control_points + 2)
        self.s_eval = (np.arange(self.n) + 1) * self.length / self.n

    def nodes(self, values) -> np.ndarray:
        """Equilibrium node positions (n + 1, 2) [m]: (lateral, axial) under control ``values``."""
        y = as_array(values, "values", shape=(self.n_control_points,))
        sp = self._spline(self.abscissae, np.r_[0.0, y, 0.0], k=3)
        tau = self.torque_scale * sp(self.s_eval)
        couple = np.cumsum(tau[::-1])[::-1][1:]  # Σ_{k>i} τ_k at Voronoi i = 0..n-2
        l_hat = self.length / self.n
        theta = np.concatenate([[0.0], np.cumsum(couple * l_hat / self.bend_stiffness)])
        seg = np.stack([np.sin(theta), np.cos(theta)], axis=1) * l_hat
        return np.vstack([[0.0, 0.0], np.cumsum(seg, axis=0)])

    def exact_solutions(
        self,
        target,
        *,
        weights=None,
        bound: float = 1.0,
        n_starts: int = 60,
        seed: int = 0,
        exact_m: float = 1e-6,
        distinct: float = 1e-3,
    ) -> np.ndarray:
        """Distinct control values (k, N) that match ``target`` to ``exact_m`` RMS, sorted by
        max |value| (a set point of one node has a family of exact solutions); (0, N) if none."""
        fits = self._starts(target, weights, bound, n_starts, seed)
        sols: list[np.ndarray] = []
        for y, rms in fits:
            if rms <= exact_m and not any(np.abs(y - z).max() < distinct for z in sols):
                sols.append(y)
        sols.sort(key=lambda y: float(np.abs(y).max()))
        return np.array(sols).reshape(len(sols), self.n_control_points)

    def _starts(self, target, weights, bound, n_starts, seed):
        from scipy.optimize import least_squares

        tgt = as_array(target, "target", shape=(self.n + 1, 2))
        w = (
            np.r_[0.0, np.ones(self.n)]
            if weights is None
            else as_array(weights, "weights", shape=(self.n + 1,))
        )
        if np.any(w < 0) or not np.any(w > 0):
            raise ValueError("weights: must be non-negative with at least one positive entry")
        bound = positive_float(bound, "bound")
        n_starts = positive_int(n_starts, "n_starts")
        sw = np.sqrt(w / w.sum())[:, None]
        rng = np.random.default_rng(seed)
        out = []
        for i in range(n_starts):
            y0 = (
                np.zeros(self.n_control_points)
                if i == 0
                else (
                    rng.uniform(-1.0, 1.0, self.n_control_points)
                    * bound
                    * rng.choice([0.1, 0.3, 1.0])
                )
            )
            sol = least_squares(
                lambda y: (sw * (self.nodes(y) - tgt)).ravel(),
                y0,
                bounds=(-bound, bound),
                ftol=1e-12,
                xtol=1e-10,
                gtol=1e-12,
            )
            out.append((np.clip(sol.x, -bound, bound), float(np.sqrt(2.0 * sol.cost))))
        return out

    def fit(
        self,
        target,
        *,
        weights=None,
        bound: float = 1.0,
        n_starts: int = 60,
        seed: int = 0,
        prefer_small: bool = False,
        exact_m: float = 1e-6,
    ) -> PlanarFit:
        """Multi-start bounded least squares of the nodes onto ``target`` (n + 1, 2) [m].

        ``weights`` (n + 1,) weight the nodes (default: every node but the clamped base). With
        ``prefer_small``, among the starts that match to ``exact_m`` the one with the smallest
        max |value| wins (the tip set point has many exact solutions: keep input headroom).
        """
        best, best_key = None, None
        for y, rms in self._starts(target, weights, bound, n_starts, seed):
            key = (
                (rms > exact_m, float(np.abs(y).max()) if rms <= exact_m else rms)
                if prefer_small
                else (rms,)
            )
            if best_key is None or key < best_key:
                best, best_key = (y, rms), key
        y, rms = best
        return PlanarFit(values=y, nodes=self.nodes(y), residual_rmse_m=rms, n_starts=int(n_starts))
