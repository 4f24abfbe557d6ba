"""Online estimate of white measurement noise from the finite differences of the measurements.

The filter's measurement covariance V comes from the identification residuals, which hold the
noise of the identification data, not that of the sensors in the run. A controller can learn
the latter online from its own measurements without a model: a sampled physical trajectory is
smooth, so its difference of order k, e.g. ``Δ²y_j = y_j − 2 y_{j−1} + y_{j−2}``, is of order
``(k-th derivative) · dt^k``, while white noise of variance σ² gives ``Var(Δᵏv) = c_k σ²`` with
c_k the sum of the squared binomial coefficients (c_2 = 6 for 1, −2, 1; c_3 = 20 for 1, −3, 3,
−1). A higher order suppresses the motion further (one more factor of frequency · dt) at the
price of a larger c_k. The estimate is robust to the transients of the motion (a median, not a
mean, over a sliding window): ``σ̂ = median |Δᵏy| / (0.6745 · √c_k)`` per channel, 0.6745 being
the median of |N(0, 1)| (the median absolute deviation of a Gaussian).
"""

from __future__ import annotations

from math import comb

import numpy as np

from softkoop._validation import as_array, positive_int

__all__ = ["DifferenceNoiseEstimator"]

_MAD_GAUSS = 0.6744897501960817  # median of |N(0, 1)|


class DifferenceNoiseEstimator:
    """Per-channel white-noise σ [units of y] from the last ``window`` differences of ``order``.

    Parameters
    ----------
    n_channels : int
        Length p of each measurement.
    window : int
        Differences in the sliding window (≥ 5).
    order : int
        Order k of the differences (2 or more; default 2, the second difference).

    Use ``update(y)`` once per sample; ``sigma`` is None until the window is full.
    """

    def __init__(self, n_channels: int, window: int = 100, order: int = 2):
        self.n_channels = positive_int(n_channels, "n_channels")
        self.window = positive_int(window, "window", minimum=5)
        self.order = positive_int(order, "order", minimum=2)
        # Δᵏy_j = Σ_i (−1)^i C(k, i) y_{j−i}, newest sample first
        self._coef = np.array([(-1) ** i * comb(self.order, i) for i in range(self.order + 1)])
        self._scale = _MAD_GAUSS * np.sqrt(float(np.sum(self._coef**2)))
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
        if len(self._last) > self.order + 1:
            self._last.pop(0)
        if len(self._last) == self.order + 1:
            newest_first = self._last[::-1]
            self._d2[self._count % self.window] = sum(
                c * v for c, v in zip(self._coef, newest_first)
            )
            self._count += 1

    @property
    def count(self) -> int:
        """Differences seen since the last reset (the window is full at ``window``)."""
        return self._count

    @property
    def sigma(self) -> np.ndarray | None:
        """(p,) σ̂ per channel, or None before ``window`` differences."""
        if self._count < self.window:
            return None
        return np.median(np.abs(self._d2), axis=0) / self._scale
