"""The path approach: the schedule it tracks instead of the given reference, and bad input."""

from __future__ import annotations

import numpy as np
import pytest

import softkoop.rod as rod
from softkoop.kinematics import KinematicChains
from softkoop.path_approach import PathApproach


class _Recorder:
    """A stand-in controller that records the references it is given."""

    def __init__(self):
        self.refs, self.timings, self.qp_failures, self.last_target = [], {"total": []}, 0, None

    def control(self, y, r):
        self.refs.append(np.array(r))
        return np.zeros(3)

    def reset(self):
        self.refs = []


@pytest.fixture(scope="module")
def shapes():
    arm = rod.soft_arm(n_elements=6)
    u = np.r_[np.zeros(5), np.full(5, 0.3)]
    Y = np.asarray(arm.simulate(np.repeat(u[None], 200, axis=0)).y)
    chains = KinematicChains.from_rod_model(arm)
    return chains, Y[0], Y[100], Y[-1]


def test_holds_the_via_shape_then_moves_to_the_reference_along_q(shapes):
    chains, rest, via, ref = shapes
    rec = _Recorder()
    ctrl = PathApproach(rec, chains, rest, ref, via=via, approach_steps=10, ramp_steps=4)
    for k in range(20):  # the caller's ramp to the same reference is replaced by the schedule
        ctrl.control(rest, rest + min(1.0, (k + 1) / 5) * (ref - rest))
    r = np.array(rec.refs)
    np.testing.assert_allclose(r[0], rest + 0.25 * (via - rest))
    np.testing.assert_allclose(r[3:10], np.repeat(via[None], 7, axis=0), atol=1e-12)
    q_via, q_ref = chains.encode(via), chains.encode(ref)
    np.testing.assert_allclose(chains.encode(r[11]), q_via + 0.5 * (q_ref - q_via), atol=1e-9)
    np.testing.assert_allclose(r[13:], np.repeat(ref[None], 7, axis=0))
    ctrl.reset()
    assert rec.refs == [] and ctrl.reference_at(0).shape == ref.shape


def test_without_via_it_is_the_ramp_from_rest(shapes):
    chains, rest, _, ref = shapes
    ctrl = PathApproach(_Recorder(), chains, rest, ref, ramp_steps=5)
    np.testing.assert_allclose(ctrl.reference_at(1), rest + 0.4 * (ref - rest))
    np.testing.assert_allclose(ctrl.reference_at(7), ref)
    with pytest.raises(ValueError, match="via"):
        PathApproach(_Recorder(), chains, rest, ref, via=ref[:-1])
    with pytest.raises(ValueError, match="ramp_steps"):
        PathApproach(_Recorder(), chains, rest, ref, ramp_steps=0)


def test_bad_schedule_and_a_foreign_reference_raise(shapes):
    chains, rest, via, ref = shapes
    with pytest.raises(ValueError, match="approach_steps"):
        PathApproach(_Recorder(), chains, rest, ref, via=via, approach_steps=3, ramp_steps=4)
    ctrl = PathApproach(_Recorder(), chains, rest, ref, via=via, approach_steps=4, ramp_steps=4)
    ctrl.control(rest, ref)
    ctrl.control(rest)
    with pytest.raises(ValueError, match="reference"):
        ctrl.control(rest, rest + 1.0)
    with pytest.raises(ValueError, match="reference"):
        ctrl.control(rest, via)  # a shape off the ramp from rest to the reference
    with pytest.raises(ValueError, match="reference"):
        ctrl.control(rest, rest + 2.0 * (ref - rest))  # beyond the reference


def test_the_kinematic_ramp_from_rest_is_linear_in_q(shapes):
    chains, rest, via, ref = shapes
    q_rest, q_via, q_ref = chains.encode(rest), chains.encode(via), chains.encode(ref)
    ctrl = PathApproach(
        _Recorder(), chains, rest, ref, via=via, approach_steps=10, ramp_steps=4, ramp="kinematic"
    )
    np.testing.assert_allclose(
        chains.encode(ctrl.reference_at(1)), q_rest + 0.5 * (q_via - q_rest), atol=1e-9
    )
    np.testing.assert_allclose(ctrl.reference_at(5), via)
    mid = chains.encode(ctrl.reference_at(11))  # the move to the reference: along q as before
    np.testing.assert_allclose(mid, q_via + 0.5 * (q_ref - q_via), atol=1e-9)
    plain = PathApproach(_Recorder(), chains, rest, ref, ramp_steps=4, ramp="kinematic")
    np.testing.assert_allclose(
        chains.encode(plain.reference_at(0)), q_rest + 0.25 * (q_ref - q_rest), atol=1e-9
    )
    # the segments keep their lengths along the kinematic ramp, not along the positions' one
    seg = lambda y: np.linalg.norm(np.diff(y.reshape(-1, 3), axis=0), axis=1)  # noqa: E731
    lin = PathApproach(_Recorder(), chains, rest, ref, ramp_steps=4)
    assert (
        np.abs(seg(plain.reference_at(1)) - seg(rest)).max()
        < np.abs(seg(lin.reference_at(1)) - seg(rest)).max()
    )
    with pytest.raises(ValueError, match="ramp"):
        PathApproach(_Recorder(), chains, rest, ref, ramp="spline")
