"""The implicit midpoint stepper on joined rods (``stepper="implicit"`` with several rods and
FreeJoint/HingeJoint/FixedJoint): two rods joined by a FixedJoint against the explicit engine,
and the 4x4 grid preset far above the explicit stability limit against a converged explicit
run."""

from __future__ import annotations

import math

import numpy as np
import pytest

import softkoop.rod as rod
from softkoop._core import rod as core

N_ELEM = 8
LENGTH, RADIUS, E = 0.5, 0.05, 1e7


def _jointed_l():
    """An L of two arm rods: rod 0 clamped at the origin along +z, rod 1 from its tip along +x,
    joined there by a FixedJoint (the grid preset's stiffnesses), under gravity, undamped."""
    s = core.RodSystem()
    for start, direction, normal in (
        ([0, 0, 0.0], [0, 0, 1.0], [1.0, 0, 0]),
        ([0, 0, LENGTH], [1.0, 0, 0], [0, 1.0, 0]),
    ):
        s.add_straight_rod(
            N_ELEM,
            np.array(start),
            np.array(direction),
            np.array(normal),
            LENGTH,
            RADIUS,
            1000.0,
            youngs_modulus=E,
            shear_modulus=E / 3,
        )
    s.add_one_end_fixed(0)
    area, l_hat = math.pi * RADIUS**2, LENGTH / N_ELEM
    rest = s.relative_rotation(0, -1, 1, 0)
    s.add_fixed_joint(
        0,
        -1,
        1,
        0,
        0.25 * E * area / l_hat,
        0.0,
        0.25 * E * area**2 / (4 * math.pi) / l_hat,
        0.0,
        rest,
    )
    for r in (0, 1):
        s.add_gravity(r, np.array([0, 0, -9.81]))
    s.finalize()
    return s


_NODES = np.array([[r, i] for r in (0, 1) for i in range(N_ELEM + 1)])


def _run_l(dt, stepper, samples=10, span=0.01):
    out = core.simulate(
        _jointed_l(), np.zeros((samples, 0)), round(span / dt), dt, _NODES, stepper=stepper
    )
    return out


def test_two_rods_with_a_fixed_joint_match_the_explicit_engine_to_second_order():
    ref = _run_l(1e-6, "PositionVerlet")["tracking"]
    h = 1e-3
    coarse, fine = _run_l(h, "implicit"), _run_l(h / 2, "implicit")
    assert coarse["implicit_stats"]["rejected"] == 0
    err_coarse = np.linalg.norm(coarse["tracking"] - ref, axis=-1).max()
    err_fine = np.linalg.norm(fine["tracking"] - ref, axis=-1).max()
    # the method's own error at h, estimated from the halving (Richardson, second order)
    own = 4.0 / 3.0 * np.linalg.norm(coarse["tracking"] - fine["tracking"], axis=-1).max()
    assert 0.0 < err_coarse < 1.5 * own
    assert err_fine < err_coarse / 3.0
    # the joint holds: the two ends stay together, within a few times the spring's stretch
    # under the weight of rod 1
    area, l_hat = math.pi * RADIUS**2, LENGTH / N_ELEM
    stretch = 1000.0 * area * LENGTH * 9.81 / (0.25 * E * area / l_hat)
    tips = coarse["tracking"][:, [N_ELEM, N_ELEM + 1]]
    assert np.linalg.norm(tips[:, 0] - tips[:, 1], axis=-1).max() < 3 * stretch


@pytest.mark.parametrize("joint", ["fixed", "hinge"])
def test_grid_4x4_far_above_the_explicit_limit_tracks_a_converged_run(joint):
    rng = np.random.default_rng(1)
    base = rod.grid(4, joint=joint)
    U = np.repeat(rng.uniform(-1, 1, (2, base.n_inputs)), 5, axis=0)  # 0.1 s
    ref = rod.grid(4, joint=joint, dt=2e-6).simulate(U).tracking
    default = base.simulate(U).tracking  # explicit at its default dt near the limit
    dt = 5e-3
    imp = rod.grid(4, joint=joint, stepper="implicit", dt=dt)
    assert dt > 40 * imp.stable_dt()
    res = imp.simulate(U)
    assert np.isfinite(res.tracking).all()
    assert res.implicit_stats["rejected"] == 0
    err_imp = np.linalg.norm(res.tracking - ref, axis=-1).max()
    err_default = np.linalg.norm(default - ref, axis=-1).max()
    swing = np.linalg.norm(ref - ref[0], axis=-1).max()
    print(
        f"{joint}: implicit dt={dt} err {err_imp:.3e} m, explicit dt={base.dt} err "
        f"{err_default:.3e} m, swing {swing:.3e} m"
    )
    assert swing > 1e-3
    assert err_imp < err_default


def test_batch_of_a_grid_equals_single_runs():
    g = rod.grid(2, stepper="implicit", dt=5e-3)
    U = np.random.default_rng(2).uniform(-1, 1, (2, 4, g.n_inputs))
    batch = rod.simulate_batch(g, U, progress=False)
    for b in range(2):
        np.testing.assert_array_equal(batch.tracking[b], g.simulate(U[b]).tracking)
