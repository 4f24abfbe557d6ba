"""How the identification estimators pair input rows with output rows (docs/trajectory_data.md).

One rule for :class:`softkoop.EDMD`, :class:`softkoop.OnlineEDMD` and
:class:`softkoop.DeepKoopman`, decided per trajectory by the lengths alone. For a trajectory of
``n`` outputs ``y_0 … y_{n-1}``:

* ``n - 1`` input rows: the simulation layout, ``u_k`` acts between ``y_k`` and ``y_{k+1}``
  (what :func:`softkoop.data.generate` stores and a rod simulation returns);
* ``n`` input rows: ``u_k`` listed at the instant of ``y_k``; the last row acts after the last
  output, so no snapshot pair uses it, and it is dropped before anything (the input scaling
  included) sees it.

Any other pairing raises a ValueError naming the trajectory. Both layouts give the same fit.
"""

from __future__ import annotations

import numpy as np

__all__ = ["simulation_inputs"]


def simulation_inputs(y: np.ndarray, u: np.ndarray, name_y: str, name_u: str) -> np.ndarray:
    """The inputs of one trajectory in the simulation layout (one row fewer than ``y``).

    Parameters
    ----------
    y : (n, p) array
        Outputs of the trajectory.
    u : (n - 1, m) or (n, m) array
        Its inputs in either layout (module docstring); a view is returned, nothing copied.
    name_y, name_u : str
        Argument names for the error message, e.g. ``"Y[3]"`` and ``"U[3]"``.
    """
    n = y.shape[0]
    if u.shape[0] == n - 1:
        return u
    if u.shape[0] == n:
        return u[:-1]
    raise ValueError(
        f"{name_u}: expected {n - 1} rows (u_k acting between y_k and y_(k+1)) or {n} (u_k at "
        f"the instant of y_k, the last row unused) for the {n} outputs of {name_y}, got "
        f"{u.shape[0]} (docs/trajectory_data.md)"
    )
