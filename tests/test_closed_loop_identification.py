"""Closed-loop identification rounds: reachable references, exploration, refits, seeding,
the reference-local refit, bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import softkoop.rod as rod
from helpers.arm_open_loop import piecewise_data
from softkoop import EDMD
from softkoop import closed_loop_identification as cli
from softkoop.offset_free import OffsetFreeMPC


def fitter(Y, U):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the clamped base point is a constant channel
        return EDMD(delays=1).fit(Y, U)


def factory(fit, data):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return OffsetFreeMPC(
            fit.model_,
            horizon=5,
            R=1e-2,
            R_delta=0.3,
            u_min=-1.0,
            u_max=1.0,
            estimator=dict(residuals=data, W_d=1e-4),
        )


def rounds(arm, open_loop, **settings):
    """closed_loop_identification on the small arm with short runs (overridable)."""
    kw = dict(seed=4, rounds=1, runs_per_round=1, run_steps=30, ramp_steps=10, settle_steps=60)
    return cli.closed_loop_identification(arm, factory, fitter, open_loop, **{**kw, **settings})


@pytest.fixture(scope="module")
def arm():
    return rod.soft_arm(n_elements=6)


@pytest.fixture(scope="module")
def open_loop(arm):
    return piecewise_data(arm, n_runs=6, n_levels=6, hold=20, amplitude=0.3, seed=0)


@pytest.fixture(scope="module")
def ident(arm, open_loop):
    msgs = []
    out = rounds(arm, open_loop, rounds=2, runs_per_round=2, progress=msgs.append)
    out.messages = msgs
    return out


def test_rounds_record_runs_and_refit_on_the_union(arm, open_loop, ident):
    assert len(ident.messages) == 2 and "round 2/2" in ident.messages[-1]
    assert ident.open_loop == 6 and len(ident.Y) == len(ident.U) == 6 + 4
    assert ident.run_round.tolist() == [1, 1, 2, 2]
    for y, u in zip(ident.Y[6:], ident.U[6:]):
        assert y.shape == (31, arm.n_outputs) and u.shape == (31, arm.n_inputs)
        assert np.abs(u).max() <= 1.0
    # the recorded outputs are the plant's response to the recorded (noisy) inputs
    np.testing.assert_allclose(arm.simulate(ident.U[-1][:-1]).y, ident.Y[-1], rtol=0, atol=1e-12)
    # the returned fit is the refit on everything recorded
    again = fitter(ident.Y, ident.U)
    np.testing.assert_allclose(ident.fit.model_.A, again.model_.A, rtol=0, atol=1e-12)
    first = fitter(*open_loop)
    assert np.abs(ident.fit.model_.A - first.model_.A).max() > 1e-6


def test_references_are_held_shapes(arm, ident):
    for ref, u in zip(ident.references, ident.reference_inputs):
        y = arm.simulate(np.repeat(u[None], 60, axis=0)).y
        np.testing.assert_allclose(y[-1], ref, rtol=0, atol=1e-12)
    assert all(r["unsettled_references"] >= 0 for r in ident.rounds)


def test_moving_references_are_redrawn(arm):
    rngs = [np.random.default_rng([2, i]) for i in range(4)]
    refs, u, unsettled = cli.random_reachable_references(arm, rngs, settle_steps=150)
    for i in range(4):
        y = arm.simulate(np.repeat(u[i][None], 150, axis=0)).y
        np.testing.assert_allclose(y[-1], refs[i], rtol=0, atol=1e-12)
        motion = np.linalg.norm((y[-1] - y[-16]).reshape(-1, 3), axis=1).max()
        assert (motion <= 1e-3) == (i not in unsettled)


def test_planar_references_bend_in_one_plane(arm):
    rngs = [np.random.default_rng([1, i]) for i in range(3)]
    _, u, _ = cli.random_reachable_references(arm, rngs, planar=True, settle_steps=40)
    h = arm.n_inputs // 2
    for row in u:  # [-sin(phi) v, cos(phi) v]: the two families are proportional
        a, b = row[:h], row[h:]
        assert abs(a @ b) == pytest.approx(np.linalg.norm(a) * np.linalg.norm(b), rel=1e-12)


def test_seeded_and_exploring(arm, open_loop, ident):
    again = rounds(arm, open_loop)
    np.testing.assert_array_equal(again.U[6], ident.U[6])  # same seed, same first run
    quiet = rounds(arm, open_loop, noise=0.0)
    gap = np.abs(quiet.U[6][0] - ident.U[6][0])
    assert 0 < gap.max() <= 0.02 + 1e-12  # first sample: same state, noise only


def test_keep_rounds_drops_old_runs(arm, open_loop):
    out = rounds(arm, open_loop, rounds=2, run_steps=20, ramp_steps=5, keep_rounds=1)
    assert len(out.Y) == 6 + 1 and out.run_round.tolist() == [2]


def test_reference_local_fit_picks_the_nearest_runs(ident):
    target = ident.references[2] + 1e-4
    fit, (Y, U) = cli.reference_local_fit(ident, fitter, target, k=1)
    assert len(Y) == 7
    np.testing.assert_array_equal(Y[-1], ident.Y[6 + 2])
    np.testing.assert_allclose(fit.model_.A, fitter(Y, U).model_.A, rtol=0, atol=1e-12)


def test_bad_input(arm, open_loop, ident):
    with pytest.raises(ValueError, match="runs_per_round"):
        cli.closed_loop_identification(arm, factory, fitter, open_loop, runs_per_round=0)
    with pytest.raises(ValueError, match="noise"):
        cli.closed_loop_identification(arm, factory, fitter, open_loop, noise=-0.1)
    with pytest.raises(TypeError, match="open_loop_data"):
        cli.closed_loop_identification(arm, factory, fitter, 3)
    with pytest.raises(ValueError, match="open_loop_data"):
        cli.closed_loop_identification(arm, factory, fitter, ([], []))
    with pytest.raises(ValueError, match="k: at most"):
        cli.reference_local_fit(ident, fitter, ident.references[0], k=99)
    with pytest.raises(ValueError, match="reference"):
        cli.reference_local_fit(ident, fitter, np.zeros(3), k=1)
