"""A tiny deterministic stand-in for a rod model (tests only, never shipped).

Discrete linear system y_{k+1} = a * y_k + B u_k with y_0 = 0 and p = 3 * n_points outputs. It
follows the protocol of softkoop.data.systems (n_inputs, n_outputs, sample_dt, config,
simulate_batch). ``delay`` (s per trajectory) makes runs slow enough to be killed mid-way.
"""

from __future__ import annotations

import time

import numpy as np


class StandIn:
    def __init__(self, n_inputs=2, n_points=2, sample_dt=0.01, decay=0.9, delay=0.0, state_size=0):
        self.n_inputs = int(n_inputs)
        self.n_outputs = 3 * int(n_points)
        self.sample_dt = float(sample_dt)
        self.decay = float(decay)
        self.delay = float(delay)
        self.state_size = int(state_size)
        rng = np.random.default_rng(1234)
        self.B = rng.standard_normal((self.n_outputs, self.n_inputs))
        self.config = {
            "kind": "standin",
            "n_inputs": self.n_inputs,
            "n_outputs": self.n_outputs,
            "sample_dt": self.sample_dt,
            "decay": self.decay,
        }

    def simulate(self, U):
        T = U.shape[0]
        y = np.zeros((T + 1, self.n_outputs))
        for k in range(T):
            y[k + 1] = self.decay * y[k] + self.B @ U[k]
        return y

    def simulate_batch(self, U, threads=None, record_state=False):
        ys = []
        for b in range(U.shape[0]):
            if self.delay:
                time.sleep(self.delay)
            ys.append(self.simulate(U[b]))
        out = {"y": np.stack(ys)}
        if record_state:
            out["state"] = np.concatenate([out["y"], -out["y"]], axis=2)[
                ..., : max(self.state_size, 1)
            ]
        return out


def make(**overrides):
    return StandIn(**overrides)


def standin_config(
    n_train=10, n_validation=3, n_steps=40, chunk_size=4, kind="piecewise", seed=7, **overrides
):
    return {
        "system": {
            "kind": "custom",
            "factory": "helpers.data_standin:make",
            "overrides": overrides,
        },
        "schedule": {"kind": kind, "hold": 0.1},
        "dataset": {
            "n_train": n_train,
            "n_validation": n_validation,
            "n_steps": n_steps,
            "chunk_size": chunk_size,
            "seed": seed,
        },
    }
