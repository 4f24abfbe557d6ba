"""Ring rods (CosseratRod.ring_rod) against pyelastica 1.0.0: the same arrays at construction and
after finalize (rest strains taken from the initial ring), the same motion of a ring pulled
apart at two opposite nodes by a Python forcing and of a ring hanging from one node (the
upstream ring example's shape), under gravity and damping, and restart files across engines."""

import numpy as np
import pytest

elastica = pytest.importorskip("elastica")

import softkoop.elastica as sk  # noqa: E402
from helpers.elastica_comparison import assert_same_motion, engine, recorder, run_both  # noqa: E402
from helpers.elastica_scripts import integrate_recorded, simulator_class  # noqa: E402
from softkoop.elastica._rod import ARRAY_FIELDS  # noqa: E402

N = 16
DT = 1e-4
# The pulling forcing is Python code on purpose (what a ring supports besides gravity).
pytestmark = pytest.mark.filterwarnings("ignore::softkoop.elastica.SlowPathWarning")


@pytest.fixture(autouse=True)
def _restore_pyelastica_requisites():
    """pyelastica's ring_rod appends Constraints to the class-wide CosseratRod.REQUISITE_MODULES,
    which would make every later straight rod of the test session require Constraints."""
    saved = list(elastica.CosseratRod.REQUISITE_MODULES)
    yield
    elastica.CosseratRod.REQUISITE_MODULES[:] = saved


def _ring(ea):
    return ea.CosseratRod.ring_rod(
        N,
        np.array([0.1, 0.0, 0.2]),
        np.array([0.0, 0.0, 1.0]),
        np.array([1.0, 0.0, 0.0]),
        1.0,
        0.02,
        1000.0,
        youngs_modulus=1e6,
        shear_modulus=1e6 / 3.0,
    )


def test_construction_matches_pyelastica():
    ours, ref = _ring(sk), _ring(elastica)
    assert ours.ring_rod_flag and ours.n_nodes == ref.n_nodes == N
    for name in ARRAY_FIELDS:
        np.testing.assert_array_equal(getattr(ours, name), getattr(ref, name), err_msg=name)


def _pulled_ring_simulator(ea, store):
    """The ring under gravity and damping, pulled apart at nodes 0 and N/2; finalized."""

    Sim = simulator_class(ea, "Constraints", "Forcing", "Damping", "CallBacks")

    class PullApart(ea.NoForces):
        def apply_forces(self, system, time=np.float64(0.0)):
            system.external_forces[1, 0] -= 0.05
            system.external_forces[1, N // 2] += 0.05

    sim = Sim()
    rod = _ring(ea)
    sim.append(rod)
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array([0.0, 0.0, -9.81]))
    sim.add_forcing_to(rod).using(PullApart)
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, damping_constant=0.5, time_step=DT)
    sim.collect_diagnostics(rod).using(recorder(ea, 100), step_skip=100, store=store)
    sim.finalize()
    return sim, rod


def _pulled_ring(ea, n_steps=1500):
    store = {}
    sim, rod = _pulled_ring_simulator(ea, store)
    store["rest_kappa"] = [rod.rest_kappa.copy()]
    store["rest_sigma"] = [rod.rest_sigma.copy()]
    rod.omega_collection[0, 3] += 0.5  # a twist the ring has to carry round
    ea.integrate(ea.PositionVerlet(), sim, n_steps * DT, n_steps, progress_bar=False)
    return store


def test_pulled_ring_follows_pyelastica():
    ref, got = run_both(_pulled_ring)
    np.testing.assert_allclose(got["rest_kappa"], ref["rest_kappa"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(got["rest_sigma"], ref["rest_sigma"], rtol=0, atol=1e-15)
    assert np.max(np.abs(ref["rest_kappa"])) > 1.0  # the ring's own curvature 2π/L
    # Relative to the falling centre: the ring deforms, and both engines agree on how.
    shape = lambda r: r["position"] - r["position"].mean(axis=2, keepdims=True)  # noqa: E731
    assert np.max(np.abs(shape(ref)[-1] - shape(ref)[0])) > 1e-4
    # The ring's energies are those of small deviations from a large rest curvature (2π/L):
    # κ − κ⁰ carries the round-off of κ, relative to |κ| (the two engines' curvature kernels
    # round differently even on bitwise equal states), and the energy carries the round-off of
    # the positions, amplified by 1/(κ − κ⁰). The energy tolerance is what that conditioning
    # allows; the energy formulas themselves are checked to round-off in
    # test_rod_methods.py::test_methods_are_pyelastica_formulas.
    assert_same_motion(ref, got, energy_rtol=1e-11)
    # Round-off level: the ghost rates must be the undamped copies PyElastica's seam sees
    # (damped ghosts give ~3e-13 m here, still far inside 1e-9).
    assert np.max(np.abs(got["position"] - ref["position"])) < 1e-14


def _hanging_ring(ea, constraint, n_steps=1500):
    """The upstream ring example's shape: a ring held at one node, under gravity, damped."""

    Sim = simulator_class(ea, "Constraints", "Forcing", "Damping", "CallBacks")

    sim = Sim()
    rod = _ring(ea)
    sim.append(rod)
    if constraint == "one_end":
        sim.constrain(rod).using(
            ea.OneEndFixedBC, constrained_position_idx=(0,), constrained_director_idx=(0,)
        )
    else:  # node N/4 held in place but free to turn, element 3 kept from twisting
        sim.constrain(rod).using(
            ea.GeneralConstraint,
            constrained_position_idx=(N // 4,),
            constrained_director_idx=(3,),
            translational_constraint_selector=np.array([True, True, True]),
            rotational_constraint_selector=np.array([False, False, True]),
        )
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array([0.0, -9.80665, 0.0]))
    sim.dampen(rod).using(ea.AnalyticalLinearDamper, damping_constant=4e-3, time_step=DT)
    return integrate_recorded(ea, sim, rod, n_steps, DT, every=100)


@pytest.mark.parametrize("constraint", ["one_end", "general"])
def test_hanging_ring_follows_pyelastica(constraint):
    ref, got = run_both(_hanging_ring, constraint)
    assert_same_motion(ref, got, energy_rtol=1e-12)
    assert np.max(np.abs(got["position"] - ref["position"])) < 1e-14


def _restarted_ring(writer, reader, directory, n_steps=300):
    """n_steps under ``writer``, save_state, load_state into ``reader``'s simulator, n_steps more."""
    wa, ra = engine(writer), engine(reader)
    sim, rod = _pulled_ring_simulator(wa, {})
    rod.omega_collection[0, 3] += 0.5
    stepper, t = wa.PositionVerlet(), np.float64(0.0)
    for _ in range(n_steps):
        t = stepper.step(sim, t, DT)
    wa.save_state(sim, directory=str(directory), time=t)
    sim2, rod2 = _pulled_ring_simulator(ra, {})
    t = np.float64(ra.load_state(sim2, directory=str(directory)))
    stepper = ra.PositionVerlet()
    for _ in range(n_steps):
        t = stepper.step(sim2, t, DT)
    return rod2.position_collection.copy()


@pytest.mark.parametrize(
    "writer,reader", [("softkoop.elastica", "elastica"), ("elastica", "softkoop.elastica")]
)
def test_ring_restart_crosses_engines(tmp_path, writer, reader):
    ref = _restarted_ring("elastica", "elastica", tmp_path / "ref")
    got = _restarted_ring(writer, reader, tmp_path / "cross")
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)


def test_unsupported_operators_on_a_ring_raise_at_finalize():
    Sim = simulator_class(sk, "Constraints", "Forcing")

    sim = Sim()
    rod = _ring(sk)
    sim.append(rod)
    sim.constrain(rod).using(
        sk.OneEndFixedBC, constrained_position_idx=(3,), constrained_director_idx=(3,)
    )
    with pytest.raises(NotImplementedError, match="ring rod 0"):
        sim.finalize()


def test_a_ring_needs_the_constraints_module():
    Sim = simulator_class(sk, "Forcing")

    with pytest.raises(RuntimeError, match="Constraints"):
        Sim().append(_ring(sk))


def test_too_few_elements_is_refused():
    with pytest.raises(ValueError, match="n_elements"):
        sk.CosseratRod.ring_rod(
            2,
            np.zeros(3),
            np.array([0, 0, 1.0]),
            np.array([1.0, 0, 0]),
            1.0,
            0.1,
            1.0,
            youngs_modulus=1.0,
        )
