"""The target held on the identification data's input support: the box, and an offset-free
loop on a linear plant whose gain the model has wrong in an input direction its data never
excited."""

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from softkoop.linear_model import LinearModel
from softkoop.offset_free import OffsetFreeMPC
from softkoop.target_support import data_input_box, restrict_target_inputs


def test_box_spans_the_data_and_the_included_inputs_widened_and_cut_to_the_bounds():
    runs = [np.array([[0.1, -0.2, 0.9], [0.3, 0.0, 0.95]]), np.array([[0.2, 0.1, 0.8]])]
    lo, hi = data_input_box(runs, 0.1, -1.0, np.array([1.0, 1.0, 1.0]), include=np.zeros(3))
    np.testing.assert_allclose(lo, [-0.1, -0.3, -0.1])
    np.testing.assert_allclose(hi, [0.4, 0.2, 1.0])  # 0.95 + 0.1 cut to the bound
    lo, hi = data_input_box(runs[0], 0.0, -1.0, 1.0)  # one run as an array, no margin
    np.testing.assert_allclose(lo, [0.1, -0.2, 0.9])
    np.testing.assert_allclose(hi, [0.3, 0.0, 0.95])


def test_box_bad_input():
    U = np.zeros((4, 2))
    with pytest.raises(ValueError, match="margin"):
        data_input_box(U, -0.1, -1.0, 1.0)
    with pytest.raises(ValueError, match="inputs"):
        data_input_box([], 0.1, -1.0, 1.0)
    with pytest.raises(ValueError, match="inputs"):
        data_input_box(np.zeros((0, 2)), 0.1, -1.0, 1.0)
    with pytest.raises(ValueError, match="include"):
        data_input_box(U, 0.1, -1.0, 1.0, include=np.zeros(3))
    with pytest.raises(ValueError, match="u_min"):
        data_input_box(U, 0.1, 1.0, -1.0)
    with pytest.raises(ValueError, match="inputs"):
        data_input_box(np.full((3, 2), np.nan), 0.1, -1.0, 1.0)


def _static_model(G, a=0.5):
    """A first-order model whose outputs are its state, with steady-state gain G (p, m)."""
    p = G.shape[0]
    return LinearModel(a * np.eye(p), (1 - a) * G, np.eye(p), lift=lambda yh, uh: yh[-1])


def _settle(ctrl, Gp, r, steps=600, a=0.5):
    """Closed loop on the plant z⁺ = a z + (1 − a) Gp u, y = z (the model's scalers are the
    identity); returns the last output and input."""
    z = np.zeros(Gp.shape[0])
    for _ in range(steps):
        u = ctrl.control(z, r)
        z = a * z + (1 - a) * Gp @ u
    return z, u


# The model knows input 0 (it moves output 0 on the plant and the model), but its data never
# excited input 1: the model believes input 1 moves output 1, which the reference needs and
# no plant input reaches; on the plant it moves output 2, which the reference holds at 0.
G_PLANT = np.array([[1.0, 0.0], [0.0, 0.0], [0.0, 1.0]])
G_MODEL = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, 0.0]])
REFERENCE = np.array([0.5, 0.4, 0.0])


def _controller():
    return OffsetFreeMPC(
        _static_model(G_MODEL),
        horizon=10,
        R=1e-3,
        u_min=-1.0,
        u_max=1.0,
        disturbance="output",
        estimator=dict(W=1e-4, V=1e-4, W_d=1e-2),
    )


def test_the_unrestricted_target_spends_the_unexcited_input_where_the_plant_moves_elsewhere():
    y, u = _settle(_controller(), G_PLANT, REFERENCE)
    # the model's least squares through its own gain drives input 1 to its bound (output 1
    # never answers), and the plant's output 2 follows it
    assert u[1] == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(y[0], REFERENCE[0], atol=1e-4)
    assert np.sum((y - REFERENCE) ** 2) > 1.0


def test_the_target_on_the_data_box_settles_at_the_models_bounded_least_squares_in_the_box():
    data = np.array([[-0.3, -0.05], [0.8, 0.05]])  # input 1 moved only by a small dither
    ctrl = _controller()
    lo, hi = data_input_box(data, 0.0, ctrl.target.u_min, ctrl.target.u_max)
    restrict_target_inputs(ctrl, lo, hi)
    np.testing.assert_array_equal(ctrl.u_min, -1.0)  # the MPC's own bounds are kept
    np.testing.assert_array_equal(ctrl.u_max, 1.0)
    y, u = _settle(ctrl, G_PLANT, REFERENCE)
    # the offset-free fixed point: the output disturbance absorbs the plant's error, the target
    # is the model's bounded least squares of the corrected reference inside the box
    d = y - G_MODEL @ u
    best = lsq_linear(G_MODEL, REFERENCE - d, bounds=(lo, hi)).x
    np.testing.assert_allclose(u, best, atol=1e-4)
    assert u[1] == pytest.approx(0.05, abs=1e-6)  # held on the box, not on the bound
    np.testing.assert_allclose(y[0], REFERENCE[0], atol=1e-4)
    # the plant's squared error: the unreachable output 1 plus only the box's share on output 2
    assert np.sum((y - REFERENCE) ** 2) == pytest.approx(0.4**2 + 0.05**2, abs=1e-4)


def test_restrict_bad_input():
    ctrl = _controller()
    with pytest.raises(ValueError, match="lo"):
        restrict_target_inputs(ctrl, np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match="lo <= hi"):
        restrict_target_inputs(ctrl, np.array([0.5, 0.0]), np.array([0.0, 0.1]))
    with pytest.raises(ValueError, match="inside the MPC's input bounds"):
        restrict_target_inputs(ctrl, np.array([-2.0, 0.0]), np.array([0.0, 0.1]))
