"""A tip set point's reference shape chosen among the arm's equilibria by how well the plant holds it.

The tip task asks for the tip at a point; the shape of the rest of the arm is free. The
closed-form planar statics (:class:`softkoop.shapes.ArmPlanarStatics`) gives a whole family of
exact planar equilibria with that tip (:meth:`~softkoop.shapes.ArmPlanarStatics.exact_solutions`,
several multi-start seeds), but an equilibrium can be open-loop unstable: the muscle couples act
in the body frame, like follower loads, and a small out-of-plane push grows into whirling. This
is reference generation (shooting on the physics, thesis §4.4.2), not control; the controller
sees only the chosen reference positions. Two measurements on the plant itself rank the
candidates:

* a hold of each candidate's inputs from rest, with a small input pulse at the start that breaks
  the planar symmetry; a candidate is *stable* when at the end of the hold every tracking point
  moved less than ``drift_tol_m`` over the last ``drift_window_s`` and the tip is within
  ``tip_tol_m`` of the set point;
* the growth rate of each candidate's out-of-plane mode
  (:func:`softkoop.tasks.out_of_plane_growth.out_of_plane_growth`: the planar equilibrium
  settled on a damped copy, handed to the plant, pushed out of its plane).

The rule: the stable candidate with the smallest tip error wins (ties: the smallest input
amplitude, for headroom), and its reference is the held positions at the end of the hold (a
steady state of the plant with the tip at the set point). When none is stable, the candidate
whose out-of-plane mode grows slowest wins (``stable=False``; the *most holdable* shape, the one
that leaves feedback the most time per sample): of the candidates whose rate is within
``growth_margin`` (relative) of the slowest, the one of smallest input amplitude (the rates of a
family cluster, and the input headroom is what the feedback acts with). Its reference is its
exact planar equilibrium (the damped hold's positions, rotated to the set point's azimuth). A candidate whose
planar equilibrium misses the set point by more than ``tip_tol_m`` (the damped hold settled
elsewhere) is never chosen this way; when every candidate misses, the one that drifted least is
carried with ``reference=None`` so that a caller falls back, and reports.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from softkoop._validation import as_array, positive_float, positive_int

__all__ = ["StableTipReference", "stable_tip_reference"]


@dataclass
class StableTipReference:
    """The chosen tip reference and the figures of the checks.

    Attributes
    ----------
    reference : (n_tracking * 3,) ndarray or None
        The chosen candidate's tracking-point positions [m]: the end of its hold on the plant
        (stable), or its exact planar equilibrium (unstable, the slowest-growing); None when no
        candidate's planar equilibrium reaches the set point.
    inputs : (m,) ndarray
        The chosen inputs (the shot inputs u*; only plant-knowledge options may use them).
    stable : bool
        Whether the chosen candidate passed the hold check (module docstring).
    tip_error_m : float
        |tip − set point| at the end of its hold [m].
    drift_m : float
        Largest movement of any tracking point over the last ``drift_window_s`` of its hold [m].
    growth_per_s : float
        Growth rate of the chosen candidate's out-of-plane mode [1/s] (< 0: it decays).
    chosen : int
        Index of the chosen candidate in ``candidates``.
    n_candidates, n_stable : int
        Candidates held on the plant, and how many of them passed.
    candidates : list of dict
        Per candidate: ``max_abs_input``, ``tip_error_m``, ``drift_m``, ``stable``,
        ``growth_per_s``, ``sign_changes`` (of the tip's out-of-plane deviation: 0 a divergence,
        several a flutter) and ``planar_tip_error_m`` (its planar equilibrium's tip against the
        set point [m]).
    """

    reference: np.ndarray | None
    inputs: np.ndarray
    stable: bool
    tip_error_m: float
    drift_m: float
    n_candidates: int
    n_stable: int
    growth_per_s: float = float("nan")
    chosen: int = 0
    candidates: list = field(default_factory=list)


def _planar_candidates(statics, tip, input_bound, seeds, n_starts):
    """The distinct exact planar equilibria with the tip at ``tip``: their inputs (k, m), their
    planar values (k, m / 2) (binormal values at azimuth 0) and the bend problem."""
    from softkoop.tasks.planar_tip import planar_tip_bend

    bend = planar_tip_bend(statics.n, tip, input_bound)
    found: list[np.ndarray] = []
    values: list[np.ndarray] = []
    for seed in seeds:
        sols = statics.exact_solutions(
            bend.dense, weights=bend.weights, bound=bend.bound, n_starts=n_starts, seed=seed
        )
        for v in sols:
            u = np.clip(bend.inputs(v), -input_bound, input_bound)
            if not any(np.abs(u - w).max() < 1e-3 for w in found):
                found.append(u)
                values.append(np.asarray(v, dtype=np.float64))
    k, ncp = len(found), statics.n_control_points
    return np.array(found).reshape(k, 2 * ncp), np.array(values).reshape(k, ncp), bend


def _choose(ok, tip_err, amp, growth, planar_err, drift, tip_tol_m, growth_margin):
    """Index of the chosen candidate and whether it has a reference (module docstring)."""
    if np.any(ok):
        idx = np.flatnonzero(ok)
        return int(idx[np.lexsort((amp[idx], tip_err[idx]))[0]]), True
    reach = np.flatnonzero(planar_err <= tip_tol_m)
    if reach.size:
        slowest = growth[reach].min()
        near = reach[growth[reach] <= slowest + growth_margin * abs(slowest)]
        return int(near[np.lexsort((growth[near], amp[near]))[0]]), True
    return int(np.argmin(drift)), False


def stable_tip_reference(
    model,
    tip,
    *,
    seeds=(0, 1, 2),
    n_starts: int = 30,
    input_bound: float = 1.0,
    hold_s: float = 8.0,
    drift_window_s: float = 1.0,
    drift_tol_m: float = 1e-3,
    tip_tol_m: float = 2e-3,
    pulse: float = 1e-3,
    pulse_s: float = 0.1,
    pulse_seed: int = 0,
    growth_push: float = 1e-6,
    growth_margin: float = 0.1,
    threads: int = 2,
) -> StableTipReference:
    """The most holdable equilibrium of ``model`` (a ``softkoop.rod.soft_arm``) with its tip at
    ``tip``: a stable one if there is one, else the one whose out-of-plane mode grows slowest.

    Parameters
    ----------
    model : softkoop.rod.RodModel
        The plant (its own damping: the check holds on the plant, not a damped copy).
    tip : (3,) array_like
        Tip set point [m].
    seeds, n_starts :
        Multi-start seeds and starts per seed of the planar statics' exact solutions.
    input_bound : float
        Bound on every input.
    hold_s : float
        Length of each hold from rest [s]; long enough for an unstable shape to whirl away.
    drift_window_s, drift_tol_m, tip_tol_m :
        The stability check (module docstring) [s, m, m].
    pulse, pulse_s, pulse_seed :
        Amplitude, length [s] and seed of the random input pulse added at the start of each
        hold (it breaks the planar symmetry; 0 disables it).
    growth_push : float
        Push of the growth-rate measurement
        (:func:`softkoop.tasks.out_of_plane_growth.out_of_plane_growth`).
    growth_margin : float
        Relative margin on the slowest growth rate within which the unstable candidates count
        as equally holdable (the smallest input amplitude of them wins).
    threads : int
        Simulation threads (the candidates are held in one batch).

    Raises
    ------
    ValueError
        If no planar equilibrium puts the tip at ``tip`` within ``input_bound``.
    """
    import softkoop.rod as rod
    from softkoop import shapes
    from softkoop.tasks.out_of_plane_growth import out_of_plane_growth

    tip = as_array(tip, "tip", shape=(3,))
    hold_s = positive_float(hold_s, "hold_s")
    drift_window_s = positive_float(drift_window_s, "drift_window_s")
    if drift_window_s >= hold_s:
        raise ValueError(
            f"drift_window_s: must be shorter than hold_s = {hold_s}, got {drift_window_s}"
        )
    drift_tol_m = positive_float(drift_tol_m, "drift_tol_m")
    tip_tol_m = positive_float(tip_tol_m, "tip_tol_m")
    if not growth_margin >= 0:
        raise ValueError(f"growth_margin: expected a relative margin >= 0, got {growth_margin!r}")
    if not pulse >= 0:
        raise ValueError(f"pulse: expected an amplitude >= 0, got {pulse!r}")
    statics = shapes.ArmPlanarStatics(model.config)
    U, V, bend = _planar_candidates(
        statics,
        tip,
        positive_float(input_bound, "input_bound"),
        tuple(seeds),
        positive_int(n_starts, "n_starts"),
    )
    if U.shape[0] == 0:
        raise ValueError(
            f"tip: no planar equilibrium puts the tip at {tip.tolist()} with inputs in "
            f"±{input_bound}; choose a reachable set point or raise input_bound"
        )
    dt = float(model.sample_dt)
    n = max(2, int(round(hold_s / dt)))
    window = max(1, int(round(drift_window_s / dt)))
    sched = np.repeat(U[:, None, :], n, axis=1)
    k_pulse = min(n, int(round(pulse_s / dt)))
    if pulse > 0 and k_pulse > 0:
        rng = np.random.default_rng(pulse_seed)
        sched[:, :k_pulse] += pulse * rng.standard_normal((U.shape[0], k_pulse, U.shape[1]))
        sched = np.clip(sched, -input_bound, input_bound)
    Y = np.asarray(rod.simulate_batch(model, sched, threads=threads, progress=False).y)
    if not np.all(np.isfinite(Y)):
        raise RuntimeError(
            "stable_tip_reference: a hold on the plant diverged (non-finite outputs)"
        )
    P = Y.reshape(U.shape[0], Y.shape[1], -1, 3)
    tip_err = np.linalg.norm(P[:, -1, -1] - tip, axis=1)
    drift = np.abs(Y[:, -1] - Y[:, -1 - window]).max(axis=1)
    ok = (drift <= drift_tol_m) & (tip_err <= tip_tol_m)
    amp = np.abs(U).max(axis=1)
    modes = [out_of_plane_growth(model, v, push=growth_push) for v in V]
    growth = np.array([g.growth_per_s for g in modes])
    rotation = bend.rotation()
    planar = np.stack([g.positions @ rotation.T for g in modes])  # at the set point's azimuth
    planar_err = np.linalg.norm(planar[:, -1] - tip, axis=1)
    best, has_reference = _choose(
        ok, tip_err, amp, growth, planar_err, drift, tip_tol_m, growth_margin
    )
    if ok[best]:
        reference = Y[best, -1].copy()
    else:
        reference = planar[best].reshape(-1).copy() if has_reference else None
    return StableTipReference(
        reference=reference,
        inputs=U[best].copy(),
        stable=bool(ok[best]),
        tip_error_m=float(tip_err[best]),
        drift_m=float(drift[best]),
        n_candidates=int(U.shape[0]),
        n_stable=int(ok.sum()),
        growth_per_s=float(growth[best]),
        chosen=best,
        candidates=[
            {
                "max_abs_input": float(a),
                "tip_error_m": float(e),
                "drift_m": float(d),
                "stable": bool(s),
                "growth_per_s": float(g.growth_per_s),
                "sign_changes": g.sign_changes,
                "planar_tip_error_m": float(pe),
            }
            for a, e, d, s, g, pe in zip(amp, tip_err, drift, ok, modes, planar_err)
        ],
    )
