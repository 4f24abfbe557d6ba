"""Failures of rod simulation are reported, never returned as data: non-physical growth,
inputs outside the calibrated range, foreign initial states, callback exceptions, Ctrl-C."""

from __future__ import annotations

import os
import signal
import threading
import time
import warnings

import numpy as np
import pytest

import softkoop
import softkoop.rod as rod


@pytest.fixture(scope="module")
def arm():
    return rod.soft_arm()


def test_unstable_dt_blow_up_is_detected_while_finite(arm):
    dt = 1.5 * arm.stable_dt()
    fast = arm.with_overrides(dt=dt, sample_dt=10 * dt)
    with pytest.raises(
        softkoop.SimulationDiverged, match=r"simulation diverged at step \d+ \(t = .* s\): arm"
    ) as ei:
        fast.simulate(np.zeros((2000, fast.n_inputs)), allow_unstable_dt=True)
    e = ei.value
    assert e.rod == 0 and e.step > 0 and e.time == pytest.approx(e.step * dt, rel=1e-9)
    assert "stretched to" in str(e) or "elastic wave speed" in str(e)


def test_inputs_outside_input_range_warn_raise_or_run(arm):
    U = np.full((400, arm.n_inputs), 10.0)
    with pytest.raises(
        ValueError, match=r"U: inputs span \[10, 10\], outside the model's input_range \[-1, 1\]"
    ):
        arm.simulate(U, on_input_range="raise")
    with pytest.raises(ValueError, match="U: inputs span"):
        rod.simulate_batch(arm, U[None], progress=False, on_input_range="raise")
    with pytest.warns(RuntimeWarning, match="outside the model's input_range"):
        with pytest.raises(softkoop.SimulationDiverged, match="stretched to|elastic wave speed"):
            arm.simulate(U)
    with pytest.raises(ValueError, match="on_input_range: expected"):
        arm.simulate(U[:1], on_input_range="loud")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        arm.simulate(np.ones((3, arm.n_inputs)))  # the bounds themselves are inside


def test_in_range_runs_do_not_trip_the_growth_check(arm):
    U = np.random.default_rng(1).uniform(-1, 1, (300, arm.n_inputs))
    res = arm.simulate(U, record=("positions",))
    assert np.isfinite(res.y).all()
    g = rod.grid(2)
    assert np.isfinite(
        g.simulate(np.random.default_rng(2).uniform(-1, 1, (100, g.n_inputs))).y
    ).all()


def test_initial_state_of_another_model_is_refused(arm):
    stiff = arm.with_overrides(youngs_modulus=2 * arm.config["youngs_modulus"])
    st = stiff.initial_state()
    with pytest.raises(
        ValueError,
        match=r"initial_state: the snapshot was taken from a different model \(config differs in \['youngs_modulus'\]\)",
    ):
        arm.simulate(np.zeros((1, arm.n_inputs)), initial_state=st)
    with pytest.raises(ValueError, match="different model"):
        rod.simulate_batch(arm, np.zeros((1, 1, arm.n_inputs)), progress=False, initial_state=st)
    with pytest.raises(ValueError, match="state: the snapshot was taken from a different model"):
        arm.simulator().reset(stiff.simulator().state)
    with pytest.raises(TypeError, match="initial_state: expected a RodState .* got str"):
        arm.simulate(np.zeros((1, arm.n_inputs)), initial_state="x")
    # Its own snapshots (and copies of them) are accepted.
    own = arm.simulate(np.zeros((2, arm.n_inputs))).final_state.copy()
    assert arm.simulate(np.zeros((1, arm.n_inputs)), initial_state=own).t[0] == pytest.approx(0.02)


def test_empty_batch_is_refused_with_a_message(arm):
    with pytest.raises(
        ValueError,
        match=r"U: the batch is empty \(shape \(0, 5, 10\)\); pass at least one schedule",
    ):
        rod.simulate_batch(arm, np.zeros((0, 5, arm.n_inputs)), progress=False)


class _Boom(Exception):
    pass


@pytest.mark.parametrize("exc", [_Boom("from the callback"), KeyboardInterrupt()])
def test_batch_progress_callback_exception_is_reraised(arm, exc):
    def cb(done, total):
        if done >= 1:
            raise exc
        return None

    with pytest.raises(type(exc)) as ei:
        rod.simulate_batch(arm, np.zeros((6, 40, arm.n_inputs)), threads=1, progress=cb)
    assert ei.value is exc
    assert arm.simulate(np.zeros((1, arm.n_inputs))).y.shape == (
        2,
        18,
    )  # the interpreter stays usable


def test_callback_free_simulate_honours_ctrl_c(arm):
    timer = threading.Timer(0.5, lambda: os.kill(os.getpid(), signal.SIGINT))
    t0 = time.perf_counter()
    timer.start()
    with pytest.raises(KeyboardInterrupt):
        arm.simulate(np.zeros((20000, arm.n_inputs)))  # 200 s of simulated time: minutes of work
    timer.join()
    assert time.perf_counter() - t0 < 30.0
