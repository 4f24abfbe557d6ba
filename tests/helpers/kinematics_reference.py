"""The kinematic encoding q = κ(y) written with numpy, straight from its definition
(softkoop.kinematics module docstring): the reference the C++ encoding is tested against."""

import numpy as np

from softkoop.kinematics import _coefficients, _rotation_and_jacobian


def encode_reference(chains, Y) -> np.ndarray:
    """Coordinates (S, n_q) of positions Y (S, 3 n_points) for a softkoop KinematicChains."""
    y = np.atleast_2d(np.asarray(Y, dtype=np.float64))
    single = np.ndim(Y) == 1
    P = y.reshape(y.shape[0], chains.n_points, 3)
    q = np.empty((y.shape[0], chains.n_coordinates))
    for c, F0, (base_at, off) in zip(chains.chains, chains.base_frames, chains._layout):
        if base_at is not None:
            q[:, base_at : base_at + 3] = P[:, c[0]]
        F = np.broadcast_to(F0, (y.shape[0], 3, 3))
        for i in range(len(c) - 1):
            v = P[:, c[i + 1]] - P[:, c[i]]
            length = np.linalg.norm(v, axis=1)
            tl = np.einsum("sji,sj->si", F, v) / length[:, None]
            s = np.hypot(tl[:, 0], tl[:, 1])
            ang = np.arctan2(s, tl[:, 2])
            a, _, _ = _coefficients(ang)  # ω = ang/s·(-t_y, t_x) and s = sin(ang)
            w = np.column_stack([-tl[:, 1], tl[:, 0]]) / a[:, None]
            q[:, off + 3 * i : off + 3 * i + 2] = w
            q[:, off + 3 * i + 2] = length
            R, _ = _rotation_and_jacobian(w, False)
            F = F @ R
    for k, j in enumerate(chains.loose):
        q[:, chains._loose_at + 3 * k : chains._loose_at + 3 * k + 3] = P[:, j]
    return q[0] if single else q
