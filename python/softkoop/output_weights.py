"""Output weights of a tracking cost on a LinearModel's scaled outputs, in physical units.

A :class:`~softkoop.linear_model.LinearModel` works in per-channel scaled outputs, each
coordinate's data range mapped to [-1, 1]. When the channels' ranges differ by orders of
magnitude (on a grid, in-plane coordinates move far less than out-of-plane ones, and points next
to a clamp hardly at all), a uniform weight on scaled outputs counts a millimetre on a small-range
channel far more than one on a large-range channel, and the controller chases the errors the
inputs barely move and the model predicts worst. Weighting each channel by its squared half-range
makes the cost the Euclidean error in metres (docs/shape_control.md, "Reference shapes", grid).
"""

from __future__ import annotations

import numpy as np

from softkoop._validation import as_array

__all__ = ["metric_output_weights"]


def metric_output_weights(model, moving=None) -> np.ndarray:
    """Diagonal output weights (p,) on the model's *scaled* outputs whose quadratic form is the
    squared Euclidean error in metres (up to one overall factor).

    A scaled output is ``(y − centre) / half_range`` per channel, so weighting it by
    ``half_range²`` (normalised by the largest) turns ``Σ w_i (ŷ_i − r̂_i)²`` back into the
    physical ``Σ (y_i − r_i)²`` / max half_range². Channels that are constant in the data (the
    clamped points) and channels with ``moving == 0`` get weight 0.

    Parameters
    ----------
    model : LinearModel
    moving : (p,) array_like, optional
        Non-zero for the channels to track (default: every non-constant channel).
    """
    sc = model.y_scaler
    half = np.asarray(sc.half_range, dtype=np.float64)
    keep = ~np.asarray(sc.constant, dtype=bool)
    if moving is not None:
        keep &= as_array(moving, "moving", shape=(half.shape[0],)) != 0
    if not keep.any():
        raise ValueError("moving: no output channel left to track")
    w = np.where(keep, half**2, 0.0)
    return w / w.max()
