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
