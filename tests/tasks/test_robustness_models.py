"""The suite's "kinematic" options: softkoop.model_only's controller on the suite's data."""

import numpy as np
import pytest

import softkoop.rod as rod
from helpers.arm_open_loop import piecewise_data
from softkoop import EDMD
from softkoop.kinematic_offset_free import KinematicOffsetFreeMPC
from softkoop.tasks.robustness_models import CONTROLLERS, make_controller


def test_kinematic_option_builds_the_model_only_controller():
    arm = rod.soft_arm(n_elements=6)
    data = piecewise_data(arm, n_runs=6, n_levels=6, hold=20, amplitude=0.3, seed=2)
    Y = data[0]
    with pytest.warns(UserWarning):  # the clamped base is a constant channel
        fit = EDMD(delays=1).fit(*data)
    assert "kinematic" in CONTROLLERS
    ctrl = make_controller(fit, data, option="kinematic", rod_model=arm)
    assert isinstance(ctrl, KinematicOffsetFreeMPC) and ctrl.model.n_delays == 1
    u = ctrl.control(Y[0][0], Y[1][-1])
    assert u.shape == (arm.n_inputs,) and np.abs(u).max() <= 1.0
    with pytest.raises(ValueError, match="rod_model"):
        make_controller(fit, data, option="kinematic")
    metric = make_controller(
        fit, data, option="kinematic_metric", rod_model=arm, reference=Y[1][-1]
    )
    assert np.asarray(metric.inner._base.Q).ndim == 2 and metric.integral_gain is None
    integral = make_controller(
        fit, data, option="kinematic_integral", rod_model=arm, reference=Y[1][-1]
    )
    assert integral.integral_gain == 0.01
    with pytest.raises(ValueError, match="reference"):
        make_controller(fit, data, option="kinematic_metric", rod_model=arm)


def test_kinematic_path_controller_approaches_through_the_via_shape():
    from softkoop.path_approach import PathApproach
    from softkoop.tasks.robustness_models import path_controller

    arm = rod.soft_arm(n_elements=6)
    data = piecewise_data(arm, n_runs=6, n_levels=6, hold=20, amplitude=0.3, seed=2)
    Y = data[0]
    with pytest.warns(UserWarning):  # the clamped base is a constant channel
        fit = EDMD(delays=1).fit(*data)
    ref, via = Y[1][-1], Y[1][40]
    ctrl = path_controller(fit, data, rod_model=arm, reference=ref, via=via)
    assert isinstance(ctrl, PathApproach) and ctrl.controller.integral_gain == 0.01
    np.testing.assert_allclose(ctrl.reference_at(149), via)
    np.testing.assert_allclose(ctrl.reference_at(180), ref)
    u = ctrl.control(Y[0][0])
    assert u.shape == (arm.n_inputs,) and np.abs(u).max() <= 1.0
