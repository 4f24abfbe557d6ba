"""The suite's "kinematic" options: softkoop.model_only's controller on the suite's data."""

import numpy as np
import pytest

import softkoop.rod as rod
from helpers.arm_open_loop import piecewise_data
from softkoop import EDMD
from softkoop.kinematic_offset_free import KinematicOffsetFreeMPC
from softkoop.tasks.robustness_models import CONTROLLERS, make_controller


@pytest.fixture(scope="module")
def small_arm_fit():
    """A 6-element arm, open-loop data and an EDMD fit of it."""
    arm = rod.soft_arm(n_elements=6)
    data = piecewise_data(arm, n_runs=6, n_levels=6, hold=20, amplitude=0.3, seed=2)
    with pytest.warns(UserWarning):  # the clamped base is a constant channel
        fit = EDMD(delays=1).fit(*data)
    return arm, data, fit


def test_kinematic_option_builds_the_model_only_controller(small_arm_fit):
    arm, data, fit = small_arm_fit
    Y = data[0]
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
    sensor = make_controller(
        fit, data, option="kinematic_sensor_noise", rod_model=arm, reference=Y[1][-1]
    )
    assert sensor.noise_model == "positions" and sensor.noise.order == 3
    assert sensor.noise.n_channels == arm.n_outputs and sensor.hold_samples == 1
    learnt = make_controller(fit, data, option="kinematic_noise", rod_model=arm, reference=Y[1][-1])
    assert learnt.noise_model == "coordinates" and learnt.noise.order == 2


def test_kinematic_learnt_option_takes_its_target_input_from_the_learner(small_arm_fit):
    arm, data, fit = small_arm_fit
    Y = data[0]
    ctrl = make_controller(fit, data, option="kinematic_learnt", rod_model=arm, reference=Y[1][-1])
    assert ctrl.learner is not None and ctrl.integral_gain is None
    for _ in range(3):  # the reference is held: the learner sets the target input from sample 1
        u = ctrl.control(Y[0][0], Y[1][-1])
    assert u.shape == (arm.n_inputs,) and np.abs(u).max() <= 1.0
    np.testing.assert_allclose(ctrl.last_target.u, ctrl.learner.u_target)
    with pytest.raises(ValueError, match="reference"):
        make_controller(fit, data, option="kinematic_learnt", rod_model=arm)
    fast = make_controller(
        fit, data, option="kinematic_learnt_fast", rod_model=arm, reference=Y[1][-1]
    )
    # a faster disturbance walk than the suite's default
    assert fast.learner is not None
    assert np.diag(fast.inner.estimator.W_d).min() > np.diag(ctrl.inner.estimator.W_d).max()


def test_pod_modes_option_builds_offset_free_mpc_on_the_pod_model():
    from helpers.linear_network import linear_network
    from softkoop.offset_free import OffsetFreeMPC
    from softkoop.pod_model import PODLift

    Ys, Us, *_ = linear_network(seed=0, n=4, p=40, m=3, runs=4, T=60, clamped=(0, 1, 2))
    ctrl = make_controller(None, (Ys, Us), option="pod_modes", system="grid")
    assert isinstance(ctrl, OffsetFreeMPC) and isinstance(ctrl.model.lifter, PODLift)
    assert ctrl.model.n_delays == 1 and ctrl.estimator.n_disturbances == 16
    u = ctrl.control(Ys[0][0], Ys[1][-1])
    assert u.shape == (3,) and np.abs(u).max() <= 1.0
    # a given POD model is used as it is (one fit per seed in the suite)
    again = make_controller(ctrl.model, (Ys, Us), option="pod_modes", system="grid")
    assert again.model is ctrl.model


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


def test_the_direct_path_option_ramps_from_rest_along_q_without_the_via_hold(small_arm_fit):
    from softkoop.tasks.robustness_models import PATH_IDENTIFICATION_OF, path_controller

    arm, data, fit = small_arm_fit
    Y = data[0]
    ref, via = Y[1][-1], Y[1][40]
    option = "kinematic_path_qramp_direct"
    assert PATH_IDENTIFICATION_OF[option] == "kinematic_path_qramp"  # the same rounds
    ctrl = path_controller(fit, data, rod_model=arm, reference=ref, via=via, option=option)
    assert ctrl.via is None and ctrl.ramp == "kinematic"
    np.testing.assert_allclose(ctrl.reference_at(ctrl.ramp_steps - 1), ref)
    half = ctrl.reference_at(ctrl.ramp_steps // 2 - 1)  # the midpoint in q, not in positions
    q_rest, q_ref = ctrl.chains.encode(ctrl.rest), ctrl.chains.encode(ref)
    np.testing.assert_allclose(ctrl.chains.encode(half), 0.5 * (q_rest + q_ref), atol=1e-9)
    assert ctrl.controller.noise is None
    # the same task run learning the sensor noise as kinematic_sensor_noise does
    option = "kinematic_path_qramp_direct_noise"
    assert PATH_IDENTIFICATION_OF[option] == "kinematic_path_qramp"
    noisy = path_controller(fit, data, rod_model=arm, reference=ref, via=via, option=option)
    assert noisy.via is None and noisy.ramp == "kinematic"
    assert noisy.controller.noise_model == "positions" and noisy.controller.noise.order == 3


def _direct_variant(small_arm_fit, option):
    """The task controllers (KinematicOffsetFreeMPC) of the direct path ``option`` and of
    kinematic_path_qramp_direct_noise, after checking what every direct variant shares."""
    from softkoop.tasks.robustness_models import PATH_IDENTIFICATION_OF, path_controller

    arm, data, fit = small_arm_fit
    Y = data[0]
    ref, via = Y[1][-1], Y[1][40]
    assert PATH_IDENTIFICATION_OF[option] == "kinematic_path_qramp"  # the same rounds
    ctrl = path_controller(fit, data, rod_model=arm, reference=ref, via=via, option=option)
    base = path_controller(
        fit, data, rod_model=arm, reference=ref, via=via, option="kinematic_path_qramp_direct_noise"
    )
    kin, kin0 = ctrl.controller, base.controller
    assert ctrl.via is None and ctrl.ramp == "kinematic"
    assert kin.noise_model == "positions" and kin.noise.order == 3
    assert kin.integral_gain == kin0.integral_gain and kin.hold_samples == kin0.hold_samples
    return kin, kin0


@pytest.mark.parametrize(
    "option",
    [
        "kinematic_path_qramp_direct_step",
        "kinematic_path_qramp_direct_antiwindup",
        "kinematic_path_qramp_direct_lsq",
        "kinematic_path_qramp_direct_support",
        "kinematic_path_qramp_direct_metres",
        "kinematic_path_qramp_direct_positions",
    ],
)
def test_the_direct_noise_variants_change_only_their_own_part(small_arm_fit, option):
    kin, kin0 = _direct_variant(small_arm_fit, option)
    arm, data, _ = small_arm_fit
    ref = data[0][1][-1]
    step = kin.inner.estimator.step_detector
    assert kin0.inner.estimator.step_detector is None and kin0.anti_windup is False
    if option.endswith("_step"):
        assert step is not None and kin.anti_windup is False
    else:
        assert step is None and kin.anti_windup == "directional"
    # the _lsq, _support and _metres options project their integrator in the target's weights,
    # the _positions one in the position error at the reference (Jᵀ J, metres)
    weighted = option.endswith(("_lsq", "_support", "_metres", "_positions"))
    assert (kin._W is not None) == weighted and kin0._W is None
    if option.endswith("_positions"):
        _, J = kin.chains.decode(kin.chains.encode(ref), jacobian=True)
        np.testing.assert_allclose(kin._W, J.T @ J)
    # only the _support option's target keeps its inputs in the data's box (and the rest input)
    lo, hi = kin.inner.target.u_min, kin.inner.target.u_max
    np.testing.assert_array_equal(kin.inner.u_min, -1.0)  # the MPC's own bounds are kept
    np.testing.assert_array_equal(kin0.inner.target.u_min, -1.0)
    if option.endswith("_support"):
        from softkoop.tasks.robustness_models import TARGET_SUPPORT_MARGIN

        U = np.vstack([*data[1], np.zeros((1, arm.n_inputs))])
        np.testing.assert_allclose(lo, np.clip(U.min(0) - TARGET_SUPPORT_MARGIN, -1.0, 1.0))
        np.testing.assert_allclose(hi, np.clip(U.max(0) + TARGET_SUPPORT_MARGIN, -1.0, 1.0))
        assert (hi - lo < 2.0).any()  # a box tighter than the bounds
    else:
        np.testing.assert_array_equal(lo, -1.0)
        np.testing.assert_array_equal(hi, 1.0)
    # only the _metres option weighs the position error in metres
    W = kin.inner.target.Q
    metres = kin.metric_weights(kin.model, ref, units="metres")
    scaled = kin.metric_weights(kin.model, ref)
    np.testing.assert_allclose(W, metres if option.endswith("_metres") else scaled, rtol=1e-12)


@pytest.mark.parametrize(
    "option", ["kinematic_path_qramp_direct_restart", "kinematic_path_qramp_direct_target_integral"]
)
def test_the_restart_options_add_the_restart_and_their_integrator_error(small_arm_fit, option):
    kin, kin0 = _direct_variant(small_arm_fit, option)
    assert kin.restart_on_hold and not kin0.restart_on_hold
    assert kin0.integrator_error == "measured"
    assert kin.integrator_error == ("target" if option.endswith("_target_integral") else "measured")
    assert kin.anti_windup is False and kin._W is None


@pytest.mark.parametrize(
    "option",
    [
        "kinematic_path_qramp_direct_metres_target_integral",
        "kinematic_path_qramp_direct_metres_restart",
    ],
)
def test_the_metres_restart_options_combine_the_metres_and_restart_options(small_arm_fit, option):
    kin, kin0 = _direct_variant(small_arm_fit, option)
    ref = small_arm_fit[1][0][1][-1]
    target = option.endswith("_target_integral")
    assert kin.restart_on_hold and kin.integrator_error == ("target" if target else "measured")
    assert kin.anti_windup == "directional" and kin._W is not None and kin0._W is None
    metres = kin.metric_weights(kin.model, ref, units="metres")
    np.testing.assert_allclose(kin.inner.target.Q, metres, rtol=1e-12)


def test_path_local_data_warns_when_it_falls_back_to_the_open_loop_data(monkeypatch):
    import softkoop.path_identification as pid
    from softkoop.tasks.robustness_models import path_local_data

    arm = rod.soft_arm(n_elements=6)
    data = piecewise_data(arm, n_runs=2, n_levels=2, hold=10, amplitude=0.3, seed=2)
    step = {"alpha": 0.3, "accepted": False}
    rejected = pid.PathIdentification(Y=[], U=[], reached_alpha=0.0, steps=[step])
    # a path whose first step is rejected (the identification itself is tested on its own)
    monkeypatch.setattr(pid, "path_identification", lambda *a, **k: rejected)
    with pytest.warns(UserWarning, match="falls back to the open-loop data"):
        local, res, via = path_local_data(None, arm, data, data[0][1][-1], seed=0)
    assert local is data and res is rejected and via is None


def test_kinematic_local_velocity_option_adapts_the_sensor_noise_controller(small_arm_fit):
    from softkoop.local_adaptation import LocalModelAdaptation

    arm, data, fit = small_arm_fit
    Y = data[0]
    ctrl = make_controller(
        fit, data, option="kinematic_local_velocity", rod_model=arm, reference=Y[1][-1]
    )
    assert isinstance(ctrl, LocalModelAdaptation) and ctrl.filter_gain == "recursion"
    assert ctrl.controller.noise_model == "positions"  # kinematic_sensor_noise inside
    assert ctrl.local.global_model is ctrl.controller.inner.model
    n = ctrl.lin.n_delays + 2 + 6 * ctrl.every  # six windows of velocity pairs
    sim = arm.simulator()
    sim.reset()
    y, rng = np.asarray(sim.y), np.random.default_rng(3)
    for _ in range(n):  # the closed loop on the arm, with exploration on the applied input
        u = ctrl.control(y, Y[1][-1])
        assert u.shape == (arm.n_inputs,) and np.abs(u).max() <= 1.0
        u = np.clip(u + rng.uniform(-0.2, 0.2, u.size), -1.0, 1.0)
        ctrl._U[-1] = u  # the exploration is part of the applied input
        y = np.asarray(sim.step_sample(u))
    assert len(ctrl.adapt_timings["rls"]) == len(ctrl.local.history) == 6
    assert ctrl.local.n_accepted >= 1, [h["reason"] for h in ctrl.local.history]
    assert ctrl.n_updates == ctrl.local.n_accepted == len(ctrl.adapt_timings["rebuild"])
    assert ctrl.controller.inner.model is ctrl.local.model is not ctrl.local.global_model


def test_path_local_data_passes_the_prior_of_the_prior_option(monkeypatch):
    import softkoop.path_identification as pid
    from softkoop.tasks.robustness_models import PATH_PRIOR_WEIGHT, path_local_data

    arm = rod.soft_arm(n_elements=6)
    data = piecewise_data(arm, n_runs=2, n_levels=2, hold=10, amplitude=0.3, seed=2)
    seen = {}

    def fake(*a, **k):
        seen.update(k)
        return pid.PathIdentification(Y=data[0], U=data[1], reached_alpha=1.0, steps=[])

    monkeypatch.setattr(pid, "path_identification", fake)
    path_local_data(None, arm, data, data[0][1][-1], seed=0, option="kinematic_path_prior")
    assert seen["prior_weight"] == PATH_PRIOR_WEIGHT
    path_local_data(None, arm, data, data[0][1][-1], seed=0)
    assert seen["prior_weight"] is None
    with pytest.raises(ValueError, match="option"):
        path_local_data(None, arm, data, data[0][1][-1], seed=0, option="kinematic")


def test_kinematic_bilinear_options_build_the_sensor_noise_controller_on_a_bilinear_model(
    small_arm_fit,
):
    from softkoop.bilinear import BilinearModel
    from softkoop.bilinear_offset_free import BilinearOffsetFreeMPC

    arm, data, fit = small_arm_fit
    Y = data[0]
    for option, terms in (("kinematic_bilinear", "all"), ("kinematic_bilinear_current", "current")):
        ctrl = make_controller(fit, data, option=option, rod_model=arm, reference=Y[1][-1])
        assert isinstance(ctrl.model.inner, BilinearModel)
        assert isinstance(ctrl.inner, BilinearOffsetFreeMPC)
        assert ctrl.model.info["bilinear_terms"] == terms
        # the kinematic_sensor_noise settings
        assert ctrl.integral_gain == 0.01 and ctrl.hold_samples == 1
        assert ctrl.noise_model == "positions" and ctrl.noise.order == 3
        H = ctrl.model.inner.H
        n_q = ctrl.chains.n_coordinates
        assert np.abs(H[:, :, :n_q]).max() > 0
        if terms == "current":  # the inputs multiply the current coordinates only
            assert not H[:, :, n_q:].any()
        u = ctrl.control(Y[0][0], Y[1][-1])
        assert u.shape == (arm.n_inputs,) and np.abs(u).max() <= 1.0
    with pytest.raises(ValueError, match="reference"):
        make_controller(fit, data, option="kinematic_bilinear", rod_model=arm)
