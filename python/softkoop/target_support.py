"""The steady-state target held inside the input region the model was identified on.

A local model fitted on closed-loop windows around one shape (e.g. the path rounds of
:mod:`softkoop.path_identification`) knows its steady-state gain only along the input
directions the windows excited; the inputs off the feedback move only by the dither. When the
reference is out of reach (a stiffer plant, an input on its bound), the target calculator's
bounded least squares through that gain (:class:`softkoop.target.TargetCalculator`) spends
those barely identified directions at full scale, where the model extrapolates and the plant
does something else; an offset-free loop then settles wherever the model's gain says the
weighted error is stationary, not where the plant's does.

:func:`data_input_box` is the box spanned by the identification inputs (and the inputs the
loop must pass through, e.g. the rest input of a ramp from rest), widened by a margin and cut
to the input bounds. :func:`restrict_target_inputs` gives an offset-free MPC's target
calculator that box as its input bounds: the steady state stays where the model has data,
while the MPC's own input bounds, for the transient's feedback, are unchanged: a trust region
of the steady state on the data's support (docs/estimation.md, "The target on the data's
support"). It cannot correct the gain error inside the box.
"""

from __future__ import annotations

import numpy as np

from softkoop._validation import as_array

__all__ = ["data_input_box", "restrict_target_inputs"]


def data_input_box(inputs, margin: float, u_min, u_max, *, include=None):
    """The box ``[lo, hi]`` (each (m,), physical) spanned by identification inputs.

    Parameters
    ----------
    inputs : (T, m) array or a list of them
        The inputs of the identification runs (physical).
    margin : float
        Widening of the box on each side, in input units (≥ 0).
    u_min, u_max : float or (m,)
        The input bounds; the box is cut to them.
    include : (k, m) or (m,) array, optional
        Further inputs the box must contain (e.g. the rest input, zeros, of a ramp from rest).

    Returns
    -------
    lo, hi : (m,) arrays with ``u_min ≤ lo ≤ hi ≤ u_max``.
    """
    runs = [inputs] if isinstance(inputs, np.ndarray) else list(inputs)
    if not runs:
        raise ValueError("inputs: expected at least one run of identification inputs")
    U = np.vstack([as_array(u, "inputs", ndim=2) for u in runs])
    if U.shape[0] == 0:
        raise ValueError("inputs: the identification runs have no samples")
    m = U.shape[1]
    if include is not None:
        U = np.vstack([U, as_array(np.atleast_2d(include), "include", shape=(None, m))])
    margin = float(margin)
    if not margin >= 0.0:
        raise ValueError(f"margin: expected a number >= 0 (input units), got {margin!r}")
    lo_b = np.broadcast_to(np.asarray(u_min, dtype=float), (m,))
    hi_b = np.broadcast_to(np.asarray(u_max, dtype=float), (m,))
    if np.isnan(lo_b).any() or np.isnan(hi_b).any() or (lo_b > hi_b).any():
        raise ValueError(f"u_min/u_max: need u_min <= u_max without NaN (got {u_min}, {u_max})")
    lo = np.clip(U.min(axis=0) - margin, lo_b, hi_b)
    hi = np.clip(U.max(axis=0) + margin, lo_b, hi_b)
    return lo, hi


def restrict_target_inputs(mpc, lo, hi) -> None:
    """Give the target calculator of ``mpc`` (a :class:`softkoop.offset_free.OffsetFreeMPC`)
    the input box ``[lo, hi]`` (each (m,), physical), inside the MPC's own bounds; the MPC's
    bounds, filter and condensed matrices are kept. The calculator is rebuilt with the same
    model, disturbance model, weights and ε (``OffsetFreeMPC.set_model`` rebuilds it with the
    MPC's bounds: restrict it again after a model change)."""
    from softkoop.target import TargetCalculator

    old = mpc.target
    m = old.n_inputs
    lo = as_array(lo, "lo", shape=(m,))
    hi = as_array(hi, "hi", shape=(m,))
    if (lo > hi).any():
        raise ValueError(f"lo/hi: need lo <= hi on every input (got {lo}, {hi})")
    if (lo < old.u_min - 1e-12).any() or (hi > old.u_max + 1e-12).any():
        raise ValueError(
            "lo/hi: the target's box must lie inside the MPC's input bounds "
            f"[{old.u_min}, {old.u_max}]; cut it to them (data_input_box does)"
        )
    mpc.target = TargetCalculator(
        old.model, old.B_d, old.C_d, Q=old.Q, epsilon=old.epsilon, u_min=lo, u_max=hi, tol=old.tol
    )
