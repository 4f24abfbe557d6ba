"""The kinematic decoder option of :class:`~softkoop.deep.DeepKoopman` (docs/deep_koopman.md,
"Kinematic decoder"): its configuration entry, the scalers of the bending state, and the C++
head (``softkoop._core.deep.KinematicDecoder``) built from them.

The decoder MLP outputs a scaled bending state q̃ per output block (the current output and,
with delays, each delayed one) and optionally a residual r; the outputs are

    q = q_c + q_h ⊙ q̃,   ŷ = (FK(q) − y_c) / y_h (+ r)

with FK the exact forward kinematics of :class:`~softkoop.kinematics.KinematicChains`.
"""

from __future__ import annotations

import numpy as np

from softkoop import _core
from softkoop.kinematics import KinematicChains

# A coordinate whose training range is narrower than this (a planar arm's out-of-plane angles)
# keeps this half-range, so the network's O(1) outputs move it by O(this), not by O(1).
MIN_Q_HALF_RANGE = 1e-6


def kinematic_config(chains, residual) -> dict:
    """The config entry of a kinematic decoder over ``chains`` (no scalers yet)."""
    if not isinstance(chains, KinematicChains):
        raise TypeError(
            "kinematics: expected a softkoop.kinematics.KinematicChains (e.g. "
            f"KinematicChains.from_rod_model(rod_model, Y)), got {type(chains).__name__}"
        )
    if not isinstance(residual, (bool, np.bool_)):
        raise TypeError(f"kinematic_residual: expected a bool, got {type(residual).__name__}")
    return {"chains": chains.spec(), "residual": bool(residual)}


def chains_of(cfg: dict) -> KinematicChains:
    return KinematicChains.from_spec(cfg["chains"])


def fit_scalers(cfg: dict, y_scaler, ys=None) -> None:
    """Set the output scaler (from ``y_scaler``) and the bending-state scaler (the range of
    κ(y) over the physical training outputs ``ys``, a list of (T_i+1, p); identity without)."""
    chains = chains_of(cfg)
    nq = chains.n_coordinates
    if ys is None:
        qc, qh = np.zeros(nq), np.ones(nq)
    else:
        q = chains.encode(np.concatenate(ys, axis=0))
        lo, hi = q.min(axis=0), q.max(axis=0)
        qc, qh = (hi + lo) / 2, np.maximum((hi - lo) / 2, MIN_Q_HALF_RANGE)
    cfg.update(
        y_centre=np.asarray(y_scaler.centre, float).tolist(),
        y_half_range=np.asarray(y_scaler.half_range, float).tolist(),
        q_centre=qc.tolist(),
        q_half_range=qh.tolist(),
    )


def make_decoder(cfg: dict, n_blocks: int):
    """The C++ head for ``n_blocks`` output blocks (the network's p(d+1) decoded rows)."""
    chains = chains_of(cfg)
    fk = forward_kinematics(chains)
    return _core.deep.KinematicDecoder(
        fk,
        int(n_blocks),
        bool(cfg["residual"]),
        np.tile(np.asarray(cfg["y_centre"], float), n_blocks),
        np.tile(np.asarray(cfg["y_half_range"], float), n_blocks),
        np.asarray(cfg["q_centre"], float),
        np.asarray(cfg["q_half_range"], float),
    )


def forward_kinematics(chains: KinematicChains):
    """The C++ forward kinematics of ``chains`` (the map of ``chains.decode``)."""
    return _core.deep.ForwardKinematics(
        chains.n_points,
        chains.chains,
        np.ascontiguousarray(chains.base_frames, dtype=float),
        [None if b is None else np.asarray(b, float) for b in chains.fixed_bases],
    )


def head_jacobian(cfg: dict, raw0: np.ndarray, p: int) -> tuple[np.ndarray, np.ndarray]:
    """Value (p,) and Jacobian (p, len(raw0)) of the first output block of the head with
    respect to the MLP's outputs raw0 (all of its rows)."""
    chains = chains_of(cfg)
    nq = chains.n_coordinates
    qc, qh = np.asarray(cfg["q_centre"]), np.asarray(cfg["q_half_range"])
    yc, yh = np.asarray(cfg["y_centre"]), np.asarray(cfg["y_half_range"])
    q = qc + qh * raw0[:nq]
    y, Jq = chains.decode(q, jacobian=True)
    val = (y - yc) / yh
    J = np.zeros((p, len(raw0)))
    J[:, :nq] = (Jq * qh[None, :]) / yh[:, None]
    if cfg["residual"]:
        nb = (len(raw0)) // (nq + p)
        at = nb * nq
        val = val + raw0[at : at + p]
        J[:, at : at + p] += np.eye(p)
    return val, J
