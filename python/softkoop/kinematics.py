"""Kinematic coordinates of tracking points on rods: encoding, exact forward kinematics, jacobian.

The tracking points of each rod form a *chain* from the rod's clamped (or joined) end. Each
segment i (point i to point i+1) is described by its length l_i and the rotation vector ω_i
of the minimal rotation taking the previous segment's frame axis d3 onto the segment's
tangent t_i, expressed in the previous frame (docs/identification.md, "Kinematic
observables"):

    t_loc = F_{i-1}^T t_i,   ω_i = atan2(|e3 × t_loc|, e3·t_loc) (e3 × t_loc)/|e3 × t_loc|,

whose third component is zero, so a segment has 3 numbers (ω_ix, ω_iy, l_i). The frames are
transported along the chain, F_i = F_{i-1} exp([ω_i]×), from the chain's base frame F_{-1}.
The read-out is the exact forward kinematics

    p_{i+1} = p_i + l_i F_i e3,

and its jacobian is analytic: d p_j / d l_i = F_i e3 and d p_j / d ω_{i,a} = μ_{i,a} ×
(p_j - p_i) for i < j, with μ_{i,a} = F_{i-1} J_l(ω_i) e_a and J_l the left jacobian of
SO(3). Positions of a chain's base point are a coordinate of their own (3 numbers) unless the
base is fixed (clamped), in which case it is a constant of the map.

The encoding runs in the C++ core (cpp/include/softkoop/koopman/kinematic_chains.hpp); the
decoding and its jacobian are vectorised over samples with numpy (S samples at a time).
"""

from __future__ import annotations

import numpy as np

from softkoop._validation import as_array

__all__ = ["KinematicChains"]

_SMALL = 1e-4  # below this angle the rotation coefficients use their Taylor series


def _coefficients(theta):
    """sinθ/θ, (1-cosθ)/θ², (θ-sinθ)/θ³ with series near 0 (vectorised)."""
    t2 = theta * theta
    small = theta < _SMALL
    ts = np.where(small, 1.0, theta)
    a = np.where(small, 1.0 - t2 / 6.0 + t2 * t2 / 120.0, np.sin(ts) / ts)
    b = np.where(small, 0.5 - t2 / 24.0 + t2 * t2 / 720.0, (1.0 - np.cos(ts)) / (ts * ts))
    c = np.where(
        small, 1.0 / 6.0 - t2 / 120.0 + t2 * t2 / 5040.0, (ts - np.sin(ts)) / (ts * ts * ts)
    )
    return a, b, c


def _skew2(w):
    """[ω]× for ω = (wx, wy, 0): (S, 2) -> (S, 3, 3)."""
    K = np.zeros(w.shape[:-1] + (3, 3))
    K[..., 0, 2] = w[..., 1]
    K[..., 1, 2] = -w[..., 0]
    K[..., 2, 0] = -w[..., 1]
    K[..., 2, 1] = w[..., 0]
    return K


def _rotation_and_jacobian(w, jacobian: bool):
    """exp([ω]×) (S, 3, 3) and, if asked, the first two columns of J_l(ω) (S, 3, 2)."""
    theta = np.sqrt(w[..., 0] ** 2 + w[..., 1] ** 2)
    a, b, c = _coefficients(theta)
    K = _skew2(w)
    K2 = K @ K
    eye = np.eye(3)
    R = eye + a[..., None, None] * K + b[..., None, None] * K2
    if not jacobian:
        return R, None
    J = eye + b[..., None, None] * K + c[..., None, None] * K2
    return R, J[..., :, :2]


def _base_frame(d3, hint=None) -> np.ndarray:
    """An orthonormal frame [d1 d2 d3] (columns) with the given d3; d1 from ``hint`` if given."""
    d3 = np.asarray(d3, dtype=np.float64)
    d3 = d3 / np.linalg.norm(d3)
    cands = [] if hint is None else [np.asarray(hint, dtype=np.float64)]
    cands += [np.eye(3)[0], np.eye(3)[1]]
    for h in cands:
        d1 = h - (h @ d3) * d3
        if np.linalg.norm(d1) > 1e-6:
            d1 = d1 / np.linalg.norm(d1)
            return np.column_stack([d1, np.cross(d3, d1), d3])
    raise ValueError("base frame: could not build a frame")  # unreachable: e_x, e_y span


class KinematicChains:
    """Kinematic coordinates q of a set of tracking points grouped into chains.

    Parameters
    ----------
    n_points : int
        Number of tracking points; outputs are y = [p_0, p_1, ...] (3 n_points,), metres.
    chains : list of lists of int
        Point indices of each chain, base first (each point in at most one chain; points in
        no chain are kept as raw coordinates).
    base_frames : (n_chains, 3, 3) array
        Frame F_{-1} (columns d1, d2, d3) of each chain's base; orthonormal.
    fixed_bases : (n_chains, 3) array or None entries
        The position of a fixed (clamped) base, or None for a base whose position is a
        coordinate.

    Attributes
    ----------
    n_coordinates : int
        Size of q: 3 per segment, 3 per free base, 3 per point in no chain.
    """

    def __init__(self, n_points: int, chains, base_frames, fixed_bases=None):
        self.n_points = int(n_points)
        self.chains = [list(map(int, c)) for c in chains]
        if not self.chains:
            raise ValueError("chains: at least one chain of tracking points is needed")
        seen = set()
        for ci, c in enumerate(self.chains):
            if len(c) < 2:
                raise ValueError(f"chains[{ci}]: a chain needs at least 2 points, got {c}")
            for j in c:
                if not 0 <= j < self.n_points or j in seen:
                    raise ValueError(
                        f"chains[{ci}]: point {j} is out of range [0, {self.n_points}) "
                        "or in another chain"
                    )
                seen.add(j)
        self.loose = [j for j in range(self.n_points) if j not in seen]
        F = as_array(base_frames, "base_frames", shape=(len(self.chains), 3, 3))
        for ci, f in enumerate(F):
            if np.abs(f.T @ f - np.eye(3)).max() > 1e-10 or np.linalg.det(f) < 0:
                raise ValueError(
                    f"base_frames[{ci}]: expected a rotation matrix (orthonormal, det +1)"
                )
        self.base_frames = F
        fb = [None] * len(self.chains) if fixed_bases is None else list(fixed_bases)
        if len(fb) != len(self.chains):
            raise ValueError(f"fixed_bases: expected {len(self.chains)} entries, got {len(fb)}")
        self.fixed_bases = [
            None if b is None else as_array(b, f"fixed_bases[{i}]", shape=(3,))
            for i, b in enumerate(fb)
        ]
        # Layout of q: per chain [base xyz if free] + [wx, wy, l] per segment; then loose xyz.
        off = 0
        self._layout = []
        for c, b in zip(self.chains, self.fixed_bases):
            base_at = None
            if b is None:
                base_at, off = off, off + 3
            self._layout.append((base_at, off))
            off += 3 * (len(c) - 1)
        self._loose_at = off
        self.n_coordinates = off + 3 * len(self.loose)
        from softkoop import _core

        self._core = _core.koopman.KinematicChains(
            self.n_points,
            self.chains,
            np.ascontiguousarray(F),
            [b is None for b in self.fixed_bases],
        )
        if self._core.n_coordinates != self.n_coordinates:  # the two layouts must agree
            raise RuntimeError("KinematicChains: the core's coordinate layout differs")
        # the fixed bases' positions for the core's decoding (rows of free bases are unused)
        self._base_positions = np.array(
            [np.zeros(3) if b is None else b for b in self.fixed_bases], dtype=np.float64
        ).reshape(len(self.chains), 3)

    @property
    def n_outputs(self) -> int:
        return 3 * self.n_points

    def bending_mask(self) -> np.ndarray:
        """(n_coordinates,) bool: True on the bending coordinates (ω_x, ω_y) of every chain
        segment, False on its length, the free bases' positions and the loose points."""
        mask = np.zeros(self.n_coordinates, dtype=bool)
        for c, (_, off) in zip(self.chains, self._layout):
            for i in range(len(c) - 1):
                mask[off + 3 * i : off + 3 * i + 2] = True
        return mask

    # -- construction ------------------------------------------------------------------------
    @classmethod
    def from_rod_model(cls, model, Y=None, *, fixed_tol: float = 1e-12) -> "KinematicChains":
        """Chains of a softkoop rod model: each rod's tracking points in node order.

        The base frame of a chain has d3 along its first segment at rest (and d1 along the
        rod's rest director d1 when the model's geometry gives one, else a fixed axis). A
        base is fixed when its position is constant in the outputs ``Y`` (a list of (T, p)
        arrays, e.g. the training data) to ``fixed_tol`` m, or, without Y, when it does not
        move in the model's rest configuration (always true: pass Y for grids).
        """
        idx = np.asarray(model.tracking_indices)
        rest = model.rest_positions()
        P0 = np.array([rest[r][:, n] if rest[r].shape[0] == 3 else rest[r][n] for r, n in idx])
        chains, frames = [], []
        for r in sorted(set(idx[:, 0].tolist())):
            pts = [j for j in np.argsort(idx[:, 1], kind="stable") if idx[j, 0] == r]
            if len(pts) < 2:
                continue
            chains.append(pts)
            normal = model.config.get("normal") if hasattr(model, "config") else None
            frames.append(_base_frame(P0[pts[1]] - P0[pts[0]], normal))
        fixed = []
        Ys = (
            None if Y is None else [as_array(y, "Y", ndim=2, shape=(None, 3 * len(idx))) for y in Y]
        )
        for c in chains:
            if Ys is None:
                fixed.append(P0[c[0]].copy())
                continue
            base = np.concatenate([y[:, 3 * c[0] : 3 * c[0] + 3] for y in Ys])
            moves = np.abs(base - base[0]).max() > fixed_tol
            fixed.append(None if moves else base[0].copy())
        return cls(len(idx), chains, np.array(frames), fixed)

    def spec(self) -> dict:
        return {
            "n_points": self.n_points,
            "chains": self.chains,
            "base_frames": self.base_frames.tolist(),
            "fixed_bases": [None if b is None else b.tolist() for b in self.fixed_bases],
        }

    def __reduce__(self):
        # the core encoder is rebuilt from the spec (it holds no other state)
        return (KinematicChains.from_spec, (self.spec(),))

    @classmethod
    def from_spec(cls, spec: dict) -> "KinematicChains":
        return cls(
            spec["n_points"], spec["chains"], np.array(spec["base_frames"]), spec["fixed_bases"]
        )

    # -- encode / decode ---------------------------------------------------------------------
    def encode(self, Y) -> np.ndarray:
        """Kinematic coordinates of outputs: Y (S, 3 n_points) or (3 n_points,) -> q (S, n_q).

        Computed by the C++ core (``softkoop._core.koopman.KinematicChains``): this is the
        per-sample path of the kinematic controllers.
        """
        single = np.ndim(Y) == 1
        y = as_array(np.atleast_2d(Y), "Y", ndim=2, shape=(None, self.n_outputs))
        q = self._core.encode(np.ascontiguousarray(y))
        return q[0] if single else q

    def decode(self, Q, *, jacobian: bool = False):
        """Positions from coordinates by forward kinematics: Q (S, n_q) -> Y (S, 3 n_points).

        With ``jacobian=True`` also returns dY/dQ (S, 3 n_points, n_q). A 1-D Q gives 1-D Y
        (and a 2-D jacobian). The positions alone are computed by the C++ core (the read-out of
        every kinematic rollout step); the jacobian here, in numpy.
        """
        single = np.ndim(Q) == 1
        q = as_array(np.atleast_2d(Q), "Q", ndim=2, shape=(None, self.n_coordinates))
        if not jacobian:  # the C++ core: the per-sample read-out of the kinematic rollouts
            Y = self._core.decode(np.ascontiguousarray(q), self._base_positions)
            return Y[0] if single else Y
        S = q.shape[0]
        P = np.empty((S, self.n_points, 3))
        J = np.zeros((S, self.n_points, 3, self.n_coordinates)) if jacobian else None
        for c, F0, fb, (base_at, off) in zip(
            self.chains, self.base_frames, self.fixed_bases, self._layout
        ):
            if base_at is None:
                P[:, c[0]] = fb
            else:
                P[:, c[0]] = q[:, base_at : base_at + 3]
            F = np.broadcast_to(F0, (S, 3, 3))
            mus, tangents = [], []
            for i in range(len(c) - 1):
                w = q[:, off + 3 * i : off + 3 * i + 2]
                length = q[:, off + 3 * i + 2]
                R, Jl = _rotation_and_jacobian(w, jacobian)
                if jacobian:
                    mus.append(F @ Jl)  # (S, 3, 2): μ_{i,a} = F_{i-1} J_l(ω_i) e_a
                F = F @ R
                t = F[:, :, 2]
                tangents.append(t)
                P[:, c[i + 1]] = P[:, c[i]] + length[:, None] * t
            if jacobian:
                ca = np.asarray(c)
                if base_at is not None:
                    J[:, ca, :, base_at : base_at + 3] = np.eye(3)
                if len(c) > 1:
                    # Segment i moves every later point j: all pairs i < j at once (one np.cross
                    # per column kind instead of one per pair, the per-sample cost of the
                    # online noise estimate).
                    jj, ii = np.nonzero(np.tri(len(c), len(c) - 1, -1, dtype=bool))
                    arms = P[:, ca[jj]] - P[:, ca[ii]]  # (S, pairs, 3)
                    mu = np.stack(mus, axis=1)[:, ii]  # (S, pairs, 3, 2)
                    cols = off + 3 * ii
                    J[:, ca[jj], :, cols] = np.cross(mu[..., 0], arms).transpose(1, 0, 2)
                    J[:, ca[jj], :, cols + 1] = np.cross(mu[..., 1], arms).transpose(1, 0, 2)
                    J[:, ca[jj], :, cols + 2] = np.stack(tangents, axis=1)[:, ii].transpose(1, 0, 2)
        for k, j in enumerate(self.loose):
            at = self._loose_at + 3 * k
            P[:, j] = q[:, at : at + 3]
            if jacobian:
                J[:, j, :, at : at + 3] = np.eye(3)
        Y = P.reshape(S, -1)
        if not jacobian:
            return Y[0] if single else Y
        J = J.reshape(S, self.n_outputs, self.n_coordinates)
        return (Y[0], J[0]) if single else (Y, J)

    def __repr__(self) -> str:
        return (
            f"KinematicChains(n_points={self.n_points}, chains={len(self.chains)}, "
            f"n_coordinates={self.n_coordinates})"
        )
