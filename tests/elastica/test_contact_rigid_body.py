"""Rod contact with fixed rigid bodies against pyelastica 1.0.0: a rod dropped across a
cylinder (with and without friction) and onto a sphere; the recorded callback data must
agree."""

import numpy as np
import pytest

import softkoop.elastica as sk
from helpers import contact_scripts as scripts

elastica = pytest.importorskip("elastica")

DT = 1e-4


def _rod_on_cylinder(ea, n_steps=2500, contact=True, friction=0.0, fixed=True, sphere=False):
    """A rod along x falls (gravity, initial speed) onto a cylinder lying along y below its
    middle, slightly off-centre so that it tips and slides."""

    class Sim(ea.BaseSystemCollection, ea.Constraints, ea.Forcing, ea.Contact, ea.CallBacks):
        pass

    sim = Sim()
    rod = ea.CosseratRod.straight_rod(
        16,
        np.array([-0.17, 0.0, 0.05]),
        np.array([1.0, 0.0, 0.0]),
        np.array([0.0, 0.0, 1.0]),
        0.3,
        0.008,
        1000.0,
        youngs_modulus=1e5,
    )
    rod.velocity_collection[2, :] = -0.5
    rod.velocity_collection[1, :] = 0.1
    sim.append(rod)
    if sphere:
        cylinder = ea.Sphere(center=np.array([0.04, 0.0, 0.0]), base_radius=0.03, density=1000.0)
    else:
        cylinder = ea.Cylinder(
            start=np.array([0.0, -0.1, 0.0]),
            direction=np.array([0.0, 1.0, 0.0]),
            normal=np.array([0.0, 0.0, 1.0]),
            base_length=0.2,
            base_radius=0.03,
            density=1000.0,
        )
    sim.append(cylinder)
    if fixed:
        sim.constrain(cylinder).using(
            ea.FixedConstraint, constrained_position_idx=(0,), constrained_director_idx=(0,)
        )
    sim.add_forcing_to(rod).using(ea.GravityForces, acc_gravity=np.array([0.0, 0.0, -9.80665]))
    if contact:
        sim.detect_contact_between(rod, cylinder).using(
            ea.RodSphereContact if sphere else ea.RodCylinderContact,
            k=5e3,
            nu=2.0,
            velocity_damping_coefficient=10.0,
            friction_coefficient=friction,
        )
    return sim, rod, cylinder, n_steps


def _run(ea, **kwargs):
    sim, rod, cylinder, n_steps = _rod_on_cylinder(ea, **kwargs)
    store = scripts.record(
        ea,
        sim,
        [rod, cylinder],
        100,
        lambda s: (
            s[0].position_collection.copy(),
            s[1].position_collection.copy(),
            s[0].compute_translational_energy(),
        ),
    )
    scripts.integrate(ea, sim, n_steps, DT)
    return scripts.columns(store)


@pytest.mark.parametrize("sphere,friction", [(False, 0.0), (False, 0.4), (True, 0.4)])
def test_rod_on_fixed_body_matches_pyelastica(sphere, friction):
    xr, cr, er = _run(elastica, friction=friction, sphere=sphere)
    xs, cs, es = _run(sk, friction=friction, sphere=sphere)
    x_free, _, _ = _run(sk, contact=False, sphere=sphere)
    assert np.abs(x_free[-1] - xr[-1]).max() > 1e-2  # the cylinder stopped the rod
    np.testing.assert_allclose(xs, xr, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(cs, cr)  # held in place in both
    np.testing.assert_allclose(es, er, rtol=1e-12, atol=1e-12 * er.max())


def test_friction_acts():
    x0, _, _ = _run(sk, friction=0.0)
    x1, _, _ = _run(sk, friction=0.4)
    assert np.abs(x0[-1] - x1[-1]).max() > 1e-4


@pytest.mark.parametrize("sphere", [False, True])
def test_free_body_raises(sphere):
    sim, *_ = _rod_on_cylinder(sk, fixed=False, sphere=sphere)
    with pytest.raises(NotImplementedError, match="FixedConstraint"):
        sim.finalize()


def test_contact_class_must_match_the_body():
    sim, rod, cylinder, _ = _rod_on_cylinder(sk, contact=False)
    sim.detect_contact_between(rod, cylinder).using(sk.RodSphereContact, k=1.0, nu=0.0)
    with pytest.raises(TypeError, match="Sphere"):
        sim.finalize()
