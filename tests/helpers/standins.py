"""Cheap analytic stand-ins for the physics plant, used by the shape/closed-loop tests.

ToyArm: a planar-or-3-D inextensible chain of unit length whose bending curvature in the x–z and
y–z planes is a hat-function expansion of the inputs (5 hats per plane, 10 inputs, like the
arm's two spline muscles), behind a first-order lag per input. Its steady state under a constant
u is known in closed form (the lag settles to u), so shooting and closed-loop code can be tested
against exact answers without a rod simulator.
"""

import numpy as np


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
        pts = np.concatenate(
            [np.zeros((1, 3)), np.cumsum(0.5 * (tan[1:] + tan[:-1]) * ds[:, None], axis=0)]
        )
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


class _Result:
    def __init__(self, y):
        self.y = y


class ToyArmModel:
    """The ToyArm as a model for the pipeline (softkoop.data "custom" system protocol plus the
    rod model's simulator()/simulate()/with_overrides())."""

    n_inputs = 10
    n_outputs = 18
    n_tracking = 6
    sample_dt = 0.01

    def __init__(self, curvature_scale=6.0, lag=0.3):
        self.curvature_scale = float(curvature_scale)
        self.lag = float(lag)
        self.config = {"toy": "arm", "curvature_scale": self.curvature_scale, "lag": self.lag}

    # one chain of 6 tracking points from a clamped base, as a rod model's (the kinematic
    # coordinates of softkoop.kinematics.KinematicChains.from_rod_model)
    tracking_indices = [(0, i) for i in range(6)]

    def rest_positions(self):
        return [self.simulator().positions(np.zeros(10))]

    def simulator(self):
        return ToyArm(curvature_scale=self.curvature_scale, lag=self.lag)

    def with_overrides(self, damping_constant=None):
        # stronger damping = faster lag; the steady states do not change
        return ToyArmModel(self.curvature_scale, 0.9 if damping_constant else self.lag)

    def simulate(self, U):
        sim = self.simulator()
        ys = [sim.y.copy()] + [sim.step_sample(u).copy() for u in np.asarray(U)]
        return _Result(np.array(ys))

    def simulate_batch(self, U, threads=None, record_state=False):
        return {"y": np.stack([self.simulate(u).y for u in np.asarray(U)])}


def make_toy_arm(**overrides):
    return ToyArmModel(**overrides)


class CondensedLstsqMPC:
    """Unconstrained condensed MPC solved by least squares, then clipped to the input box: a
    stand-in for softkoop.DenseMPC (same constructor and ``control``), used only to exercise the
    pipeline's wiring when the real one is not built."""

    def __init__(
        self,
        model,
        horizon=25,
        Q=None,
        R=None,
        Q_terminal=None,
        u_min=None,
        u_max=None,
        du_max=None,
    ):
        self.model = model
        self.n_inputs = model.n_inputs
        A, B, C = model.A, model.B, model.C
        p, m, N = C.shape[0], B.shape[1], horizon
        Q = np.eye(p) if Q is None else np.asarray(Q)
        R = np.zeros((m, m)) if R is None else np.asarray(R)
        Qt = Q if Q_terminal is None else np.asarray(Q_terminal)
        Phi, Gam = [], np.zeros((N * p, N * m))
        Ak = np.eye(A.shape[0])
        AkB = []
        for i in range(N):
            AkB.append(Ak @ B)
            Ak = A @ Ak
            Phi.append(C @ Ak)
        for i in range(N):
            for j in range(i + 1):
                Gam[i * p : (i + 1) * p, j * m : (j + 1) * m] = C @ AkB[i - j]
        self.Phi = np.vstack(Phi)
        wq = np.concatenate([np.sqrt(np.diag(Q))] * (N - 1) + [np.sqrt(np.diag(Qt))])
        self.wq = wq
        self.Gw = np.vstack([wq[:, None] * Gam, np.kron(np.eye(N), np.sqrt(np.maximum(R, 0)))])
        self.N, self.p, self.m = N, p, m
        self.Gpinv = np.linalg.pinv(self.Gw)  # the unconstrained solution is linear in the data
        self.lo = -np.inf if u_min is None else model.u_scaler.transform(u_min)
        self.hi = np.inf if u_max is None else model.u_scaler.transform(u_max)

    def control(self, y_history, u_history, reference):
        lm = self.model
        z0 = lm.lift_history(y_history, u_history)
        r = np.tile(lm.y_scaler.transform(reference), self.N)
        rhs = np.concatenate([self.wq * (r - self.Phi @ z0), np.zeros(self.N * self.m)])
        U = self.Gpinv @ rhs
        return lm.u_scaler.inverse_transform(np.clip(U[: self.m], self.lo, self.hi))
