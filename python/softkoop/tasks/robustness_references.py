"""The robustness suite's references: reachable tracking-point positions made on the physics
(reference generation, thesis §4.4.2), with the shot inputs u* as a by-product.

The arm's: the closed-form planar statics (:class:`softkoop.shapes.ArmPlanarStatics`) finds the
muscle values of the letter or the tip bend (:mod:`softkoop.tasks.planar_tip`), a hold of them on
a strongly damped copy of the plant is the reference; the tip's is the most holdable of its exact
equilibria (:func:`softkoop.tasks.stable_tip.stable_tip_reference`: a stable one, else the one
whose out-of-plane mode grows slowest on the plant). The grid's: per-rod forces fitted to the
ideal surface on one steady-state Jacobian of the physics, corrected on the physics
(:func:`softkoop.references.shoot_grid`), then held on the plant itself.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from softkoop.tasks.planar_tip import planar_letter_bend, planar_tip_bend
from softkoop.tasks.stable_tip import stable_tip_reference

__all__ = ["TIP_TARGET", "References", "arm_references", "grid_references"]

TIP_TARGET = np.array([0.1, 0.2, 0.3])  # the arm's tip set point [m]


@dataclass
class References:
    """References of a set of tasks on one plant.

    reference : {task: (p,) ndarray} tracking-point positions [m] the controller tracks;
    shot_inputs : {task: (m,) ndarray} the inputs u* that hold them (reference generation's
    by-product: only plant-knowledge options may use them); edge_m : the grid's cell edge [m]
    (None for the arm); stability : {task: StableTipReference} the tip's stability check
    (:func:`softkoop.tasks.stable_tip.stable_tip_reference`).
    """

    reference: dict
    shot_inputs: dict
    edge_m: float | None = None
    stability: dict = field(default_factory=dict)


def arm_references(model, tasks, seed: int, threads: int) -> References:
    """Reachable arm references of ``tasks`` (tip, C, S, U) by the planar statics (multi-start
    seeded by ``seed``) and a 4 s hold on the plant with damping 2.5. The tip: the most holdable
    equilibrium with the tip at the set point (:func:`~softkoop.tasks.stable_tip.stable_tip_reference`:
    a stable one held on the plant itself, else the exact planar equilibrium whose out-of-plane
    mode grows slowest), and the planar bend of smallest inputs only when no candidate's planar
    equilibrium reaches the set point."""
    from softkoop import shapes

    statics = shapes.ArmPlanarStatics(model.config)
    n_el, L = statics.n, statics.length
    s_nodes = np.linspace(0.0, L, n_el + 1)
    final = shapes.RodSteadyState(model, damping_constant=2.5, settle_s=4.0, threads=threads)
    out = References({}, {})
    for task in tasks:
        if task == "tip":
            held = stable_tip_reference(model, TIP_TARGET, seeds=(seed,), threads=threads)
            out.stability[task] = held
            if held.reference is not None:  # the most holdable shape with the tip at the set point
                out.reference[task] = held.reference
                out.shot_inputs[task] = held.inputs
                continue
            bend = planar_tip_bend(n_el, TIP_TARGET, 1.0)
            fit = statics.fit(
                bend.dense,
                weights=bend.weights,
                bound=bend.bound,
                n_starts=60,
                seed=seed,
                prefer_small=True,
            )
        else:
            letter = shapes.letter_curve(task, s_nodes, length=L, base_fraction=0.2)
            bend = planar_letter_bend(letter[:, [0, 2]], 1.0)
            fit = statics.fit(bend.dense, bound=bend.bound, n_starts=60, seed=seed)
        planar = np.concatenate([np.zeros(statics.n_control_points), fit.values])
        ref = final(planar[None])[0] @ bend.rotation().T
        if task == "tip":
            ref[-1] = TIP_TARGET  # reachable by construction: the set point is tracked as given
        out.reference[task] = ref.reshape(-1)
        out.shot_inputs[task] = bend.inputs(fit.values)
    return out


def grid_references(model, tasks, threads: int, *, amplitude: float = 0.05) -> References:
    """Reachable grid references of ``tasks`` (fold, bowl, franke; ideal surfaces of peak
    ``amplitude`` [m]) by :func:`softkoop.references.shoot_grid` (forces in ±0.8, ridge 1e-3,
    two physics corrections) and a 6 s hold on the plant itself."""
    from softkoop import shapes
    from softkoop.references import shoot_grid, steady_state_gain

    steady = shapes.RodSteadyState(model, damping_constant=2.5, settle_s=2.5, threads=threads)
    gain = steady_state_gain(steady, int(model.n_inputs), step=0.5)
    rest = gain.rest
    side = float(max(np.ptp(rest[:, 0]), np.ptp(rest[:, 2])))
    edge = side / int(model.config["m"])
    targets = {t: shapes.grid_target(t, rest, amplitude=amplitude) for t in tasks}
    shot = shoot_grid(
        steady, gain, targets, bounds=(-0.8, 0.8), ridge=1e-3, iterations=2, tolerance_m=0.01
    )
    final = shapes.RodSteadyState(model, damping_constant=None, settle_s=6.0, threads=threads)
    held = final(np.stack([shot[t].u for t in tasks]))
    return References(
        reference={t: h.reshape(-1) for t, h in zip(tasks, held)},
        shot_inputs={t: np.asarray(shot[t].u, dtype=float) for t in tasks},
        edge_m=edge,
    )
