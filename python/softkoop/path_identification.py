"""Closed-loop identification along a path of references towards a task's reference.

A strongly bent shape of a rod robot driven by body-frame muscle couples (follower-like loads)
can be an open-loop unstable equilibrium whose unstable mode exists only near such shapes:
open-loop data from rest under random inputs never visit it, so a model fitted to them has no
unstable mode there, and a controller on that model cannot hold the shape. Closed-loop rounds
on the task's reference itself do not help either: the controller never gets near the shape, so
its data never contain the local dynamics.

This module walks there instead (a continuation in the kinematic coordinates q of
:class:`~softkoop.kinematics.KinematicChains`):

1. the path: references ``r(α) = FK(q_rest + α (q_ref − q_rest))``, α from ``start`` to 1 in
   steps of ``step``; near the rest shape (small α) the open-loop model's controller holds them;
2. at each α the controller built on the current model tracks ``r(α)`` and ``runs_per_step − 1``
   references perturbed around it in q (± ``perturbation``, normal) for ``run_steps`` samples,
   with uniform ± ``noise`` exploration on every applied input; each run first holds the last
   accepted path shape (ramped from rest) for ``approach_steps`` samples and then moves to its
   reference along q (:class:`~softkoop.path_approach.PathApproach`), so that it reaches the
   new shape from one the controller already holds;
3. of each run (after its approach) only the *local windows* are kept: the stretches of at
   least ``min_window`` samples during which every tracking point is within ``radius_m`` of
   that run's reference;
4. the next model is fitted on the newest ``keep_windows`` windows only: a local model of the
   dynamics around the path's current end, unstable modes included when the windows contain
   them (the deviation growing while the controller holds the shape);
5. a model refitted on closed-loop windows can be worse than the model that collected them: a
   step whose runs no longer hold the last accepted shape during their approach (median error
   ≥ ``accept_m``) is retried once on the model of the last accepted step;
6. optionally (``prior_weight``) each refit after the first accepted local model is centred
   on the coefficients of the last accepted step's model instead of on zero
   (:func:`softkoop.prior_centred_fit.prior_centred_refit`): the directions the closed-loop
   windows hardly excite (the inputs move mostly along the feedback) keep the model that held
   the shape, the others follow the new windows;
7. a step whose runs end farther than ``accept_m`` (median over its runs) from their
   references is not accepted: the path retries from the last accepted α with half the step
   (down to ``min_step``; then it stops and reports how far it got); an accepted step doubles
   a halved step again, up to ``step``.

The controller sees only its measured outputs, its references and its own inputs (the plant is
driven sample by sample through ``simulator()``); the references are chosen from the task's
reference and the rest shape only, so the identification uses no plant knowledge beyond what
the controller measures. Everything is seeded: step k, run i draws its perturbation and its
exploration noise from ``numpy.random.default_rng([seed, k, i])``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from softkoop._core import SimulationDiverged
from softkoop._validation import as_array, positive_float, positive_int
from softkoop.path_approach import RAMPS, PathApproach
from softkoop.prior_centred_fit import prior_centred_refit

__all__ = [
    "PathIdentification",
    "kinematic_path_reference",
    "local_windows",
    "path_identification",
    "rest_outputs",
]


@dataclass
class PathIdentification:
    """Result of :func:`path_identification`.

    Attributes
    ----------
    Y, U : lists of (T_i + 1, p) outputs [m] and (T_i + 1, m) inputs: the data of the model of
        the last accepted step (local windows, inputs padded by repeating the last one, as the
        estimators accept; the open-loop data when that was the first step); empty when no step
        was accepted
    reached_alpha : float, the last accepted α (1.0: the path reached the task's reference)
    steps : list of dict per step tried: ``alpha``, ``accepted``, ``final_error_m`` (median of
        the runs' final max point distance to their references), ``best_error_m`` (their
        minimum), ``windows`` (collected in the step), ``diverged`` (runs whose plant
        diverged), ``approach_error_m`` (median error to the last accepted shape at the end of
        the approach hold; None for steps from rest), ``retry`` (the step ran on the last
        accepted step's model)
    info : dict of the settings
    model : the model of the last accepted step (the controller's ``model`` attribute; None
        when no step was accepted or the controllers have none)
    """

    Y: list
    U: list
    reached_alpha: float
    steps: list = field(default_factory=list)
    info: dict = field(default_factory=dict)
    model: object = None


def rest_outputs(rod_model) -> np.ndarray:
    """The rest shape (p,) [m] of ``rod_model``: the outputs of a freshly reset simulator."""
    sim = rod_model.simulator()
    sim.reset()
    return np.array(sim.y, dtype=np.float64, copy=True)


def kinematic_path_reference(chains, rest, reference, alpha: float) -> np.ndarray:
    """The path's reference at ``alpha``: ``FK(q_rest + α (q_ref − q_rest))`` (p,) [m].

    ``chains`` is a :class:`~softkoop.kinematics.KinematicChains`; ``rest`` and ``reference``
    are (p,) tracking-point positions [m]. α = 0 gives the rest shape, α = 1 the reference (to
    the chains' round trip)."""
    q0 = chains.encode(as_array(rest, "rest", shape=(chains.n_outputs,)))
    q1 = chains.encode(as_array(reference, "reference", shape=(chains.n_outputs,)))
    return chains.decode(q0 + float(alpha) * (q1 - q0))


def local_windows(Y, U, reference, radius_m: float, min_window: int):
    """Stretches of a run near its reference: ``[(Y_w, U_w), ...]``.

    Y (T + 1, p) outputs [m], U (T, m) applied inputs (U[k] acts between Y[k] and Y[k + 1]),
    reference (p,) [m]. A window is a maximal run of at least ``min_window`` transitions
    k -> k + 1 whose both samples have every tracking point within ``radius_m`` of the
    reference; it is returned as its outputs (n + 1, p) and inputs padded to (n + 1, m)."""
    Y = as_array(Y, "Y", ndim=2)
    U = as_array(U, "U", ndim=2, shape=(Y.shape[0] - 1, None))
    ref = as_array(reference, "reference", shape=(Y.shape[1],))
    radius = positive_float(radius_m, "radius_m")
    min_window = positive_int(min_window, "min_window")
    dist = np.linalg.norm((Y - ref[None]).reshape(Y.shape[0], -1, 3), axis=2).max(axis=1)
    inside = dist < radius
    near = np.append(inside[:-1] & inside[1:], False)  # transition k -> k + 1 inside
    out, k, n = [], 0, Y.shape[0] - 1
    while k < n:
        if not near[k]:
            k += 1
            continue
        j = k
        while near[j]:
            j += 1
        if j - k >= min_window:
            out.append((Y[k : j + 1].copy(), np.vstack([U[k:j], U[j - 1 : j]])))
        k = j
    return out


def _run(sim, ctrl, n_steps, noise, bound, rng):
    """One closed-loop run from rest of ``ctrl`` (its own reference schedule); returns
    (Y, U, diverged): the run up to its end, or cut before the plant's divergence."""
    sim.reset()
    Y = [np.array(sim.y, dtype=np.float64, copy=True)]
    U = []
    for _ in range(n_steps):
        u = np.asarray(ctrl.control(Y[-1]), dtype=float)
        if noise:
            u = np.clip(u + rng.uniform(-noise, noise, u.shape), -bound, bound)
        try:
            y = np.array(sim.step_sample(u), dtype=np.float64, copy=True)
        except SimulationDiverged:  # the plant's divergence check (e.g. an over-stretched element)
            return np.array(Y), np.array(U).reshape(-1, u.size), True
        if not np.all(np.isfinite(y)):
            return np.array(Y), np.array(U).reshape(-1, u.size), True
        Y.append(y)
        U.append(u)
    return np.array(Y), np.array(U), False


def _build(factory, data, reference, model):
    """The factory's controller on ``data`` (it fits the model), or on ``model``."""
    if model is None:
        return factory(data[0], data[1], reference)
    return factory(data[0], data[1], reference, model=model)


def path_identification(
    rod_model,
    chains,
    reference,
    controller_factory: Callable,
    open_loop_data,
    *,
    seed: int = 0,
    start: float = 0.3,
    step: float = 0.05,
    min_step: float = 0.0125,
    runs_per_step: int = 6,
    run_steps: int = 300,
    ramp_steps: int = 30,
    approach_steps: int = 150,
    noise: float = 0.02,
    perturbation: float = 0.03,
    radius_m: float = 0.15,
    min_window: int = 12,
    keep_windows: int = 20,
    accept_m: float = 0.05,
    max_steps: int = 40,
    input_bound: float = 1.0,
    prior_weight: float | None = None,
    approach_ramp: str = "positions",
    progress: Callable[[str], None] | None = None,
) -> PathIdentification:
    """Closed-loop identification along the kinematic path to ``reference`` (module docstring).

    Parameters
    ----------
    rod_model : softkoop.rod.RodModel
        The plant, driven sample by sample through ``rod_model.simulator()``.
    chains : softkoop.kinematics.KinematicChains
        The kinematic coordinates of the path (e.g. ``KinematicChains.from_rod_model``).
    reference : (p,) array
        The task's reference [m].
    controller_factory : callable ``(Y, U, reference) -> controller``
        Builds the model-only controller (``control(y, r) -> u``, physical units, optional
        ``reset()``) on data (lists of trajectories) for a reference (p,). With
        ``prior_weight`` it is also called as ``(Y, U, reference, model=model)`` to build the
        controller on a given model (``Y, U`` then its residuals), and its controllers must
        expose their model as ``model`` (a :class:`~softkoop.kinematic_model.KinematicModel`).
    open_loop_data : (Y, U)
        Task-agnostic open-loop trajectories: the model before any window is collected.
    seed : int
    start, step, min_step : float
        The first α, the step in α, and the smallest step before the path stops.
    runs_per_step, run_steps, ramp_steps : int
        Runs per step (the first on the path's reference, the others perturbed), samples per
        run, and samples over which each run's reference is ramped from rest.
    approach_steps : int
        Samples each run first holds the last accepted α's reference (ramped from rest) before
        it moves along the path to its own reference (:class:`~softkoop.path_approach.PathApproach`):
        the arm reaches the new shape from the nearby one the controller already holds (0:
        straight from rest). Runs then last ``approach_steps + run_steps`` samples.
    noise : float
        Half-width of the uniform exploration noise on every applied input.
    perturbation : float
        Standard deviation [rad] of the perturbation of the bending coordinates of the
        perturbed references.
    radius_m, min_window, keep_windows :
        The local windows (:func:`local_windows`) and how many of the newest the model keeps.
    accept_m : float
        A step is accepted when its runs' median final error is below this [m].
    max_steps : int
        The most steps tried (the identification's budget: each costs ``runs_per_step`` runs).
    input_bound : float
        Inputs are clipped to [−bound, bound] after the exploration noise.
    prior_weight : float, optional
        Centre each refit on the last accepted step's model, when that is a local model (not
        the open-loop one), with this relative precision (``weight`` of
        :func:`softkoop.prior_centred_fit.prior_centred_refit`); default None: each refit is
        the factory's own fit of the windows.
    approach_ramp : {"positions", "kinematic"}
        How each run's ramp from rest interpolates (``ramp`` of
        :class:`~softkoop.path_approach.PathApproach`).
    progress : callable, optional
        ``progress(message)`` after each step.

    Returns
    -------
    PathIdentification
    """
    p = int(chains.n_outputs)
    reference = as_array(reference, "reference", shape=(p,))
    start = positive_float(start, "start")
    step = initial_step = positive_float(step, "step")
    max_steps = positive_int(max_steps, "max_steps")
    min_step = positive_float(min_step, "min_step")
    if min_step > step:
        raise ValueError(f"min_step: must be <= step = {step}, got {min_step}")
    if not callable(controller_factory):
        raise TypeError(
            "controller_factory: expected a callable (Y, U, reference) -> controller, got "
            f"{type(controller_factory).__name__}"
        )
    radius_m = positive_float(radius_m, "radius_m")
    min_window = positive_int(min_window, "min_window")
    if not start <= 1.0:
        raise ValueError(f"start: the path's first α must be in (0, 1], got {start}")
    runs_per_step = positive_int(runs_per_step, "runs_per_step")
    run_steps = positive_int(run_steps, "run_steps")
    ramp_steps = positive_int(ramp_steps, "ramp_steps")
    approach_steps = positive_int(approach_steps, "approach_steps", minimum=0)
    if 0 < approach_steps < ramp_steps:
        raise ValueError(
            f"approach_steps: must be 0 or >= ramp_steps = {ramp_steps} (the ramp to the held "
            f"shape must end before the move), got {approach_steps}"
        )
    noise = positive_float(noise, "noise", allow_zero=True)
    perturbation = positive_float(perturbation, "perturbation", allow_zero=True)
    keep_windows = positive_int(keep_windows, "keep_windows")
    accept_m = positive_float(accept_m, "accept_m")
    bound = positive_float(input_bound, "input_bound")
    if prior_weight is not None:
        prior_weight = positive_float(prior_weight, "prior_weight")
    if approach_ramp not in RAMPS:
        raise ValueError(
            f"approach_ramp: expected 'positions' or 'kinematic', got {approach_ramp!r}"
        )
    try:
        Y0, U0 = (list(x) for x in open_loop_data)
    except (TypeError, ValueError) as exc:
        raise TypeError("open_loop_data: expected a pair (Y, U) of trajectory lists") from exc
    sim = rod_model.simulator()
    rest = rest_outputs(rod_model)
    q0, q1 = chains.encode(rest), chains.encode(reference)
    bending = chains.bending_mask()  # the perturbed coordinates: not the segments' lengths
    windows: list = []
    steps: list = []
    reached, alpha, k = 0.0, min(start, 1.0), 0
    held_data, held_model, retry = None, None, False  # the last accepted step's data, model
    while True:
        data = (Y0, U0) if not windows else tuple(map(list, zip(*windows[-keep_windows:])))
        model = None  # None: the factory fits the data itself
        if retry:
            # the model that held the shape: refitted by the factory from its data, or (with
            # prior_weight, whose factories take model=) that model itself
            data, model = held_data, (held_model if prior_weight is not None else None)
        elif prior_weight is not None and held_model is not None and held_data[0] is not Y0:
            # centred on a local model only: the open-loop model's coefficients in what the
            # windows do not excite are the global dynamics, not the shape's
            model = prior_centred_refit(held_model, *data, weight=prior_weight)
        q_alpha = q0 + alpha * (q1 - q0)  # the perturbations are drawn around it in q
        r_alpha = kinematic_path_reference(chains, rest, reference, alpha)
        ctrl = _build(controller_factory, data, r_alpha, model)
        step_model = getattr(ctrl, "model", None)
        if prior_weight is not None and step_model is None:
            raise TypeError(
                "controller_factory: with prior_weight its controllers must expose their "
                f"model as `model`; {type(ctrl).__name__} has none"
            )
        errs, held, new, diverged = [], [], [], 0
        for i in range(runs_per_step):
            rng = np.random.default_rng([seed, k, i])
            q_to = q_alpha
            if i:
                q_to = q_alpha + bending * rng.normal(0.0, perturbation, q0.size)
            ref = chains.decode(q_to)
            if i and hasattr(ctrl, "reset"):
                ctrl.reset()
            elif i:
                ctrl = _build(controller_factory, data, r_alpha, model)
            first = approach_steps if reached else 0  # no accepted shape yet: from rest
            run = PathApproach(
                ctrl,
                chains,
                rest,
                ref,
                via=kinematic_path_reference(chains, rest, reference, reached) if first else None,
                approach_steps=first,
                ramp_steps=ramp_steps,
                ramp=approach_ramp,
            )
            Y, U, bad = _run(sim, run, first + run_steps, noise, bound, rng)
            diverged += bad
            if first:  # how well it held the last accepted shape before the move
                held.append(
                    float(np.linalg.norm((Y[first] - run.via).reshape(-1, 3), axis=1).max())
                    if len(Y) > first
                    else np.inf
                )
            errs.append(
                np.inf if bad else float(np.linalg.norm((Y[-1] - ref).reshape(-1, 3), axis=1).max())
            )
            if len(U) > first:  # the windows near this run's own reference
                new += local_windows(Y[first:], U[first:], ref, radius_m, min_window)
        windows += new
        accepted = bool(np.median(errs) < accept_m)
        steps.append(
            {
                "alpha": float(alpha),
                "accepted": accepted,
                "final_error_m": float(np.median(errs)),
                "best_error_m": float(np.min(errs)),
                "windows": len(new),
                "diverged": int(diverged),
                "approach_error_m": float(np.median(held)) if held else None,
                "retry": retry,
            }
        )
        if progress is not None:
            progress(
                f"path step {k}: alpha {alpha:.4f} {'accepted' if accepted else 'rejected'}, "
                f"median final error {np.median(errs):.4f} m, {len(new)} windows"
                + (f", approach hold error {np.median(held):.4f} m" if held else "")
                + (" (the last accepted model)" if retry else "")
            )
        k += 1
        lost = bool(held) and np.median(held) >= accept_m
        if not accepted and lost and not retry and held_data is not None and k < max_steps:
            retry = True  # the refit lost the shape its data came from: keep the model that held it
            continue
        retry = False
        if accepted:
            reached, held_data, held_model = alpha, data, step_model
            if alpha >= 1.0 or k >= max_steps:
                break
            step = min(initial_step, 2.0 * step)  # regrow a halved step after a success
            alpha = min(1.0, alpha + step)
        else:
            step *= 0.5
            if not reached or step < min_step or k >= max_steps:
                break  # nothing to continue from, too small a step, or the budget is spent
            alpha = min(1.0, reached + step)
    Yw, Uw = ([], []) if held_data is None else (list(held_data[0]), list(held_data[1]))
    return PathIdentification(
        Y=Yw,
        U=Uw,
        reached_alpha=float(reached),
        steps=steps,
        info={
            "seed": seed,
            "start": start,
            "runs_per_step": runs_per_step,
            "run_steps": run_steps,
            "ramp_steps": ramp_steps,
            "approach_steps": approach_steps,
            "noise": noise,
            "perturbation": perturbation,
            "radius_m": radius_m,
            "min_window": min_window,
            "keep_windows": keep_windows,
            "accept_m": accept_m,
            "prior_weight": prior_weight,
            "approach_ramp": approach_ramp,
        },
        model=held_model,
    )
