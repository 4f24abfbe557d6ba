"""Closed-loop validation data: a controller built on a rough model, exploring the plant.

Open-loop data (random inputs) seldom visit the shapes a controller drives the robot to; an
identified model should also be validated (and can be refitted) on closed-loop data. This
module makes such a set:

1. a *rough* model: EDMD (d = 1) from small-amplitude open-loop data (piecewise-constant
   inputs |u| ≤ ``id_amplitude``), unless a model is given;
2. per run, a random *reachable* reference: the shape the plant settles to under inputs
   u* ~ U[-input_bound, input_bound]^m held from rest for ``settle_steps`` samples;
3. the run: :class:`~softkoop.control.DenseMPC` on the rough model tracks that reference on
   the plant (:func:`softkoop.closed_loop.run_closed_loop`), with uniform exploration noise of
   ±``noise`` added to every input (then clipped to the bounds); the applied inputs and the
   measured outputs are recorded.

Everything is seeded: run i draws its reference inputs and its noise from
``numpy.random.default_rng([seed, i])``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from softkoop._validation import as_array, positive_float, positive_int

__all__ = ["ClosedLoopData", "closed_loop_dataset"]


@dataclass
class ClosedLoopData:
    """A closed-loop data set (physical units).

    Attributes
    ----------
    Y : list of (n_steps + 1, p) arrays, measured outputs (row 0 at rest)
    U : list of (n_steps, m) arrays, applied inputs (with the exploration noise)
    references : (n_runs, p) array, the reference of each run
    reference_inputs : (n_runs, m) array, the held inputs that reach each reference
    model : the controller's model (LinearModel)
    info : dict of the settings
    """

    Y: list
    U: list
    references: np.ndarray
    reference_inputs: np.ndarray
    model: object
    info: dict = field(default_factory=dict)


class _Exploring:
    """A controller whose inputs get uniform ±noise, clipped to [-bound, bound]."""

    def __init__(self, controller, noise: float, bound: float, rng):
        self.controller, self.noise, self.bound, self.rng = controller, noise, bound, rng

    def control(self, y_history, u_history, reference):
        u = np.asarray(self.controller.control(y_history, u_history, reference), dtype=np.float64)
        u = u + self.rng.uniform(-self.noise, self.noise, u.shape)
        return np.clip(u, -self.bound, self.bound)


def _rough_model(
    rod_model, n_id: int, id_steps: int, id_amplitude: float, hold_steps: int, seed: int, threads
):
    from softkoop.edmd import EDMD
    from softkoop.rod import simulate_batch

    rng = np.random.default_rng([seed, 10**6])
    m = rod_model.n_inputs
    n_levels = -(-id_steps // hold_steps)
    U = np.repeat(
        rng.uniform(-id_amplitude, id_amplitude, (n_id, n_levels, m)), hold_steps, axis=1
    )[:, :id_steps]
    Y = simulate_batch(rod_model, np.ascontiguousarray(U), threads=threads, progress=False).y
    return EDMD(delays=1).fit(list(Y), list(U)).model_


def closed_loop_dataset(
    rod_model,
    *,
    n_runs: int,
    n_steps: int,
    model=None,
    input_bound: float = 1.0,
    noise: float = 0.02,
    settle_steps: int = 300,
    horizon: int = 25,
    Q=1.0,
    R=1e-3,
    id_amplitude: float = 0.1,
    n_id: int = 16,
    id_steps: int = 300,
    hold_steps: int = 50,
    seed: int = 0,
    threads: int | None = None,
) -> ClosedLoopData:
    """Closed-loop runs of DenseMPC on a rough model tracking random reachable references.

    Parameters
    ----------
    rod_model : softkoop.rod.RodModel
        The plant (e.g. ``softkoop.rod.soft_arm()``).
    n_runs, n_steps : int
        Number of runs and samples per run.
    model : LinearModel, optional
        The controller's model; default: EDMD (d = 1) on ``n_id`` small-amplitude
        trajectories of ``id_steps`` samples, inputs |u| ≤ ``id_amplitude`` held
        ``hold_steps`` samples.
    input_bound : float
        Inputs (references' held inputs and the controller's bounds) lie in [-bound, bound].
    noise : float
        Half-width of the uniform exploration noise added to every applied input.
    settle_steps : int
        Samples the reference inputs are held to find each reference shape.
    horizon, Q, R : DenseMPC settings (prediction horizon in samples, weights).
    seed : int
    threads : int, optional
        Threads for the batch simulations (references, rough-model data).

    Returns
    -------
    ClosedLoopData
    """
    from softkoop.closed_loop import run_closed_loop
    from softkoop.control import DenseMPC
    from softkoop.rod import simulate_batch

    n_runs = positive_int(n_runs, "n_runs")
    n_steps = positive_int(n_steps, "n_steps")
    settle_steps = positive_int(settle_steps, "settle_steps")
    bound = positive_float(input_bound, "input_bound")
    noise = positive_float(noise, "noise", allow_zero=True)
    rough = model is None
    if rough:
        model = _rough_model(
            rod_model,
            positive_int(n_id, "n_id"),
            positive_int(id_steps, "id_steps"),
            positive_float(id_amplitude, "id_amplitude"),
            positive_int(hold_steps, "hold_steps"),
            seed,
            threads,
        )
    m = rod_model.n_inputs
    if model.n_inputs != m or model.n_outputs != rod_model.n_outputs:
        raise ValueError(
            f"model: has {model.n_inputs} inputs / {model.n_outputs} outputs, the "
            f"plant {m} / {rod_model.n_outputs}"
        )
    rngs = [np.random.default_rng([seed, i]) for i in range(n_runs)]
    u_star = np.array([r.uniform(-bound, bound, m) for r in rngs])
    held = np.ascontiguousarray(np.repeat(u_star[:, None, :], settle_steps, axis=1))
    refs = simulate_batch(rod_model, held, threads=threads, progress=False).y[:, -1]
    if not np.all(np.isfinite(refs)):
        raise RuntimeError("a reference simulation produced non-finite outputs")
    mpc = DenseMPC(
        model,
        horizon=positive_int(horizon, "horizon"),
        Q=Q,
        R=R,
        u_min=-bound * np.ones(m),
        u_max=bound * np.ones(m),
    )
    plant = rod_model.simulator()
    Ys, Us = [], []
    for i in range(n_runs):
        ctrl = _Exploring(mpc, noise, bound, rngs[i])
        res = run_closed_loop(
            plant,
            ctrl,
            as_array(refs[i], "reference"),
            n_steps=n_steps,
            n_delays=model.n_delays,
            u_init=np.zeros(m),
        )
        Ys.append(res.y)
        Us.append(res.u)
    info = {
        "n_runs": n_runs,
        "n_steps": n_steps,
        "input_bound": bound,
        "noise": noise,
        "settle_steps": settle_steps,
        "horizon": horizon,
        "seed": seed,
        "rough_model": rough,
        "id_amplitude": id_amplitude if rough else None,
    }
    return ClosedLoopData(Ys, Us, refs, u_star, model, info)
