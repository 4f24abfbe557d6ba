"""Input schedules: bounds, reproducibility from (root seed, index), and shape of each family."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from softkoop.data import Schedule, trajectory_rng
from softkoop.data.schedules import SCHEDULE_KINDS

DT = 0.01


@pytest.mark.parametrize("kind", SCHEDULE_KINDS)
@pytest.mark.parametrize("amplitude", [1.0, 0.3])
def test_bounds_shape_dtype(kind, amplitude):
    s = Schedule(kind=kind, amplitude=amplitude, hold=0.07, f0=0.5, f1=5.0)
    U = s.sample(257, 3, DT, root_seed=11, index=4)
    assert U.shape == (257, 3) and U.dtype == np.float64 and U.flags.c_contiguous
    assert np.all(np.abs(U) <= amplitude)
    # The signal uses a good part of its range (not a constant near 0).
    if kind != "step":
        assert np.ptp(U, axis=0).min() > 0.3 * amplitude


@pytest.mark.parametrize("kind", SCHEDULE_KINDS)
def test_depends_only_on_root_seed_and_index(kind):
    s = Schedule(kind=kind, hold=0.1)
    a = s.sample(100, 2, DT, 5, 17)
    np.testing.assert_array_equal(a, s.sample(100, 2, DT, 5, 17))
    batch = s.sample_batch(100, 2, DT, 5, [3, 17, 40])
    np.testing.assert_array_equal(batch[1], a)  # same whatever the batch it is generated in
    assert not np.array_equal(a, s.sample(100, 2, DT, 5, 18))
    assert not np.array_equal(a, s.sample(100, 2, DT, 6, 17))


def test_step_is_constant_uniform_draw():
    U = Schedule("step").sample(50, 4, DT, 1, 2)
    expected = trajectory_rng(1, 2).uniform(-1, 1, size=4)
    np.testing.assert_array_equal(U, np.tile(expected, (50, 1)))
    # Across many trajectories the levels are ~U[-1, 1]: mean ~0, variance ~1/3.
    levels = np.array([Schedule("step").sample(1, 1, DT, 0, i)[0, 0] for i in range(2000)])
    assert abs(levels.mean()) < 0.05 and abs(levels.var() - 1 / 3) < 0.03


def test_piecewise_holds_levels_for_hold_time():
    s = Schedule("piecewise", hold=0.25)
    U = s.sample(103, 2, DT, 3, 9)
    hold = s.hold_steps(DT)
    assert hold == 25
    changes = np.flatnonzero(np.any(np.diff(U, axis=0) != 0, axis=1)) + 1
    assert set(changes) <= set(range(hold, 103, hold)) and len(changes) >= 3
    levels = trajectory_rng(3, 9).uniform(-1, 1, size=(5, 2))
    np.testing.assert_array_equal(U[::hold], levels)


def test_smooth_interpolates_knots_without_overshoot_and_is_smooth():
    s = Schedule("smooth", hold=0.2)
    U = s.sample(200, 2, DT, 8, 1)
    hold = s.hold_steps(DT)
    knots = trajectory_rng(8, 1).uniform(-1, 1, size=(200 // hold + 1, 2))
    np.testing.assert_allclose(U[::hold], knots[: len(U[::hold])], rtol=0, atol=1e-12)
    # A monotone cubic's slope is at most 3x the secant slope: |du| <= 3 * 2 / hold per sample.
    assert np.max(np.abs(np.diff(U, axis=0))) <= 6.0 / hold + 1e-12
    # Much smoother than the piecewise schedule with the same hold: no jumps.
    P = Schedule("piecewise", hold=0.2).sample(200, 2, DT, 8, 1)
    assert np.max(np.abs(np.diff(U, axis=0))) < 0.5 * np.max(np.abs(np.diff(P, axis=0)))


def test_chirp_matches_scipy_and_sinusoid_case():
    n, dt = 400, 0.005
    s = Schedule("chirp", amplitude=0.8, f0=0.5, f1=7.0)
    U = s.sample(n, 3, dt, 2, 5)
    phase = trajectory_rng(2, 5).uniform(0, 2 * np.pi, size=3)
    t = np.arange(n) * dt
    for j in range(3):
        # scipy's linear chirp is cos(2 pi (f0 t + (f1-f0) t^2 / (2 t1)) + phi); ours is sin(... + phase).
        ref = 0.8 * signal.chirp(
            t, f0=0.5, t1=n * dt, f1=7.0, method="linear", phi=np.degrees(phase[j] - np.pi / 2)
        )
        np.testing.assert_allclose(U[:, j], ref, rtol=0, atol=1e-12)
    sine = Schedule("chirp", f0=2.0, f1=2.0).sample(n, 1, dt, 2, 5)[:, 0]
    np.testing.assert_allclose(sine, np.sin(2 * np.pi * 2.0 * t + phase[0]), atol=1e-12)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"kind": "ramp"}, "kind: 'ramp' is not a schedule kind; allowed: step"),
        ({"amplitude": 1.5}, r"amplitude: must be in \(0, 1\]"),
        ({"amplitude": 0.0}, "amplitude: must be finite and > 0"),
        ({"hold": -1.0}, "hold: must be finite and > 0"),
        ({"f0": float("nan")}, "f0: must be finite"),
    ],
)
def test_bad_schedule_parameters(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Schedule(**kwargs)


def test_bad_sample_arguments():
    s = Schedule("piecewise")
    with pytest.raises(ValueError, match="n_steps: must be >= 1"):
        s.sample(0, 2, DT, 0, 0)
    with pytest.raises(ValueError, match="index: must be >= 0"):
        s.sample(5, 2, DT, 0, -1)
    with pytest.raises(TypeError, match="root_seed: expected an integer"):
        s.sample(5, 2, DT, 1.5, 0)
    with pytest.raises(ValueError, match="dt: must be finite and > 0"):
        s.sample(5, 2, 0.0, 0, 0)
