"""How fast a planar equilibrium of the arm leaves its plane on the plant: the growth rate of its
out-of-plane mode.

Plant analysis for reference generation (never inside a controller). In the bending plane's own
frame (azimuth 0: inputs on the binormal muscles only) a hold of the planar muscle values on a
damped copy of the plant (damping 2.5) stays exactly planar and settles to the planar
equilibrium. Its state is then handed to the plant itself (its own damping), a push of ``push``
on the normal muscles over 5 samples breaks the planar symmetry, and the out-of-plane deviation
of the tracking points (the largest |y| offset) is fitted by an exponential: the growth rate
[1/s] (negative: the mode decays). The sign changes of the tip's deviation over the fitted
window tell a divergence (none) from a flutter (an oscillation whose amplitude grows). The rate
is invariant under the rotation of the bend about z (round cross-section), so one measurement
serves the bend at every azimuth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from softkoop._validation import positive_float, positive_int
from softkoop.tasks.robustness_scenarios import take_over_state

__all__ = ["OutOfPlaneGrowth", "out_of_plane_growth"]

_PUSH_SAMPLES = 5  # samples of the symmetry-breaking push
_SKIP_SAMPLES = 8  # the push's own transient, not part of the exponential fit


@dataclass(frozen=True)
class OutOfPlaneGrowth:
    """The out-of-plane mode of one planar equilibrium.

    Attributes
    ----------
    growth_per_s : float
        Exponential growth rate of the out-of-plane deviation [1/s] (< 0: it decays).
    sign_changes : int
        Sign changes of the tip's out-of-plane deviation over the fitted window (0: a
        divergence; several: a flutter).
    positions : (n_tracking, 3) ndarray
        Tracking-point positions of the planar equilibrium in the bending plane's frame (x–z
        plane) [m].
    """

    growth_per_s: float
    sign_changes: int
    positions: np.ndarray


def out_of_plane_growth(
    model,
    planar_values,
    *,
    push: float = 1e-6,
    settle_s: float = 8.0,
    max_s: float = 3.0,
    stop_m: float = 1e-2,
) -> OutOfPlaneGrowth:
    """The out-of-plane growth rate on ``model`` of the planar equilibrium of ``planar_values``.

    Parameters
    ----------
    model : softkoop.rod.RodModel
        The arm (``softkoop.rod.soft_arm``; inputs (normal, binormal) muscle values).
    planar_values : (m / 2,) array_like
        Binormal muscle values of the bend in its own plane (azimuth 0).
    push : float
        Amplitude of the push on every normal muscle over the first 5 samples.
    settle_s : float
        Length of the damped planar hold that settles to the equilibrium [s].
    max_s : float
        Longest record on the plant after the hand-over [s].
    stop_m : float
        The record stops once the deviation exceeds this [m] (the mode has left the linear
        range).

    Raises
    ------
    ValueError
        If ``planar_values`` is not m / 2 finite values.
    RuntimeError
        If the planar hold does not stay finite.
    """
    m = int(model.n_inputs)
    v = np.asarray(planar_values, dtype=np.float64).reshape(-1)
    if v.shape != (m // 2,) or not np.all(np.isfinite(v)):
        raise ValueError(
            f"planar_values: expected {m // 2} finite binormal muscle values, got shape {v.shape}"
        )
    push = float(push)
    if not push > 0:
        raise ValueError(f"push: must be positive, got {push!r}")
    stop_m = positive_float(stop_m, "stop_m")
    dt = float(model.sample_dt)
    n_settle = positive_int(int(round(positive_float(settle_s, "settle_s") / dt)), "settle_s")
    n_max = positive_int(int(round(positive_float(max_s, "max_s") / dt)), "max_s")
    inputs = np.r_[np.zeros(m - v.size), v]
    damped = model.with_overrides(damping_constant=2.5).simulator()
    damped.reset()
    for _ in range(n_settle):
        y = np.array(damped.step_sample(inputs))
    if not np.all(np.isfinite(y)):
        raise RuntimeError("out_of_plane_growth: the damped planar hold diverged")
    P0 = y.reshape(-1, 3)
    sim = model.simulator()
    sim.reset()
    take_over_state(sim._system, damped._system, model.n_rods)
    kick = np.r_[np.ones(m - v.size), np.zeros(v.size)]  # the normal muscles: out of the plane
    dev, side = [], []
    for k in range(n_max):
        Y = np.array(sim.step_sample(inputs + (push * kick if k < _PUSH_SAMPLES else 0.0)))
        off = Y.reshape(-1, 3)[:, 1] - P0[:, 1]
        dev.append(np.abs(off).max())
        side.append(off[-1])
        if not dev[-1] <= stop_m:  # grown out of the linear range (or non-finite)
            break
    dev_a = np.array(dev)
    t = dt * (1 + np.arange(len(dev_a)))
    fit = np.flatnonzero((dev_a > 0.2 * push) & (dev_a < 0.5 * stop_m))
    fit = fit[fit >= _SKIP_SAMPLES]
    if len(fit) > 5:
        rate = float(np.polyfit(t[fit], np.log(dev_a[fit]), 1)[0])
        s = np.asarray(side)[fit]
    else:  # no clean exponential window: the mean rate over the record's tail
        tail = slice(len(dev_a) // 3, None)
        rate = float(np.polyfit(t[tail], np.log(np.maximum(dev_a[tail], 1e-30)), 1)[0])
        s = np.asarray(side)
    return OutOfPlaneGrowth(
        growth_per_s=rate,
        sign_changes=int(np.sum(np.diff(np.sign(s)) != 0)),
        positions=P0.copy(),
    )
