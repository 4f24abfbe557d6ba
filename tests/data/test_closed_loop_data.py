"""Closed-loop validation data: shapes, bounds, reachable references, seeding, bad input."""

from __future__ import annotations

import numpy as np
import pytest

import softkoop.rod as rod
from softkoop.data.closed_loop_data import closed_loop_dataset


@pytest.fixture(scope="module")
def arm():
    return rod.soft_arm(n_elements=6)


@pytest.fixture(scope="module")
def data(arm):
    with pytest.warns(UserWarning):  # the clamped base point is a constant channel of the fit
        return closed_loop_dataset(
            arm, n_runs=2, n_steps=40, settle_steps=60, n_id=6, id_steps=120, hold_steps=20, seed=3
        )


def test_records_runs_within_the_bounds(arm, data):
    assert len(data.Y) == len(data.U) == 2
    for y, u in zip(data.Y, data.U):
        assert y.shape == (41, arm.n_outputs) and u.shape == (40, arm.n_inputs)
        assert np.abs(u).max() <= 1.0
        np.testing.assert_allclose(y[0], arm.simulate(np.zeros((1, arm.n_inputs))).y[0])
    # the recorded outputs are the plant's response to the recorded inputs
    np.testing.assert_allclose(arm.simulate(data.U[1]).y, data.Y[1], rtol=0, atol=1e-12)
    assert data.info["rough_model"] and data.model.n_delays == 1


def test_references_are_reachable(arm, data):
    held = np.repeat(data.reference_inputs[:1], 60, axis=0)
    np.testing.assert_allclose(arm.simulate(held).y[-1], data.references[0], rtol=0, atol=1e-12)
    assert np.abs(data.reference_inputs).max() <= 1.0


def test_exploration_noise_and_seeding(arm, data):
    quiet = closed_loop_dataset(
        arm, n_runs=1, n_steps=40, settle_steps=60, model=data.model, noise=0.0, seed=3
    )
    again = closed_loop_dataset(
        arm, n_runs=1, n_steps=40, settle_steps=60, model=data.model, seed=3
    )
    np.testing.assert_array_equal(again.U[0], data.U[0])  # same seed, same run
    gap = np.abs(quiet.U[0] - data.U[0])
    assert 0 < gap[0].max() <= 0.02 + 1e-12  # first step: same state, noise only


def test_bad_input(arm, data):
    with pytest.raises(ValueError, match="n_runs"):
        closed_loop_dataset(arm, n_runs=0, n_steps=10, model=data.model)
    with pytest.raises(ValueError, match="noise"):
        closed_loop_dataset(arm, n_runs=1, n_steps=10, model=data.model, noise=-1.0)
    from softkoop.linear_model import LinearModel

    with pytest.raises(ValueError, match="model: has 1 inputs"):
        closed_loop_dataset(
            arm, n_runs=1, n_steps=10, model=LinearModel(np.eye(2), np.ones((2, 1)), np.eye(2))
        )
