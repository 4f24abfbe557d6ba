"""Cheap analytic stand-ins for the physics plant, used by the shape/closed-loop tests.

ToyArm: a planar-or-3-D inextensible chain of unit length whose bending curvature in the x–z and
y–z planes is a hat-function expansion of the inputs (5 hats per plane, 10 inputs, like the
arm's two spline muscles), behind a first-order lag per input. Its steady state under a constant
u is known in closed form (the lag settles to u), so shooting and closed-loop code can be tested
against exact answers without a rod simulator.
"""
import importlib.util
import pathlib

import numpy as np


def load(name):
    """Import tests/<name>.py by path (pytest runs with --import-mode=importlib)."""
    path = pathlib.Path(__file__).with_name(f"{name}.py")
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


class ToyArm:
    n_inputs = 10
    n_tracking = 6
    n_outputs = 18
    sample_dt = 0.01

    def __init__(self, curvature_scale=6.0, lag=0.3, n_fine=201):
        self.scale = curvature_scale
        self.lag = lag
        self.s = np.linspace(0.0, 1.0, n_fine)
        self.track_idx = np.round(np.linspace(0, n_fine - 1, 6)).astype(int)
        nodes = np.linspace(0.2, 1.0, 5)
        width = nodes[1] - nodes[0]
        self.hats = np.clip(1.0 - np.abs(self.s[:, None] - nodes[None]) / width, 0.0, None)
        self.hats[self.s < 0.2 - width] = 0.0
        self.reset()

    @property
    def arclengths(self):
        return self.s[self.track_idx]

    def positions(self, a):
        """Tracking points (6, 3) for activations a (10,)."""
        kx = self.scale * self.hats @ a[:5]
        ky = self.scale * self.hats @ a[5:]
        ds = np.diff(self.s)
        tx = np.concatenate([[0.0], np.cumsum(0.5 * (kx[1:] + kx[:-1]) * ds)])
        ty = np.concatenate([[0.0], np.cumsum(0.5 * (ky[1:] + ky[:-1]) * ds)])
        tan = np.stack([np.sin(tx) * np.cos(ty), np.sin(ty), np.cos(tx) * np.cos(ty)], axis=1)
        pts = np.concatenate([np.zeros((1, 3)), np.cumsum(0.5 * (tan[1:] + tan[:-1]) * ds[:, None], axis=0)])
        return pts[self.track_idx]

    def steady(self, U):
        U = np.atleast_2d(U)
        return np.stack([self.positions(u) for u in U])

    # plant protocol
    def reset(self):
        self.a = np.zeros(10)
        self.t = 0.0
        self.y = self.positions(self.a).ravel()

    def step_sample(self, u):
        self.a = self.a + self.lag * (np.asarray(u, dtype=float) - self.a)
        self.t += self.sample_dt
        self.y = self.positions(self.a).ravel()
        return self.y
