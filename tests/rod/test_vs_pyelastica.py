"""softkoop's rod engine against PyElastica 1.0.0 on identical setups (≥ 1000 steps).

Acceptance: max node-position difference ≤ 1e-9 m and max director difference ≤ 1e-9.
One PyElastica run per case (module-scoped fixtures) to keep numba's JIT cost bounded.
"""

from __future__ import annotations

import numpy as np
import pytest

ea = pytest.importorskip("elastica")

from elastica._rotations import get_relative_rotation_two_systems  # noqa: E402

import softkoop.rod as rod  # noqa: E402
from softkoop._core import rod as core  # noqa: E402
from helpers.elastica_reference import (  # noqa: E402
    Sim,
    SplineMuscleTorquesReference,
    directors,
    positions,
    run,
    straight_rod,
)

TOL_X = 1e-9
TOL_Q = 1e-9

E_ARM, RHO, R_ARM = 1e7, 1000.0, 0.05
G_ARM = E_ARM / 3.0
Z, X_, Y_ = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])


def assert_rods_match(sk_system, ref_rods):
    for i, ref in enumerate(ref_rods):
        dx = np.abs(sk_system.position(i) - positions(ref)).max()
        dq = np.abs(sk_system.director(i) - directors(ref)).max()
        assert dx <= TOL_X, f"rod {i}: max node difference {dx:.3g} m"
        assert dq <= TOL_Q, f"rod {i}: max director difference {dq:.3g}"


def moved(ref, start):
    """The case must actually deform (guards against comparing two static rods)."""
    return np.abs(positions(ref) - start).max()


# ------------------------------------------------------------------------------- the arm
ARM_STEPS_PER_SAMPLE = 100
ARM_SAMPLES = 12  # 1200 steps


@pytest.fixture(scope="module", params=["plain", "gravity"])
def arm_case(request):
    """Thesis arm (n_e = 20) with spline muscles in both directions and the damping_constant
    damper; random inputs changing every 100 steps; optionally gravity."""
    gravity = request.param == "gravity"
    model = rod.soft_arm(gravity=gravity, torque_scale=20.0, muscle_profile="current")
    U = np.random.default_rng(3).uniform(-1, 1, (ARM_SAMPLES, model.n_inputs))
    res = model.simulate(U, record=("positions", "directors"))

    cfg = model.config
    sim = Sim()
    r = straight_rod(20, np.zeros(3), Z, X_, 1.0, R_ARM, RHO, E_ARM, G_ARM)
    sim.append(r)
    sim.constrain(r).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    if gravity:
        sim.add_forcing_to(r).using(ea.GravityForces, acc_gravity=np.array([0.0, 0.0, -9.81]))
    ctrl_n, ctrl_b = np.zeros(5), np.zeros(5)
    sim.add_forcing_to(r).using(SplineMuscleTorquesReference, 1.0, 5, 20.0, 0, ctrl_n)
    sim.add_forcing_to(r).using(SplineMuscleTorquesReference, 1.0, 5, 20.0, 1, ctrl_b)
    sim.dampen(r).using(
        ea.AnalyticalLinearDamper, damping_constant=cfg["damping_constant"], time_step=1e-4
    )
    sim.finalize()
    start = positions(r)

    def hook(s):
        ctrl_n[:] = U[s, :5]
        ctrl_b[:] = U[s, 5:]

    run(sim, 1e-4, ARM_SAMPLES * ARM_STEPS_PER_SAMPLE, every=ARM_STEPS_PER_SAMPLE, hook=hook)
    return res, r, start


def test_arm_spline_muscles_match_pyelastica(arm_case):
    res, ref, start = arm_case
    assert moved(ref, start) > 0.05  # the muscles bend the arm substantially
    dx = np.abs(res.positions[-1] - positions(ref)).max()
    dq = np.abs(res.directors[-1] - directors(ref)).max()
    assert dx <= TOL_X, f"max node difference {dx:.3g} m"
    assert dq <= TOL_Q, f"max director difference {dq:.3g}"


# ------------------------------------------------------------------------------- single-rod forcings
N_STEPS = 1500
DT = 1e-4


def _pair(n=12, start=(0.0, 0.0, 0.0), direction=Z, normal=X_):
    sk = core.RodSystem()
    sk.add_straight_rod(
        n,
        np.asarray(start, float),
        direction,
        normal,
        1.0,
        R_ARM,
        RHO,
        youngs_modulus=E_ARM,
        shear_modulus=G_ARM,
    )
    sim = Sim()
    ref = straight_rod(n, start, direction, normal, 1.0, R_ARM, RHO, E_ARM, G_ARM)
    sim.append(ref)
    return sk, sim, ref


CASES = {}


def case(fn):
    CASES[fn.__name__] = fn
    return fn


@case
def damper_uniform():
    sk, sim, ref = _pair()
    sk.add_one_end_fixed(0)
    sim.constrain(ref).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    sk.add_endpoint_forces(0, np.zeros(3), np.array([20.0, 5.0, 0.0]), 0.01)
    sim.add_forcing_to(ref).using(
        ea.EndpointForces,
        start_force=np.zeros(3),
        end_force=np.array([20.0, 5.0, 0.0]),
        ramp_up_time=0.01,
    )
    sk.add_damper(0, "uniform", DT, 3.0)
    sim.dampen(ref).using(ea.AnalyticalLinearDamper, uniform_damping_constant=3.0, time_step=DT)
    return sk, sim, [ref]


@case
def damper_physical():
    sk, sim, ref = _pair()
    sk.add_one_end_fixed(0)
    sim.constrain(ref).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    sk.add_uniform_torques(0, 30.0, np.array([0.0, 1.0, 0.0]))
    sim.add_forcing_to(ref).using(
        ea.UniformTorques, torque=30.0, direction=np.array([0.0, 1.0, 0.0])
    )
    sk.add_damper(0, "physical", DT, 2.0, 0.01)
    sim.dampen(ref).using(
        ea.AnalyticalLinearDamper,
        translational_damping_constant=2.0,
        rotational_damping_constant=0.01,
        time_step=DT,
    )
    return sk, sim, [ref]


@case
def damper_constant_uniform_forces():
    sk, sim, ref = _pair()
    sk.add_one_end_fixed(0)
    sim.constrain(ref).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    sk.add_uniform_forces(0, 40.0, np.array([1.0, 1.0, 0.0]) / np.sqrt(2))
    sim.add_forcing_to(ref).using(
        ea.UniformForces, force=40.0, direction=np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    )
    sk.add_damper(0, "damping_constant", DT, 10.0)
    sim.dampen(ref).using(ea.AnalyticalLinearDamper, damping_constant=10.0, time_step=DT)
    return sk, sim, [ref]


@case
def free_rod():
    """No boundary condition, undamped: end forces and a uniform torque spin and stretch it."""
    sk, sim, ref = _pair(n=10, start=(0.1, -0.2, 0.3), direction=X_, normal=Z)
    sk.add_endpoint_forces(0, np.array([-5.0, 2.0, 1.0]), np.array([5.0, 0.0, -3.0]), 0.02)
    sim.add_forcing_to(ref).using(
        ea.EndpointForces,
        start_force=np.array([-5.0, 2.0, 1.0]),
        end_force=np.array([5.0, 0.0, -3.0]),
        ramp_up_time=0.02,
    )
    sk.add_uniform_torques(0, 4.0, np.array([0.0, 0.0, 1.0]))
    sim.add_forcing_to(ref).using(
        ea.UniformTorques, torque=4.0, direction=np.array([0.0, 0.0, 1.0])
    )
    return sk, sim, [ref]


@case
def muscle_torques_travelling_wave():
    """PyElastica's MuscleTorques (B-spline envelope) on a rod lying along x."""
    sk, sim, ref = _pair(n=15, direction=X_, normal=Y_)
    b = np.array([0.0, 17.4, 48.5, 5.4, 14.7, 0.0])
    kw = dict(
        base_length=1.0,
        b_coeff=b,
        period=0.5,
        wave_number=2 * np.pi,
        phase_shift=0.0,
        direction=np.array([0.0, 1.0, 0.0]),
        rest_lengths=ref.rest_lengths,
        ramp_up_time=0.05,
        with_spline=True,
    )
    sim.add_forcing_to(ref).using(ea.MuscleTorques, **kw)
    probe = ea.MuscleTorques(**kw)
    sk.add_muscle_torques(
        0, probe.my_spline, probe.s, 0.5, 2 * np.pi, 0.0, np.array([0.0, 1.0, 0.0]), 0.05
    )
    sk.add_damper(0, "uniform", DT, 1.0)
    sim.dampen(ref).using(ea.AnalyticalLinearDamper, uniform_damping_constant=1.0, time_step=DT)
    return sk, sim, [ref]


@case
def general_and_fixed_constraints():
    """GeneralConstraint (x, y of node 0 and rotation about lab z) + FixedConstraint at the end."""
    sk, sim, ref = _pair(n=12, direction=X_, normal=Z)
    sk.add_general_constraint(0, [0], [0], [True, True, False], [False, False, True])
    sim.constrain(ref).using(
        ea.GeneralConstraint,
        constrained_position_idx=(0,),
        constrained_director_idx=(0,),
        translational_constraint_selector=np.array([True, True, False]),
        rotational_constraint_selector=np.array([False, False, True]),
    )
    sk.add_fixed_constraint(0, [-1], [-1])
    sim.constrain(ref).using(
        ea.FixedConstraint, constrained_position_idx=(-1,), constrained_director_idx=(-1,)
    )
    sk.add_gravity(0, np.array([0.0, -9.81, -9.81]))
    sim.add_forcing_to(ref).using(ea.GravityForces, acc_gravity=np.array([0.0, -9.81, -9.81]))
    sk.add_uniform_torques(0, 3.0, np.array([1.0, 0.0, 0.0]))
    sim.add_forcing_to(ref).using(
        ea.UniformTorques, torque=3.0, direction=np.array([1.0, 0.0, 0.0])
    )
    return sk, sim, [ref]


@pytest.fixture(scope="module", params=sorted(CASES))
def forcing_case(request):
    sk, sim, refs = CASES[request.param]()
    sim.finalize()
    sk.finalize()
    start = [positions(r) for r in refs]
    run(sim, DT, N_STEPS)
    sk.step(DT, N_STEPS)
    return request.param, sk, refs, start


def test_single_rod_cases_match_pyelastica(forcing_case):
    name, sk, refs, start = forcing_case
    assert moved(refs[0], start[0]) > 1e-4, f"{name}: the case does not move"
    assert abs(sk.time - N_STEPS * DT) < 1e-12
    assert_rods_match(sk, refs)


def test_pefrl_matches_pyelastica():
    """PEFRL stage sequence (and the damper at every dynamic stage) on a clamped rod."""
    sk, sim, ref = _pair(n=10)
    sk.add_one_end_fixed(0)
    sim.constrain(ref).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    sk.add_endpoint_forces(0, np.zeros(3), np.array([10.0, 0.0, 0.0]), 0.01)
    sim.add_forcing_to(ref).using(
        ea.EndpointForces,
        start_force=np.zeros(3),
        end_force=np.array([10.0, 0.0, 0.0]),
        ramp_up_time=0.01,
    )
    sk.add_damper(0, "uniform", DT, 1.0)
    sim.dampen(ref).using(ea.AnalyticalLinearDamper, uniform_damping_constant=1.0, time_step=DT)
    sim.finalize()
    sk.finalize()
    start = positions(ref)
    run(sim, DT, 1000, stepper=ea.PEFRL())
    sk.step(DT, 1000, "PEFRL")
    assert moved(ref, start) > 1e-3
    assert_rods_match(sk, [ref])


# ------------------------------------------------------------------------------- two-rod joints
def _two_rods(layout):
    """Rod A along +x from the origin; rod B continues straight (+x) or turns up (+z)."""
    n, L = 10, 0.5
    dirB = X_ if layout == "straight" else Z
    startB = np.array([L, 0.0, 0.0])
    sk = core.RodSystem()
    sim = Sim()
    refs = []
    for start, d in ((np.zeros(3), X_), (startB, dirB)):
        sk.add_straight_rod(
            n, start, d, Y_, L, 0.02, RHO, youngs_modulus=E_ARM, shear_modulus=G_ARM
        )
        r = straight_rod(n, start, d, Y_, L, 0.02, RHO, E_ARM, G_ARM)
        sim.append(r)
        refs.append(r)
    return sk, sim, refs


JOINT_K, JOINT_NU, JOINT_KT, JOINT_NUT = 2e4, 0.5, 5.0, 1e-3


@pytest.fixture(
    scope="module",
    params=[(j, lay) for j in ("free", "hinge", "fixed") for lay in ("straight", "corner")],
    ids=lambda p: f"{p[0]}-{p[1]}",
)
def joint_case(request):
    joint, layout = request.param
    sk, sim, (a, b) = _two_rods(layout)
    sk.add_one_end_fixed(0)
    sim.constrain(a).using(
        ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
    )
    if joint == "free":
        sk.add_free_joint(0, -1, 1, 0, JOINT_K, JOINT_NU)
        sim.connect(a, b, first_connect_idx=-1, second_connect_idx=0).using(
            ea.FreeJoint, k=JOINT_K, nu=JOINT_NU
        )
    elif joint == "hinge":
        sk.add_hinge_joint(0, -1, 1, 0, JOINT_K, JOINT_NU, JOINT_KT, Y_)
        sim.connect(a, b, first_connect_idx=-1, second_connect_idx=0).using(
            ea.HingeJoint, k=JOINT_K, nu=JOINT_NU, kt=JOINT_KT, normal_direction=Y_
        )
    else:
        R = get_relative_rotation_two_systems(a, -1, b, 0)
        R_sk = sk.relative_rotation(0, -1, 1, 0)
        assert np.abs(R - R_sk).max() < 1e-15
        sk.add_fixed_joint(0, -1, 1, 0, JOINT_K, JOINT_NU, JOINT_KT, JOINT_NUT, R_sk)
        sim.connect(a, b, first_connect_idx=-1, second_connect_idx=0).using(
            ea.FixedJoint,
            k=JOINT_K,
            nu=JOINT_NU,
            kt=JOINT_KT,
            nut=JOINT_NUT,
            rest_rotation_matrix=R,
        )
    for i, r in enumerate((a, b)):
        sk.add_gravity(i, np.array([0.0, -9.81, -4.0]))
        sim.add_forcing_to(r).using(ea.GravityForces, acc_gravity=np.array([0.0, -9.81, -4.0]))
    sk.add_endpoint_forces(1, np.zeros(3), np.array([0.0, 0.3, 0.2]), 0.01)
    sim.add_forcing_to(b).using(
        ea.EndpointForces,
        start_force=np.zeros(3),
        end_force=np.array([0.0, 0.3, 0.2]),
        ramp_up_time=0.01,
    )
    for i, r in enumerate((a, b)):
        sk.add_damper(i, "uniform", DT, 2.0)
        sim.dampen(r).using(ea.AnalyticalLinearDamper, uniform_damping_constant=2.0, time_step=DT)
    sim.finalize()
    sk.finalize()
    start = positions(b)
    run(sim, DT, 1200)
    sk.step(DT, 1200)
    return sk, (a, b), start


def test_two_rod_joints_match_pyelastica(joint_case):
    sk, refs, start = joint_case
    assert moved(refs[1], start) > 1e-3
    assert_rods_match(sk, refs)


# ------------------------------------------------------------------------------- 2x2 grid
@pytest.fixture(scope="module")
def grid_case():
    """softkoop.rod.grid(2) against the same 12 rods, joints, BCs, dampers and inputs built
    by hand in PyElastica (inputs: one uniform y force per rod, changing every 100 steps)."""
    from softkoop.rod.presets import grid_layout

    model = rod.grid(2)
    cfg = model.config
    U = np.random.default_rng(5).uniform(-1, 1, (11, model.n_inputs))
    res = model.simulate(U, record=("positions", "directors"))
    geo = model.geometry
    edge, n = geo["edge_length"], cfg["n_elements"]
    sim = Sim()
    refs = []
    for start, d, _ in grid_layout(2, edge, np.zeros(3)):
        r = straight_rod(
            n,
            start,
            d,
            Y_,
            edge,
            cfg["radius"],
            cfg["density"],
            cfg["youngs_modulus"],
            cfg["youngs_modulus"] / 3.0,
        )
        sim.append(r)
        refs.append(r)
    # same registration order as the builder: BCs, joints, forcings, dampers
    for k, rd in enumerate(geo["rods"]):
        ja, jb = map(tuple, rd["junctions"])
        clamped = {tuple(c) for c in geo["clamped_junctions"]}
        if ja in clamped and jb in clamped:
            sim.constrain(refs[k]).using(
                ea.FixedConstraint,
                constrained_position_idx=(0, -1),
                constrained_director_idx=(0, -1),
            )
        elif ja in clamped:
            sim.constrain(refs[k]).using(
                ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
            )
    A = np.pi * cfg["radius"] ** 2
    lh = edge / n
    k_j = 0.25 * cfg["youngs_modulus"] * A / lh
    kt = 0.25 * cfg["youngs_modulus"] * (A * A / (4 * np.pi)) / lh
    for ra, ia, rb, ib in geo["joints"]:
        R = get_relative_rotation_two_systems(refs[ra], ia, refs[rb], ib)
        sim.connect(refs[ra], refs[rb], first_connect_idx=ia, second_connect_idx=ib).using(
            ea.FixedJoint, k=k_j, nu=0.0, kt=kt, nut=0.0, rest_rotation_matrix=R
        )
    forces = []
    for k, r in enumerate(refs):
        f = ea.UniformForces(force=0.0, direction=Y_)
        forces.append(f)
        sim.add_forcing_to(r).using(_Proxy, f)
    for r in refs:
        sim.dampen(r).using(
            ea.AnalyticalLinearDamper, damping_constant=cfg["damping_constant"], time_step=1e-4
        )
    sim.finalize()
    start = [positions(r) for r in refs]

    def hook(s):
        for k, f in enumerate(forces):
            f.force = (cfg["force_scale"] * U[s, k] * Y_).reshape(3, 1)

    run(sim, 1e-4, 1100, every=100, hook=hook)
    return model, res, refs, start


class _Proxy(ea.NoForces):
    """Forward to a UniformForces object whose force the test changes between samples."""

    def __init__(self, inner):
        super().__init__()
        self.inner = inner

    def apply_forces(self, system, time=np.float64(0.0)):
        self.inner.apply_forces(system, time)


def test_grid_2x2_matches_pyelastica(grid_case):
    model, res, refs, start = grid_case
    assert max(np.abs(positions(r) - s).max() for r, s in zip(refs, start)) > 1e-3
    for k, r in enumerate(refs):
        dx = np.abs(res.positions[-1, k] - positions(r)).max()
        dq = np.abs(res.directors[-1, k] - directors(r)).max()
        assert dx <= TOL_X, f"grid rod {k}: max node difference {dx:.3g} m"
        assert dq <= TOL_Q, f"grid rod {k}: max director difference {dq:.3g}"
