"""`stepper.step` driven from a script's own Python loop (softkoop.elastica._timestepper).

The step call is one C++ crossing (time, step, step index); these tests pin what it must keep
from PyElastica: the trajectory and callback samples of a step loop equal `integrate`'s bit for
bit and pyelastica's to round-off, one stepper may alternate between simulators, and bad
arguments raise naming them.
"""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest

import softkoop.elastica as sk
from helpers.elastica_scripts import sagging_rod

elastica = pytest.importorskip("elastica")

DT = 1e-4


def step_loop(ea, sim, n_steps, stepper=None):
    stepper = stepper or ea.PositionVerlet()
    t = 0.0
    for _ in range(n_steps):
        t = stepper.step(sim, t, DT)
    return t


def test_step_loop_equals_integrate_bit_for_bit():
    by_step, by_integrate = [], []
    sim_a, rod_a = sagging_rod(sk, by_step)
    sim_b, rod_b = sagging_rod(sk, by_integrate)
    t = step_loop(sk, sim_a, 300)
    with contextlib.redirect_stdout(io.StringIO()):
        sk.integrate(sk.PositionVerlet(), sim_b, 300 * DT, 300, progress_bar=False)
    assert isinstance(t, np.float64) and abs(t - 300 * DT) < 1e-12
    assert [s[0] for s in by_step] == [s[0] for s in by_integrate] == list(range(0, 301, 7))
    for a, b in zip(by_step, by_integrate):
        np.testing.assert_array_equal(a[2], b[2])
        np.testing.assert_array_equal(a[3], b[3])  # radius updated after every step
    np.testing.assert_array_equal(rod_a.velocity_collection, rod_b.velocity_collection)
    assert np.abs(rod_a.position_collection - rod_a.position_collection[:, :1]).max() > 0.1


def test_step_loop_agrees_with_pyelastica():
    ours, ref = [], []
    sim, _ = sagging_rod(sk, ours)
    sim_ref, _ = sagging_rod(elastica, ref)
    step_loop(sk, sim, 200)
    step_loop(elastica, sim_ref, 200)
    assert [s[0] for s in ours] == [s[0] for s in ref]
    for a, b in zip(ours, ref):
        assert a[1] == pytest.approx(b[1], abs=1e-15)
        np.testing.assert_allclose(a[2], b[2], rtol=0, atol=1e-12)
        np.testing.assert_allclose(a[3], b[3], rtol=1e-12)
    moved = np.abs(ours[-1][2] - ours[0][2]).max()
    assert moved > 1e-3  # the comparison is not of a static state


def test_one_stepper_alternates_between_simulators():
    store_a, store_b, store_c = [], [], []
    sim_a, rod_a = sagging_rod(sk, store_a)
    sim_b, rod_b = sagging_rod(sk, store_b, n_elem=9)
    sim_c, rod_c = sagging_rod(sk, store_c)
    stepper = sk.PositionVerlet()
    ta = tb = 0.0
    for _ in range(50):
        ta = stepper.step(sim_a, ta, DT)
        tb = stepper.step(sim_b, tb, DT)
    step_loop(sk, sim_c, 50)
    np.testing.assert_array_equal(rod_a.position_collection, rod_c.position_collection)
    assert rod_b.position_collection.shape == (3, 10)
    assert len(store_a) == len(store_b) == len(store_c)


@pytest.mark.parametrize("dt", [0.0, -1e-4, np.inf, np.nan])
def test_step_rejects_bad_dt(dt):
    sim, _ = sagging_rod(sk, [])
    with pytest.raises(ValueError, match="dt must be > 0"):
        sk.PositionVerlet().step(sim, 0.0, dt)


def test_step_rejects_non_numbers_and_non_finite_time():
    sim, _ = sagging_rod(sk, [])
    with pytest.raises(TypeError, match="time and dt must be numbers"):
        sk.PositionVerlet().step(sim, "zero", DT)
    with pytest.raises(ValueError, match="time: must be finite"):
        sk.PositionVerlet().step(sim, np.nan, DT)


@pytest.mark.parametrize("watch_constants", [False, True])
@pytest.mark.parametrize("which", ["time", "dt"])
def test_step_rejects_non_scalar_time_and_dt_by_name(which, watch_constants):
    sim, rod = sagging_rod(sk, [])
    if watch_constants:
        rod.mass  # a constant array handed out: every step runs before_run first
    args = {"time": 0.0, "dt": DT}
    args[which] = np.array([args[which], args[which]])
    with pytest.raises(TypeError, match=f"{which} must be a scalar number.*shape \\(2,\\)"):
        sk.PositionVerlet().step(sim, args["time"], args["dt"])


def test_step_on_a_foreign_simulator_after_a_softkoop_one_raises():
    stepper = sk.PositionVerlet()
    sim, _ = sagging_rod(sk, [])
    stepper.step(sim, 0.0, DT)
    ref, _ = sagging_rod(elastica, [])
    with pytest.raises(TypeError, match="expected a softkoop.elastica simulator"):
        stepper.step(ref, 0.0, DT)
