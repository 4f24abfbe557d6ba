"""Trajectory data of the deep Koopman estimator: the accepted layouts of (Y, U) and the
output scaling shared by all channels (docs/trajectory_data.md)."""

from __future__ import annotations

import numpy as np

from softkoop._validation import as_array
from softkoop.linear_model import AffineScaler
from softkoop.trajectory_layout import simulation_inputs


def trajectories(Y, U, name_y: str = "Y", name_u: str = "U"):
    """Normalise trajectory data to lists of (T_i+1, p) outputs and (T_i, m) inputs (float64).

    Accepts one trajectory as 2-D arrays, a batch as 3-D arrays (n_traj, T+1, p) with
    (n_traj, T, m) or (n_traj, T+1, m), or lists of 2-D arrays of possibly different lengths.
    Each trajectory's inputs may have one row fewer than its outputs or as many (the last
    row is then unused and dropped): the rule of :mod:`softkoop.trajectory_layout`.
    """
    if isinstance(Y, (list, tuple)) and len(Y) and np.ndim(Y[0]) == 2:
        ys = [as_array(y, f"{name_y}[{i}]", ndim=2) for i, y in enumerate(Y)]
    else:
        y = as_array(Y, name_y, ndim=(2, 3))
        ys = [y] if y.ndim == 2 else list(y)
    if isinstance(U, (list, tuple)) and len(U) and np.ndim(U[0]) == 2:
        us = [as_array(u, f"{name_u}[{i}]", ndim=2) for i, u in enumerate(U)]
    else:
        u = as_array(U, name_u, ndim=(2, 3))
        us = [u] if u.ndim == 2 else list(u)
    if len(ys) == 0:
        raise ValueError(f"{name_y}: no trajectories given")
    if len(ys) != len(us):
        raise ValueError(
            f"{name_y}/{name_u}: {len(ys)} output trajectories but {len(us)} input trajectories"
        )
    p, m = ys[0].shape[1], us[0].shape[1]
    if p == 0:
        raise ValueError(f"{name_y}: has zero output channels")
    for i, (y, u) in enumerate(zip(ys, us)):
        if y.shape[1] != p:
            raise ValueError(f"{name_y}[{i}]: has {y.shape[1]} channels, trajectory 0 has {p}")
        if u.shape[1] != m:
            raise ValueError(f"{name_u}[{i}]: has {u.shape[1]} channels, trajectory 0 has {m}")
        us[i] = np.ascontiguousarray(simulation_inputs(y, u, f"{name_y}[{i}]", f"{name_u}[{i}]"))
    return ys, us


def shared_half_range(scaler: AffineScaler) -> AffineScaler:
    """The same centres, one half-range (the largest) for every non-constant channel."""
    const = np.asarray(scaler.constant, dtype=bool)
    if const.all():
        return scaler
    half = np.where(const, scaler.half_range, scaler.half_range[~const].max())
    return AffineScaler(scaler.centre.copy(), half, const.copy())
