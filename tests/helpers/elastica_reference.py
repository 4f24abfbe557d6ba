"""PyElastica 1.0.0 reference runs for the rod tests (test helper, not part of the package).

Each builder returns a finalized PyElastica simulator and the rods, set up exactly like the
softkoop system built next to it in the tests. ``run`` steps PositionVerlet with an optional
per-sample hook (used to change the spline muscle controls every sample).
"""

from __future__ import annotations

import numpy as np
import pytest

ea = pytest.importorskip("elastica")
from scipy.interpolate import make_interp_spline  # noqa: E402


class SplineMuscleTorquesReference(ea.NoForces):
    """Spline muscle torques of the soft-arm control environment (docs/theory/rod.md §8).

    Control values at X_j = j·L/(N+1) with zero end values; when the controls change, fit
    scipy's not-a-knot cubic spline and evaluate it at the cumulative current lengths; add
    scale·spline(s_k) to component `component` of the local external torque of element k.
    """

    def __init__(self, base_length, n_control_points, torque_scale, component, controls):
        super().__init__()
        self.X = np.linspace(0.0, base_length, n_control_points + 2)
        self.Y = np.zeros(n_control_points + 2)
        self.scale = torque_scale
        self.component = component
        self.controls = controls  # mutable array read at every call
        self.first = True
        self.tau = None

    def apply_torques(self, system, time=np.float64(0.0)):
        target = self.controls
        if self.first or not np.array_equal(self.Y[1:-1], target):
            self.first = False
            d = target - self.Y[1:-1]
            self.Y[1:-1] += np.sign(d) * np.minimum(np.inf, np.abs(d))
            spline = make_interp_spline(self.X, self.Y)
            self.tau = self.scale * spline(np.cumsum(system.lengths))
        system.external_torques[self.component, :] += self.tau


class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Damping, ea.Connections):
    pass


def straight_rod(n, start, direction, normal, L, r, rho, E, G):
    return ea.CosseratRod.straight_rod(
        n,
        np.asarray(start, float),
        np.asarray(direction, float),
        np.asarray(normal, float),
        L,
        r,
        rho,
        youngs_modulus=E,
        shear_modulus=G,
    )


def run(sim, dt, n_steps, *, stepper=None, every=None, hook=None):
    """Step `sim` n_steps times; call hook(sample_index) before each block of `every` steps."""
    stepper = stepper or ea.PositionVerlet()
    t = np.float64(0.0)
    for k in range(n_steps):
        if hook is not None and every and k % every == 0:
            hook(k // every)
        t = stepper.step(sim, t, dt)
    return t


def positions(rod):
    """PyElastica (3, n) -> softkoop (n, 3)."""
    return np.ascontiguousarray(rod.position_collection.T)


def directors(rod):
    """PyElastica (3, 3, n) -> softkoop (n, 3, 3)."""
    return np.ascontiguousarray(np.moveaxis(rod.director_collection, 2, 0))
