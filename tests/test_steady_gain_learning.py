"""The learnt target input: the Newton integrator reaches a reference a static plant holds
through a wrong gain, inside the bounds; the secant update; bad input."""

from __future__ import annotations

import numpy as np
import pytest

from softkoop.steady_gain_learning import SteadyGainLearner


def _static_plant(n_q=6, m=3, seed=0):
    rng = np.random.default_rng(seed)
    G = rng.normal(size=(n_q, m))
    return G, rng.normal(size=n_q), rng


def _run(learner, G, q0, q_ref, n_steps):
    """Static plant q = q0 + G u; the loop applies the target input itself."""
    u = learner.u_target
    for _ in range(n_steps):
        u = learner.step(q0 + G @ u, q_ref, u)
    return u


def test_newton_integrator_reaches_a_held_reference_through_a_wrong_gain():
    G, q0, rng = _static_plant()
    wrong = G * (1.0 + 0.4 * rng.uniform(-1, 1, G.shape))  # 40 % element-wise gain error
    u_ref = np.array([0.3, -0.5, 0.2])
    q_ref = q0 + G @ u_ref
    learner = SteadyGainLearner(
        wrong, np.full(6, 2.0), np.full(3, 0.5), rate=0.2, regularisation=0.0
    )
    learner.start(np.zeros(3))
    u = _run(learner, G, q0, q_ref, 400)
    np.testing.assert_allclose(u, u_ref, atol=1e-8)
    # an unreachable reference keeps the target input inside the bounds
    u_far = _run(learner, G, q0, q0 + G @ np.array([3.0, 0.0, 0.0]), 400)
    assert np.all(np.abs(u_far) <= 1.0 + 1e-12) and np.isclose(u_far[0], 1.0)


def test_secant_update_matches_the_settled_step_and_rejects_an_offset_change():
    G, q0, _ = _static_plant(seed=1)
    learner = SteadyGainLearner(0.8 * G, np.ones(6), np.ones(3), settle_samples=2)
    learner.start(np.zeros(3))
    ua, ub = np.array([0.1, 0.0, 0.0]), np.array([0.1, 0.2, -0.1])
    for u in (ua, ua, ua, ua, ub, ub, ub, ub):  # two settled windows at ua, then at ub
        learner.step(q0 + G @ u, q0, u)
    assert learner.secant_updates == 1 and learner.secant_rejections == 0
    # Broyden: the new gain maps the settled step onto the settled response exactly
    np.testing.assert_allclose(learner.gain @ (ub - ua), G @ (ub - ua), atol=1e-12)
    before = learner.gain.copy()
    uc = ub + np.array([0.0, 0.0, 0.01])
    for u in (uc, uc, uc, uc):  # a small step with a large offset jump: not a gain
        learner.step(q0 + 1.0 + G @ u, q0, u)
    assert learner.secant_rejections == 1 and learner.secant_updates == 1
    np.testing.assert_array_equal(learner.gain, before)
    learner.reset()
    np.testing.assert_allclose(learner.gain, 0.8 * G)
    assert learner.u_target is None and learner.secant_updates == 0


def test_bad_input():
    G, _, _ = _static_plant()
    h_q, h_u = np.ones(6), np.ones(3)
    with pytest.raises(ValueError, match="gain"):
        SteadyGainLearner(G[0], h_q, h_u)
    with pytest.raises(ValueError, match="q_half_range"):
        SteadyGainLearner(G, np.ones(5), h_u)
    with pytest.raises(ValueError, match="half_range"):
        SteadyGainLearner(G, -h_q, h_u)
    with pytest.raises(ValueError, match="rate"):
        SteadyGainLearner(G, h_q, h_u, rate=1.5)
    with pytest.raises(ValueError, match="u_min"):
        SteadyGainLearner(G, h_q, h_u, u_min=1.0, u_max=-1.0)
    learner = SteadyGainLearner(G, h_q, h_u)
    with pytest.raises(RuntimeError, match="start"):
        learner.step(np.zeros(6), np.zeros(6), np.zeros(3))
    learner.start(np.zeros(3))
    with pytest.raises(ValueError, match="q_ref"):
        learner.step(np.zeros(6), np.zeros(5), np.zeros(3))


def test_a_failed_newton_qp_keeps_the_target_and_is_counted():
    from softkoop.control import DenseQP

    G, q0, _ = _static_plant()
    learner = SteadyGainLearner(G, np.ones(6), np.ones(3), u_min=-0.01, u_max=0.01)
    learner.start(np.zeros(3))
    # a QP allowed one working-set change cannot activate the three bounds the step needs
    H = learner._qp  # the learner's own QP, for its Hessian's size only
    learner._qp = DenseQP(np.eye(H.n), np.eye(H.n), max_iter=1)
    u = learner.step(q0, q0 + 10.0 * G @ np.ones(3), np.zeros(3))
    np.testing.assert_array_equal(u, np.zeros(3))
    assert learner.qp_failures == 1
    learner.reset()
    assert learner.qp_failures == 0


def test_bad_bounds_name_the_argument():
    G, _, _ = _static_plant()
    h_q, h_u = np.ones(6), np.ones(3)
    with pytest.raises(ValueError, match="u_min"):
        SteadyGainLearner(G, h_q, h_u, u_min=np.full(2, -1.0))
    with pytest.raises(ValueError, match="u_max"):
        SteadyGainLearner(G, h_q, h_u, u_max=[1.0, np.nan, 1.0])
    with pytest.raises(ValueError, match="u_max"):
        SteadyGainLearner(G, h_q, h_u, u_max=np.ones((3, 1)))
