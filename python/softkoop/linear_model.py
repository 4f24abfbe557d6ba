"""The single hand-off between identification and control: a lifted linear model.

    z[k+1] = A z[k] + B u[k],    y[k] = C z[k]

in *scaled* coordinates: outputs and inputs are mapped to [-1, 1] by affine scalers fitted on
training data (shared/design/koopman_mpc.md §1). Control code (DenseMPC, LQR) consumes a
LinearModel whatever produced it (EDMD, DeepKoopman, online RLS); it converts references,
bounds and measurements with the model's scalers and lifts measured histories with
``model.lift``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softkoop._validation import as_array

__all__ = ["AffineScaler", "LinearModel"]


@dataclass(frozen=True)
class AffineScaler:
    """x_scaled = (x - centre) / half_range, channel-wise.

    ``fit`` maps the data range of each channel to [-1, 1]; a constant channel gets
    half_range 1 (kept, not dropped) and is listed in ``constant``.
    """

    centre: np.ndarray
    half_range: np.ndarray

    @classmethod
    def identity(cls, n: int) -> "AffineScaler":
        return cls(np.zeros(n), np.ones(n))

    @classmethod
    def fit(cls, data, name: str = "data") -> "AffineScaler":
        x = as_array(data, name, ndim=2)
        if x.shape[0] == 0:
            raise ValueError(f"{name}: cannot fit a scaler on zero samples")
        lo, hi = x.min(axis=0), x.max(axis=0)
        half = (hi - lo) / 2.0
        half = np.where(half > 1e-12 * np.maximum(1.0, np.abs(hi)), half, 1.0)
        return cls((hi + lo) / 2.0, half)

    @property
    def size(self) -> int:
        return int(self.centre.shape[0])

    def transform(self, x) -> np.ndarray:
        return (np.asarray(x, dtype=np.float64) - self.centre) / self.half_range

    def inverse_transform(self, x) -> np.ndarray:
        return np.asarray(x, dtype=np.float64) * self.half_range + self.centre

    def transform_delta(self, dx) -> np.ndarray:
        """Scale a difference (no offset), e.g. a Δu bound."""
        return np.asarray(dx, dtype=np.float64) / self.half_range


class LinearModel:
    """z+ = A z + B u, y = C z (scaled coordinates), with scalers and a lift.

    Parameters
    ----------
    A : (N, N), B : (N, m), C : (p, N)
    y_scaler, u_scaler : AffineScaler, optional (identity if omitted)
    lift : callable ``lift(y_hist, u_hist) -> z`` on *scaled* histories, optional
        ``y_hist`` is (n_delays + 1, p) oldest first, ``u_hist`` is (n_delays, m) oldest
        first. The identifier that made the model provides it (EDMD: delay dictionary;
        deep: encoder). Without one, the model can only be simulated from a given z0.
    n_delays : int
        Number of past samples the lift needs (0 for a static lift).
    """

    def __init__(self, A, B, C, *, y_scaler=None, u_scaler=None, lift=None, n_delays: int = 0,
                 info: dict | None = None):
        self.A = as_array(A, "A", ndim=2)
        n = self.A.shape[0]
        if self.A.shape != (n, n):
            raise ValueError(f"A: expected a square matrix, got shape {self.A.shape}")
        self.B = as_array(B, "B", ndim=2)
        if self.B.shape[0] != n:
            raise ValueError(f"B: expected {n} rows to match A {self.A.shape}, got shape {self.B.shape}")
        self.C = as_array(C, "C", ndim=2)
        if self.C.shape[1] != n:
            raise ValueError(f"C: expected {n} columns to match A {self.A.shape}, got shape {self.C.shape}")
        self.y_scaler = y_scaler or AffineScaler.identity(self.C.shape[0])
        self.u_scaler = u_scaler or AffineScaler.identity(self.B.shape[1])
        if self.y_scaler.size != self.n_outputs:
            raise ValueError(f"y_scaler: size {self.y_scaler.size} != n_outputs {self.n_outputs}")
        if self.u_scaler.size != self.n_inputs:
            raise ValueError(f"u_scaler: size {self.u_scaler.size} != n_inputs {self.n_inputs}")
        self.lift = lift
        self.n_delays = int(n_delays)
        self.info = dict(info or {})

    @property
    def n_state(self) -> int:
        return self.A.shape[0]

    @property
    def n_inputs(self) -> int:
        return self.B.shape[1]

    @property
    def n_outputs(self) -> int:
        return self.C.shape[0]

    def lift_history(self, y_hist, u_hist) -> np.ndarray:
        """Lifted state from *physical* histories (scales them, then calls ``lift``)."""
        if self.lift is None:
            raise ValueError("this LinearModel has no lift; pass z0 directly")
        y = as_array(y_hist, "y_hist", shape=(self.n_delays + 1, self.n_outputs))
        u = as_array(u_hist, "u_hist", shape=(self.n_delays, self.n_inputs))
        return np.asarray(self.lift(self.y_scaler.transform(y), self.u_scaler.transform(u)), dtype=np.float64)

    def simulate(self, z0, U) -> np.ndarray:
        """Roll the model out from z0 under scaled inputs U (T, m); returns scaled Y (T+1, p)."""
        z = as_array(z0, "z0", shape=(self.n_state,)).copy()
        u = as_array(U, "U", ndim=2)
        if u.shape[1] != self.n_inputs:
            raise ValueError(f"U: expected {self.n_inputs} columns, got shape {u.shape}")
        out = np.empty((u.shape[0] + 1, self.n_outputs))
        out[0] = self.C @ z
        for k in range(u.shape[0]):
            z = self.A @ z + self.B @ u[k]
            out[k + 1] = self.C @ z
        return out

    def __repr__(self) -> str:
        return (f"LinearModel(n_state={self.n_state}, n_inputs={self.n_inputs}, "
                f"n_outputs={self.n_outputs}, n_delays={self.n_delays})")
