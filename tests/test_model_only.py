"""The model-only controller in one call: it is the kinematic offset-free MPC on a
KinematicEDMD of the given data, its inputs stay within the bound, bad input."""

from __future__ import annotations

import numpy as np
import pytest

import softkoop.rod as rod
from helpers.arm_open_loop import piecewise_data
from softkoop.kinematic_offset_free import KinematicOffsetFreeMPC
from softkoop.model_only import model_only_controller


@pytest.fixture(scope="module")
def arm_data():
    arm = rod.soft_arm(n_elements=6)
    return arm, *piecewise_data(arm, n_runs=8, n_levels=6, hold=25, amplitude=0.4, seed=1)


def test_builds_the_kinematic_controller_and_respects_the_bound(arm_data):
    arm, Y, U = arm_data
    ctrl = model_only_controller(arm, Y, U, delays=1, horizon=8, input_bound=0.3)
    assert isinstance(ctrl, KinematicOffsetFreeMPC)
    assert ctrl.model.n_delays == 1 and ctrl.inner.horizon == 8
    far = Y[2][-1] + 0.05  # an unreachable reference drives the inputs to the bound
    sim = arm.simulator()
    sim.reset()
    y = np.asarray(sim.y)
    for _ in range(20):
        u = ctrl.control(y, far)
        assert np.all(np.isfinite(u)) and np.abs(u).max() <= 0.3 + 1e-12
        y = np.asarray(sim.step_sample(u))
    assert np.abs(u).max() > 0.1


def test_reference_gives_metric_weights(arm_data):
    arm, Y, U = arm_data
    ref = Y[3][-1]
    ctrl = model_only_controller(arm, Y, U, reference=ref, delays=1, horizon=8)
    W = KinematicOffsetFreeMPC.metric_weights(ctrl.model, ref)
    np.testing.assert_allclose(ctrl.inner._base.Q, W, rtol=1e-12, atol=1e-14)
    assert np.all(np.isfinite(ctrl.control(Y[0][0], ref)))


def test_bad_input(arm_data):
    arm, Y, U = arm_data
    with pytest.raises(ValueError, match="input_bound"):
        model_only_controller(arm, Y, U, input_bound=0.0)
    with pytest.raises(TypeError, match="model: expected a softkoop.kinematic_model.Kinematic"):
        model_only_controller(arm, Y, U, model=np.eye(3))
    with pytest.raises(ValueError, match="metric_units='metres'.*pass reference"):
        model_only_controller(arm, Y, U, metric_units="metres")


def test_a_given_model_is_used_and_the_fit_settings_refused_with_it(arm_data):
    arm, Y, U = arm_data
    fitted = model_only_controller(arm, Y, U, delays=1, horizon=8).model
    ctrl = model_only_controller(arm, Y, U, horizon=8, model=fitted)
    assert ctrl.model is fitted
    for kw in (dict(delays=1), dict(degree=1), dict(ridge=0.0)):
        name = next(iter(kw))
        with pytest.raises(ValueError, match=f"{name}: settings of the fit"):
            model_only_controller(arm, Y, U, model=fitted, **kw)
