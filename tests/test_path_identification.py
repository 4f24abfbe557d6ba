"""Closed-loop identification along a path of references: the windows it keeps, the path's
end points, a small arm walked to a shape beyond its open-loop data, bad input."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import softkoop.rod as rod
from helpers.arm_open_loop import final_error, piecewise_data
from softkoop import SimulationDiverged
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

    def factory(Yd, Ud, r):
        raise AssertionError("bad input must raise before any controller is built")

    with pytest.raises(ValueError, match="start"):
        path_identification(arm, chains, ref, factory, (Y, U), start=1.5)
    with pytest.raises(TypeError, match="open_loop_data"):
        path_identification(arm, chains, ref, factory, 3)
    with pytest.raises(ValueError, match="reference"):
        path_identification(arm, chains, ref[:-1], factory, (Y, U))
    with pytest.raises(TypeError, match="controller_factory"):
        path_identification(arm, chains, ref, None, (Y, U))
    with pytest.raises(ValueError, match="min_step"):
        path_identification(arm, chains, ref, factory, (Y, U), step=0.01, min_step=0.02)
    with pytest.raises(ValueError, match="radius_m"):
        path_identification(arm, chains, ref, factory, (Y, U), radius_m=0.0)
    with pytest.raises(ValueError, match="min_window"):
        path_identification(arm, chains, ref, factory, (Y, U), min_window=0)
    with pytest.raises(ValueError, match="approach_steps"):
        path_identification(arm, chains, ref, factory, (Y, U), approach_steps=10, ramp_steps=30)
    with pytest.raises(ValueError, match="approach_ramp: expected 'positions' or 'kinematic'"):
        path_identification(arm, chains, ref, factory, (Y, U), approach_ramp="linear")
    with pytest.raises(ValueError, match="radius_m"):
        local_windows(Y[0], U[0][:-1], ref, radius_m=-1.0, min_window=3)


class _ReachPlant:
    """A stand-in plant whose outputs follow its input (a position command) at once, but no
    farther than ``reach`` [m] (max point distance) from rest; optionally raising ``error`` at
    the first step."""

    def __init__(self, rest, reach, error=None):
        self.rest, self.reach, self.error = rest, reach, error

    def simulator(self):
        return self

    def reset(self):
        self.y = self.rest.copy()

    def step_sample(self, u):
        if self.error is not None:
            raise self.error
        d = np.linalg.norm((u - self.rest).reshape(-1, 3), axis=1).max()
        self.y = self.rest + min(1.0, self.reach / d if d else 1.0) * (u - self.rest)
        return self.y


class _Command:
    """A controller that commands its reference (``good``) or the rest shape."""

    def __init__(self, rest, good):
        self.rest, self.good = rest, good

    def control(self, y, r):
        return r if self.good else self.rest


@pytest.fixture(scope="module")
def bent_arm(arm_data):
    """The arm, its data, chains, rest shape and a planar bend target (p,) [m]."""
    arm, Y, U = arm_data
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chains = KinematicChains.from_rod_model(arm, Y)
    rest = np.array(arm.simulator().y, dtype=float)
    target = arm.simulate(np.repeat(np.r_[np.zeros(5), np.full(5, 0.5)][None], 300, axis=0)).y[-1]
    return arm, Y, U, chains, rest, target


def test_rejection_retry_halving_and_the_min_step_stop(bent_arm):
    arm, Y, U, chains, rest, target = bent_arm

    def reach(alpha):
        r = kinematic_path_reference(chains, rest, target, alpha)
        return np.linalg.norm((r - rest).reshape(-1, 3), axis=1).max()

    assert reach(0.5) < reach(0.625) < reach(0.75)
    plant = _ReachPlant(rest, 0.5 * (reach(0.625) + reach(0.75)))  # 0.625 held, 0.75 not

    def factory(Yd, Ud, r):
        # the model of the open-loop data holds its references; any refit loses them
        return _Command(rest, good=Yd[0] is Y[0])

    settings = dict(
        start=0.25, step=0.25, min_step=0.1, runs_per_step=1, run_steps=40, ramp_steps=10,
        approach_steps=30, noise=0.0, radius_m=0.05, min_window=3, accept_m=1e-3,
        input_bound=10.0,
    )  # fmt: skip
    res = path_identification(plant, chains, target, factory, (Y, U), **settings)
    got = [(s["alpha"], s["accepted"], s["retry"]) for s in res.steps]
    # each refit loses the held shape and is retried on the accepted model; 0.75 is out of the
    # plant's reach, so the step halves to 0.125 (0.625), regrows to 0.25 (0.875), halves to
    # 0.125 (0.75) and then to 0.0625 < min_step: stop
    assert got == [
        (0.25, True, False),
        (0.5, False, False),
        (0.5, True, True),
        (0.75, False, False),
        (0.75, False, True),
        (0.625, False, False),
        (0.625, True, True),
        (0.875, False, False),
        (0.875, False, True),
        (0.75, False, False),
        (0.75, False, True),
    ], got
    assert res.reached_alpha == 0.625 and res.Y[0] is Y[0]
    assert all(s["approach_error_m"] >= 1e-3 for s in res.steps[1:] if not s["retry"])

    # a diverging plant counts as diverged; any other error propagates
    res = path_identification(
        _ReachPlant(rest, 1.0, SimulationDiverged("over-stretched")),
        chains, target, factory, (Y, U), **settings,
    )  # fmt: skip
    assert res.steps[0]["diverged"] == 1 and not res.steps[0]["accepted"] and res.Y == []
    with pytest.raises(KeyError):
        path_identification(
            _ReachPlant(rest, 1.0, KeyError("bug")), chains, target, factory, (Y, U), **settings
        )


class _Modelled(_Command):
    """A :class:`_Command` that exposes the model it was built on."""

    def __init__(self, rest, good, model):
        super().__init__(rest, good)
        self.model = model


def test_a_retry_without_prior_weight_calls_the_factory_as_documented(bent_arm):
    """Controllers that expose a model, a factory of the (Y, U, reference) signature: the
    retry refits the accepted step's data (no model= without prior_weight)."""
    arm, Y, U, chains, rest, target = bent_arm
    plant = _ReachPlant(rest, 10.0)
    calls = []

    def factory(Yd, Ud, r):
        calls.append(Yd[0] is Y[0])
        return _Modelled(rest, Yd[0] is Y[0], model="fit")  # refits lose the held shape

    settings = dict(
        start=0.25, step=0.25, min_step=0.2, runs_per_step=1, run_steps=40, ramp_steps=10,
        approach_steps=30, noise=0.0, radius_m=0.05, min_window=3, accept_m=1e-3,
        input_bound=10.0, max_steps=3,
    )  # fmt: skip
    res = path_identification(plant, chains, target, factory, (Y, U), **settings)
    got = [(s["alpha"], s["accepted"], s["retry"]) for s in res.steps]
    assert got == [(0.25, True, False), (0.5, False, False), (0.5, True, True)], got
    assert calls == [True, False, True]  # the retry refitted the open-loop data


def test_prior_weight_centres_each_refit_on_the_last_accepted_model(bent_arm, monkeypatch):
    import softkoop.path_identification as pid

    arm, Y, U, chains, rest, target = bent_arm
    plant = _ReachPlant(rest, 10.0)  # every reference held
    refits = []

    def refit(prior, Yd, Ud, *, weight):
        refits.append((prior, weight, len(Yd)))
        return f"refit {len(refits)} of {prior}"

    monkeypatch.setattr(pid, "prior_centred_refit", refit)
    built = []

    def factory(Yd, Ud, r, model=None):
        built.append(model)
        return _Modelled(rest, True, "own fit" if model is None else model)

    settings = dict(
        start=0.25, step=0.25, runs_per_step=1, run_steps=40, ramp_steps=10, approach_steps=30,
        noise=0.0, radius_m=0.05, min_window=3, accept_m=1e-3, input_bound=10.0,
    )  # fmt: skip
    res = path_identification(plant, chains, target, factory, (Y, U), prior_weight=0.1, **settings)
    assert [s["accepted"] for s in res.steps] == [True] * 4
    # the open-loop model and the first local model are the factory's own fits; each later one
    # the refit of the newest windows centred on the local model of the step before
    assert built == [None, None, "refit 1 of own fit", "refit 2 of refit 1 of own fit"]
    assert [(p, w) for p, w, _ in refits] == [("own fit", 0.1), ("refit 1 of own fit", 0.1)]
    assert res.model == built[-1] and res.info["prior_weight"] == 0.1
    with pytest.raises(TypeError, match="model"):  # the prior needs the controllers' model
        path_identification(
            plant, chains, target, lambda *a, **k: _Command(rest, True), (Y, U),
            prior_weight=0.1, **settings,
        )  # fmt: skip
    with pytest.raises(ValueError, match="prior_weight"):
        path_identification(plant, chains, target, factory, (Y, U), prior_weight=-1.0)
