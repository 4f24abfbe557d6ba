"""The model protocol: what control and estimation code may ask of an identified model.

Every identified form (the linear :class:`~softkoop.linear_model.LinearModel`, the bilinear
and kinematic forms) offers the same methods, all in the model's *scaled* coordinates
(outputs and inputs mapped by the model's ``y_scaler`` and ``u_scaler``):

    z_{k+1} = f(z_k, u_k),    y_k = g(z_k)

and its linearisation along a trajectory (z̄_k, ū_k),

    z_{k+1} ≈ A_k z_k + B_k u_k + c_k,    y_k ≈ C_k z_k + y0_k,

with c_k = f(z̄_k, ū_k) - A_k z̄_k - B_k ū_k and y0_k = g(z̄_k) - C_k z̄_k, so that the affine
model is exact on the trajectory itself. For a linear model A_k = A, B_k = B, C_k = C and
c = y0 = 0. See docs/identification.md for the forms and the equations.

A consumer calls :func:`check_model` once, up front, so that a model missing a method fails
with a TypeError naming it instead of an AttributeError deep inside a solver.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol, runtime_checkable

import numpy as np

__all__ = [
    "Linearization",
    "KoopmanModel",
    "PROTOCOL_METHODS",
    "PROTOCOL_ATTRIBUTES",
    "check_model",
    "check_linearize_args",
]


class Linearization(NamedTuple):
    """An affine model along a trajectory of T steps (state size N, m inputs, p outputs).

    The fields, so that z_{k+1} ≈ A_k z_k + B_k u_k + c_k and y_k ≈ C_k z_k + y0_k:

    * ``A`` (T, N, N): d f / d z at (z̄_k, ū_k);
    * ``B`` (T, N, m): d f / d u at (z̄_k, ū_k);
    * ``c`` (T, N): f(z̄_k, ū_k) − A_k z̄_k − B_k ū_k;
    * ``C`` (T+1, p, N): d g / d z at z̄_k;
    * ``y0`` (T+1, p): g(z̄_k) − C_k z̄_k.
    """

    A: np.ndarray
    B: np.ndarray
    c: np.ndarray
    C: np.ndarray
    y0: np.ndarray


@runtime_checkable
class KoopmanModel(Protocol):
    """An identified model in scaled coordinates (see the module docstring).

    Attributes: ``n_state`` (N), ``n_inputs`` (m), ``n_outputs`` (p), ``n_delays`` (d, the
    past samples ``lift`` needs), ``y_scaler`` and ``u_scaler``
    (:class:`~softkoop.linear_model.AffineScaler`).
    """

    n_state: int
    n_inputs: int
    n_outputs: int
    n_delays: int
    y_scaler: object
    u_scaler: object

    def lift(self, y_hist, u_hist) -> np.ndarray:
        """z (N,) from *physical* histories y_hist (d+1, p), u_hist (d, m), oldest first."""

    def step(self, z, u) -> np.ndarray:
        """z_next (N,) from z (N,) and a scaled input u (m,)."""

    def output(self, z) -> np.ndarray:
        """Scaled output y (p,) of a state z (N,)."""

    def output_jacobian(self, z) -> np.ndarray:
        """d output / d z at z: (p, N)."""

    def simulate(self, z0, U) -> np.ndarray:
        """Scaled outputs (T+1, p) of a rollout from z0 (N,) under scaled inputs U (T, m)."""

    def simulate_batch(self, Z0, U, *, threads: int = 1) -> np.ndarray:
        """Scaled outputs (B, T+1, p) of rollouts from Z0 (B, N) under U (B, T, m)."""

    def linearize(self, z_traj, u_traj) -> Linearization:
        """The affine model along z_traj (T+1, N), u_traj (T, m): a :class:`Linearization`."""


PROTOCOL_ATTRIBUTES = ("n_state", "n_inputs", "n_outputs", "n_delays", "y_scaler", "u_scaler")
PROTOCOL_METHODS = (
    "lift",
    "step",
    "output",
    "output_jacobian",
    "simulate",
    "simulate_batch",
    "linearize",
)


def check_model(model, *, need=PROTOCOL_ATTRIBUTES + PROTOCOL_METHODS, name: str = "model"):
    """Raise TypeError unless ``model`` offers every attribute/method named in ``need``.

    Parameters
    ----------
    model : object
        The identified model to check.
    need : iterable of str
        Names to require; by default the whole protocol. A consumer that only rolls out
        passes e.g. ``need=("lift", "simulate")``.
    name : str
        The argument name used in the error message.

    Returns
    -------
    model, unchanged (so ``self.model = check_model(model)`` reads naturally).
    """
    if isinstance(need, str):
        need = (need,)
    unknown = [n for n in need if n not in PROTOCOL_ATTRIBUTES + PROTOCOL_METHODS]
    if unknown:
        raise ValueError(
            f"need: {unknown} are not part of the model protocol; choose from "
            f"{list(PROTOCOL_ATTRIBUTES + PROTOCOL_METHODS)}"
        )
    missing = [n for n in need if not hasattr(model, n)]
    not_callable = [
        n
        for n in need
        if n in PROTOCOL_METHODS and n not in missing and not callable(getattr(model, n))
    ]
    if missing or not_callable:
        parts = []
        if missing:
            parts.append("has no " + ", ".join(repr(n) for n in missing))
        if not_callable:
            parts.append(", ".join(repr(n) for n in not_callable) + " not callable")
        raise TypeError(
            f"{name}: a {type(model).__name__} does not implement the model protocol "
            f"({'; '.join(parts)}); pass a softkoop model (LinearModel, "
            "BilinearModel, KinematicModel) or implement these methods "
            "(see softkoop.model_protocol.KoopmanModel)"
        )
    return model


def check_linearize_args(model, z_traj, u_traj):
    """Validate linearize's arguments: z_traj (T+1, N), u_traj (T, m), finite -> both arrays."""
    from softkoop._validation import as_array

    z = as_array(z_traj, "z_traj", ndim=2, shape=(None, model.n_state))
    u = as_array(u_traj, "u_traj", ndim=2, shape=(None, model.n_inputs))
    if z.shape[0] != u.shape[0] + 1:
        raise ValueError(
            f"z_traj: expected {u.shape[0] + 1} rows (one more than u_traj's "
            f"{u.shape[0]}), got {z.shape[0]}"
        )
    return z, u
