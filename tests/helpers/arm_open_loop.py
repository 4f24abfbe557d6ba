"""Open-loop data of a small soft arm for controller tests: piecewise-constant random inputs."""

import numpy as np

import softkoop.rod as rod


def piecewise_data(arm, *, n_runs: int, n_levels: int, hold: int, amplitude: float, seed: int):
    """(Y, U) lists from rest: each run holds ``n_levels`` U[-a, a]^m levels ``hold`` samples
    each; U padded to the outputs' length (the estimators' layout)."""
    rng = np.random.default_rng(seed)
    U = np.repeat(rng.uniform(-amplitude, amplitude, (n_runs, n_levels, arm.n_inputs)), hold, 1)
    Y = rod.simulate_batch(arm, np.ascontiguousarray(U), progress=False).y
    return list(np.asarray(Y)), [np.vstack([u, u[-1:]]) for u in U]


def final_error(arm, controller, target, n_steps: int = 200) -> float:
    """Largest tracking-point distance [m] to ``target`` after ``n_steps`` samples of
    ``controller.control(y, target)`` on ``arm`` from rest."""
    sim = arm.simulator()
    sim.reset()
    y = np.asarray(sim.y)
    for _ in range(n_steps):
        y = np.asarray(sim.step_sample(controller.control(y, target)))
    return float(np.linalg.norm((y - target).reshape(-1, 3), axis=1).max())


def kinematic_fit(arm, **edmd):
    """A KinematicEDMD (delays 1 unless ``edmd`` says otherwise) of 12 open-loop runs of
    ``arm`` (8 levels of U[-0.4, 0.4] held 25 samples), and its data ``(Y, U)``."""
    import warnings

    from softkoop.kinematic_model import KinematicEDMD

    Y, U = piecewise_data(arm, n_runs=12, n_levels=8, hold=25, amplitude=0.4, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the clamped base: constant channels of the q fit
        return KinematicEDMD(arm, **{"delays": 1, **edmd}).fit(Y, U), (Y, U)
