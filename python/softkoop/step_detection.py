"""Detection of a step in a Kalman filter's innovations, for covariance resetting of its
disturbance states.

A disturbance random walk slow enough to leave the model's own errors out of the disturbance
estimate (a small W_d) is also slow to follow a real step: the estimate approaches a new
constant offset with the steady-state gain, over hundreds of samples. A step is visible at once
in the innovations ``e_k = y_k − ŷ_k⁻``: their short-window mean jumps far above their usual
size. This detector runs that test per sample. When it fires, the filter resets the covariance
of its disturbance states to the size of the step just seen (covariance resetting, Goodwin &
Sin 1984, §3.3; the innovation test in the spirit of Willsky & Jones 1976), so that the next
samples' gain on the disturbance is large — a least-squares fit of the new offset — and then
returns to the steady-state gain by the Riccati recursion
(:meth:`softkoop.estimation.KalmanFilter.reset_disturbance_covariance`).

The test (per sample, on the innovations in the filter's scaled coordinates)::

    s_j² = median of e_{i,j}² over the n_b samples before the window, / 0.4549
    m_j  = mean of e_{k−n_w+1 .. k, j}           (the short-window mean)
    fire when  Σ_j m_j² / Σ_j s_j²  >  threshold

The baseline s_j² is the channel's usual mean square, measured robustly: a median (0.4549 is the
median of χ²₁, so that s_j² estimates the mean square of Gaussian innovations), over the
samples *before* the newest window, so neither the step itself nor a large transient earlier
in the baseline window (the approach to the reference) raises it. For stationary innovations,
white or not, ``E[m_j²] ≤ E[e_j²] ≈ s_j²`` (Jensen), so the statistic stays about 1 or below;
zero-mean white noise gives about 1/n_w. A threshold of 25 fires when the window's mean innovation is five
times the usual RMS. The ratio of sums (not a mean of per-channel ratios) keeps a channel whose
usual innovation is nearly zero (a clamped coordinate) from dominating the test. After a detection the test is held off
for ``hold`` samples (the filter's recovery from the reset) and the baseline is not updated in
that time, so the step's transient does not become the usual size.
"""

from __future__ import annotations

import numpy as np

from softkoop._validation import as_array, positive_float, positive_int

__all__ = ["InnovationStepDetector"]

_MEDIAN_CHI2_1 = 0.454936423119572  # median of χ²₁ (the square of a standard normal)


class InnovationStepDetector:
    """Per-sample test for a step in a filter's innovations (module docstring).

    Parameters
    ----------
    n_channels : int
        Length p of each innovation.
    window : int
        Samples n_w of the short-window mean (≥ 1).
    baseline : int
        Samples n_b of the median of each channel's squared innovation (≥ 2); the test is
        armed once that many samples are in it.
    threshold : float
        Level of the statistic Σ m_j² / Σ s_j² that fires (> 1).
    hold : int
        Samples after a detection during which the test is off and the baseline frozen (≥ 0).
    channels : (p,) bool array, optional
        The channels the test uses (default all): e.g. only the tracked outputs.

    Attributes
    ----------
    detections : list of int
        The samples (counted from 0 since the last reset) at which the test fired.
    last_statistic : float
        The latest value of the statistic (0 before the test is armed).
    last_mean : (p,) ndarray
        The latest short-window mean innovation (zeros on unused channels).
    """

    def __init__(
        self,
        n_channels: int,
        *,
        window: int = 5,
        baseline: int = 100,
        threshold: float = 25.0,
        hold: int = 50,
        channels=None,
    ):
        self.n_channels = positive_int(n_channels, "n_channels")
        self.window = positive_int(window, "window")
        self.baseline = positive_int(baseline, "baseline", minimum=2)
        self.threshold = positive_float(threshold, "threshold")
        if self.threshold <= 1.0:
            raise ValueError(
                f"threshold: must be > 1 (stationary innovations give a statistic of about 1 "
                f"or below, so a threshold <= 1 fires without a step), got {threshold!r}"
            )
        self.hold = positive_int(hold, "hold", minimum=0)
        if channels is None:
            self.channels = np.ones(self.n_channels, dtype=bool)
        else:
            c = np.asarray(channels)
            if c.shape != (self.n_channels,) or c.dtype != bool:
                raise ValueError(
                    f"channels: expected a boolean array of shape ({self.n_channels},), "
                    f"got {c.dtype} of shape {c.shape}"
                )
            if not c.any():
                raise ValueError("channels: select at least one channel")
            self.channels = c.copy()
        self.reset()

    def reset(self) -> None:
        """Forget every sample and detection."""
        p = self.n_channels
        self._recent = np.zeros((self.window, p))  # the last n_w innovations (ring buffer)
        self._delayed: list = []  # innovations not yet in the baseline (the newest window)
        self._squares = np.zeros((self.baseline, p))  # the baseline's squared innovations
        self._n_base = 0  # squared innovations added to the baseline
        self._ms = np.zeros(p)
        self._count = 0
        self._off = 0  # samples left of the hold
        self.detections: list = []
        self.last_statistic = 0.0
        self.last_mean = np.zeros(p)

    def update(self, innovation) -> bool:
        """Add the innovation e_k (p,); True when the test fires at this sample."""
        e = as_array(innovation, "innovation", shape=(self.n_channels,))
        k = self._count
        self._recent[k % self.window] = e
        self._count += 1
        self._delayed.append(e)
        if self._off:
            self._off -= 1
            self._delayed = self._delayed[-self.window :]
            return False
        if len(self._delayed) > self.window:  # the baseline lags the window by n_w samples
            old = self._delayed.pop(0)
            self._squares[self._n_base % self.baseline] = old**2
            self._n_base += 1
        if self._n_base < self.baseline:
            return False
        self._ms = np.median(self._squares, axis=0) / _MEDIAN_CHI2_1
        m = self._recent.mean(axis=0)
        self.last_mean = np.where(self.channels, m, 0.0)
        c = self.channels
        usual = float(self._ms[c].sum())
        step = float((m[c] ** 2).sum())
        self.last_statistic = step / usual if usual > 0 else (np.inf if step > 0 else 0.0)
        if self.last_statistic > self.threshold:
            self.detections.append(k)
            self._off = self.hold
            return True
        return False
