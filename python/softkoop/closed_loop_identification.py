"""Closed-loop identification rounds: a model-only controller improves its own model.

Open-loop data under random inputs seldom visit the shapes a feedback controller holds the
robot in. The rounds here collect data with the controller itself (the
``closed_loop`` data kind, see docs/estimation.md):

1. round 0: a model fitted on task-agnostic open-loop data (given by the caller);
2. round k = 1..K: the controller built on the current model tracks ``runs_per_round`` random
   *reachable* references (the shapes the plant settles to under random held inputs
   |u| ≤ ``input_bound``, never a task's inputs), with uniform ±``noise`` exploration added to
   every applied input; the model is refitted on the union of all data (or only on the
   open-loop data and the newest ``keep_rounds`` rounds).

The controller only ever sees measured outputs, its references and its own inputs; the plant is
driven sample by sample through ``plant.simulator()``. Reference generation (holding the random
inputs on the plant) is the only open-loop use of the plant.

For a task, :func:`reference_local_fit` refits the model on the open-loop data and the
closed-loop runs whose references lie nearest the task's reference (the controller knows its
reference; it never uses the task's inputs).

Everything is seeded: round k, run i draws its reference inputs and its exploration noise from
``numpy.random.default_rng([seed, k, i])``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from softkoop._validation import as_array, positive_float, positive_int

__all__ = [
    "ClosedLoopIdentification",
    "closed_loop_identification",
    "random_reachable_references",
    "reference_local_fit",
    "track",
]


@dataclass
class ClosedLoopIdentification:
    """Result of :func:`closed_loop_identification` (physical units).

    Attributes
    ----------
    fit : the fitted estimator of the last round (e.g. :class:`softkoop.EDMD`)
    Y, U : lists of (T_i + 1, p) outputs and (T_i + 1, m) inputs of every trajectory used by the
        last fit (open-loop first, then closed-loop runs; the input rows padded by repeating the
        last input, as the estimators accept)
    open_loop : int, number of leading open-loop trajectories in ``Y``/``U``
    references : (n_runs, p) array, the reference of each closed-loop run (in data order)
    reference_inputs : (n_runs, m) array, the held inputs that made each reference
    run_round : (n_runs,) int array, the round of each closed-loop run
    rounds : list of dict, per round: ``round``, ``n_runs``, ``unsettled_references`` (see
        :func:`random_reachable_references`), ``tracking_error_m`` (median over the round's
        runs of the final max point distance to the reference)
    info : dict of the settings
    """

    fit: object
    Y: list
    U: list
    open_loop: int
    references: np.ndarray
    reference_inputs: np.ndarray
    run_round: np.ndarray
    rounds: list = field(default_factory=list)
    info: dict = field(default_factory=dict)


def random_reachable_references(
    rod_model,
    rngs,
    *,
    input_bound: float = 1.0,
    settle_steps: int = 300,
    planar: bool = False,
    settle_tol: float = 1e-3,
    threads: int | None = None,
    max_tries: int = 8,
):
    """One reachable reference per generator: the plant's output after random held inputs.

    Held inputs whose shape is still moving at the end (more than ``settle_tol`` metres of
    maximum point motion over the last 10 % of the hold: an open-loop unstable equilibrium that
    whirls off) are redrawn from the same generator, up to ``max_tries`` times.

    Parameters
    ----------
    rod_model : softkoop.rod.RodModel
    rngs : list of numpy.random.Generator, one per reference
    input_bound : float
        Inputs ~ U[-bound, bound]^m.
    settle_steps : int
        Samples the inputs are held from rest.
    planar : bool
        Draw planar inputs (the arm's two muscle families as ``[-sin φ v, cos φ v]`` with
        v ~ U[-bound, bound]^(m/2), φ ~ U[0, 2π)): shapes bent in one vertical plane.
    settle_tol : float
        Motion [m] over the last 10 % of the hold above which an input is redrawn.

    Returns
    -------
    refs : (n, p) array, u_star : (n, m) array, unsettled : (k,) int array, the references
    still moving after ``max_tries`` draws (kept: the shape at the end of the hold)
    """
    from softkoop.rod import simulate_batch

    bound = positive_float(input_bound, "input_bound")
    settle_steps = positive_int(settle_steps, "settle_steps")
    m = int(rod_model.n_inputs)
    if planar and m % 2:
        raise ValueError(f"planar: needs an even number of inputs (two muscle families), got {m}")

    def draw(r):
        if not planar:
            return r.uniform(-bound, bound, m)
        v = r.uniform(-bound, bound, m // 2)
        phi = r.uniform(0.0, 2.0 * np.pi)
        return np.concatenate([-np.sin(phi) * v, np.cos(phi) * v])

    n = len(rngs)
    u_star = np.array([draw(r) for r in rngs]).reshape(n, m)
    refs = np.empty((n, int(rod_model.n_outputs)))
    todo = np.arange(n)
    tail = max(1, settle_steps // 10)
    max_tries = positive_int(max_tries, "max_tries")
    for attempt in range(max_tries):
        held = np.ascontiguousarray(np.repeat(u_star[todo, None, :], settle_steps, axis=1))
        Y = np.asarray(simulate_batch(rod_model, held, threads=threads, progress=False).y)
        if not np.all(np.isfinite(Y)):
            raise RuntimeError("a reference simulation produced non-finite outputs")
        P = Y.reshape(len(todo), Y.shape[1], -1, 3)
        motion = np.linalg.norm(P[:, -1] - P[:, -1 - tail], axis=2).max(axis=1)
        refs[todo] = Y[:, -1]
        moving = motion > settle_tol
        todo = todo[moving]
        if not todo.size or attempt == max_tries - 1:
            break
        for i in todo:
            u_star[i] = draw(rngs[i])
    return refs, u_star, todo


def track(
    plant_sim,
    controller,
    reference,
    *,
    n_steps: int,
    ramp_steps: int = 0,
    noise: float = 0.0,
    input_bound: float = 1.0,
    rng=None,
):
    """One closed-loop run from rest: ``controller.control(y, r) -> u`` with ±``noise``.

    The reference is ramped from the rest output over ``ramp_steps`` samples. Returns
    ``(Y, U)``: (n_steps + 1, p) measured outputs and (n_steps, m) applied inputs.
    """
    n_steps = positive_int(n_steps, "n_steps")
    plant_sim.reset()
    rest = np.array(plant_sim.y, dtype=np.float64, copy=True)
    reference = as_array(reference, "reference", shape=rest.shape)
    Y = np.empty((n_steps + 1, rest.shape[0]))
    Y[0] = rest
    U = []
    for k in range(n_steps):
        s = min(1.0, (k + 1) / ramp_steps) if ramp_steps else 1.0
        u = np.asarray(controller.control(Y[k], rest + s * (reference - rest)), dtype=float)
        if noise:
            u = np.clip(u + rng.uniform(-noise, noise, u.shape), -input_bound, input_bound)
        U.append(u)
        Y[k + 1] = plant_sim.step_sample(u)
        if not np.all(np.isfinite(Y[k + 1])):
            raise FloatingPointError(f"the plant diverged at sample {k + 1} of a closed-loop run")
    return Y, np.array(U)


def _pad(U):
    return np.vstack([U, U[-1:]])


def closed_loop_identification(
    rod_model,
    controller_factory: Callable,
    fitter: Callable,
    open_loop_data,
    *,
    seed: int = 0,
    rounds: int = 2,
    runs_per_round: int = 16,
    run_steps: int = 300,
    ramp_steps: int = 100,
    noise: float = 0.02,
    input_bound: float = 1.0,
    settle_steps: int = 300,
    planar: bool = False,
    keep_rounds: int | None = None,
    threads: int | None = None,
    progress: Callable[[str], None] | None = None,
) -> ClosedLoopIdentification:
    """Closed-loop identification rounds (module docstring).

    Parameters
    ----------
    rod_model : softkoop.rod.RodModel
        The plant: references by held inputs (``simulate_batch``), runs through
        ``rod_model.simulator()``.
    controller_factory : callable ``(fit, (Y, U)) -> controller``
        Builds the model-only controller (``control(y, r) -> u``, physical units) on a fitted
        estimator and its training data (e.g. for noise covariances from residuals). Built once
        per round; its ``reset()``, when it has one, is called between runs.
    fitter : callable ``(Y, U) -> fitted estimator``
        E.g. ``lambda Y, U: softkoop.EDMD(delays=2).fit(Y, U)``.
    open_loop_data : (Y, U)
        Task-agnostic open-loop trajectories (lists, the estimators' layouts) for round 0.
    seed : int
    rounds, runs_per_round, run_steps : int
        Closed-loop rounds, runs per round and samples per run (0 rounds: the open-loop model).
    ramp_steps : int
        Samples over which each run's reference is ramped from rest.
    noise : float
        Half-width of the uniform exploration noise on every applied input.
    input_bound, settle_steps, planar : reference generation, see
        :func:`random_reachable_references`.
    keep_rounds : int, optional
        Refit on the open-loop data and only the newest ``keep_rounds`` rounds (default: all).
    threads : int, optional
        Threads of the reference simulations.
    progress : callable, optional
        ``progress(message)`` after each round.

    Returns
    -------
    ClosedLoopIdentification
    """
    rounds = positive_int(rounds, "rounds", minimum=0)
    runs_per_round = positive_int(runs_per_round, "runs_per_round")
    run_steps = positive_int(run_steps, "run_steps")
    ramp_steps = positive_int(ramp_steps, "ramp_steps", minimum=0)
    noise = positive_float(noise, "noise", allow_zero=True)
    bound = positive_float(input_bound, "input_bound")
    if keep_rounds is not None:
        keep_rounds = positive_int(keep_rounds, "keep_rounds")
    try:
        Y0, U0 = (list(x) for x in open_loop_data)
    except (TypeError, ValueError) as exc:
        raise TypeError("open_loop_data: expected a pair (Y, U) of trajectory lists") from exc
    if not Y0 or len(Y0) != len(U0):
        raise ValueError(
            f"open_loop_data: needs as many input as output trajectories, at least one; "
            f"got {len(Y0)} and {len(U0)}"
        )
    fit = fitter(Y0, U0)
    runs: list = []  # (round, Y, U_padded, reference, u_star)
    history = []
    sim = rod_model.simulator()
    for k in range(1, rounds + 1):
        Yd, Ud = _select(Y0, U0, runs, k, keep_rounds)
        ctrl_rngs = [np.random.default_rng([seed, k, i]) for i in range(runs_per_round)]
        refs, u_star, unsettled = random_reachable_references(
            rod_model,
            ctrl_rngs,
            input_bound=bound,
            settle_steps=settle_steps,
            planar=planar,
            threads=threads,
        )
        errs = []
        ctrl = controller_factory(fit, (Yd, Ud))
        for i in range(runs_per_round):
            if i and hasattr(ctrl, "reset"):  # the same controller, forgetting its estimate
                ctrl.reset()
            elif i:
                ctrl = controller_factory(fit, (Yd, Ud))
            Y, U = track(
                sim,
                ctrl,
                refs[i],
                n_steps=run_steps,
                ramp_steps=ramp_steps,
                noise=noise,
                input_bound=bound,
                rng=ctrl_rngs[i],
            )
            err = np.linalg.norm((Y[-1] - refs[i]).reshape(-1, 3), axis=1).max()
            errs.append(float(err))
            runs.append((k, Y, _pad(U), refs[i], u_star[i]))
        Yd, Ud = _select(Y0, U0, runs, k + 1, keep_rounds)
        fit = fitter(Yd, Ud)
        history.append(
            {
                "round": k,
                "n_runs": runs_per_round,
                "unsettled_references": int(unsettled.size),
                "tracking_error_m": float(np.median(errs)),
            }
        )
        if progress is not None:
            progress(
                f"closed-loop round {k}/{rounds}: median final error {np.median(errs):.4f} m "
                f"over {runs_per_round} runs; refit on {len(Yd)} trajectories"
            )
    Yd, Ud = _select(Y0, U0, runs, rounds + 1, keep_rounds)
    kept = [r for r in runs if keep_rounds is None or r[0] > rounds - keep_rounds]
    p, m = np.shape(Y0[0])[1], np.shape(U0[0])[1]
    return ClosedLoopIdentification(
        fit=fit,
        Y=Yd,
        U=Ud,
        open_loop=len(Y0),
        references=np.array([r[3] for r in kept]).reshape(-1, p),
        reference_inputs=np.array([r[4] for r in kept]).reshape(-1, m),
        run_round=np.array([r[0] for r in kept], dtype=int),
        rounds=history,
        info={
            "seed": seed,
            "rounds": rounds,
            "runs_per_round": runs_per_round,
            "run_steps": run_steps,
            "ramp_steps": ramp_steps,
            "noise": noise,
            "input_bound": bound,
            "settle_steps": settle_steps,
            "planar": planar,
            "keep_rounds": keep_rounds,
        },
    )


def _select(Y0, U0, runs, next_round, keep_rounds):
    """Open-loop data plus the closed-loop runs a fit before ``next_round`` uses."""
    keep = [r for r in runs if keep_rounds is None or r[0] >= next_round - keep_rounds]
    return list(Y0) + [r[1] for r in keep], list(U0) + [r[2] for r in keep]


def reference_local_fit(ident: ClosedLoopIdentification, fitter: Callable, reference, *, k: int):
    """Refit on the open-loop data and the ``k`` closed-loop runs nearest ``reference``.

    Distance: the maximum tracking-point distance between a run's reference and ``reference``.

    Returns
    -------
    (fit, (Y, U)) : the fitted estimator and its training data.
    """
    refs = ident.references
    if not refs.shape[0]:
        raise ValueError("ident: has no closed-loop runs (rounds=0); nothing to select from")
    reference = as_array(reference, "reference", shape=(refs.shape[1],))
    k = positive_int(k, "k")
    if k > refs.shape[0]:
        raise ValueError(f"k: at most the {refs.shape[0]} closed-loop runs, got {k}")
    d = np.linalg.norm((refs - reference[None]).reshape(refs.shape[0], -1, 3), axis=2).max(1)
    pick = np.sort(np.argsort(d, kind="stable")[:k])
    n0 = ident.open_loop
    Y = list(ident.Y[:n0]) + [ident.Y[n0 + i] for i in pick]
    U = list(ident.U[:n0]) + [ident.U[n0 + i] for i in pick]
    return fitter(Y, U), (Y, U)
