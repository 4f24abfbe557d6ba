"""The robustness suite's plants and scenarios, and the closed loop that applies them.

Scenarios (the step at ``step_k``):

* ``nominal``;
* ``input_bias``: ``+bias`` on every input from the step on;
* ``tip_load``: a constant point force from the step on (the arm: ``tip_force`` [N] in −x at the
  tip; the grid: ``grid_load`` [N] in +y at the middle node of the top edge);
* ``noise``: Gaussian σ = ``noise_sigma`` [m] on every output, every sample;
* ``mismatch``: the plant's Young's modulus +20 % and damping ×1.5 against the plant that made
  the data.

The controller sees the measured outputs and the reference only; the loop alone touches the
plant.
"""

from __future__ import annotations

import numpy as np
from threadpoolctl import threadpool_limits

__all__ = [
    "ARM_TASKS",
    "GRID_TASKS",
    "SCENARIOS",
    "loaded_config",
    "mismatched",
    "plant_model",
    "run_loop",
    "step_scenarios",
    "switch_to_loaded",
    "take_over_state",
]

ARM_TASKS = ("tip", "C", "S", "U")
GRID_TASKS = ("fold", "bowl", "franke")
SCENARIOS = ("nominal", "input_bias", "tip_load", "noise", "mismatch")
step_scenarios = ("input_bias", "tip_load")  # the scenarios with a step (recovery is measured)


def plant_model(system: str = "arm", *, mismatch: bool = False, grid_size: int = 4, overrides=None):
    """The physics plant of the suite: ``system`` "arm" (``soft_arm(torque_scale=80)``) or
    "grid" (``grid(grid_size)``); with ``mismatch``, E +20 % and damping ×1.5. ``overrides``
    (a dict of the preset's config entries, e.g. the arm's ``muscle_profile``) change the plant
    before the mismatch is applied; an unknown entry raises naming it."""
    import softkoop.rod as rod

    if system == "arm":
        base = rod.soft_arm(torque_scale=80.0)
    elif system == "grid":
        base = rod.grid(int(grid_size))
    else:
        raise ValueError(f"system: expected 'arm' or 'grid', got {system!r}")
    if overrides:
        unknown = sorted(set(overrides) - set(base.config))
        if unknown:
            raise ValueError(
                f"overrides: unknown {system} config entries {unknown}; known: "
                f"{sorted(base.config)}"
            )
        base = base.with_overrides(**overrides)
    return mismatched(base) if mismatch else base


def mismatched(model):
    """The ``mismatch`` scenario's plant: ``model`` with Young's modulus +20 % and damping ×1.5
    (a rod model with ``youngs_modulus`` and ``damping_constant`` config entries); an explicit
    time step beyond the stiffer plant's stability estimate is lowered to the largest one within
    it that divides the sample period."""
    cfg = model.config
    missing = [k for k in ("youngs_modulus", "damping_constant") if k not in cfg]
    if missing:
        raise ValueError(f"mismatch: the plant's config has no {missing} to perturb")
    stiffer = model.with_overrides(
        youngs_modulus=1.2 * float(cfg["youngs_modulus"]),
        damping_constant=1.5 * float(cfg["damping_constant"]),
    )
    if stiffer.config.get("stepper") == "implicit" or stiffer.dt <= stiffer.stable_dt():
        return stiffer
    # The stiffer plant's waves are faster: an explicit step that was stable may no longer be
    # (the grid). Take the largest dt within the estimate that divides the sample period.
    n = int(np.ceil(stiffer.sample_dt / stiffer.stable_dt()))
    return stiffer.with_overrides(dt=stiffer.sample_dt / n)


def loaded_config(plant, force: float) -> dict:
    """The plant's config with the ``tip_load`` scenario's constant point force of ``force`` [N]:
    the arm's ``tip_force`` entry (in −x), or the grid's ``end_force`` entry on the rod whose end
    is the middle node of the top edge (in +y)."""
    if plant.kind == "arm":
        return {**plant.config, "tip_force": [-float(force), 0.0, 0.0]}
    if plant.kind == "grid":
        m = int(plant.config["m"])
        if m % 2:
            raise ValueError(f"grid_size: the top edge has a middle node for even sizes, got {m}")
        # horizontal rods come first, m per line bottom to top; rod (i = m/2 − 1, j = m) ends at
        # junction (m/2, m)
        rod_index = m * m + m // 2 - 1
        return {**plant.config, "end_force": {"rod": rod_index, "force": [0.0, float(force), 0.0]}}
    raise ValueError(f"plant: no tip_load scenario for a {plant.kind!r} model")


def switch_to_loaded(sim, plant, force: float) -> None:
    """Apply the ``tip_load`` force from now on: a system built with it takes over the running
    system's kinematic state and time (every rod)."""
    from softkoop.rod.model import RodModel

    loaded = RodModel(plant.kind, loaded_config(plant, force)).system()
    take_over_state(loaded, sim._system, plant.n_rods)  # the suite's plant-side access
    sim._system = loaded


def take_over_state(system, running, n_rods: int) -> None:
    """Copy the kinematic state (positions, velocities, angular velocities, directors) and the
    time of every rod of the C++ system ``running`` into ``system`` (same rods and sizes)."""
    for r in range(n_rods):
        for view in ("position", "velocity", "omega", "director"):
            getattr(system, view)(r)[...] = getattr(running, view)(r)
    system.time = running.time


def run_loop(
    plant,
    controller,
    reference,
    rest,
    *,
    n_steps: int,
    ramp_steps: int,
    step_k: int,
    scenario: str,
    rng,
    noise_sigma: float = 1e-3,
    bias: float = 0.05,
    load: float = 2.0,
    step_cpu_ns: list | None = None,
) -> np.ndarray:
    """Closed loop on ``plant`` for ``n_steps`` samples; returns the outputs Y (n_steps + 1, p).

    The controller (``control(y_measured, reference) -> u``) gets the (noisy) outputs and the
    reference (p,) ramped from ``rest`` (p,) over ``ramp_steps`` samples; the scenario acts on
    the plant at sample ``step_k`` (``load`` [N] for ``tip_load``, ``bias`` on the inputs).
    ``step_cpu_ns``, if given, gets the CPU time of the calling thread spent in each
    controller call [ns] (``time.thread_time_ns``: the controller's work without the time the
    thread waited to be scheduled, which the controller's wall-clock timings include)."""
    import time

    if scenario not in SCENARIOS:
        raise ValueError(f"scenario: expected one of {SCENARIOS}, got {scenario!r}")
    sim = plant.simulator()
    sim.reset()
    p = reference.shape[0]
    Y = np.empty((n_steps + 1, p))
    Y[0] = sim.y
    # One BLAS thread in the loop: on two shared cores a multi-threaded factorisation inside a
    # controller call waits for the other core, and its workers' time would escape
    # the calling thread's CPU clock that step_cpu_ns reads.
    with threadpool_limits(limits=1):
        for k in range(n_steps):
            if scenario == "tip_load" and k == step_k:
                switch_to_loaded(sim, plant, load)
            y_meas = Y[k] + (noise_sigma * rng.normal(size=p) if scenario == "noise" else 0.0)
            s = min(1.0, (k + 1) / ramp_steps) if ramp_steps else 1.0
            ref_k = rest + s * (reference - rest)
            c0 = time.thread_time_ns()
            u = controller.control(y_meas, ref_k)
            if step_cpu_ns is not None:
                step_cpu_ns.append(time.thread_time_ns() - c0)
            Y[k + 1] = sim.step_sample(
                u + bias if (scenario == "input_bias" and k >= step_k) else u
            )
    return Y
