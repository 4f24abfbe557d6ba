"""The main job's validation of the model it controls with on closed-loop data, beside the
open-loop job set, with the physics floor drawn in.

Closed-loop data (:func:`softkoop.data.closed_loop_data.closed_loop_dataset`): DenseMPC on the
job's model tracks random reachable references (shapes held by random inputs, never a task's
solution inputs) with ±0.02 exploration noise. On each set the model's open-loop rollouts are
scored by eq. 2.14 (:func:`softkoop.tasks.common.validation_errors`). The physics floor is the
plant against itself under 1e-9 input noise: with the muscle profile re-evaluated at every input
change, no model can beat it.
"""

from __future__ import annotations

import numpy as np

from softkoop.tasks.common import validation_errors

__all__ = ["closed_loop_validation_stage", "physics_floor"]

FLOOR_NOISE = 1e-9


def physics_floor(model, Y, U, length: float, seed: int, threads: int) -> np.ndarray:
    """eq. 2.14 Error_mean(t) (B, T + 1) of the plant ``model`` against its own outputs ``Y``
    (B, T + 1, p) under its inputs ``U`` (B, T, m) plus Gaussian noise of σ = 1e-9."""
    import softkoop.rod as rod

    rng = np.random.default_rng(seed)
    lo, hi = getattr(model, "input_range", (-np.inf, np.inf))
    Un = np.asarray(U) + FLOOR_NOISE * rng.standard_normal(np.shape(U))
    Un = np.ascontiguousarray(np.clip(Un, lo, hi))  # saturated inputs stay on the bound
    Yn = np.asarray(rod.simulate_batch(model, Un, threads=threads, progress=False).y)
    return np.sqrt(np.mean((Yn - np.asarray(Y)) ** 2, axis=2)) / length


def closed_loop_validation_stage(ctx, model, val, lms: dict, length: float) -> dict:
    """Validate ``lms[suite.model]`` on ``suite.validation_runs`` closed-loop runs and on the
    job's validation set ``val``; fills ``metrics["suite"]["validation"]`` and saves the
    ``validation_closed_loop`` figure. Returns the entry ({} when off or not a rod plant)."""
    from softkoop.data.closed_loop_data import closed_loop_dataset
    from softkoop.rod.model import RodModel
    from softkoop.tasks import plots

    cfg = ctx.cfg
    sc = cfg["suite"]
    suite = ctx.metrics.get("suite")
    if not sc["validation_runs"] or not suite or suite.get("skipped"):
        return {}
    if not isinstance(model, RodModel):  # the floor needs the batch rod simulator
        suite["validation"] = {"skipped": "the plant is not a rod model"}
        return suite["validation"]
    lm = lms[sc["model"]]
    seed = int(cfg["run"]["seed"])
    with ctx.st.timed("closed_loop_validation"):
        cld = closed_loop_dataset(
            model,
            n_runs=sc["validation_runs"],
            n_steps=sc["validation_steps"],
            model=lm,
            noise=0.02,
            seed=seed,
            threads=ctx.threads,
        )
        sets = {
            "open-loop job set": (np.asarray(val.y), np.asarray(val.u)),
            "closed-loop set": (np.stack(cld.Y), np.stack(cld.U)),
        }
        panels, entry = {}, {"closed_loop_data": cld.info}
        for label, (Y, U) in sets.items():
            ve = validation_errors(lm, Y, U, length=length)
            floor = physics_floor(model, Y, U, length, seed, ctx.threads)
            d = int(lm.n_delays)
            panels[label] = {
                sc["model"]: ve["error_mean_t"].mean(axis=0),
                "physics floor": floor[:, d:].mean(axis=0),
            }
            entry[label.replace(" ", "_").replace("-", "_")] = {
                "mean_error_max": float(ve["mean_error"].max()),
                "mean_error_min": float(ve["mean_error"].min()),
                "floor_mean_error_max": float(floor[:, d:].mean(axis=1).max()),
                "n_trajectories": int(Y.shape[0]),
            }
        suite["validation"] = entry
    dt = float(model.sample_dt)
    ctx.save(
        plots.plot_validation_panels(panels, dt=dt, title=f"{sc['model']}: eq. 2.14"),
        "validation_closed_loop",
    )
    return entry
