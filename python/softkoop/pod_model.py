"""A reduced linear model of a joined-rod network's positions: POD modes of the moving outputs.

A network of rods (a grid, a lattice) has hundreds of position outputs, some of them clamped
(constant), while its motion under the inputs lives in a few dozen shapes. A static-lift EDMD
of the raw outputs keeps every output and a constant in its state: the clamped outputs and the
constant are modes at λ = 1 that no output disturbance can be told apart from, so an
offset-free controller cannot be built on it (docs/estimation.md, detectability). This model
keeps instead

    a_k = Φᵀ ŷ_k[moving],    ŷ = (y − y_rest) / s,

the coordinates of the scaled moving outputs on their r leading POD modes Φ (p_moving, r), the
leading left singular vectors of the data matrix (p_moving, samples), so that ‖ŷ − Φ a‖ is the
smallest truncation error in metres (one scale ``s`` for every channel keeps the Euclidean
metric). The state is
``z_k = [a_k, a_{k−1}, …, a_{k−d}, u_{k−1}, …, u_{k−d}]`` (newest first, as the EDMD lift with
``d`` delays) and ``z⁺ = A z + B u`` is fitted by ridge least squares; ``y = C z`` with C = Φ on
the moving rows of the current block and 0 on the clamped ones. The outputs are centred at the
rest output (the steady state of u = 0) and the inputs at 0, so the model has no constant state
and its rest is z = 0.

:func:`mode_output_disturbance` gives the output disturbance on the retained modes
(B_d = 0, C_d = C[:, :r]): with A free of eigenvalues at 1 the pair is detectable by
construction (``rank [I − A, 0; C, C_d] = N + r``), and it removes every steady offset within
the span of the modes. Use it with :class:`softkoop.OffsetFreeMPC` (``disturbance=``).
"""

from __future__ import annotations

import numpy as np

from softkoop._validation import as_array, positive_float, positive_int
from softkoop.linear_model import AffineScaler, LinearModel

__all__ = ["PODLift", "fit_pod_model", "mode_output_disturbance", "moving_channels"]

MOVING_TOL_M = 1e-9
"""Default data range [m] below which an output channel counts as clamped."""


def moving_channels(Y, tol_m: float = MOVING_TOL_M) -> np.ndarray:
    """(p,) bool: the channels of outputs Y (T, p) [m] whose data range exceeds ``tol_m`` [m]
    (the others are clamped)."""
    Y = as_array(Y, "Y", ndim=2)
    return np.ptp(Y, axis=0) > positive_float(tol_m, "tol_m")


class PODLift:
    """The lift of :func:`fit_pod_model`: POD coordinates of the moving outputs and past inputs.

    Parameters
    ----------
    modes : (p_moving, r) orthonormal POD modes of the scaled moving outputs.
    moving : (p,) bool, the output channels that move (the others are clamped).
    n_inputs : int
    delays : int
        Past samples in the state (0: ``z = a_k``).
    """

    not_serialisable = (
        "a PODLift model cannot be saved; refit it with softkoop.pod_model.fit_pod_model"
    )

    def __init__(self, modes, moving, n_inputs: int, delays: int = 0):
        self.modes = as_array(modes, "modes", ndim=2)
        self.moving = np.asarray(moving, dtype=bool)
        if int(self.moving.sum()) != self.modes.shape[0]:
            raise ValueError(
                f"modes: expected {int(self.moving.sum())} rows (the moving channels), "
                f"got {self.modes.shape[0]}"
            )
        self.n_inputs = int(n_inputs)
        self.delays = int(delays)
        if self.delays < 0:
            raise ValueError(f"delays: must be >= 0, got {delays}")

    @property
    def n_modes(self) -> int:
        return int(self.modes.shape[1])

    @property
    def n_features(self) -> int:
        return (self.delays + 1) * self.n_modes + self.delays * self.n_inputs

    def coordinates(self, Y_scaled) -> np.ndarray:
        """Mode coordinates a (T, r) of scaled outputs (T, p)."""
        return np.asarray(Y_scaled, dtype=np.float64)[:, self.moving] @ self.modes

    def __call__(self, y_hist, u_hist) -> np.ndarray:
        """z (N,) from *scaled* histories y_hist (d + 1, p) and u_hist (d, m), oldest first."""
        d = self.delays
        a = self.coordinates(np.reshape(y_hist, (d + 1, -1)))[::-1]  # newest first
        u = np.reshape(u_hist, (d, self.n_inputs))[::-1]
        return np.concatenate([a.ravel(), u.ravel()])

    def lift_trajectory(self, Y, U) -> np.ndarray:
        """z_k for k = d .. T − 1 of one *scaled* trajectory Y (T, p), U (T, m) -> (T − d, N)."""
        d = self.delays
        a = self.coordinates(Y)
        U = np.asarray(U, dtype=np.float64)
        T = a.shape[0]
        blocks = [a[d - j : T - j] for j in range(d + 1)]
        blocks += [U[d - j : T - j] for j in range(1, d + 1)]
        return np.hstack(blocks)


def _stacked(Ys, name: str, width: int | None = None) -> list:
    out = []
    for i, y in enumerate(Ys):
        out.append(as_array(y, f"{name}[{i}]", ndim=2, shape=(None, width)))
        width = out[-1].shape[1]
    if not out:
        raise ValueError(f"{name}: expected at least one trajectory")
    return out


def fit_pod_model(
    Ys,
    Us,
    *,
    n_modes: int = 24,
    delays: int = 0,
    rest=None,
    ridge: float = 1e-8,
    moving_tol_m: float = MOVING_TOL_M,
) -> LinearModel:
    """Fit the reduced linear model of the module docstring to open-loop data.

    Parameters
    ----------
    Ys : list of (T_i + 1, p) physical outputs [m] per run (EDMD layout: y_k and u_k on the
        same row).
    Us : list of (T_i + 1, m) physical inputs per run (the last row is not used).
    n_modes : int
        POD modes r kept (at most the number of moving channels).
    delays : int
        Past mode coordinates and inputs in the state (0: a static lift).
    rest : (p,) the rest output [m] (the steady state under u = 0); default the first sample
        of the first run (runs that start from rest).
    ridge : float
        Tikhonov weight of the least-squares fit, relative to the mean squared regressor.
    moving_tol_m : float
        A channel whose data range is below this [m] is clamped (not modelled, weight 0).

    Returns
    -------
    LinearModel
        ``A`` (N, N), ``B`` (N, m), ``C`` (p, N), N = (d + 1) r + d m, with the
        :class:`PODLift` as its lift; ``info`` holds ``n_modes``, ``delays``,
        ``captured_energy`` (fraction of the data's squared norm in the modes),
        ``spectral_radius`` of A and ``fit_rmse_m`` (one-step output RMSE of the fit).
    """
    Ys = _stacked(Ys, "Ys")
    p = Ys[0].shape[1]
    Us = _stacked(Us, "Us")
    if len(Us) != len(Ys):
        raise ValueError(f"Us: {len(Us)} input runs for {len(Ys)} output runs")
    for i, (y, u) in enumerate(zip(Ys, Us)):
        if u.shape[0] != y.shape[0]:
            raise ValueError(f"Us[{i}]: {u.shape[0]} rows, expected {y.shape[0]} as Ys[{i}]")
    m = Us[0].shape[1]
    d = int(delays)
    if d < 0:
        raise ValueError(f"delays: must be >= 0, got {delays}")
    if any(y.shape[0] < d + 2 for y in Ys):
        raise ValueError(f"Ys: every run needs at least delays + 2 = {d + 2} samples")
    ridge = positive_float(ridge, "ridge") if ridge else 0.0
    rest = Ys[0][0] if rest is None else as_array(rest, "rest", shape=(p,))
    Yall = np.concatenate(Ys)
    moving = moving_channels(Yall, positive_float(moving_tol_m, "moving_tol_m"))
    if not moving.any():
        raise ValueError("Ys: no output channel moves in the data")
    scale = float(np.abs(Yall[:, moving] - rest[moving]).max())
    y_scaler = AffineScaler(rest.copy(), np.full(p, scale), ~moving)
    u_half = np.abs(np.concatenate(Us)).max(axis=0)
    u_const = ~(u_half > 0)
    u_scaler = AffineScaler(np.zeros(m), np.where(u_const, 1.0, u_half), u_const)

    Ym = y_scaler.transform(Yall)[:, moving]
    n_mov = Ym.shape[1]
    r = positive_int(n_modes, "n_modes")
    if not r <= n_mov:
        raise ValueError(f"n_modes: expected 1 .. {n_mov} (the moving channels), got {n_modes}")
    # The modes are the leading eigenvectors of the (p_moving, p_moving) Gram matrix: the right
    # singular vectors of Ym, without the SVD of the (samples, p_moving) data matrix.
    ev, V = np.linalg.eigh(Ym.T @ Ym)
    order = np.argsort(ev)[::-1]
    ev, modes = np.clip(ev[order], 0.0, None), V[:, order[:r]]
    lift = PODLift(modes, moving, m, d)

    Z, Zn, Uk = [], [], []
    for y, u in zip(Ys, Us):
        z = lift.lift_trajectory(y_scaler.transform(y), u_scaler.transform(u))
        Z.append(z[:-1])
        Zn.append(z[1:])
        Uk.append(u_scaler.transform(u[d:-1]))
    X = np.hstack([np.concatenate(Z), np.concatenate(Uk)])
    Zn = np.concatenate(Zn)
    G = X.T @ X
    G[np.diag_indices_from(G)] += ridge * np.trace(G) / G.shape[0]
    AB = np.linalg.solve(G, X.T @ Zn).T
    N = lift.n_features
    A, B = AB[:, :N], AB[:, N:]
    C = np.zeros((p, N))
    C[moving, :r] = modes
    fit_err = (Zn - X @ AB.T)[:, :r]  # the next mode coordinates; the shift rows are exact
    info = {
        "kind": "pod",
        "n_modes": r,
        "delays": d,
        "n_moving": int(n_mov),
        "captured_energy": float(np.sum(ev[:r]) / np.sum(ev)),
        "spectral_radius": float(np.abs(np.linalg.eigvals(A)).max()),
        "fit_rmse_m": float(scale * np.sqrt(np.mean(np.sum(fit_err**2, axis=1)) / n_mov)),
        "scale_m": scale,
    }
    return LinearModel(
        A, B, C, y_scaler=y_scaler, u_scaler=u_scaler, lift=lift, n_delays=d, info=info
    )


def mode_output_disturbance(model: LinearModel) -> tuple[np.ndarray, np.ndarray]:
    """The output disturbance on the retained modes of a :func:`fit_pod_model` model:
    ``(B_d, C_d) = (0 (N, r), C[:, :r])`` for ``OffsetFreeMPC(disturbance=...)``.

    Raises ValueError if ``model`` is not a POD model, or if A has an eigenvalue within 1e-6
    of 1 (a model steady state would then be indistinguishable from the disturbance).
    """
    lift = getattr(model, "lifter", None)
    if not isinstance(lift, PODLift):
        raise ValueError("model: expected a POD model of fit_pod_model (its lift is a PODLift)")
    r = lift.n_modes
    A = np.asarray(model.A)
    gap = float(np.abs(np.linalg.eigvals(A) - 1.0).min())
    if gap < 1e-6:
        raise ValueError(
            f"model: A has an eigenvalue {gap:.1e} from 1, so the mode disturbance is not "
            "detectable; fit with a larger ridge or fewer modes"
        )
    return np.zeros((A.shape[0], r)), np.asarray(model.C)[:, :r].copy()
