"""Online estimate of white measurement noise from the second differences of the measurements.

The filter's measurement covariance V comes from the identification residuals, which hold the
noise of the identification data, not that of the sensors in the run. A controller can learn
the latter online from its own measurements without a model: a sampled physical trajectory is
smooth, so its second difference ``Δ²y_k = y_k − 2 y_{k−1} + y_{k−2}`` is of order
``acceleration · dt²``, while white noise of variance σ² gives ``Var(Δ²v) = 6 σ²`` (the
coefficients 1, −2, 1). The estimate is robust to the transients of the motion (a median, not a
mean, over a sliding window): ``σ̂ = median |Δ²y| / (0.6745 · √6)`` per channel, 0.6745 being
the median of |N(0, 1)| (the median absolute deviation of a Gaussian).
"""

from __future__ import annotations

import numpy as np

from softkoop._validation import as_array, positive_int

__all__ = ["DifferenceNoiseEstimator"]

_MAD_GAUSS = 0.6744897501960817  # median of |N(0, 1)|


class DifferenceNoiseEstimator:
    """Per-channel white-noise σ [units of y] from the last ``window`` second differences.

    Parameters
    ----------
    n_channels : int
        Length p of each measurement.
    window : int
        Second differences in the sliding window (≥ 5).

    Use ``update(y)`` once per sample; ``sigma`` is None until the window is full.
    """

    def __init__(self, n_channels: int, window: int = 100):
        self.n_channels = positive_int(n_channels, "n_channels")
        self.window = positive_int(window, "window", minimum=5)
        self._last: list[np.ndarray] = []
        self._d2 = np.zeros((self.window, self.n_channels))
        self._count = 0

    def reset(self) -> None:
        """Forget every sample."""
        self._last, self._count = [], 0

    def update(self, y) -> None:
        """Add the measurement y_k (p,)."""
        yv = as_array(y, "y", shape=(self.n_channels,))
        self._last.append(yv.copy())
        if len(self._last) > 3:
            self._last.pop(0)
        if len(self._last) == 3:
            y2, y1, y0 = self._last
            self._d2[self._count % self.window] = y0 - 2.0 * y1 + y2
            self._count += 1

    @property
    def count(self) -> int:
        """Second differences seen since the last reset (the window is full at ``window``)."""
        return self._count

    @property
    def sigma(self) -> np.ndarray | None:
        """(p,) σ̂ per channel, or None before ``window`` second differences."""
        if self._count < self.window:
            return None
        return np.median(np.abs(self._d2), axis=0) / (_MAD_GAUSS * np.sqrt(6.0))
