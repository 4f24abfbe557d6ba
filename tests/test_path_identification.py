"""Closed-loop identification along a path of references: the windows it keeps, the path's
end points, a small arm walked to a shape beyond its open-loop data, bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import softkoop.rod as rod
from helpers.arm_open_loop import final_error, piecewise_data
from softkoop.kinematics import KinematicChains
from softkoop.model_only import model_only_controller
from softkoop.path_identification import (
    kinematic_path_reference,
    local_windows,
    path_identification,
)


@pytest.fixture(scope="module")
def arm_data():
    arm = rod.soft_arm(n_elements=6)
    # small open-loop inputs: the path's far end lies beyond what these data visit
    return arm, *piecewise_data(arm, n_runs=8, n_levels=6, hold=25, amplitude=0.15, seed=2)


def test_local_windows_are_the_long_stretches_near_the_reference():
    ref = np.zeros(6)  # two points
    far = np.r_[0.0, 0.0, 0.0, 1.0, 0.0, 0.0]
    near = np.r_[0.0, 0.0, 0.0, 0.05, 0.0, 0.0]
    pattern = [far] * 3 + [near] * 5 + [far] * 2 + [near] * 2 + [far] + [near] * 6
    Y = np.array(pattern)
    U = np.arange(len(Y) - 1, dtype=float)[:, None]
    wins = local_windows(Y, U, ref, radius_m=0.1, min_window=3)
    # the stretch of 5 near samples (4 transitions from inside), the one of 2 is too short, the
    # last stretch of 6 ends with the data (5 transitions)
    assert [len(w[0]) for w in wins] == [5, 6]
    (y0, u0), (y1, u1) = wins
    np.testing.assert_array_equal(y0, Y[3:8])
    np.testing.assert_array_equal(u0[:, 0], [3, 4, 5, 6, 6])  # padded by its last input
    np.testing.assert_array_equal(y1, Y[13:19])
    assert local_windows(Y, U, ref, radius_m=0.01, min_window=3) == []


def test_path_reference_runs_from_rest_to_the_reference(arm_data):
    arm, Y, U = arm_data
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chains = KinematicChains.from_rod_model(arm, Y)
    rest, ref = Y[0][0], Y[3][-1]
    np.testing.assert_allclose(kinematic_path_reference(chains, rest, ref, 0.0), rest, atol=1e-9)
    np.testing.assert_allclose(kinematic_path_reference(chains, rest, ref, 1.0), ref, atol=1e-9)
    mid = kinematic_path_reference(chains, rest, ref, 0.5)
    assert 0 < np.abs(mid - rest).max() < np.abs(ref - rest).max()


def test_the_path_walks_the_arm_to_a_shape_beyond_its_open_loop_data(arm_data):
    arm, Y, U = arm_data
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chains = KinematicChains.from_rod_model(arm, Y)
    u_far = np.r_[np.zeros(5), np.full(5, 0.9)]  # a strong planar bend, 6x the data's inputs
    target = arm.simulate(np.repeat(u_far[None], 400, axis=0)).y[-1]

    def factory(Yd, Ud, r):
        return model_only_controller(
            arm, Yd, Ud, reference=r, delays=1, horizon=10, integral_gain=0.01, ridge=1e-6
        )

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        open_loop = final_error(arm, factory(Y, U, target), target)
        res = path_identification(
            arm,
            chains,
            target,
            factory,
            (Y, U),
            start=0.5,
            step=0.5,
            runs_per_step=3,
            run_steps=150,
            radius_m=0.05,
            accept_m=0.05,
        )
        local = final_error(arm, factory(res.Y, res.U, target), target)
    assert [s["alpha"] for s in res.steps][:1] == [0.5]
    assert res.reached_alpha == 1.0 and res.Y and len(res.Y) == len(res.U)
    for y, u in zip(res.Y, res.U):
        assert y.shape[0] == u.shape[0] >= 12
    # the local model of the path's last windows holds the far shape better than the model of
    # the open-loop data
    assert local < 0.5 * open_loop, (local, open_loop)


def test_bad_input_names_the_argument(arm_data):
    arm, Y, U = arm_data
    chains = KinematicChains.from_rod_model(arm, Y)
    ref = Y[0][-1]
    with pytest.raises(ValueError, match="start"):
        path_identification(arm, chains, ref, None, (Y, U), start=1.5)
    with pytest.raises(TypeError, match="open_loop_data"):
        path_identification(arm, chains, ref, None, 3)
    with pytest.raises(ValueError, match="reference"):
        path_identification(arm, chains, ref[:-1], None, (Y, U))
    with pytest.raises(ValueError, match="radius_m"):
        local_windows(Y[0], U[0][:-1], ref, radius_m=-1.0, min_window=3)
