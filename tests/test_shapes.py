"""References by shooting (softkoop.shapes), checked against a stand-in plant whose steady
states are known exactly (tests/helpers/standins.py)."""

import numpy as np
import pytest

from softkoop import shapes

from helpers import standins


@pytest.mark.parametrize("letter", shapes.LETTERS)
def test_letter_curve_is_arclength_parametrised_with_vertical_base(letter):
    s = np.linspace(0.0, 1.0, 4001)
    pts = shapes.letter_curve(letter, s, base_fraction=0.2)
    assert np.allclose(pts[0], 0.0)
    assert np.allclose(pts[:, 1], 0.0)  # drawn in the x–z plane
    seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assert np.allclose(seg, s[1] - s[0], rtol=1e-3)  # unit speed: inextensible
    base = s <= 0.2
    assert np.allclose(pts[base, 0], 0.0) and np.allclose(pts[base, 2], s[base])


def test_letter_shapes_have_their_features():
    s = np.linspace(0.0, 1.0, 2001)
    u = shapes.letter_curve("U", s)
    th = shapes.letter_tangent_angle("U", s)
    assert th[-1] == pytest.approx(np.pi)  # the arch ends pointing down
    r = 0.8 / np.pi  # semicircle of length 0.8 on a 0.2 m base
    assert u[-1, 0] == pytest.approx(2 * r, rel=1e-4) and u[-1, 2] == pytest.approx(0.2, rel=1e-3)
    c = shapes.letter_curve("C", s)
    assert c[:, 0].min() < -0.05 and c[-1, 0] > c[:, 0].min() + 0.1  # bulges left, opens right
    sx = shapes.letter_curve("S", s)[:, 0]
    assert sx.max() > 0.05 and sx.min() < -0.05  # bulges to both sides
    assert np.argmax(sx) < np.argmin(sx)


def test_letter_rejects_bad_input():
    with pytest.raises(ValueError, match="letter"):
        shapes.letter_curve("Q")
    with pytest.raises(ValueError, match="s: arclengths"):
        shapes.letter_curve("C", [0.0, 2.0])
    with pytest.raises(ValueError, match="base_fraction"):
        shapes.letter_tangent_angle("C", [0.1], base_fraction=1.5)


def test_shoot_recovers_a_reachable_reference(rng):
    arm = standins.ToyArm()
    u_true = rng.uniform(-0.6, 0.6, 10)
    target = arm.steady(u_true)[0]
    res = shapes.shoot(arm.steady, target, n_inputs=10, tolerance_m=1e-4, max_iterations=60)
    assert res.reachable
    assert res.residual_rmse_m < 1e-6
    # the reference is the plant's steady state under the returned inputs, exactly
    np.testing.assert_allclose(res.reference, arm.steady(res.u)[0], atol=0, rtol=0)
    assert np.all(np.abs(res.u) <= 1.0)


def test_shoot_reports_unreachable_target_with_its_residual():
    arm = standins.ToyArm()
    far = np.zeros((6, 3))
    far[-1] = [0.0, 0.0, 3.0]  # 2 m beyond the tip of a 1 m inextensible arm
    w = np.zeros(6)
    w[-1] = 1.0
    res = shapes.shoot(arm.steady, far, n_inputs=10, weights=w, tolerance_m=0.01)
    assert not res.reachable
    # the best achievable is the straight arm: tip at z = 1, 2 m away
    assert res.residual_rmse_m == pytest.approx(2.0, abs=1e-6)
    with pytest.raises(shapes.UnreachableReferenceError, match="not reachable") as info:
        shapes.shoot(arm.steady, far, n_inputs=10, weights=w, strict=True)
    assert info.value.result.max_residual_m == pytest.approx(2.0, abs=1e-6)


@pytest.mark.parametrize("letter", shapes.LETTERS)
def test_shoot_letter_beats_the_straight_arm(letter):
    arm = standins.ToyArm(curvature_scale=15.0)  # S needs ~12 1/m of curvature
    res = shapes.shoot_letter(arm.steady, letter, arm.arclengths, n_inputs=10, tolerance_m=0.05)
    target = shapes.letter_curve(letter, arm.arclengths)
    straight = np.sqrt(np.mean(np.sum((arm.steady(np.zeros(10))[0] - target)[1:] ** 2, axis=1)))
    assert res.residual_rmse_m < 0.25 * straight
    assert res.info["letter"] == letter
    assert res.weights[0] == 0.0  # the clamped base is not fitted


def test_shoot_point_tip_target():
    arm = standins.ToyArm()
    res = shapes.shoot_point(arm.steady, [0.3, 0.2, 0.7], n_points=6, n_inputs=10, tolerance_m=1e-3)
    assert res.reachable
    assert np.linalg.norm(res.reference[-1] - [0.3, 0.2, 0.7]) < 1e-3


def test_shoot_validates_arguments():
    arm = standins.ToyArm()
    with pytest.raises(ValueError, match="target"):
        shapes.shoot(arm.steady, np.zeros((6, 2)), n_inputs=10)
    with pytest.raises(ValueError, match="weights"):
        shapes.shoot(arm.steady, np.zeros((6, 3)), n_inputs=10, weights=np.zeros(6))
    with pytest.raises(ValueError, match="steady: expected output shape"):
        shapes.shoot(lambda U: np.zeros((len(U), 5, 3)), np.zeros((6, 3)), n_inputs=10)
    with pytest.raises(ValueError, match="non-finite"):
        shapes.shoot(lambda U: np.full((len(U), 6, 3), np.nan), np.zeros((6, 3)), n_inputs=10)


def test_franke_known_values():
    # Franke (1979): F(0,0) and the global maximum ≈ 1.2216 near (0.2, 0.2)
    f00 = (
        0.75 * np.exp(-2.0)
        + 0.75 * np.exp(-1 / 49 - 0.1)
        + 0.5 * np.exp(-(49 + 9) / 4)
        - 0.2 * np.exp(-16 - 49)
    )
    assert shapes.franke(0.0, 0.0) == pytest.approx(f00, rel=1e-14)
    x, y = np.meshgrid(np.linspace(0, 1, 401), np.linspace(0, 1, 401))
    f = shapes.franke(x, y)
    assert f.max() == pytest.approx(1.2216, abs=2e-3)
    i = np.unravel_index(np.argmax(f), f.shape)
    assert abs(x[i] - 0.21) < 0.03 and abs(y[i] - 0.21) < 0.03


@pytest.mark.parametrize("shape", shapes.GRID_SHAPES)
def test_grid_targets_vanish_on_the_clamped_edge(shape):
    x, z = np.meshgrid(np.linspace(0, 1, 9), np.linspace(0, 1, 9))
    pts = np.stack([x.ravel(), np.zeros(x.size), z.ravel()], axis=1)
    tgt = shapes.grid_target(shape, pts, amplitude=0.1)
    np.testing.assert_allclose(tgt[:, [0, 2]], pts[:, [0, 2]])
    assert np.allclose(tgt[pts[:, 2] == 0, 1], 0.0)
    assert np.abs(tgt[:, 1]).max() == pytest.approx(0.1)
    with pytest.raises(ValueError, match="shape"):
        shapes.grid_target("saddle", pts)


def test_shoot_skips_the_search_when_the_start_is_good_enough(rng):
    arm = standins.ToyArm()
    u_true = rng.uniform(-0.5, 0.5, 10)
    target = arm.steady(u_true)[0]
    u0 = u_true + 1e-4
    res = shapes.shoot(arm.steady, target, n_inputs=10, u0=u0, good_enough_m=1e-3)
    assert res.n_evaluations == 1 and res.info["message"] == "good enough at u0"
    np.testing.assert_array_equal(res.u, u0)
    res = shapes.shoot(
        arm.steady, target, n_inputs=10, u0=u0, good_enough_m=1e-9, max_iterations=20
    )
    assert res.n_evaluations > 1 and res.residual_rmse_m < 1e-6


# --------------------------------------------------------------------------------------------
# Closed-form planar statics of the arm, against the C++ physics plant
# --------------------------------------------------------------------------------------------


def _arm(**over):
    rod = pytest.importorskip("softkoop.rod")
    return rod.soft_arm(n_tracking=21, **over)


@pytest.mark.parametrize("muscle", ["binormal", "normal"])
def test_planar_statics_matches_the_physics_steady_state(muscle):
    arm = _arm(torque_scale=80.0)
    statics = shapes.ArmPlanarStatics(arm.config)
    values = np.array([0.3, -0.5, 0.2, 0.6, -0.4])
    u = np.r_[np.zeros(5), values] if muscle == "binormal" else np.r_[values, np.zeros(5)]
    held = shapes.rod_steady_state(arm, damping_constant=2.5, settle_s=3.0, threads=2)(u[None])[0]
    nodes = statics.nodes(values)
    assert held.shape == (21, 3)
    if muscle == "binormal":  # bends in the x–z plane, positive towards +x
        lateral, off_plane = held[:, 0], held[:, 1]
    else:  # the normal (d1 = e_x) muscle bends in the y–z plane, positive towards −y
        lateral, off_plane = -held[:, 1], held[:, 0]
    assert np.abs(off_plane).max() < 1e-12
    assert np.abs(nodes[:, 1] - held[:, 2]).max() < 1e-7
    assert np.abs(nodes[:, 0] - lateral).max() < 1e-7
    assert np.abs(nodes[:, 0]).max() > 0.1  # a real bend, not the straight rod


def test_planar_fit_recovers_known_values_and_prefers_small_inputs():
    arm = _arm()
    statics = shapes.ArmPlanarStatics(arm.config)
    truth = np.array([0.2, -0.4, 0.5, 0.1, -0.3])
    fit = statics.fit(statics.nodes(truth), n_starts=5)
    assert fit.residual_rmse_m < 1e-9
    np.testing.assert_allclose(fit.values, truth, atol=1e-6)
    # one point has many exact solutions: prefer_small keeps the one with the least max |value|
    w = np.zeros(21)
    w[-1] = 1.0
    target = np.zeros((21, 2))
    target[-1] = statics.nodes(truth)[-1]
    small = statics.fit(target, weights=w, n_starts=20, prefer_small=True)
    assert small.residual_rmse_m < 1e-6
    assert np.abs(small.values).max() <= np.abs(truth).max() + 1e-9
    # bounded: a target needing more than the bound is reported with its residual
    far = statics.fit(statics.nodes(truth), bound=0.05, n_starts=3)
    assert np.abs(far.values).max() <= 0.05 and far.residual_rmse_m > 1e-3


def test_exact_solutions_are_distinct_exact_and_sorted():
    statics = shapes.ArmPlanarStatics(_arm().config)
    w = np.zeros(21)
    w[-1] = 1.0
    target = np.zeros((21, 2))
    target[-1] = [0.2236, 0.3]
    sols = statics.exact_solutions(target, weights=w, n_starts=16, exact_m=1e-7)
    assert len(sols) >= 2
    for y in sols:
        np.testing.assert_allclose(statics.nodes(y)[-1], target[-1], atol=2e-7)
        assert np.abs(y).max() <= 1.0
    mx = np.abs(sols).max(axis=1)
    assert np.all(np.diff(mx) >= 0)
    assert min(np.abs(a - b).max() for i, a in enumerate(sols) for b in sols[i + 1 :]) >= 1e-3
    assert statics.exact_solutions(target * 10, weights=w, n_starts=3).shape == (
        0,
        5,
    )  # out of reach


def test_planar_statics_rejects_bad_input():
    statics = shapes.ArmPlanarStatics(_arm().config)
    with pytest.raises(ValueError, match="values"):
        statics.nodes(np.zeros(4))
    with pytest.raises(ValueError, match="target"):
        statics.fit(np.zeros((5, 2)))
    with pytest.raises(ValueError, match="weights"):
        statics.fit(np.zeros((21, 2)), weights=np.zeros(21))
